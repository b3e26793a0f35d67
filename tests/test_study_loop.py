"""The compiled study loop (ground_tools/study_loop.py) against the step-by-step loop.

Known truth: the reference implementation, run_closed_loop, on the same seed and inputs, for
every method and both scenarios: every recorded series array_equal, the metrics equal, and the
metrics equal to the array forms of ground_tools/metrics.py written out here in numpy.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pytest

from auv_core.kinematics import ssa
from auv_core.trajectories import scenario_initial_eta, scenario_reference
from auv_core.vehicle import load_vehicle_params
from controller_service.controller import make_controller
from controller_service.gains import METHODS, load_gains
from controller_service.nominal import load_nominal_model
from ground_tools.closed_loop import RunRecord, run_closed_loop
from ground_tools.metrics import (
    SATURATION_TOL,
    SETTLING_BAND_M,
    SLIDING,
    SLIDING_BAND,
    last_exceedance,
    metrics_of,
    reaching_time,
    run_metrics,
    settle_verdict,
)
from ground_tools.studies import StudySpec, run_one
from ground_tools.study_loop import run_study_loop, window_start, wrap_angle
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

DT = 0.01
SERIES = ("t", "eta", "eta_d", "nu", "nu_c", "tau", "command", "actuators", "sliding", "lam",
          "tau_d")  # fmt: skip


@pytest.fixture(scope="module")
def parts() -> dict[str, Any]:
    return {"plant_params": load_vehicle_params(), "gains": load_gains(),
            "model": load_nominal_model()}  # fmt: skip


def _both(parts: dict[str, Any], scenario: int, method: str, duration: float, window_s: float,
          **loop: Any) -> tuple[RunRecord, Any]:  # fmt: skip
    def inputs() -> dict[str, Any]:
        law = make_controller(method=method, gains=parts["gains"], model=parts["model"], dt=DT)
        return {
            "plant_params": parts["plant_params"],
            "controller": law,
            "reference": scenario_reference(scenario),
            "duration": duration,
            "dt": DT,
            "initial_state": plant.initial_state(eta=scenario_initial_eta(scenario, 1)),
            "disturbance": make_disturbance(f"scenario{scenario}", seed=3),
        }

    ref = run_closed_loop(**inputs())
    return ref, run_study_loop(**inputs(), window_s=window_s, **loop)


def _numpy_metrics(rec: RunRecord, window_s: float) -> dict[str, Any]:
    """The metrics as arrays over the whole record (what run_metrics computed before the sums)."""
    err = rec.error
    pos = np.linalg.norm(err[:, :3], axis=1)
    steady = err[rec.t >= window_s]
    return {
        "mae": np.mean(np.abs(err), axis=0), "mse": np.mean(err**2, axis=0),
        "mae_steady": np.mean(np.abs(steady), axis=0), "mse_steady": np.mean(steady**2, axis=0),
        "sliding": {k: reaching_time(rec.t, rec.sliding[:, i], SLIDING_BAND)
                    for k, i in SLIDING.items()},
        "tv": np.sum(np.abs(np.diff(rec.actuators, axis=0)), axis=0),
        "settling": last_exceedance(rec.t, pos, SETTLING_BAND_M), "final": pos[-1],
        "saturated": np.mean(np.abs(rec.command) >= 1.0 - SATURATION_TOL, axis=0),
        "verdict": settle_verdict(rec.t, err, window_s=window_s),
    }  # fmt: skip


@pytest.mark.parametrize("scenario", [1, 2])
def test_compiled_loop_equals_the_step_by_step_loop(parts: dict[str, Any], scenario: int) -> None:
    for method in METHODS:
        ref, full = _both(parts, scenario, method, 12.0, 4.0, record=True)
        assert full.full
        for name in SERIES:
            assert np.array_equal(getattr(ref, name), getattr(full.record, name)), (method, name)
        _, bounded = _both(parts, scenario, method, 12.0, 4.0)
        assert not bounded.full
        every = round(1.0 / DT)
        for name in SERIES:  # one row a simulated second, the very rows
            assert np.array_equal(getattr(ref, name)[::every], getattr(bounded.record, name))
        ours = metrics_of(bounded.sums, wall_s=ref.wall_s)
        assert ours == run_metrics(ref, window_s=4.0), method
        arrays = _numpy_metrics(ref, 4.0)
        for key in ("mae", "mse", "mae_steady", "mse_steady"):
            assert [ours[key][d] for d in ("x", "y", "z", "phi", "theta", "psi")] == list(
                arrays[key]
            ), (method, key)
        assert ours["sliding_convergence_s"] == arrays["sliding"]
        assert list(ours["input_total_variation"].values()) == list(arrays["tv"])
        assert list(ours["saturation_fraction"].values()) == list(arrays["saturated"])
        assert ours["settling_time_s"] == arrays["settling"]
        assert ours["final_position_error_m"] == arrays["final"]
        assert ours["verdict"] == arrays["verdict"]


def test_progress_between_chunks_and_study_entry(parts: dict[str, Any]) -> None:
    seen: list[float] = []
    spec = StudySpec(2, ("aftfontsmc",), 5.0, DT, 1, window_s=2.0)
    result = run_one(spec, "aftfontsmc", 1, progress=seen.append, **parts)
    assert seen == sorted(seen) and seen[0] == 0.0 and seen[-1] == 1.0
    assert len(seen) == 6  # once per simulated second, and the end
    assert len(result.record.t) == 5
    with_rows = run_one(spec, "aftfontsmc", 1, record=True, **parts)
    assert with_rows.full and len(with_rows.record.t) == 500
    assert metrics_of(result.sums, wall_s=1.0) == metrics_of(with_rows.sums, wall_s=1.0)


def test_wrap_angle_is_ssa_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    xs = np.concatenate([
        rng.uniform(-20.0, 20.0, 20000), rng.normal(0.0, 1e-12, 1000),
        np.array([0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 3 * math.pi,
                  -1e-300, 1e-300, 1e6 + 0.5, -1e6 - 0.5, np.nextafter(math.pi, 0.0),
                  np.nextafter(-math.pi, 0.0), math.inf, -math.inf, math.nan]),
    ])  # fmt: skip
    ours = np.array([wrap_angle(float(x)) for x in xs])
    with np.errstate(invalid="ignore"):  # inf wraps to NaN in both
        theirs = ssa(xs)
    assert np.array_equal(ours, theirs, equal_nan=True)


def test_window_start_is_the_first_time_in_the_window() -> None:
    for n, dt, w in ((1000, 0.01, 1.0), (1000, 0.01, 0.0), (10, 0.01, 5.0), (777, 0.013, 3.3)):
        t = dt * np.arange(n, dtype=np.float64)
        assert window_start(n, dt, w) == int(np.count_nonzero(t < w))


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_a_long_study_keeps_bounded_records(parts: dict[str, Any]) -> None:
    """The issue's 5000 s run held 270 MB of rows; the sums and one row a second stay small.

    1000 s here (the default suite stays fast); the slow test below runs the 5000 s.
    """
    spec = StudySpec(2, ("aftfontsmc",), 1000.0, DT, 1)
    run_one(StudySpec(2, ("aftfontsmc",), 2.0, DT, 1), "aftfontsmc", 1, **parts)  # compiled
    before = _rss_bytes()
    result = run_one(spec, "aftfontsmc", 1, **parts)
    grown = _rss_bytes() - before
    assert len(result.record.t) == 1000
    # every row of 1000 s is 54 MB (0.43 kB a step); the steady window's two series 1.4 MB
    assert grown < 8 * 2**20, f"RSS grew {grown / 2**20:.1f} MB"


@pytest.mark.slow
@pytest.mark.skipif(not os.path.exists("/proc/self/statm"), reason="needs Linux /proc")
def test_a_5000_s_study_grows_rss_less_than_20_mb(parts: dict[str, Any]) -> None:
    spec = StudySpec(2, ("aftfontsmc",), 5000.0, DT, 1)
    run_one(StudySpec(2, ("aftfontsmc",), 2.0, DT, 1), "aftfontsmc", 1, **parts)
    before = _rss_bytes()
    result = run_one(spec, "aftfontsmc", 1, **parts)
    grown = _rss_bytes() - before
    assert metrics_of(result.sums, wall_s=result.wall_s)["mae"]["total"] > 0.0
    assert grown < 20 * 2**20, f"RSS grew {grown / 2**20:.1f} MB"
