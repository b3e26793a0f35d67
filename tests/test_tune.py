"""`auv-ground tune`: the search space, the objective on known records, a real (tiny) tune end to
end through the console script, the held-out check and split spec files (``FILE#NAME``).

Every closed-loop run is a 100 s Scenario 2 run (a few tenths of a CPU second); a tune of 3
trials on 2 training points and 1 test point is 8 runs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from conftest import auv_ground

from auv_core.vehicle import load_vehicle_params
from controller_service.gains import METHODS, load_gains
from controller_service.parameters import IDS, ParamTable
from ground_tools import tune
from ground_tools.sweep.spec import SpecError, load_sweep

#: A guard against a hung child process (scaled), not a timing assertion.
CHILD_TIMEOUT_S = 300.0

TRAIN_SPEC = """\
[sweep]
scenario = 2
duration_s = 100.0
window_s = 40.0

[axes]
method = ["method1"]  # ignored: tune replaces the method axis
seed = [1]
initial_state = ["paper", "on_reference"]
"""
TEST_SPEC = """\
[sweep]
scenario = 2
duration_s = 100.0
window_s = 40.0

[axes]
seed = [2]
"""
SPLIT_SPEC = """\
[train.sweep]
scenario = 2
duration_s = 100.0
window_s = 40.0

[train.axes]
seed = [1]
initial_state = ["paper", "on_reference"]

[test.sweep]
scenario = 2
duration_s = 100.0
window_s = 40.0

[test.axes]
seed = [2]
"""


def _shipped() -> ParamTable:
    return ParamTable.from_gains(load_gains())


# --- 1. the space ---------------------------------------------------------------------------


def test_every_method_has_a_space_and_an_unknown_one_is_refused() -> None:
    for method in METHODS:
        knobs = tune.space(method)
        if method in tune.OWN_GUIDANCE:  # flies its own guidance: SHARED would do nothing
            assert knobs == tune.OWN[method]
            assert not {pid for k in tune.SHARED for pid in k.ids} & {
                p for k in knobs for p in k.ids
            }
        else:
            assert knobs[: len(tune.SHARED)] == tune.SHARED  # the outer loop is common to all
            assert len(knobs) > len(tune.SHARED)  # and each method has gains of its own
        names = [k.name for k in knobs]
        assert len(set(names)) == len(names)
        ids = [pid for k in knobs for pid in k.ids]
        assert len(set(ids)) == len(ids), f"{method}: an id is tuned by two knobs"
    assert set(tune.OWN) == set(METHODS)
    with pytest.raises(ValueError, match="nope"):
        tune.space("nope")


def _value_of(k: tune.Knob, pid: str, x: float) -> float:
    """The parameter value a knob's number ``x`` gives ``pid`` (the module's rule, stated here
    on its own): a factor on the shipped value, or the value itself."""
    return _shipped().value(pid) * x if k.scale else x


@pytest.mark.parametrize("method", METHODS)
def test_every_knob_is_a_known_parameter_within_its_admitted_range(method: str) -> None:
    table = _shipped()
    for k in tune.space(method):
        assert k.low < k.high, k
        if k.log:
            assert k.low > 0, f"{k.name}: a log-scale knob needs a positive low end"
        if k.integer:
            assert (k.low, k.high) == (0, 1) and not k.scale, k
        if k.scale:
            assert k.low <= 1.0 <= k.high, f"{k.name}: factor 1 (the shipped gains) is outside"
        for pid in k.ids:
            assert pid in IDS, f"{k.name}: unknown parameter id {pid}"
            middle = math.sqrt(k.low * k.high) if k.log else 0.5 * (k.low + k.high)
            for x in (k.low, k.high, round(middle) if k.integer else middle):
                value = _value_of(k, pid, x)
                new = table.set(pid, value)  # raises ParamError outside the admitted range
                assert ParamTable.from_gains(new).value(pid) == pytest.approx(value)


def test_candidate_params_apply_each_knob_to_all_its_ids() -> None:
    knobs = tune.space("method1")
    by_name = {k.name: k for k in knobs}
    assert by_name["l5_ang"].scale and not by_name["M1_blayer"].scale
    values = {k.name: 1.0 for k in knobs} | {
        "l5_ang": 2.0,
        "kappa_eta_attitude": 0.5,
        "M1_blayer": 0.25,
        "M1_mscale": 1.0,
    }
    params = tune.candidate_params(knobs, values)
    table = _shipped()
    assert set(params) == {pid for k in knobs for pid in k.ids}
    # A factor multiplies each element's own shipped value, also when the elements differ.
    shipped_l5 = [table.value(f"M1_L5_{d}") for d in "PQR"]
    assert shipped_l5 == [0.9, 0.9, 1.2]
    assert [params[f"M1_L5_{d}"] for d in "PQR"] == pytest.approx([1.8, 1.8, 2.4])
    assert params["KIN_KETA_THETA"] == pytest.approx(0.5 * table.value("KIN_KETA_THETA"))
    assert params["KIN_KETA_PSI"] == pytest.approx(0.5 * table.value("KIN_KETA_PSI"))
    # The value knobs set the value itself.
    assert (params["M1_BLAYER"], params["M1_MSCALE"]) == (0.25, 1.0)
    # Factor 1 is the shipped value.
    assert params["M1_L4_U"] == table.value("M1_L4_U")


@pytest.mark.parametrize("method", METHODS)
def test_the_first_trial_is_the_shipped_gains(method: str) -> None:
    """The shipped gains are the first trial and the held-out baseline ("test (shipped
    gains)"): the defaults' candidate leaves every tuned id of the shipped gains as it is."""
    knobs = tune.space(method)
    table = _shipped()
    defaults = tune._defaults(knobs)
    for k in knobs:
        assert defaults[k.name] == (1.0 if k.scale else table.value(k.ids[0]))
    candidate = tune.candidate_params(knobs, defaults)
    changed = {pid: (table.value(pid), v) for pid, v in candidate.items() if table.value(pid) != v}
    assert changed == {}


