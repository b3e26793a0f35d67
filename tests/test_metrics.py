"""Steady-state metrics, saturation and the settle verdict: on signals whose answer is known by
construction, then on real Scenario 2 runs."""

from __future__ import annotations

import json
from functools import cache

import numpy as np
import pytest

from auv_core.kinematics import FloatArray
from auv_core.trajectories import scenario_initial_eta, scenario_reference
from auv_core.vehicle import load_vehicle_params
from controller_service.controller import make_controller
from controller_service.gains import Gains, load_gains
from controller_service.nominal import load_nominal_model
from controller_service.parameters import ParamTable
from ground_tools.closed_loop import RunRecord, run_closed_loop
from ground_tools.metrics import (
    DOF,
    DRIFT_M,
    INPUTS,
    MIN_WINDOW_S,
    OFFSET_M,
    POSITION_AMPLITUDE_M,
    THETA_AMPLITUDE_DEG,
    run_metrics,
    settle_verdict,
)
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

DT = 0.01
WINDOW = 100.0
VERDICT_KEYS = {"verdict", "settled", "theta_amplitude_deg", "position_amplitude_m",
                "position_drift_m", "position_median_m", "period_s"}  # fmt: skip
#: The keys `auv-ground reproduce --json` users had before the steady-state metrics.
BEFORE_KEYS = {"mae", "mse", "sliding_convergence_s", "input_total_variation",
               "final_position_error_m", "settling_time_s", "wall_s",
               "realtime_factor"}  # fmt: skip


def _signals(duration: float = 1000.0, dt: float = DT) -> tuple[FloatArray, FloatArray]:
    t = dt * np.arange(round(duration / dt), dtype=np.float64)
    return t, np.zeros((len(t), 6))


def _record(t: FloatArray, err: FloatArray, command: FloatArray | None = None) -> RunRecord:
    """A record whose error is ``err``: the reference sits at zero, so eta is the error."""
    n = len(t)
    z6 = np.zeros((n, 6))
    return RunRecord(
        t=t, eta=err.copy(), eta_d=z6, nu=z6, nu_c=z6, tau=z6,
        command=np.zeros((n, 4)) if command is None else command, actuators=np.zeros((n, 4)),
        sliding=z6, lam=np.zeros((n, 3)), tau_d=z6, wall_s=1.0,
    )  # fmt: skip


def test_the_thresholds_are_the_documented_rule() -> None:
    import ground_tools.metrics as metrics

    assert (THETA_AMPLITUDE_DEG, POSITION_AMPLITUDE_M, DRIFT_M, OFFSET_M, MIN_WINDOW_S) == (
        2.0, 0.3, 0.3, 0.5, 40.0,
    )  # fmt: skip
    doc = metrics.__doc__ or ""
    for text in ("THETA_AMPLITUDE_DEG = 2 deg", "POSITION_AMPLITUDE_M = 0.3 m", "DRIFT_M = 0.3 m",
                 "OFFSET_M = 0.5 m", "MIN_WINDOW_S = 40 s", "(p99 - p1) / 2"):  # fmt: skip
        assert text in doc


def test_decaying_error_with_noise_is_settled() -> None:
    t, err = _signals()
    rng = np.random.default_rng(7)
    err[:, 0] = 4.0 * np.exp(-t / 20.0) + rng.normal(0.0, 0.01, len(t))
    err[:, 2] = -1.5 * np.exp(-t / 15.0) + rng.normal(0.0, 0.01, len(t))
    err[:, 4] = np.radians(8.0) * np.exp(-t / 10.0) + np.radians(rng.normal(0.0, 0.1, len(t)))
    v = settle_verdict(t, err, window_s=WINDOW)
    assert set(v) == VERDICT_KEYS
    assert v["verdict"] == "settled" and v["settled"] is True
    assert v["theta_amplitude_deg"] == pytest.approx(2.33 * 0.1, rel=0.1)  # p99 of N(0, 0.1 deg)
    assert v["position_median_m"] < 0.05
    assert abs(v["position_drift_m"]) < 0.05
    assert v["period_s"] is None


