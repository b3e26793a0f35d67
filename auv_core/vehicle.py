"""Vehicle parameters: one TOML file per vehicle, loaded once into frozen dataclasses.

The file format is documented by ``auv_core/data/auv2000.toml``. Every key is required, unknown
keys are refused (a typo must not silently fall back to a default), and every number is checked
for finiteness and sign. Errors are :class:`ParameterError` and name the offending key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from auv_core.config import ANY, NONNEG, NONPOS, POS, ConfigError, build_section, num, table_at, vec
from auv_core.kinematics import FloatArray


class ParameterError(ConfigError):
    """A vehicle parameter file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Hull:
    length_m: float = num(POS)
    diameter_m: float = num(POS)
    overall_length_m: float = num(POS)


@dataclass(frozen=True)
class RigidBody:
    mass_kg: float = num(POS)
    gravity_m_s2: float = num(POS)
    buoyancy_N: float = num(POS)
    Ixx_kg_m2: float = num(POS)
    Iyy_kg_m2: float = num(POS)
    Izz_kg_m2: float = num(POS)
    r_g_m: tuple[float, float, float] = vec(3)
    r_b_m: tuple[float, float, float] = vec(3)

    @property
    def weight_N(self) -> float:
        return self.mass_kg * self.gravity_m_s2


@dataclass(frozen=True)
class AddedMass:
    X_udot: float = num(NONPOS)
    Y_vdot: float = num(NONPOS)
    Z_wdot: float = num(NONPOS)
    K_pdot: float = num(NONPOS)
    M_qdot: float = num(NONPOS)
    N_rdot: float = num(NONPOS)
    Y_rdot: float = num(ANY)
    Z_qdot: float = num(ANY)


@dataclass(frozen=True)
class LinearDamping:
    X_u: float = num(NONPOS)
    Y_v: float = num(NONPOS)
    Z_w: float = num(NONPOS)
    K_p: float = num(NONPOS)
    M_q: float = num(NONPOS)
    N_r: float = num(NONPOS)


@dataclass(frozen=True)
class QuadraticDamping:
    X_uabsu: float = num(NONPOS)
    Y_vabsv: float = num(NONPOS)
    Z_wabsw: float = num(NONPOS)
    K_pabsp: float = num(NONPOS)
    M_qabsq: float = num(NONPOS)
    N_rabsr: float = num(NONPOS)
    N_vabsv: float = num(ANY)
    M_wabsw: float = num(ANY)
    Y_rabsr: float = num(ANY)
    Z_qabsq: float = num(ANY)


@dataclass(frozen=True)
class BodyLift:
    """Hull lift, Y = Y_uv |u| v, N = N_uv |u| v (and the vertical pair). See docs/model.md."""

    Y_uv: float = num(NONPOS)
    Z_uw: float = num(NONPOS)
    N_uv: float = num(ANY)
    M_uw: float = num(ANY)


@dataclass(frozen=True)
class WingLift:
    Z_uw: float = num(NONPOS)
    Z_uq: float = num(ANY)
    M_uw: float = num(ANY)
    M_uq: float = num(NONPOS)


@dataclass(frozen=True)
class Propeller:
    thrust_forward_max_N: float = num(POS)
    thrust_reverse_max_N: float = num(NONNEG)
    roll_torque_per_thrust_m: float = num(ANY)
    time_constant_s: float = num(POS)


@dataclass(frozen=True)
class Rudder:
    angle_max_rad: float = num(POS)
    Y_uudelta: float = num(ANY)
    lever_m: float = num(POS)
    X_uudeltadelta: float = num(NONPOS)
    rate_max_rad_s: float = num(POS)
    bandwidth_rad_s: float = num(POS)


@dataclass(frozen=True)
class PitchShifter:
    mass_kg: float = num(POS)
    stroke_m: float = num(POS)
    rate_max_m_s: float = num(POS)
    bandwidth_rad_s: float = num(POS)


@dataclass(frozen=True)
class RollMasses:
    count: float = num(POS)
    mass_kg: float = num(POS)
    eccentricity_m: float = num(POS)
    angle_max_rad: float = num(POS)
    rate_max_rad_s: float = num(POS)
    bandwidth_rad_s: float = num(POS)