# --- 2. the objective -----------------------------------------------------------------------


def _record(
    steady: float | None,
    settled: bool,
    *,
    rudder_strokes: float = 0.0,
    shifter_strokes: float = 0.0,
    duration_s: float = 100.0,
) -> dict[str, Any]:
    """A run record with a steady total MAE (m/rad) and actuator travel in full strokes."""
    v = load_vehicle_params()
    return {
        "error": None,
        "settled": settled,
        "duration_s": duration_s,
        "mae_steady": {"total": steady},
        "input_total_variation": {
            "T_prop": 1234.0,
            "y_G": 5.0,  # not part of the chattering term
            "delta_R": rudder_strokes * 2.0 * v.rudder.angle_max_rad,
            "x_G": shifter_strokes * 2.0 * v.x_g_max_m,
        },
    }


def _failed() -> dict[str, Any]:
    return {"error": "PointTimeout: stopped", "settled": None, "duration_s": 100.0}


def test_objective_is_the_median_steady_mae_in_hundredths() -> None:
    records = [_record(x, True) for x in (0.40, 0.10, 0.30, 0.20)]
    score = tune.objective(records)
    assert score["mae_steady_median_e2"] == pytest.approx(25.0)  # median of 10, 20, 30, 40
    assert score["unsettled_fraction"] == 0.0
    assert score["chattering_strokes_per_100s"] == 0.0
    assert score["objective"] == pytest.approx(25.0)
    assert tune.objective([_record(0.07, True)])["objective"] == pytest.approx(7.0)


def test_objective_adds_ten_per_unit_unsettled_fraction() -> None:
    records = [_record(0.10, True), _record(0.10, False), _record(0.10, True), _record(0.10, True)]
    score = tune.objective(records)
    assert score["unsettled_fraction"] == pytest.approx(0.25)
    assert score["objective"] == pytest.approx(10.0 + 10.0 * 0.25)
    all_unsettled = tune.objective([_record(0.10, False)] * 3)
    assert all_unsettled["objective"] == pytest.approx(10.0 + 10.0)