def test_sustained_pitch_oscillation_is_a_limit_cycle_at_its_period() -> None:
    t, err = _signals()
    err[:, 0] = 0.05  # a small, steady position error: only the pitch cycles
    err[:, 4] = np.radians(10.0) * np.sin(2.0 * np.pi * t / 16.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "limit_cycle" and v["settled"] is False
    assert v["theta_amplitude_deg"] == pytest.approx(10.0, rel=0.01)
    assert v["period_s"] == pytest.approx(16.0, rel=0.05)
    assert v["position_amplitude_m"] == pytest.approx(0.0, abs=1e-9)


def test_pitch_period_is_found_in_the_shortest_window_too() -> None:
    # 41 s of window holds 2.6 cycles: the raw FFT bins there are 41, 20.5 and 13.7 s.
    t, err = _signals(duration=WINDOW + 41.0)
    err[:, 4] = np.radians(10.0) * np.sin(2.0 * np.pi * t / 16.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "limit_cycle"
    assert v["period_s"] == pytest.approx(16.0, rel=0.05)


def test_sustained_position_oscillation_is_a_limit_cycle_at_its_period() -> None:
    t, err = _signals()
    # Biased away from zero so that the norm does not fold the oscillation onto itself.
    err[:, 0] = 0.8 + 0.6 * np.sin(2.0 * np.pi * t / 40.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "limit_cycle"
    assert v["position_amplitude_m"] == pytest.approx(0.6, rel=0.01)
    assert v["theta_amplitude_deg"] == 0.0
    assert v["period_s"] == pytest.approx(40.0, rel=0.05)  # from the position: pitch is quiet


def test_position_oscillation_about_zero_is_seen_folded_by_the_norm() -> None:
    t, err = _signals()
    err[:, 2] = 1.0 * np.sin(2.0 * np.pi * t / 40.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "limit_cycle"
    assert v["position_amplitude_m"] == pytest.approx(0.5, rel=0.02)  # |sin| spans 0 to 1
    assert v["period_s"] == pytest.approx(20.0, rel=0.05)  # twice the frequency
    err[:, 2] *= 0.6
    assert settle_verdict(t, err, window_s=WINDOW)["position_amplitude_m"] < POSITION_AMPLITUDE_M


def test_linear_drift_of_one_metre_over_the_window_is_drift() -> None:
    t, err = _signals()
    span = t[-1] - WINDOW
    err[:, 1] = 0.1 + np.clip((t - WINDOW) / span, 0.0, None)  # 0.1 m, then +1 m across W
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "drift" and v["settled"] is False
    assert v["position_drift_m"] == pytest.approx(1.0, rel=1e-6)
    assert v["position_amplitude_m"] == pytest.approx(0.0, abs=1e-9)  # a line, once detrended
    assert v["period_s"] is None


def test_drift_is_judged_before_a_limit_cycle() -> None:
    t, err = _signals()
    err[:, 1] = np.clip(t - WINDOW, 0.0, None) / 900.0
    err[:, 4] = np.radians(10.0) * np.sin(2.0 * np.pi * t / 16.0)
    assert settle_verdict(t, err, window_s=WINDOW)["verdict"] == "drift"


def test_constant_offset_is_offset() -> None:
    t, err = _signals()
    rng = np.random.default_rng(3)
    err[:, 0] = 0.6
    err[:, 1] = -0.8 + rng.normal(0.0, 0.01, len(t))  # |(0.6, -0.8)| = 1 m
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "offset" and v["settled"] is False
    assert v["position_median_m"] == pytest.approx(1.0, abs=0.01)
    assert v["period_s"] is None


def test_window_shorter_than_the_minimum_is_too_short() -> None:
    t, err = _signals(duration=WINDOW + MIN_WINDOW_S - 1.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v["verdict"] == "too_short" and v["settled"] is False
    assert v["position_median_m"] == 0.0  # still measured, just not judged
    t, err = _signals(duration=WINDOW + MIN_WINDOW_S + 1.0)
    assert settle_verdict(t, err, window_s=WINDOW)["verdict"] == "settled"


def test_empty_window_has_no_statistics() -> None:
    t, err = _signals(duration=50.0)
    v = settle_verdict(t, err, window_s=WINDOW)
    assert v == {"verdict": "too_short", "settled": False, "theta_amplitude_deg": None,
                 "position_amplitude_m": None, "position_drift_m": None,
                 "position_median_m": None, "period_s": None}  # fmt: skip


def test_bad_input_is_refused() -> None:
    t, err = _signals(duration=200.0)
    with pytest.raises(ValueError, match="err"):
        settle_verdict(t, err[:, :3])
    with pytest.raises(ValueError, match="window_s"):
        settle_verdict(t, err, window_s=float("nan"))
    err[-1, 4] = np.nan
    with pytest.raises(ValueError, match="finite"):
        settle_verdict(t, err)


def test_steady_mae_and_mse_count_only_the_window() -> None:
    # dt = 0.25 s is exact in binary: the sample at t = 100 s exists and belongs to the window.
    t, err = _signals(duration=200.0, dt=0.25)
    after = t >= WINDOW
    assert np.count_nonzero(after) == 400 and t[400] == WINDOW
    err[:, 0] = np.where(after, 0.2, 5.0)
    err[:, 4] = np.where(after, np.where(np.arange(len(t)) % 2 == 0, 0.1, -0.1), -0.3)
    m = run_metrics(_record(t, err), window_s=WINDOW)
    assert m["window_s"] == WINDOW
    assert m["mae_steady"]["x"] == pytest.approx(0.2)
    assert m["mae_steady"]["theta"] == pytest.approx(0.1)
    assert m["mae_steady"]["y"] == 0.0
    assert m["mae_steady"]["total"] == pytest.approx(0.3 / 6)
    assert m["mse_steady"]["x"] == pytest.approx(0.04)
    assert m["mse_steady"]["theta"] == pytest.approx(0.01)
    assert m["mse_steady"]["total"] == pytest.approx(0.05 / 6)
    # The whole-run figures are untouched by the window.
    assert m["mae"]["x"] == pytest.approx((5.0 + 0.2) / 2)
    assert m["mse"]["theta"] == pytest.approx((0.09 + 0.01) / 2)
    assert set(m["mae_steady"]) == set(m["mse_steady"]) == {*DOF, "total"}


def test_a_window_from_the_start_reproduces_the_whole_run_figures() -> None:
    t, err = _signals(duration=200.0)
    err[:, :] = np.random.default_rng(5).normal(0.0, 0.1, err.shape)
    m = run_metrics(_record(t, err), window_s=0.0)
    assert m["mae_steady"] == pytest.approx(m["mae"], rel=1e-12)
    assert m["mse_steady"] == pytest.approx(m["mse"], rel=1e-12)


def test_saturation_fraction_on_a_constructed_command() -> None:
    n = 1000
    t = DT * np.arange(n, dtype=np.float64)
    c = np.zeros((n, 4))
    c[:250, 0] = 1.0  # full thrust a quarter of the time
    c[:, 1] = 0.999  # close to the stop, not on it ...
    c[::10, 1] = -1.0  # ... but on the other stop one period in ten
    c[:500, 2] = 1.0 - 1e-12  # the normalization's rounding still counts as the stop
    c[:, 3] = np.linspace(-0.9, 0.9, n)  # never there
    m = run_metrics(_record(t, np.zeros((n, 6)), command=c))
    assert m["saturation_fraction"] == {"T_prop": 0.25, "delta_R": 0.1, "x_G": 0.5, "y_G": 0.0}
    assert list(m["saturation_fraction"]) == list(INPUTS)


def test_empty_steady_window_gives_none_and_the_document_is_strict_json() -> None:
    t, err = _signals(duration=50.0)
    err[:, 0] = 1.0
    m = run_metrics(_record(t, err), window_s=WINDOW)
    assert m["mae_steady"] == m["mse_steady"] == dict.fromkeys((*DOF, "total"))
    assert m["verdict"]["verdict"] == "too_short" and m["settled"] is False
    text = json.dumps(m, allow_nan=False)  # raises on NaN or infinity
    assert json.loads(text) == m
    assert set(m) >= BEFORE_KEYS
    assert m["mae"]["x"] == pytest.approx(1.0)


P = load_vehicle_params()
GAINS = load_gains()
NOMINAL = load_nominal_model()


#: The outer loop of paper notes section 3, before issue 12 bounded it by the actuators'
#: authority (section 8): every share 0 and the anti-windup blind to rate limits.
SECTION3_LOOP = GAINS
for _pid in ("GDN_PHOLD", "GDN_PACC", "GDN_PRATE", "GDN_YACC", "GDN_AWRATE"):
    SECTION3_LOOP = ParamTable(SECTION3_LOOP).set(_pid, 0.0)


@cache
def _scenario2(method: str, start: str, duration: float, gains: Gains = GAINS) -> RunRecord:
    """Scenario 2 under its disturbance (eq. 58, seed 1), at rest from ``start``: the paper's
    start, or the reference at t = 0 three metres deeper ("deeper")."""
    eta0 = list(scenario_initial_eta(2))
    if start == "deeper":
        eta0 = list(scenario_reference(2).sample(0.0).eta_d)
        eta0[2] += 3.0
    return run_closed_loop(
        plant_params=P,
        controller=make_controller(method=method, gains=gains, model=NOMINAL, dt=DT),
        reference=scenario_reference(2),
        duration=duration,
        dt=DT,
        initial_state=plant.initial_state(eta=eta0),
        disturbance=make_disturbance("scenario2", seed=1),
    )


def test_scenario2_from_the_paper_start_settles() -> None:
    m = run_metrics(_scenario2("aftfontsmc", "paper", 1000.0))
    # 2.65e-2 with the outer loop of paper notes section 3; its actuator envelope (section 8)
    # slows the first turn from rest and costs 5%.
    assert m["mae"]["total"] == pytest.approx(2.79e-2, rel=0.05)
    assert m["settled"] is True, m["verdict"]
    v = m["verdict"]
    assert v["theta_amplitude_deg"] < 0.5 * THETA_AMPLITUDE_DEG
    assert v["position_amplitude_m"] < 0.5 * POSITION_AMPLITUDE_M
    assert v["position_median_m"] < 0.1
    assert m["mae_steady"]["total"] < m["mae"]["total"]  # the reaching phase is left out
    json.dumps(m, allow_nan=False)


def test_scenario2_three_metres_below_the_reference_locks_into_a_pitch_limit_cycle() -> None:
    # Found by studies/initial_states.toml (issue 12): the outer loop of section 3 asks for
    # more pitch acceleration than the shifter gives, and the loop locks into a relay
    # oscillation at the hull's pitch period (theta +-25 deg, x_G on its stops more than half
    # the time). The shipped loop, bounded by the actuators' authority, settles from this
    # start (studies/issue12_starts.toml); the section-3 loop is kept to test the rule on.
    m = run_metrics(_scenario2("aftfontsmc", "deeper", 1000.0, SECTION3_LOOP))
    v = m["verdict"]
    assert v["verdict"] == "limit_cycle" and m["settled"] is False, v
    assert v["theta_amplitude_deg"] > 5.0 * THETA_AMPLITUDE_DEG
    assert v["period_s"] is not None and 10.0 < v["period_s"] < 20.0
    assert m["saturation_fraction"]["x_G"] > 0.3


def test_scenario2_three_metres_below_the_reference_settles_with_the_shipped_loop() -> None:
    m = run_metrics(_scenario2("aftfontsmc", "deeper", 1000.0))
    v = m["verdict"]
    assert m["settled"] is True, v
    assert v["theta_amplitude_deg"] < 0.5 * THETA_AMPLITUDE_DEG
    assert m["saturation_fraction"]["x_G"] < 0.01


def test_method1_as_printed_drifts_away() -> None:
    # 300 s is enough: the error grows from about 70 m at t = 100 s to about 180 m.
    m = run_metrics(_scenario2("method1", "paper", 300.0))
    assert m["verdict"]["verdict"] == "drift" and m["settled"] is False
    assert m["verdict"]["position_drift_m"] > 100.0 * DRIFT_M
