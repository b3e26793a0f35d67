"""The controller's typed configuration: gains (Table 1 and 2 of the paper) and guidance limits.

Loaded once at the edge from a TOML file (default ``controller_service/data/gains.toml``);
every key is required and checked. Vectors are per DOF.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from auv_core.config import (
    NONNEG,
    POS,
    ConfigError,
    build_section,
    choice,
    flag,
    num,
    table_at,
    vec,
)

V6 = tuple[float, float, float, float, float, float]
V3 = tuple[float, float, float]

METHODS = ("aftfontsmc", "method1", "method2", "method3", "remus")
#: The methods of the paper (its Table 3); "remus" is the project's practitioner's baseline.
PAPER_METHODS = METHODS[:4]


class GainsError(ConfigError):
    """A gains file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Kinematic:
    """Outer loop, eq. 26-28."""

    kappa_eta: V6 = vec(6, POS)
    kappa_s: V6 = vec(6, POS)
    rho_s: V6 = vec(6, NONNEG)
    omega_s: V6 = vec(6, POS)


@dataclass(frozen=True)
class Fontsm:
    """FoNTSM manifold, eq. 31."""

    alpha: float = num(POS)
    m1: float = num(POS)
    m2: float = num(POS)
    p1: float = num(POS)
    p2: float = num(POS)
    X1: V6 = vec(6, POS)
    X2: V6 = vec(6, POS)


@dataclass(frozen=True)
class Reaching:
    """Reaching law eq. 40 and the switching control eq. 42."""

    z1: float = num(POS)
    z2: float = num(POS)
    h1: float = num(POS)
    h2: float = num(POS)
    X3: V6 = vec(6, POS)
    X4: V6 = vec(6, POS)
    delta_s: float = num(POS)


@dataclass(frozen=True)
class Adaptive:
    """Fractional adaptive law eq. 43 and the dead zone of Remark 10."""

    phi: V3 = vec(3, NONNEG)
    lam0: V3 = vec(3, NONNEG)
    dead_zone: float = num(NONNEG)


@dataclass(frozen=True)
class Guidance:
    """How the underactuated sway and heave errors are removed (docs/paper_notes.md)."""

    mode: str = choice("velocity", "literal")
    position_gain_scale: float = num(POS)
    max_correction_m_s: float = num(POS)
    u_min_m_s: float = num(NONNEG)
    u_max_m_s: float = num(POS)
    rate_max_rad_s: float = num(POS)
    theta_max_rad: float = num(POS)
    integral_limit: V6 = vec(6, POS)
    nu_c_dot_filter_s: float = num(POS)
    anti_windup: bool = flag()
    # The actuators' authority (docs/paper_notes.md, section 8); a fraction of 0 turns its
    # shaping off (the loop of section 3).
    pitch_hold_fraction: float = num(NONNEG)  # of the shifter's moment, for a steady theta_c
    pitch_accel_fraction: float = num(NONNEG)  # of the shifter's moment, to stop the pitch
    pitch_rate_fraction: float = num(NONNEG)  # of the shifter's speed, for theta_c_dot and q_c
    yaw_accel_fraction: float = num(NONNEG)  # of the rudder's moment at the current speed
    anti_windup_rate: bool = flag()  # freeze also while a servo is rate-limited


@dataclass(frozen=True)
class Allocation:
    speed_floor_m_s: float = num(POS)


@dataclass(frozen=True)
class Method1:
    """Non-singular fixed-time sliding surface (paper Section 4.2, ref. [26])."""

    l4: V6 = vec(6, POS)
    l5: V6 = vec(6, POS)
    l6: V6 = vec(6, POS)
    z1: float = num(POS)
    z2: float = num(POS)
    eps_s: float = num(NONNEG)
    l_s: float = num(NONNEG)
    boundary_layer: float = num(NONNEG)
    scale_by_mass: bool = flag()


@dataclass(frozen=True)
class Method2:
    """Finite-time integral sliding mode (paper Section 4.2, ref. [13])."""

    l2: V6 = vec(6, POS)
    l3: V6 = vec(6, POS)
    gamma1: float = num(POS)
    q1: float = num(POS)
    eps_s: float = num(NONNEG)
    l_s: float = num(NONNEG)
    boundary_layer: float = num(NONNEG)
    scale_by_mass: bool = flag()


@dataclass(frozen=True)
class Method3:
    """Robust integral sliding mode (paper Section 4.2, ref. [5])."""

    l1: V6 = vec(6, POS)
    eps_s: float = num(NONNEG)
    l_s: float = num(NONNEG)
    boundary_layer: float = num(NONNEG)
    scale_by_mass: bool = flag()