def test_a_failed_record_is_unsettled_with_the_failed_mae() -> None:
    assert tune.FAILED_MAE == 100.0  # a 1 m / 1 rad mean error, in hundredths
    score = tune.objective([_record(0.10, True), _failed(), _failed()])
    assert score["mae_steady_median_e2"] == pytest.approx(tune.FAILED_MAE)
    assert score["unsettled_fraction"] == pytest.approx(2 / 3)
    assert score["objective"] == pytest.approx(tune.FAILED_MAE + 10.0 * 2 / 3)
    only_failed = tune.objective([_failed()])
    assert only_failed["objective"] == pytest.approx(tune.FAILED_MAE + 10.0)
    assert only_failed["chattering_strokes_per_100s"] == 0.0
    # A run with no steady window (window past the end) scores the failed MAE but keeps its
    # own settled verdict.
    no_window = tune.objective([_record(None, True)])
    assert no_window["objective"] == pytest.approx(tune.FAILED_MAE)


def test_chattering_is_the_median_of_full_strokes_per_100_s() -> None:
    v = load_vehicle_params()
    assert v.rudder.angle_max_rad > 0 and v.x_g_max_m > 0
    # Independently: strokes = TV / (2 limit), per 100 s of run.
    tv = [
        (3.0 * 2 * v.rudder.angle_max_rad, 1.0 * 2 * v.x_g_max_m, 200.0),  # 4 in 200 s: 2
        (0.0, 0.0, 100.0),  # 0
        (0.5 * v.rudder.angle_max_rad, 10.0 * v.x_g_max_m, 50.0),  # 0.25 + 5 in 50 s: 10.5
    ]
    expected = [
        100.0 * (r / (2 * v.rudder.angle_max_rad) + x / (2 * v.x_g_max_m)) / d for r, x, d in tv
    ]
    assert expected == pytest.approx([2.0, 0.0, 10.5])
    records = [_record(0.10, True, duration_s=d) for _, _, d in tv]
    for rec, (r, x, _) in zip(records, tv, strict=True):
        rec["input_total_variation"].update(delta_R=r, x_G=x)
    records.append(_failed())  # a failed run has no strokes: it is not in the median
    score = tune.objective(records)
    assert score["chattering_strokes_per_100s"] == pytest.approx(2.0)  # median of 0, 2, 10.5
    assert score["objective"] == pytest.approx(score["mae_steady_median_e2"] + 10.0 * 0.25 + 2.0)
    assert score["mae_steady_median_e2"] == pytest.approx(10.0)  # median of 10, 10, 10, 100
    single = tune.objective([_record(0.0, True, rudder_strokes=1.5, shifter_strokes=0.5)])
    assert single["objective"] == pytest.approx(2.0)  # 2 strokes in 100 s, no error


def test_objective_of_no_records_raises() -> None:
    with pytest.raises(ValueError, match="no runs"):
        tune.objective([])


# --- 3. a real tune -------------------------------------------------------------------------


def _specs(tmp_path: Path, method: str) -> tuple[str, str]:
    """(train, test) arguments: separate files for method3, one split file (#NAME) otherwise."""
    if method == "method3":
        (tmp_path / "train.toml").write_text(TRAIN_SPEC, encoding="utf-8")
        (tmp_path / "test.toml").write_text(TEST_SPEC, encoding="utf-8")
        return "train.toml", "test.toml"
    (tmp_path / "split.toml").write_text(SPLIT_SPEC, encoding="utf-8")
    return "split.toml#train", "split.toml#test"


def _point_files(out: Path, method: str) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in (out / method / "points").glob("*.json")}


