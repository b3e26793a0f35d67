"""`auv-ground reproduce` options: --initial-state, --current, --window, --nominal-perturbation,
through the real console script, and the in-process equivalence of reproduce and a sweep point.

Every run is aftfontsmc, Scenario 2 for 100 s (Scenario 1 for 60 s): a few tenths of a CPU
second each. A refused option must fail before any run: exit 2, "auv-ground: error:", no JSON.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from conftest import auv_ground

from auv_core.vehicle import load_vehicle_params
from controller_service.gains import load_gains
from controller_service.nominal import load_nominal_model
from ground_tools.studies import reproduce
from ground_tools.sweep.runner import run_point
from ground_tools.sweep.setup import parse_start, with_model_factors
from ground_tools.sweep.spec import sweep_from_dict

#: A guard against a hung child process (scaled), not a timing assertion.
CHILD_TIMEOUT_S = 300.0
DURATION = "100"
BASE = ("reproduce", "--scenario", "2", "--methods", "aftfontsmc", "--duration", DURATION)


def _reproduce(tmp: Path, *args: str, base: tuple[str, ...] = BASE) -> dict[str, Any]:
    """Run reproduce with ``args`` and return its JSON document."""
    out = tmp / f"run{len(list(tmp.glob('run*.json')))}.json"
    proc = auv_ground(*base, *args, "--json", str(out), cwd=tmp, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    doc: dict[str, Any] = json.loads(out.read_text(encoding="utf-8"))
    return doc


def _refused(tmp: Path, *args: str) -> str:
    """Run reproduce with ``args``, expect the usage error, return stderr."""
    out = tmp / "refused.json"
    proc = auv_ground(*BASE, *args, "--json", str(out), cwd=tmp, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "auv-ground: error:" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()  # refused before any run
    return proc.stderr


def _only(doc: dict[str, Any]) -> dict[str, Any]:
    assert len(doc["runs"]) == 1
    run: dict[str, Any] = doc["runs"][0]
    assert run["method"] == "aftfontsmc"
    return run


@pytest.fixture(scope="module")
def default_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The default start, no current, the shipped model; steady window from 60 s."""
    return _reproduce(tmp_path_factory.mktemp("default"), "--window", "60")


# --- --initial-state --------------------------------------------------------------------------


def test_the_paper_start_is_the_default(tmp_path: Path, default_run: dict[str, Any]) -> None:
    assert default_run["initial_state"] is None
    doc = _reproduce(tmp_path, "--window", "60", "--initial-state", "paper")
    assert doc["initial_state"] == "paper"
    assert _only(doc)["mae"] == _only(default_run)["mae"]  # Scenario 2's own start, at rest


def test_a_start_changes_the_run_and_is_recorded(
    tmp_path: Path, default_run: dict[str, Any]
) -> None:
    on_ref = _reproduce(tmp_path, "--window", "60", "--initial-state", "on_reference")
    assert on_ref["initial_state"] == "on_reference"
    base = _only(default_run)["mae"]["total"]
    got = _only(on_ref)["mae"]["total"]
    assert got != pytest.approx(base, rel=1e-3)
    # Starting on the reference (zero initial error) tracks better over a short run than the
    # paper's start off it.
    assert got < base

    deeper = _reproduce(
        tmp_path, "--window", "60", "--initial-state", '{from = "reference", depth_offset_m = 3}'
    )
    assert deeper["initial_state"] == "on_reference_depth+3m"
    deep = _only(deeper)["mae"]
    assert deep["total"] != pytest.approx(got, rel=1e-3)
    assert deep["total"] != pytest.approx(base, rel=1e-3)
    assert deep["z"] > _only(on_ref)["mae"]["z"]  # 3 m off in depth at t = 0


@pytest.mark.parametrize(
    ("start", "words"),
    [
        ("nowhere", "unknown start 'nowhere'"),
        ('{from = "reference", depth_offset_m = }', "not a TOML inline table"),
        ("{depth = 3}", "unknown key 'depth'"),
        ('{from = "surface"}', "from must be paper or reference"),
    ],
)
def test_a_bad_start_is_refused(tmp_path: Path, start: str, words: str) -> None:
    err = _refused(tmp_path, "--initial-state", start)
    assert "--initial-state" in err and words in err


def test_scenario1_with_a_start_runs_one_subcase(tmp_path: Path) -> None:
    s1 = ("reproduce", "--scenario", "1", "--methods", "aftfontsmc", "--duration", "60")
    one = _reproduce(tmp_path, "--initial-state", "paper", base=s1)
    assert len(one["runs"]) == 1
    assert one["runs"][0]["subcase"] == 1 and one["initial_state"] == "paper"
    assert one["scenario"] == 1


# --- --current ------------------------------------------------------------------------------


