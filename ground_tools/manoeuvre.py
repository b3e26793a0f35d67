"""Open-loop manoeuvres of the simulated vehicle, with a printed summary (``auv-ground manoeuvre``).

Standard trials from ship and AUV practice, run in-process on the plant alone (no controller):
an acceleration run, turning circles to both sides, and the pitch and roll trims that the
moving masses give, each compared with what the moment balance of g(eta) predicts.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from auv_core.hydrodynamics import centre_of_gravity
from auv_core.kinematics import FloatArray
from auv_core.vehicle import VehicleParams
from vehicle_sim import plant
from vehicle_sim.disturbances import Disturbance


@dataclass(frozen=True)
class TrialResult:
    name: str
    figures: dict[str, float]


def _trim_prediction(p: VehicleParams, shifter_m: float, roll_rad: float) -> tuple[float, float]:
    """(phi, theta) at rest where the roll and pitch rows of g(eta) vanish (W, B as given)."""
    rb = p.rigid_body
    w, b = rb.weight_N, rb.buoyancy_N
    xg, yg, zg = centre_of_gravity(p, shifter_m, roll_rad)
    xb, yb, zb = rb.r_b_m
    mz = zg * w - zb * b
    theta = math.atan2(-(xg * w - xb * b), mz)
    phi = math.atan2((yg * w - yb * b), mz)
    return phi, theta


def _run(
    p: VehicleParams,
    dist: Disturbance,
    command: list[float],
    duration: float,
    *,
    start: plant.PlantState,
    dt: float,
) -> tuple[FloatArray, FloatArray]:
    t, xs, _ = plant.simulate(
        start, command, t0=0.0, duration=duration, dt=dt, params=p, disturbance=dist
    )
    return t, xs


def run_trials(p: VehicleParams, dist: Disturbance, *, dt: float = 0.01) -> list[TrialResult]:
    """Run the standard trials and return their figures (SI units, angles in degrees)."""
    results = []
    rest = plant.initial_state(eta=(0, 0, 2, 0, 0, 0))

    t, xs = _run(p, dist, [0.5, 0, 0, 0], 60.0, start=rest, dt=dt)
    u = xs[:, 6]
    results.append(
        TrialResult(
            "acceleration, thrust 0.5, rudder 0",
            {
                "speed after 60 s (m/s)": float(u[-1]),
                "time to 90% of it (s)": float(t[np.argmax(u >= 0.9 * u[-1])]),
                "yaw rate at 60 s (deg/s)": math.degrees(xs[-1, 11]),
                "heel at 60 s (deg)": math.degrees(xs[-1, 3]),
            },
        )
    )
    cruising = plant.PlantState(x=xs[-1])
    for rudder in (0.3, -0.3):
        t, xs = _run(p, dist, [0.5, rudder, 0, 0], 120.0, start=cruising, dt=dt)
        tail = xs[t >= 60.0]
        diameter = 0.5 * (np.ptp(tail[:, 0]) + np.ptp(tail[:, 1]))
        results.append(
            TrialResult(
                f"turning circle, thrust 0.5, rudder {rudder:+.1f}",
                {
                    "steady yaw rate (deg/s)": math.degrees(float(np.mean(tail[:, 11]))),
                    "turning diameter (m)": float(diameter),
                    "steady speed (m/s)": float(np.mean(tail[:, 6])),
                    "depth change (m)": float(xs[-1, 2] - xs[0, 2]),
                },
            )
        )
    for label, command in (
        ("pitch shifter +0.5", [0, 0, 0.5, 0]),
        ("roll masses +0.5", [0, 0, 0, 0.5]),
    ):
        t, xs = _run(p, dist, command, 300.0, start=rest, dt=0.05)
        phi_pred, theta_pred = _trim_prediction(p, xs[-1, 14], xs[-1, 15])
        results.append(
            TrialResult(
                f"trim at rest, {label}",
                {
                    "roll (deg)": math.degrees(xs[-1, 3]),
                    "roll predicted (deg)": math.degrees(phi_pred),
                    "pitch (deg)": math.degrees(xs[-1, 4]),
                    "pitch predicted (deg)": math.degrees(theta_pred),
                },
            )
        )
    return results


def print_trials(p: VehicleParams, dist: Disturbance) -> None:
    """Run the trials and print them as a table with the wall time they took."""
    print(f"Open-loop trials of {p.source} (disturbance: {dist.name})")
    t0 = time.perf_counter()
    results = run_trials(p, dist)
    wall = time.perf_counter() - t0
    for res in results:
        print(f"\n{res.name}")
        for key, value in res.figures.items():
            print(f"  {key:<28} {value:10.3f}")
    simulated = 60.0 + 2 * 120.0 + 2 * 300.0
    print(f"\n{simulated:.0f} s simulated in {wall:.2f} s wall ({simulated / wall:.0f}x real time)")