@pytest.mark.parametrize("method", ["method3", "aftfontsmc"])
def test_a_tiny_tune_end_to_end(tmp_path: Path, method: str) -> None:
    train, test = _specs(tmp_path, method)
    search = ("--budget", "3", "--seed", "0", "--workers", "2")
    args = (
        "tune",
        method,
        "--train",
        train,
        "--test",
        test,
        *search,
        "--out",
        "out",
        "--write",
        "out/g.toml",
    )
    proc = auv_ground(*args, cwd=tmp_path, timeout=CHILD_TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr
    assert f"tune {method}: 3 trials on 2 training points, judged on 1 held-out" in proc.stdout
    knobs = tune.space(method)
    doc = json.loads((tmp_path / "out" / method / "tune.json").read_text(encoding="utf-8"))
    assert doc["method"] == method and doc["budget"] == 3 and doc["seed"] == 0
    assert (doc["train_points"], doc["test_points"]) == (2, 1)
    for part in ("train", "test_tuned", "test_default"):
        assert set(doc[part]) == {
            "objective",
            "mae_steady_median_e2",
            "unsettled_fraction",
            "chattering_strokes_per_100s",
        }
        assert math.isfinite(doc[part]["objective"]) and doc[part]["objective"] >= 0.0
    trials = doc["trials"]
    assert [t["trial"] for t in trials] == [0, 1, 2]

    # The first trial is the shipped gains: factor 1, or the shipped value, inside the box.
    table = _shipped()
    for k in knobs:
        shipped = table.value(k.ids[0])
        expected = 1.0 if k.scale else min(max(shipped, k.low), k.high)
        assert trials[0]["values"][k.name] == expected, k.name
    first = tune.candidate_params(knobs, trials[0]["values"])
    assert all(first[pid] == table.value(pid) for pid in first)

    # The best candidate is the best trial; its training score is that trial's (same points).
    best_trial = min(trials, key=lambda t: t["objective"])
    best = doc["best_params"]
    assert best == pytest.approx(tune.candidate_params(knobs, best_trial["values"]))
    assert doc["train"]["objective"] == pytest.approx(best_trial["objective"])
    assert set(best) == {pid for k in knobs for pid in k.ids}
    for k in knobs:
        for pid in k.ids:
            lo, hi = sorted((_value_of(k, pid, k.low), _value_of(k, pid, k.high)))
            assert lo * (1 - 1e-12) <= best[pid] <= hi * (1 + 1e-12), (pid, best[pid])
        for t in trials:
            assert k.low <= t["values"][k.name] <= k.high

    # The overlay loads, and carries the best values for every tuned id.
    gains = load_gains(tmp_path / "out" / "g.toml")
    tuned = ParamTable.from_gains(gains)
    for pid, value in best.items():
        assert tuned.value(pid) == pytest.approx(value, rel=1e-12), pid
    # Nothing else changed: an untuned id keeps its shipped value.
    untuned = [pid for pid in IDS if pid not in best]
    assert untuned and all(tuned.value(pid) == table.value(pid) for pid in untuned)

    # 3 trials x 2 training points + the test point with the best and with the default gains
    # (one point when the best is the default).
    files = _point_files(tmp_path / "out", method)
    assert len(files) == 3 * 2 + (1 if best_trial["trial"] == 0 else 2)

    # The same command again: seeded, so the same candidates, all already run.
    again = auv_ground(*args, cwd=tmp_path, timeout=CHILD_TIMEOUT_S)
    assert again.returncode == 0, again.stderr
    doc2 = json.loads((tmp_path / "out" / method / "tune.json").read_text(encoding="utf-8"))
    assert doc2["best_params"] == best
    assert [t["values"] for t in doc2["trials"]] == [t["values"] for t in trials]
    assert _point_files(tmp_path / "out", method) == files  # no new (or rewritten) point


def test_a_test_spec_sharing_training_points_is_refused(tmp_path: Path) -> None:
    (tmp_path / "train.toml").write_text(TRAIN_SPEC, encoding="utf-8")
    (tmp_path / "test.toml").write_text(
        TEST_SPEC.replace("seed = [2]", "seed = [1, 2]"), encoding="utf-8"
    )
    proc = auv_ground(
        "tune",
        "method3",
        "--budget",
        "1",
        "--train",
        "train.toml",
        "--test",
        "test.toml",
        "--out",
        "out",
        "--write",
        "g.toml",
        cwd=tmp_path,
        timeout=CHILD_TIMEOUT_S,
    )
    assert proc.returncode == 2, proc.stderr
    assert "auv-ground: error:" in proc.stderr
    assert "1 test points share a disturbance seed and a start with training points" in proc.stderr
    assert not (tmp_path / "out").exists() and not (tmp_path / "g.toml").exists()  # nothing ran

    with pytest.raises(ValueError, match="hold them out"):
        tune.tune(
            method="aftfontsmc",
            budget=1,
            train=tmp_path / "train.toml",
            test=tmp_path / "train.toml",
            seed=0,
            out_dir=tmp_path / "o2",
            backend="local",
            workers=1,
            address=None,
            write=None,
        )
    assert not (tmp_path / "o2").exists()


def test_a_shared_seed_and_start_is_refused_whatever_the_duration(tmp_path: Path) -> None:
    (tmp_path / "train.toml").write_text(TRAIN_SPEC, encoding="utf-8")
    held_in = TEST_SPEC.replace("seed = [2]", "seed = [1]").replace("100.0", "120.0")
    (tmp_path / "test.toml").write_text(held_in, encoding="utf-8")
    with pytest.raises(ValueError, match="hold them out"):
        tune.tune(
            method="method3",
            budget=1,
            train=tmp_path / "train.toml",
            test=tmp_path / "test.toml",
            seed=0,
            out_dir=tmp_path / "out",
            backend="local",
            workers=1,
            address=None,
            write=None,
        )


def test_a_budget_below_one_is_refused(tmp_path: Path) -> None:
    (tmp_path / "train.toml").write_text(TRAIN_SPEC, encoding="utf-8")
    (tmp_path / "test.toml").write_text(TEST_SPEC, encoding="utf-8")
    proc = auv_ground(
        "tune",
        "method3",
        "--budget",
        "0",
        "--train",
        "train.toml",
        "--test",
        "test.toml",
        "--out",
        "out",
        cwd=tmp_path,
        timeout=CHILD_TIMEOUT_S,
    )
    assert proc.returncode == 2
    assert "auv-ground: error: --budget must be at least 1" in proc.stderr
    assert not (tmp_path / "out").exists()


# --- 4. split spec files --------------------------------------------------------------------


def test_a_named_table_of_a_split_file_is_one_spec(tmp_path: Path) -> None:
    path = tmp_path / "split.toml"
    path.write_text(
        SPLIT_SPEC.replace(
            "[test.axes]\nseed = [2]", '[test.axes]\nseed = [2, 3]\nmethod = ["method2"]'
        ),
        encoding="utf-8",
    )
    train = load_sweep(f"{path}#train")
    test = load_sweep(f"{path}#test")
    assert train.path == f"{path}#train" and test.path == f"{path}#test"
    assert sorted((p.seed, p.initial.label) for p in train.points) == [
        (1, "on_reference"),
        (1, "paper"),
    ]
    assert {p.method for p in train.points} == {"aftfontsmc"}
    assert sorted(p.seed for p in test.points) == [2, 3]
    assert {p.method for p in test.points} == {"method2"}
    for p in (*train.points, *test.points):
        assert (p.scenario, p.duration_s, p.window_s) == (2, 100.0, 40.0)
    assert not {p.pair for p in train.points} & {p.pair for p in test.points}


def test_a_missing_table_names_the_tables(tmp_path: Path) -> None:
    path = tmp_path / "split.toml"
    path.write_text(SPLIT_SPEC, encoding="utf-8")
    with pytest.raises(SpecError) as err:
        load_sweep(f"{path}#validation")
    msg = str(err.value)
    assert "[validation]" in msg and "train" in msg and "test" in msg
    # A whole split file is no spec: its top-level tables are not [sweep] and [axes].
    with pytest.raises(SpecError, match="unknown table"):
        load_sweep(path)


def test_the_shipped_split_holds_its_test_points_out() -> None:
    root = Path(__file__).resolve().parents[1] / "studies" / "tune_all.toml"
    train, test = load_sweep(f"{root}#train"), load_sweep(f"{root}#test")
    assert train.points and test.points
    assert {p.seed for p in train.points}.isdisjoint({p.seed for p in test.points})