def test_a_current_changes_the_run_and_is_recorded(
    tmp_path: Path, default_run: dict[str, Any]
) -> None:
    assert default_run["current_n"] == [0.0, 0.0, 0.0]
    doc = _reproduce(tmp_path, "--window", "60", "--current", "0.2,0,0")
    assert doc["current_n"] == [0.2, 0.0, 0.0]
    assert _only(doc)["mae"]["total"] != pytest.approx(_only(default_run)["mae"]["total"], rel=1e-3)


@pytest.mark.parametrize("current", ["1,2", "nan,0,0", "9,0,0", "a,b,c"])
def test_a_bad_current_is_refused(tmp_path: Path, current: str) -> None:
    assert f"--current {current!r}" in _refused(tmp_path, "--current", current)


# --- --window -------------------------------------------------------------------------------


def test_the_window_moves_the_steady_metrics_only(
    tmp_path: Path, default_run: dict[str, Any]
) -> None:
    doc = _reproduce(tmp_path, "--window", "30")
    assert doc["window_s"] == 30.0 and default_run["window_s"] == 60.0
    early, late = _only(doc), _only(default_run)
    assert (early["window_s"], late["window_s"]) == (30.0, 60.0)
    assert early["mae"] == late["mae"]  # the whole run: the same run
    assert early["input_total_variation"] == late["input_total_variation"]
    assert early["mae_steady"]["total"] is not None and late["mae_steady"]["total"] is not None
    assert early["mae_steady"]["total"] != pytest.approx(late["mae_steady"]["total"], rel=1e-6)


def test_a_window_past_the_end_has_no_steady_metrics(tmp_path: Path) -> None:
    run = _only(_reproduce(tmp_path, "--window", "150"))
    assert run["window_s"] == 150.0
    assert all(v is None for v in run["mae_steady"].values())
    assert run["mae"]["total"] is not None


@pytest.mark.parametrize("window", ["-1", "nan"])
def test_a_bad_window_is_refused(tmp_path: Path, window: str) -> None:
    assert "--window must be at least 0 s" in _refused(tmp_path, f"--window={window}")


# --- --nominal-perturbation -----------------------------------------------------------------


def test_a_model_factor_changes_the_run(tmp_path: Path, default_run: dict[str, Any]) -> None:
    doc = _reproduce(tmp_path, "--window", "60", "--nominal-perturbation", "mass=1.2")
    assert _only(doc)["mae"]["total"] != pytest.approx(_only(default_run)["mae"]["total"], rel=1e-3)
    assert doc["current_n"] == [0.0, 0.0, 0.0] and doc["initial_state"] is None


@pytest.mark.parametrize(
    ("factors", "words"),
    [
        ("mass=0.01", "must be in [0.1, 10]"),
        ("mass=nan", "must be in [0.1, 10]"),
        ("colour=2", "'colour=2' is not NAME=FACTOR"),
        ("mass=abc", "'abc' is not a number"),
    ],
)
def test_a_bad_model_factor_is_refused(tmp_path: Path, factors: str, words: str) -> None:
    err = _refused(tmp_path, "--nominal-perturbation", factors)
    assert "--nominal-perturbation" in err and words in err


# --- one code path --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("current", "factors"), [((0.0, 0.0, 0.0), ()), ((0.1, -0.05, 0.0), (("mass", 1.2),))]
)
def test_reproduce_and_a_sweep_point_are_the_same_run(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    current: tuple[float, float, float],
    factors: tuple[tuple[str, float], ...],
) -> None:
    """The CLI's in-process path (its model: load_nominal_model and the factors) and a sweep
    point with the same start, current, factors, seed and duration give the same numbers."""
    model = load_nominal_model()
    if factors:
        model = with_model_factors(model, factors)
    doc = reproduce(
        scenario=2,
        methods=["aftfontsmc"],
        duration_s=100.0,
        dt_s=0.01,
        seed=3,
        plant_params=load_vehicle_params(),
        gains=load_gains(),
        model=model,
        json_path=None,
        out_dir=None,
        start=parse_start("on_reference"),
        current_n=current,
        window_s=40.0,
    )
    assert "Scenario 2, 100 s" in capsys.readouterr().out
    axes: dict[str, Any] = {
        "method": ["aftfontsmc"],
        "seed": [3],
        "initial_state": ["on_reference"],
        "current_n": [list(current)],
    }
    if factors:
        axes["perturbation"] = [dict(factors)]
    sweep = sweep_from_dict(
        {"sweep": {"scenario": 2, "duration_s": 100.0, "window_s": 40.0}, "axes": axes},
        source="test",
        base=tmp_path,
    )
    (point,) = sweep.points
    record = run_point(point.to_dict())
    assert record["error"] is None
    run = _only(doc)
    assert record["initial_label"] == doc["initial_state"] == "on_reference"
    assert record["current_n"] == doc["current_n"] == list(current)
    for key in ("mae", "mse", "mae_steady", "input_total_variation", "settled"):
        assert record[key] == run[key], key
