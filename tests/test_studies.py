"""The study tool: metrics on known signals and `auv-ground reproduce` end to end."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import auv_ground

from ground_tools.closed_loop import RunRecord
from ground_tools.metrics import last_exceedance, reaching_time, run_metrics


def _record(n: int = 1000, dt: float = 0.01) -> RunRecord:
    t = dt * np.arange(n)
    eta = np.zeros((n, 6))
    eta_d = np.zeros((n, 6))
    eta[:, 0] = 0.2  # constant x error
    eta[:, 1] = np.where(np.arange(n) % 2 == 0, 0.1, -0.1)  # |y error| 0.1, squared 0.01
    eta[:, 5] = np.pi - 0.05  # psi near +pi against a reference near -pi: wraps to -0.1
    eta_d[:, 5] = -np.pi + 0.05
    sliding = np.zeros((n, 6))
    sliding[:, 0] = np.exp(-t)  # S_u decays from 1: within 5% after ln(20) s
    actuators = np.zeros((n, 4))
    actuators[:, 0] = np.where(np.arange(n) % 2 == 0, 1.0, 0.0)  # thrust toggles by 1 N
    z6, z4 = np.zeros((n, 6)), np.zeros((n, 4))
    return RunRecord(
        t=t, eta=eta, eta_d=eta_d, nu=z6, nu_c=z6, tau=z6, command=z4, actuators=actuators,
        sliding=sliding, lam=np.zeros((n, 3)), tau_d=z6, wall_s=2.0,
    )  # fmt: skip


def test_metrics_on_known_signals() -> None:
    m = run_metrics(_record())
    assert m["mae"]["x"] == pytest.approx(0.2)
    assert m["mae"]["y"] == pytest.approx(0.1)
    assert m["mae"]["psi"] == pytest.approx(0.1)  # wrapped, not 2 pi - 0.1
    assert m["mae"]["total"] == pytest.approx((0.2 + 0.1 + 0.1) / 6)
    assert m["mse"]["y"] == pytest.approx(0.01)
    assert m["mse"]["total"] == pytest.approx((0.04 + 0.01 + 0.01) / 6)
    assert m["sliding_convergence_s"]["u"] == pytest.approx(np.log(20.0), abs=0.011)
    assert m["sliding_convergence_s"]["p"] == 0.0  # identically zero: nothing to converge
    assert m["input_total_variation"]["T_prop"] == pytest.approx(999.0)
    assert m["final_position_error_m"] == pytest.approx(np.hypot(0.2, 0.1))
    assert m["settling_time_s"] == 0.0  # never above 0.5 m
    assert m["realtime_factor"] == pytest.approx(10.0 / 2.0)


def test_band_crossings() -> None:
    t = np.arange(10.0)
    sig = np.array([0.0, 3.0, 2.0, 0.5, 0.1, 0.6, 0.1, 0.0, 0.0, 0.0])
    assert last_exceedance(t, sig, 0.5) == 6.0  # the sample after the last one above
    assert reaching_time(t, sig, 0.05) == 4.0  # first time within 5% of the peak (3 -> 0.15)
    assert reaching_time(t, np.ones(10), 0.05) == 10.0  # never: the run's duration


def test_reproduce_cli_writes_the_json_schema_and_the_series(tmp_path: Path) -> None:
    out_json, out_dir = tmp_path / "out.json", tmp_path / "series"
    res = auv_ground("reproduce", "--scenario", "2", "--duration", "20", "--methods",
                     "aftfontsmc", "method3", "--json", str(out_json), "--out", str(out_dir),
                     timeout=600.0)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "MAE(total)" in res.stdout and "27.74" in res.stdout  # beside the paper's column
    doc = json.loads(out_json.read_text())
    assert {k: doc[k] for k in ("scenario", "duration_s", "dt_s", "seed")} == {
        "scenario": 2, "duration_s": 20.0, "dt_s": 0.01, "seed": 1,
    }  # fmt: skip
    assert [r["method"] for r in doc["runs"]] == ["aftfontsmc", "method3"]
    keys = {"method", "subcase", "mae", "mse", "sliding_convergence_s", "input_total_variation",
            "final_position_error_m", "settling_time_s", "wall_s", "realtime_factor",
            "window_s", "mae_steady", "mse_steady", "saturation_fraction", "verdict",
            "settled"}  # fmt: skip
    for run in doc["runs"]:
        assert set(run) == keys
        assert set(run["mae"]) == {"x", "y", "z", "phi", "theta", "psi", "total"}
        assert set(run["sliding_convergence_s"]) == {"u", "p", "q", "r"}
        assert set(run["input_total_variation"]) == {"T_prop", "delta_R", "x_G", "y_G"}
        six = [run["mae"][k] for k in ("x", "y", "z", "phi", "theta", "psi")]
        assert run["mae"]["total"] == pytest.approx(np.mean(six))
    series = np.load(out_dir / "scenario2_aftfontsmc_sub1.npz")
    assert series["eta"].shape == (2000, 6)
    err = np.mean(np.abs(series["error"]), axis=0)
    assert doc["runs"][0]["mae"]["x"] == pytest.approx(float(err[0]), rel=1e-12)


def test_reproduce_rejects_bad_input() -> None:
    res = auv_ground("reproduce", "--scenario", "2", "--methods", "pid")
    assert res.returncode == 2
    assert "unknown method 'pid'" in res.stderr
    assert "Traceback" not in res.stderr


def test_fixed_time_travel_times_against_closed_forms() -> None:
    from ground_tools.fixed_time import paper_bound_eq39, travel_time

    # e_dot = -x e^k alone (x2 = 0): T = (e0^(1-k) - e1^(1-k)) / (x (1 - k)).
    for k in (0.6, 5 / 3):
        exact = (2.0 ** (1 - k) - 0.01 ** (1 - k)) / (1.5 * (1 - k))
        assert travel_time(2.0, 0.01, 1.5, 0.0, k, 3.0) == pytest.approx(exact, rel=1e-6)
    assert travel_time(1.0, 0.0, 1.5, 3.0, 0.6, 11 / 3) == pytest.approx(
        travel_time(1.0, 1e-12, 1.5, 3.0, 0.6, 11 / 3) + 1e-12**0.4 / (1.5 * 0.4), rel=1e-9
    )
    assert travel_time(1.0, 0.0, 1.5, 3.0, 5 / 3, 11 / 3) == float("inf")
    # With the lemma's exponents the time to zero is bounded whatever e0 (fixed time) ...
    t_big = travel_time(1e6, 0.0, 1.5, 3.0, 0.6, 11 / 3)
    assert t_big < 2.0 and t_big == pytest.approx(travel_time(1e3, 0.0, 1.5, 3.0, 0.6, 11 / 3),
                                                  rel=1e-3)  # fmt: skip
    # ... and within the paper's eq. 39 bound, which is negative (void) for Table 1.
    assert t_big <= paper_bound_eq39(1.5, 3.0, 3, 5, 11, 3)
    assert paper_bound_eq39(1.5, 3.0, 5, 3, 11, 3) < 0


def test_the_report_takes_a_method_the_paper_does_not_have() -> None:
    """remus has no Table 3 column, no reduction bracket and no sliding variable."""
    from auv_core.vehicle import load_vehicle_params
    from controller_service.gains import PAPER_METHODS, load_gains
    from controller_service.nominal import load_nominal_model
    from ground_tools.studies import PAPER_TABLE3, StudySpec, format_report, run_study

    assert set(PAPER_TABLE3) == set(PAPER_METHODS) and "remus" not in PAPER_METHODS
    spec = StudySpec(scenario=2, methods=("aftfontsmc", "remus"), duration_s=5.0, dt_s=0.01,
                     seed=1)  # fmt: skip
    doc = run_study(spec, plant_params=load_vehicle_params(), gains=load_gains(),
                    model=load_nominal_model())  # fmt: skip
    text = format_report(doc)
    lines = text.splitlines()
    vs = [line for line in lines if line.startswith("  vs remus")]
    assert len(vs) == 1 and "[" not in vs[0]  # our reduction, no paper bracket
    assert any(line.startswith("  remus") and "no sliding variable" in line for line in lines)
    mae = next(line for line in lines if line.startswith("MAE(total)"))
    assert mae.split("|")[1].split() == ["13.06"]  # the paper's column has aftfontsmc only
