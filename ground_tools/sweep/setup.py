"""What a point means for the closed loop: the plant, the controller's model and gains, the start.

One home for the translations that ``reproduce`` and ``sweep`` share: vehicle overrides, the
nominal-model factors, parameter overrides and the initial-state generators.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import replace
from functools import lru_cache
from typing import Any

import numpy as np

from auv_core.trajectories import scenario_initial_eta, scenario_reference
from auv_core.vehicle import VehicleParams, check_physics, load_vehicle_params
from controller_service.gains import Gains, load_gains
from controller_service.nominal import load_perturbation, perturbed
from ground_tools.sweep.spec import InitialState, Point, vehicle_key_parts
from vehicle_sim import plant


@lru_cache(maxsize=8)
def _vehicle(path: str | None) -> VehicleParams:
    return load_vehicle_params(path)


@lru_cache(maxsize=32)
def _gains(path: str | None) -> Gains:
    return load_gains(path)


def with_vehicle_overrides(
    params: VehicleParams, overrides: Iterable[tuple[str, float]]
) -> VehicleParams:
    """``params`` with ``section.field`` values replaced (e.g. pitch_shifter.rate_max_m_s), or
    ``section.field[i]`` elements of a vector (e.g. rigid_body.r_g_m[2])."""
    for key, value in overrides:
        section, _, name = key.partition(".")
        sec = getattr(params, section)
        field, index = vehicle_key_parts(name)
        new: Any = float(value)
        if index is not None:
            elements = list(getattr(sec, field))
            elements[index] = new
            new = tuple(elements)
        params = replace(params, **{section: replace(sec, **{field: new})})
    if not overrides:
        return params
    params = replace(params, source=f"{params.source} with {dict(overrides)}")
    check_physics(params, params.source)  # e.g. a CG moved above the CB
    return params


def with_model_factors(model: VehicleParams, factors: Iterable[tuple[str, float]]) -> VehicleParams:
    """The nominal model with the sweep's factors (see :mod:`ground_tools.sweep.spec`).

    ``mass`` scales the mass, the inertias and the buoyancy together (the model stays trimmed:
    a ballasted vehicle is neutral whatever its mass); ``bg`` scales z_G - z_B.
    """
    f = dict(factors)
    rb = model.rigid_body
    if "mass" in f:
        k = f["mass"]
        rb = replace(rb, mass_kg=rb.mass_kg * k, buoyancy_N=rb.buoyancy_N * k,
                     Ixx_kg_m2=rb.Ixx_kg_m2 * k, Iyy_kg_m2=rb.Iyy_kg_m2 * k,
                     Izz_kg_m2=rb.Izz_kg_m2 * k)  # fmt: skip
    if "bg" in f:
        zb = rb.r_b_m[2]
        rb = replace(rb, r_g_m=(rb.r_g_m[0], rb.r_g_m[1], zb + f["bg"] * (rb.r_g_m[2] - zb)))
    out = replace(model, rigid_body=rb)
    if "added_mass" in f:
        out = replace(out, added_mass=_scaled(out.added_mass, f["added_mass"]))
    if "damping" in f:
        out = replace(out, linear=_scaled(out.linear, f["damping"]),
                      quadratic=_scaled(out.quadratic, f["damping"]))  # fmt: skip
    return replace(out, source=f"{model.source} x {f}") if f else model


def _scaled(section: Any, k: float) -> Any:
    from dataclasses import fields

    return replace(section, **{x.name: getattr(section, x.name) * k for x in fields(section)})


def with_params(gains: Gains, params: Iterable[tuple[str, float]]) -> Gains:
    """``gains`` with parameter ids (docs/parameters.md) set, each checked by the table."""
    from controller_service.parameters import ParamTable

    for pid, value in params:
        gains = ParamTable.from_gains(gains).set(pid, value)
    return gains


def initial_state(start: InitialState, scenario: int, subcase: int) -> plant.PlantState:
    """The plant state a start describes, for ``scenario`` (its reference at t = 0)."""
    if start.origin == "explicit":
        if start.eta is None:
            raise ValueError(f"start {start.label!r}: an explicit start needs eta")
        return plant.initial_state(eta=start.eta, nu=start.nu or (0.0,) * 6)
    ref = scenario_reference(scenario).sample(0.0)
    if start.origin == "reference":
        eta = np.array(ref.eta_d, dtype=np.float64)
    else:
        sub_scenario = 1 if start.paper_subcase is not None else scenario
        eta = np.array(scenario_initial_eta(sub_scenario, start.paper_subcase or subcase))
    eta[2] += start.depth_offset_m
    eta[5] = math.remainder(eta[5] + math.radians(start.heading_offset_deg), 2.0 * math.pi)
    nu = np.zeros(6)
    if start.moving:
        nu[0] = float(np.linalg.norm(ref.eta_d_dot[0:3]))  # the path speed, along the body x
    return plant.initial_state(eta=eta, nu=nu)


def setup(point: Point, *, vehicle_path: str | None = None) -> dict[str, Any]:
    """Plant parameters, the controller's model and gains, and the initial state of a point."""
    true = with_vehicle_overrides(_vehicle(vehicle_path), point.vehicle)
    model = with_model_factors(perturbed(true, load_perturbation()), point.perturbation)
    gains_path = None if point.gains == "default" else point.gains
    gains = with_params(_gains(gains_path), point.params)
    return {
        "plant_params": true,
        "model": model,
        "gains": gains,
        "initial_state": initial_state(point.initial, point.scenario, point.subcase),
    }


def parse_start(text: str) -> InitialState:
    """A start given on a command line: a name (paper, on_reference, on_reference_moving) or
    an inline TOML table such as ``{from = "reference", depth_offset_m = 3}``."""
    import tomllib

    from ground_tools.sweep.spec import SpecError, initial_state_from

    value: Any = text.strip()
    if value.startswith("{"):
        try:
            value = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError as exc:
            raise SpecError(f"--initial-state {text!r}: not a TOML inline table: {exc}") from exc
    return initial_state_from(value, "--initial-state", "command line")


def parse_factors(text: str) -> tuple[tuple[str, float], ...]:
    """``mass=1.2,damping=0.8`` as model factors (names of :data:`spec.FACTOR_NAMES`)."""
    from ground_tools.sweep.spec import FACTOR_NAMES, SpecError

    out = []
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        if not sep or name.strip() not in FACTOR_NAMES:
            raise SpecError(f"--nominal-perturbation: {part!r} is not NAME=FACTOR with NAME one "
                            f"of {', '.join(FACTOR_NAMES)}")  # fmt: skip
        try:
            k = float(value)
        except ValueError:
            raise SpecError(f"--nominal-perturbation: {value!r} is not a number") from None
        if not (math.isfinite(k) and 0.1 <= k <= 10.0):
            raise SpecError(f"--nominal-perturbation: {name} = {value} must be in [0.1, 10]")
        out.append((name.strip(), k))
    return tuple(out)