@dataclass(frozen=True)
class Remus:
    """A REMUS-class autopilot (docs/paper_notes.md, "A practitioner's baseline").

    Integral line-of-sight heading (Fossen 2021, ch. 12; Borhaug, Pavlov & Pettersen 2008), a
    depth -> pitch -> moving-mass cascade and a surge PI with drag feed-forward, each loop's
    gain in the unit of the acceleration it asks for (tau = M_ii times it). The ``*_int_max``
    bound what an integral term may contribute, in the unit of that term.
    """

    k_x: float = num(NONNEG)  # along-track P on the surge command [1/s]
    k_ix: float = num(NONNEG)  # along-track I [1/s^2]
    along_max_m_s: float = num(NONNEG)  # |u_c - |p_d_dot|| from the along-track PI
    along_int_max_m_s: float = num(NONNEG)
    k_u: float = num(POS)  # surge P [1/s]
    k_iu: float = num(NONNEG)  # surge I [1/s^2]
    surge_int_max_m_s2: float = num(NONNEG)
    lookahead_m: float = num(POS)  # ILOS look-ahead distance Delta
    k_y: float = num(NONNEG)  # ILOS integral gain kappa (0: plain LOS)
    cross_int_max_m: float = num(NONNEG)  # |kappa y_int|: the crab angle <= atan(this / Delta)
    k_psi: float = num(POS)  # heading P [1/s^2]; r_c = k_psi / k_r ssa(psi_d - psi)
    k_r: float = num(POS)  # yaw-rate damping [1/s]
    k_ipsi: float = num(NONNEG)  # heading I [1/s^3]
    heading_int_max_rad_s2: float = num(NONNEG)
    k_z: float = num(NONNEG)  # depth P [1/m]: theta_d = theta_path + atan(k_z e_z + ...)
    k_iz: float = num(NONNEG)  # depth I [1/(m s)]
    depth_int_max: float = num(NONNEG)  # |k_iz int e_z|, inside the atan
    k_theta: float = num(POS)  # pitch P [1/s^2]; q_c = k_theta / k_q (theta_d - theta)
    k_q: float = num(POS)  # pitch-rate damping [1/s]
    k_itheta: float = num(NONNEG)  # pitch I [1/s^3]
    pitch_int_max_rad_s2: float = num(NONNEG)
    k_phi: float = num(NONNEG)  # roll P [1/s^2]
    k_p: float = num(NONNEG)  # roll-rate damping [1/s]


@dataclass(frozen=True)
class Gains:
    kinematic: Kinematic
    fontsm: Fontsm
    reaching: Reaching
    adaptive: Adaptive
    guidance: Guidance
    allocation: Allocation
    method1: Method1
    method2: Method2
    method3: Method3
    remus: Remus
    source: str = "<memory>"


_SECTIONS: dict[str, type] = {
    "kinematic": Kinematic,
    "fontsm": Fontsm,
    "reaching": Reaching,
    "adaptive": Adaptive,
    "guidance": Guidance,
    "allocation": Allocation,
    "method1": Method1,
    "method2": Method2,
    "method3": Method3,
    "remus": Remus,
}


def default_gains_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "gains.toml"


def load_gains(path: str | Path | None = None) -> Gains:
    """Read and validate a gains file (default: the paper's Table 1 and 2).

    A file that starts with ``extends = "default"`` lists only what it changes from the
    shipped gains (see ``data/gains_fixed_time.toml``).
    """
    path = Path(path) if path is not None else default_gains_path()
    data = _read(path)
    base = data.pop("extends", None)
    if base is not None:
        if base != "default":
            raise GainsError(f'{path}: extends must be "default" (the shipped gains), got {base!r}')
        data = _merge(_read(default_gains_path()), data, str(path))
    return gains_from_dict(data, source=str(path))


def _read(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise GainsError(f"{path}: cannot read gains: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise GainsError(f"{path}: not valid TOML: {exc}") from exc


def _merge(base: dict[str, Any], over: dict[str, Any], src: str) -> dict[str, Any]:
    """``base`` with the tables of ``over`` laid on top key by key (an overlay file)."""
    out = {name: dict(table) for name, table in base.items()}
    for name, table in over.items():
        if name not in out or not isinstance(table, dict):
            raise GainsError(f"{src}: unknown table [{name}]")
        for key, value in table.items():
            if key not in out[name]:
                raise GainsError(f"{src}: unknown key {name}.{key}")
            out[name][key] = value
    return out


def gains_from_dict(data: dict[str, Any], *, source: str = "<memory>") -> Gains:
    for key in data:
        if key not in _SECTIONS:
            raise GainsError(f"{source}: unknown table [{key}]")
    sections = {
        name: build_section(
            table_at(data, (name,), source, GainsError), name, cls, source, GainsError
        )
        for name, cls in _SECTIONS.items()
    }
    gains = Gains(**sections, source=source)
    f = gains.fontsm
    if not 0.0 < f.alpha < 1.0:
        raise GainsError(f"{source}: fontsm.alpha = {f.alpha} must be in (0, 1)")
    if gains.guidance.u_min_m_s > gains.guidance.u_max_m_s:
        raise GainsError(f"{source}: guidance.u_min_m_s must not exceed guidance.u_max_m_s")
    g = gains.guidance
    for key in ("pitch_hold_fraction", "pitch_accel_fraction", "pitch_rate_fraction",
                "yaw_accel_fraction"):  # fmt: skip
        if getattr(g, key) > 1.0:
            raise GainsError(f"{source}: guidance.{key} must not exceed 1 (a share of a limit)")
    # Holding theta_c and stopping the pitch share the one moment of the shifter.
    if g.pitch_hold_fraction + g.pitch_accel_fraction > 1.0:
        raise GainsError(f"{source}: guidance.pitch_hold_fraction + "
                         "guidance.pitch_accel_fraction must not exceed 1")  # fmt: skip
    return gains
