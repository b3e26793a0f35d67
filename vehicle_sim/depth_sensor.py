"""The depth sensor: absolute pressure at the hull's depth, as a pressure sensor reads it.

p = p_surface + rho g z (hydrostatics; z the body origin's depth, m, down positive), plus
Gaussian noise of ``noise_std_Pa`` from the run's seeded generator, quantised to the sensor's
``resolution_Pa`` (the vehicle file's [water] and [depth_sensor]). The simulator sends it as
SCALED_PRESSURE every 1 / ``rate_hz`` of simulated time (vehicle_sim/node.py). A pure
function of the depth and one draw: the same seed gives the same readings.
"""

from __future__ import annotations

import numpy as np

from auv_core.link.codec import PressureSample
from auv_core.vehicle import VehicleParams


def pressure_Pa(depth_m: float, p: VehicleParams) -> float:
    """The true absolute pressure at ``depth_m`` (Pa)."""
    w = p.water
    return w.surface_pressure_Pa + w.density_kg_m3 * p.rigid_body.gravity_m_s2 * depth_m


def reading(
    t_ms: int, depth_m: float, p: VehicleParams, rng: np.random.Generator
) -> PressureSample:
    """What the sensor reads at ``t_ms`` at ``depth_m``: noisy, quantised, never below 0 Pa."""
    s = p.depth_sensor
    noisy = pressure_Pa(depth_m, p) + (rng.normal(0.0, s.noise_std_Pa) if s.noise_std_Pa else 0.0)
    measured = max(0.0, round(noisy / s.resolution_Pa) * s.resolution_Pa)
    return PressureSample(t_ms=t_ms, press_abs_Pa=measured,
                          press_gauge_Pa=measured - p.water.surface_pressure_Pa,
                          temperature_C=p.water.temperature_C)  # fmt: skip


def depth_of(press_abs_Pa: float, p: VehicleParams) -> float:
    """The depth (m) an absolute pressure stands for: the inverse of :func:`pressure_Pa`."""
    w = p.water
    return (press_abs_Pa - w.surface_pressure_Pa) / (w.density_kg_m3 * p.rigid_body.gravity_m_s2)
