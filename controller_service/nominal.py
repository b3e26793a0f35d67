"""The controller's nominal model: the vehicle file with documented errors (paper eq. 20-23)."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

from auv_core.config import ANY, POS, ConfigError, build_section, num
from auv_core.vehicle import VehicleParams, load_vehicle_params


@dataclass(frozen=True)
class Perturbation:
    added_mass: float = num(POS)
    linear_damping: float = num(POS)
    quadratic_damping: float = num(POS)
    lift: float = num(POS)
    rudder_effectiveness: float = num(POS)
    cg_z_offset_m: float = num(ANY)


def default_perturbation_path() -> Path:
    return Path(__file__).resolve().parent / "data" / "nominal_perturbation.toml"


def load_perturbation(path: str | Path | None = None) -> Perturbation:
    path = Path(path) if path is not None else default_perturbation_path()
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read the model perturbation: {exc}") from exc
    out: Perturbation = build_section(data, "perturbation", Perturbation, str(path))
    return out


def _scaled(section: Any, factor: float) -> Any:
    return replace(section, **{f.name: getattr(section, f.name) * factor for f in fields(section)})


def perturbed(true: VehicleParams, pert: Perturbation) -> VehicleParams:
    """``true`` with the errors of ``pert`` applied (a new, validated-shape VehicleParams)."""
    rb = true.rigid_body
    r_g = (rb.r_g_m[0], rb.r_g_m[1], rb.r_g_m[2] + pert.cg_z_offset_m)
    rudder = replace(true.rudder, Y_uudelta=true.rudder.Y_uudelta * pert.rudder_effectiveness)
    return replace(
        true,
        rigid_body=replace(rb, r_g_m=r_g),
        added_mass=_scaled(true.added_mass, pert.added_mass),
        linear=_scaled(true.linear, pert.linear_damping),
        quadratic=_scaled(true.quadratic, pert.quadratic_damping),
        body_lift=_scaled(true.body_lift, pert.lift),
        wing_lift=_scaled(true.wing_lift, pert.lift),
        rudder=rudder,
        source=f"{true.source} perturbed by {default_perturbation_path().name}",
    )


def load_nominal_model(
    model_path: str | Path | None = None, *, perturbation: str | Path | None = None
) -> VehicleParams:
    """The nominal model: ``model_path`` as given, or the shipped vehicle with the errors."""
    if model_path is not None:
        return load_vehicle_params(model_path)
    return perturbed(load_vehicle_params(), load_perturbation(perturbation))