@dataclass(frozen=True)
class Operating:
    """What a mission may ask of the vehicle: the depth band, speeds, climb and turn limits,
    and how far from home it may go.

    The planner refuses missions outside them (auv_core/mission/planner.py)."""

    min_depth_m: float = num(NONNEG)
    max_depth_m: float = num(POS)
    max_speed_m_s: float = num(POS)
    min_speed_m_s: float = num(POS)
    max_climb_rad: float = num(POS)
    min_turn_radius_m: float = num(POS)
    max_range_m: float = num(POS)


@dataclass(frozen=True)
class Water:
    """The water the vehicle is in: density, the pressure at its surface, its temperature."""

    density_kg_m3: float = num(POS)
    surface_pressure_Pa: float = num(NONNEG)
    temperature_C: float = num(ANY)


@dataclass(frozen=True)
class DepthSensor:
    """A pressure sensor at the body origin (vehicle_sim/depth_sensor.py)."""

    resolution_Pa: float = num(POS)
    noise_std_Pa: float = num(NONNEG)
    rate_hz: float = num(POS)


@dataclass(frozen=True)
class Battery:
    """The pack and what draws from it (vehicle_sim/battery.py)."""

    capacity_Wh: float = num(POS)
    cells: float = num(POS)
    cell_full_V: float = num(POS)
    cell_empty_V: float = num(POS)
    internal_resistance_ohm: float = num(NONNEG)
    hotel_load_W: float = num(NONNEG)
    propulsive_efficiency: float = num(POS)
    propeller_diameter_m: float = num(POS)
    actuator_efficiency: float = num(POS)
    rudder_hinge_arm_m: float = num(NONNEG)


@dataclass(frozen=True)
class VehicleParams:
    """All numbers of one vehicle. Build with :func:`load_vehicle_params`."""

    hull: Hull
    rigid_body: RigidBody
    added_mass: AddedMass
    linear: LinearDamping
    quadratic: QuadraticDamping
    body_lift: BodyLift
    wing_lift: WingLift
    propeller: Propeller
    rudder: Rudder
    pitch_shifter: PitchShifter
    roll_masses: RollMasses
    operating: Operating
    water: Water
    depth_sensor: DepthSensor
    battery: Battery
    source: str = "<memory>"

    @cached_property
    def mass_matrix(self) -> FloatArray:
        """M = M_RB + M_A, constant (Fossen eq. 6.5). Read-only, shape (6, 6)."""
        from auv_core.hydrodynamics import mass_matrix

        out = mass_matrix(self)
        out.setflags(write=False)
        return out

    @cached_property
    def mass_matrix_inv(self) -> FloatArray:
        """M^-1, computed once. Read-only, shape (6, 6)."""
        out = np.asarray(np.linalg.inv(self.mass_matrix), dtype=np.float64)
        out.setflags(write=False)
        return out

    @property
    def x_g_max_m(self) -> float:
        """Largest CG shift along x the pitch shifter can make (m)."""
        s = self.pitch_shifter
        return s.mass_kg * s.stroke_m / self.rigid_body.mass_kg

    @property
    def y_g_max_m(self) -> float:
        """Largest CG shift along y the roll masses can make (m)."""
        r = self.roll_masses
        moment = r.count * r.mass_kg * r.eccentricity_m
        return moment * math.sin(r.angle_max_rad) / self.rigid_body.mass_kg


# TOML table path for each section of VehicleParams.
_SECTIONS: dict[str, tuple[tuple[str, ...], type]] = {
    "hull": (("hull",), Hull),
    "rigid_body": (("rigid_body",), RigidBody),
    "added_mass": (("added_mass",), AddedMass),
    "linear": (("damping", "linear"), LinearDamping),
    "quadratic": (("damping", "quadratic"), QuadraticDamping),
    "body_lift": (("lift", "body"), BodyLift),
    "wing_lift": (("lift", "wing"), WingLift),
    "propeller": (("propeller",), Propeller),
    "rudder": (("rudder",), Rudder),
    "pitch_shifter": (("pitch_shifter",), PitchShifter),
    "roll_masses": (("roll_masses",), RollMasses),
    "operating": (("operating",), Operating),
    "water": (("water",), Water),
    "depth_sensor": (("depth_sensor",), DepthSensor),
    "battery": (("battery",), Battery),
}


def default_params_path() -> Path:
    """The AUV2000 parameter file shipped with the package."""
    return Path(__file__).resolve().parent / "data" / "auv2000.toml"


def load_vehicle_params(path: str | Path | None = None) -> VehicleParams:
    """Read and validate a vehicle TOML file (default: the shipped AUV2000).

    Raises
    ------
    ParameterError
        On a missing or unknown key, a non-number, NaN or infinity, a wrong sign, or a mass
        matrix that is not symmetric positive definite.
    """
    path = Path(path) if path is not None else default_params_path()
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read vehicle parameters: {exc}") from exc
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML: {exc}") from exc
    return params_from_dict(data, source=str(path))


def params_from_dict(data: dict[str, Any], *, source: str = "<memory>") -> VehicleParams:
    """Validate a parsed parameter table (see :func:`load_vehicle_params`)."""
    known_top = {table_path[0] for table_path, _ in _SECTIONS.values()}
    for key in data:
        if key not in known_top:
            raise ParameterError(f"{source}: unknown table [{key}]")
    sections: dict[str, Any] = {}
    for attr, (table_path, cls) in _SECTIONS.items():
        sections[attr] = _build_section(data, table_path, cls, source)
    for top in ("damping", "lift"):
        subs = {p[1] for p, _ in _SECTIONS.values() if p[0] == top}
        for key in data.get(top, {}):
            if key not in subs:
                raise ParameterError(f"{source}: unknown table [{top}.{key}]")
    params = VehicleParams(**sections, source=source)
    check_physics(params, source)
    return params


def _build_section(data: dict[str, Any], table_path: tuple[str, ...], cls: type, src: str) -> Any:
    table = table_at(data, table_path, src, ParameterError)
    return build_section(table, ".".join(table_path), cls, src, ParameterError)


def check_physics(p: VehicleParams, src: str) -> None:
    """ParameterError if ``p`` is not a physical, statically stable vehicle (``src`` names it)."""
    m = p.mass_matrix
    if not np.allclose(m, m.T, rtol=0.0, atol=1e-12):
        raise ParameterError(f"{src}: mass matrix M = M_RB + M_A is not symmetric")
    eig = np.linalg.eigvalsh(m)
    if eig[0] <= 0.0:
        raise ParameterError(
            f"{src}: mass matrix M = M_RB + M_A is not positive definite (smallest eigenvalue "
            f"{eig[0]:.4g}); check rigid_body.*, added_mass.Y_rdot and added_mass.Z_qdot"
        )
    # Lift in each plane is |u| times a 2x2 form in (velocity, rate); it must not create energy.
    wing = p.wing_lift
    form = np.array([[wing.Z_uw, 0.5 * (wing.Z_uq + wing.M_uw)], [0.0, wing.M_uq]])
    form[1, 0] = form[0, 1]
    if np.linalg.eigvalsh(form)[-1] > 1e-6 * max(1.0, abs(wing.Z_uw)):
        raise ParameterError(
            f"{src}: lift.wing is not dissipative: the form [[Z_uw, (Z_uq+M_uw)/2], "
            "[., M_uq]] must be negative semidefinite (lift at one point gives "
            "Z_uq = M_uw and M_uq = Z_uq^2 / Z_uw)"
        )
    rb = p.rigid_body
    if rb.r_g_m[2] <= rb.r_b_m[2]:
        raise ParameterError(
            f"{src}: rigid_body.r_g_m z = {rb.r_g_m[2]} must be below (greater than) "
            f"rigid_body.r_b_m z = {rb.r_b_m[2]} for a statically stable vehicle"
        )
    if p.roll_masses.angle_max_rad >= math.pi / 2:
        raise ParameterError(f"{src}: roll_masses.angle_max_rad must be below pi/2")
    op = p.operating
    if op.min_depth_m >= op.max_depth_m:
        raise ParameterError(f"{src}: operating.min_depth_m must be below operating.max_depth_m")
    if op.min_speed_m_s >= op.max_speed_m_s:
        raise ParameterError(f"{src}: operating.min_speed_m_s must be below "
                             "operating.max_speed_m_s")  # fmt: skip
    if op.max_climb_rad >= math.pi / 2:
        raise ParameterError(f"{src}: operating.max_climb_rad must be below pi/2")
    bat = p.battery
    if bat.cell_empty_V >= bat.cell_full_V:
        raise ParameterError(f"{src}: battery.cell_empty_V must be below battery.cell_full_V")
    if bat.cells != round(bat.cells):
        raise ParameterError(f"{src}: battery.cells must be a whole number")
    for key in ("propulsive_efficiency", "actuator_efficiency"):
        if getattr(bat, key) > 1.0:
            raise ParameterError(f"{src}: battery.{key} must be at most 1")
