"""Sweep statistics and figures: closed forms, constructed sweeps with known answers, files."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ground_tools.sweep import stats
from ground_tools.sweep.plots import write_plots
from ground_tools.sweep.stats import (
    SweepDataError,
    bootstrap_median_ci,
    format_table,
    pareto_front,
    summarize,
    wilson_interval,
    write_csv,
)

Z = 1.959963984540054
DOF = ("x", "y", "z", "phi", "theta", "psi")
INPUTS = ("T_prop", "delta_R", "x_G", "y_G")


def _point(
    method: str,
    pair: str,
    steady: float | None = 0.01,
    *,
    total: float | None = None,
    error: str | None = None,
    settled: bool | None = True,
    delta_r: float = 0.5,
    x_g: float = 0.02,
    **axes: Any,
) -> dict[str, Any]:
    """A point record as the runner writes it; the per-DOF values are the total's."""
    base = {"method": method, "pair": pair, "seed": 7, "initial_state": [1.0, -2.0, 0.5], **axes}
    if error is not None:
        return {**base, "error": error, "settled": None}
    total = 2.0 * steady if total is None and steady is not None else total
    per = dict.fromkeys(DOF, total) | {"total": total}
    per_steady = dict.fromkeys(DOF, steady) | {"total": steady}
    return {
        **base,
        "error": None,
        "settled": settled,
        "mae": per,
        "mse": {k: None if v is None else v * v for k, v in per.items()},
        "mae_steady": per_steady,
        "mse_steady": {k: None if v is None else v * v for k, v in per_steady.items()},
        "input_total_variation": {"T_prop": 3.0, "delta_R": delta_r, "x_G": x_g, "y_G": 0.01},
        "saturation_fraction": dict.fromkeys(INPUTS, 0.0),
        "final_position_error_m": 0.1,
        "settling_time_s": 12.5,
        "verdict": {"verdict": "settled" if settled else "not settled", "reason": "band"},
        "model": {"mass_scale": 1.1},  # nested: not an axis
    }


# -- Wilson ----------------------------------------------------------------------------------


def _wilson_by_quadratic(k: int, n: int, z: float) -> tuple[float, float]:
    # The score test's boundary (k/n - p)^2 = z^2 p (1 - p) / n, expanded in p:
    # (n + z^2) p^2 - (2k + z^2) p + k^2 / n = 0; its two roots are the interval.
    roots = np.sort(np.roots([n + z * z, -(2 * k + z * z), k * k / n]).real)
    return float(roots[0]), float(roots[1])


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 13])
def test_wilson_matches_the_score_test_boundary(n: int) -> None:
    for k in range(n + 1):
        lo, hi = wilson_interval(k, n)
        exp_lo, exp_hi = _wilson_by_quadratic(k, n, Z)
        assert lo == pytest.approx(exp_lo, abs=1e-12)
        assert hi == pytest.approx(exp_hi, abs=1e-12)
        assert 0.0 <= lo <= k / n <= hi <= 1.0
        # Swapping successes and failures mirrors the interval.
        mirror = wilson_interval(n - k, n)
        assert lo == pytest.approx(1.0 - mirror[1], abs=1e-12)


def test_wilson_known_values_and_limits() -> None:
    assert wilson_interval(0, 10) == (0.0, pytest.approx(Z * Z / (10 + Z * Z)))
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson_interval(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    for n in (1, 4, 30, 1000):
        assert wilson_interval(n, n)[1] == 1.0
        assert wilson_interval(0, n)[0] == 0.0
    assert wilson_interval(0, 0) == (0.0, 1.0)
    # More trials at the same proportion, a narrower interval.
    w = [np.subtract(*wilson_interval(3 * m, 10 * m)[::-1]) for m in (1, 10, 100)]
    assert w[0] > w[1] > w[2]
    with pytest.raises(ValueError):
        wilson_interval(4, 3)
    with pytest.raises(ValueError):
        wilson_interval(-1, 3)


# -- bootstrap -------------------------------------------------------------------------------


def test_bootstrap_ci_contains_median_shrinks_and_is_reproducible() -> None:
    sample = np.random.default_rng(1).lognormal(size=2000)
    widths = []
    for n in (20, 200, 2000):
        x = sample[:n]
        ci = bootstrap_median_ci(x, n_boot=1000, rng=np.random.default_rng(3))
        assert ci is not None
        assert ci[0] <= np.median(x) <= ci[1]
        widths.append(ci[1] - ci[0])
    assert widths[0] > widths[1] > widths[2] > 0.0
    # The median's standard error falls as 1/sqrt(n): a hundred times the data, a tenth.
    assert widths[2] / widths[0] == pytest.approx(0.1, rel=0.6)

    x = sample[:50]
    a = bootstrap_median_ci(x, n_boot=500, rng=np.random.default_rng(42))
    b = bootstrap_median_ci(x, n_boot=500, rng=np.random.default_rng(42))
    c = bootstrap_median_ci(x, n_boot=500, rng=np.random.default_rng(43))
    assert a == b
    assert a != c


def test_bootstrap_blocks_do_not_change_the_interval(monkeypatch: pytest.MonkeyPatch) -> None:
    x = np.random.default_rng(5).normal(size=37)
    whole = bootstrap_median_ci(x, n_boot=300, rng=np.random.default_rng(9))
    monkeypatch.setattr(stats, "_BOOT_BLOCK", 37 * 7)  # 43 blocks, the last one short
    blocked = bootstrap_median_ci(x, n_boot=300, rng=np.random.default_rng(9))
    assert blocked == whole


def test_bootstrap_degenerate_samples() -> None:
    assert bootstrap_median_ci([], n_boot=100, rng=np.random.default_rng(0)) is None
    assert bootstrap_median_ci([2.5], n_boot=100, rng=np.random.default_rng(0)) == (2.5, 2.5)
    assert bootstrap_median_ci([1.0] * 9, n_boot=100, rng=np.random.default_rng(0)) == (1.0, 1.0)


# -- summarize -------------------------------------------------------------------------------


def _sweep() -> list[dict[str, Any]]:
    """A sweep whose every statistic is known by hand.

    aftfontsmc: steady MAE 1..5 (x 10^-2) on pairs a..e, and a failed run on pair f.
    method2 on the same draws, in another order and with another seed axis:
      a: 2 (ref 1, ref wins), b: 3 (ref 2, ref wins), c: 3 (tie), d: 3 (ref 4, method wins),
      f: 1 (ref failed: no pair), g: 9 (no ref run: no pair), h: failed.
    remus: every run failed.
    """
    ref = [_point("aftfontsmc", p, 0.01 * v) for p, v in zip("abcde", range(1, 6), strict=True)]
    ref.append(_point("aftfontsmc", "f", error="diverged: |eta| > 1e3"))
    m2 = [
        _point("method2", "d", 0.03, seed=99, settled=False),
        _point("method2", "a", 0.02, seed=98),
        _point("method2", "h", error="NaN in tau", seed=97),
        _point("method2", "c", 0.03, seed=96),
        _point("method2", "g", 0.09, seed=95),
        _point("method2", "b", 0.03, seed=94),
        _point("method2", "f", 0.01, seed=93),
    ]
    remus = [_point("remus", p, error="timeout") for p in "ab"]
    # Interleaved so that first-seen order, not grouping, decides the key order.
    return [m2[0], ref[0], remus[0], *ref[1:], *m2[1:], remus[1]]


def test_summarize_known_statistics() -> None:
    s = summarize(_sweep(), n_boot=500)
    assert list(s) == ["method2", "aftfontsmc", "remus"]

    ref = s["aftfontsmc"]
    assert (ref["n"], ref["n_failed"], ref["n_settled"]) == (6, 1, 5)
    assert ref["settled_fraction"] == pytest.approx(5 / 6)  # the failed run is unsettled
    assert ref["settled_ci95"] == list(wilson_interval(5, 6))
    steady = ref["mae_total_steady"]
    assert steady["n"] == 5  # the failed run is not in the metrics
    assert steady["median"] == pytest.approx(0.03)
    assert steady["mean"] == pytest.approx(0.03)
    assert steady["std"] == pytest.approx(0.01 * math.sqrt(2.5))  # ddof = 1
    assert steady["ci95"][0] <= 0.03 <= steady["ci95"][1]
    assert ref["mae_total"]["median"] == pytest.approx(0.06)
    assert ref["mse_total_steady"]["median"] == pytest.approx(0.03**2)
    assert ref["chattering_delta_R"]["median"] == pytest.approx(0.5)
    assert ref["chattering_x_G"]["median"] == pytest.approx(0.02)
    assert ref["final_position_error_m"]["std"] == pytest.approx(0.0)
    assert ref["paired_vs_aftfontsmc"] is None

    m2 = s["method2"]
    assert (m2["n"], m2["n_failed"], m2["n_settled"]) == (7, 1, 5)  # d unsettled, h failed
    assert m2["mae_total_steady"]["median"] == pytest.approx(0.03)  # of 3 2 3 9 3 1
    paired = m2["paired_vs_aftfontsmc"]
    assert paired["reference"] == "aftfontsmc"
    assert paired["metric"] == "mae_total_steady"
    assert paired["n_pairs"] == 4  # a b c d: f's reference failed, g has none, h failed
    assert paired["win_fraction"] == pytest.approx((2 + 0.5) / 4)  # c is a tie
    assert paired["diff_median"] == pytest.approx(0.005)  # median of +1 +1 0 -1 (x 10^-2)
    lo, hi = paired["diff_ci95"]
    assert -0.01 - 1e-12 <= lo <= 0.005 <= hi <= 0.01 + 1e-12

    remus = s["remus"]
    assert (remus["n"], remus["n_failed"], remus["settled_fraction"]) == (2, 2, 0.0)
    for metric in stats.METRICS:
        assert remus[metric] == {"n": 0, "median": None, "mean": None, "std": None, "ci95": None}
    assert remus["paired_vs_aftfontsmc"]["n_pairs"] == 0
    assert remus["paired_vs_aftfontsmc"]["win_fraction"] is None
    assert remus["paired_vs_aftfontsmc"]["diff_ci95"] is None


def test_summarize_json_round_trip_and_reproducibility() -> None:
    points = _sweep()
    # A run that settled without a steady window, and one with a single steady value.
    points.append(_point("method3", "a", None, total=0.2))
    points.append(_point("method3", "b", 0.04))
    s = summarize(points, n_boot=300, seed=11)
    assert s["method3"]["mae_total_steady"]["n"] == 1
    assert s["method3"]["mae_total_steady"]["std"] is None
    assert s["method3"]["mae_total"]["n"] == 2
    text = json.dumps(s, allow_nan=False)
    assert json.loads(text) == s
    assert summarize(points, n_boot=300, seed=11) == s
    # Streams are per method and statistic: dropping a method leaves the others' intervals.
    without = summarize([p for p in points if p["method"] != "method3"], n_boot=300, seed=11)
    assert without["method2"] == s["method2"]


def test_pairs_are_matched_by_pair_only() -> None:
    # Same seed and order everywhere, but the pair labels say c goes with a: the pairing must
    # ignore list order and every other field.
    ref = [_point("aftfontsmc", "p1", 0.01), _point("aftfontsmc", "p2", 0.05)]
    other = [_point("method1", "p2", 0.06), _point("method1", "p1", 0.02)]
    s = summarize(ref + other, n_boot=200)
    paired = s["method1"]["paired_vs_aftfontsmc"]
    assert paired["n_pairs"] == 2
    assert paired["win_fraction"] == 1.0
    assert paired["diff_median"] == pytest.approx(0.01)
    # By list position the differences would be 0.05 and -0.03.
    assert paired["diff_ci95"] == pytest.approx([0.01, 0.01])


def test_paired_metric_and_reference_are_parameters() -> None:
    pts = [
        _point("aftfontsmc", "a", 0.01, total=0.50),
        _point("method1", "a", 0.02, total=0.10),
    ]
    by_total = summarize(pts, paired_metric="mae_total", n_boot=100)
    assert by_total["method1"]["paired_vs_aftfontsmc"]["win_fraction"] == 0.0
    assert by_total["method1"]["paired_vs_aftfontsmc"]["diff_median"] == pytest.approx(-0.4)
    vs_m1 = summarize(pts, reference="method1", n_boot=100)
    assert vs_m1["method1"]["paired_vs_method1"] is None
    assert vs_m1["aftfontsmc"]["paired_vs_method1"]["diff_median"] == pytest.approx(-0.01)
    with pytest.raises(ValueError):
        summarize(pts, paired_metric="mae_z")


def test_bad_points_fail_loudly() -> None:
    dup = [_point("aftfontsmc", "a"), _point("method1", "a"), _point("method1", "a", 0.3)]
    with pytest.raises(SweepDataError, match="pair 'a'"):
        summarize(dup, n_boot=10)
    with pytest.raises(SweepDataError, match="point 1"):
        summarize([_point("aftfontsmc", "a"), {"pair": "a"}], n_boot=10)


def test_non_finite_metrics_are_missing_not_nan() -> None:
    pts = [_point("aftfontsmc", "a", 0.01), _point("aftfontsmc", "b", float("nan"))]
    s = summarize(pts, n_boot=50)
    assert s["aftfontsmc"]["mae_total_steady"]["n"] == 1
    json.dumps(s, allow_nan=False)


# -- table -----------------------------------------------------------------------------------


def test_format_table_rows_units_and_scale() -> None:
    table = format_table(summarize(_sweep(), n_boot=200))
    lines = table.splitlines()
    body = lines[: lines.index("")]
    assert len(body) == 2 + 3  # header, rule, one row per method
    assert len({line.count("|") for line in body}) == 1  # a well-formed pipe table
    header = body[0]
    for unit in ("x10^-2", "[rad]", "[m]", "%"):
        assert unit in header
    rows = {line.split("|")[1].strip(): line for line in body[2:]}
    assert list(rows) == ["method2", "aftfontsmc", "remus"]
    cells = [c.strip() for c in rows["aftfontsmc"].split("|")[1:-1]]
    assert cells[1] == "6 (1)"
    assert cells[2].startswith("83 [")
    assert cells[3].startswith("3.00 [")  # median 0.03, x 10^-2
    assert cells[4] == "3.00 ± 1.58"  # 100 * 0.01 * sqrt(2.5)
    assert cells[5] == "6.00"
    assert cells[8] == "(reference)"
    m2 = [c.strip() for c in rows["method2"].split("|")[1:-1]]
    assert m2[8] == "62% of 4"  # 62.5 rounds half to even
    assert m2[9].startswith("+0.500 [")
    remus = [c.strip() for c in rows["remus"].split("|")[1:-1]]
    assert remus[3] == "n/a"
    assert remus[8] == "no pairs"


# -- CSV -------------------------------------------------------------------------------------


def test_csv_columns_and_values(tmp_path: Path) -> None:
    points = _sweep()
    points[0]["note"] = "only here"  # an axis one point has: a column, empty elsewhere
    path = write_csv(tmp_path / "out" / "points.csv", points)
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        columns = list(reader.fieldnames or [])
    assert len(rows) == len(points)

    axes = ["method", "pair", "seed", "initial_state", "note"]
    metric_cols = [
        *(f"{g}_{k}" for g in ("mae", "mae_steady", "mse", "mse_steady") for k in (*DOF, "total")),
        *(f"{g}_{k}" for g in ("input_total_variation", "saturation_fraction") for k in INPUTS),
    ]
    outcomes = ["final_position_error_m", "settling_time_s", "settled", "verdict", "error"]
    assert columns == axes + metric_cols + outcomes
    assert "model" not in columns and not any(c.startswith("model") for c in columns)

    first = rows[0]  # method2 on pair d, unsettled
    assert (first["method"], first["pair"], first["seed"]) == ("method2", "d", "99")
    assert first["initial_state"] == "1.0 -2.0 0.5"
    assert first["note"] == "only here"
    assert float(first["mae_steady_total"]) == 0.03
    assert float(first["mae_psi"]) == 0.06
    assert float(first["mse_steady_z"]) == 0.03**2  # repr round-trips exactly
    assert float(first["input_total_variation_delta_R"]) == 0.5
    assert first["settled"] == "False"
    assert first["verdict"] == "not settled"
    assert first["error"] == ""
    failed = next(r for r in rows if r["error"] and r["method"] == "aftfontsmc")
    assert failed["error"] == "diverged: |eta| > 1e3"
    assert failed["mae_total"] == "" and failed["settled"] == "" and failed["verdict"] == ""
    assert failed["note"] == ""


def test_csv_gives_each_key_of_the_vehicle_param_and_model_axes_a_column(tmp_path: Path) -> None:
    """A BG sweep must be groupable from the CSV alone: rigid_body.r_g_m[2] is a column."""
    a = {**_point("aftfontsmc", "a"), "vehicle": {"rigid_body.r_g_m[2]": -0.005},
         "params": {}, "perturbation": {"mass": 1.1, "bg": 0.9}}  # fmt: skip
    b = {**_point("aftfontsmc", "b"), "vehicle": {"rigid_body.r_g_m[2]": 0.07},
         "params": {"KIN_KETA_THETA": 0.25}, "perturbation": {}}  # fmt: skip
    path = write_csv(tmp_path / "p.csv", [a, b])
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        columns = list(reader.fieldnames or [])
    keyed = [c for c in columns if ":" in c]
    assert keyed == ["vehicle:rigid_body.r_g_m[2]", "perturbation:mass", "perturbation:bg",
                     "params:KIN_KETA_THETA"]  # fmt: skip
    assert [r["vehicle:rigid_body.r_g_m[2]"] for r in rows] == ["-0.005", "0.07"]
    assert [r["params:KIN_KETA_THETA"] for r in rows] == ["", "0.25"]
    assert [r["perturbation:bg"] for r in rows] == ["0.9", ""]
    assert "vehicle" not in columns and "params" not in columns


def test_csv_union_keeps_runner_added_keys(tmp_path: Path) -> None:
    a = _point("aftfontsmc", "a")
    b = _point("aftfontsmc", "b")
    b["input_total_variation"]["tau_u"] = 4.0  # a key the runner may add later
    c = {"method": "remus", "pair": "c", "error": "boom"}
    path = write_csv(tmp_path / "p.csv", [c, a, b])
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        rows = list(reader)
        columns = list(reader.fieldnames or [])
    tv = [col for col in columns if col.startswith("input_total_variation_")]
    assert tv == [f"input_total_variation_{k}" for k in INPUTS] + ["input_total_variation_tau_u"]
    assert columns[:4] == ["method", "pair", "seed", "initial_state"]  # error is an outcome
    assert columns[-1] == "error"
    assert [r["input_total_variation_tau_u"] for r in rows] == ["", "", "4.0"]


# -- Pareto front ----------------------------------------------------------------------------


def test_pareto_front_hand_made() -> None:
    x = [1.0, 2.0, 3.0, 4.0, 2.0, 5.0, 1.0, np.nan, 0.5]
    y = [5.0, 3.0, 4.0, 1.0, 3.0, 1.0, 6.0, 0.0, np.inf]
    # 2 is dominated by 1; 5 by 3 (same y, more x); 6 by 0 (same x, more y); 7 and 8 are not
    # finite; 4 duplicates 1 and neither dominates the other.
    assert pareto_front(x, y).tolist() == [0, 1, 4, 3]
    assert pareto_front([], []).tolist() == []
    assert pareto_front([3.0], [2.0]).tolist() == [0]
    with pytest.raises(ValueError):
        pareto_front([1.0, 2.0], [1.0])


def test_pareto_front_matches_the_definition() -> None:
    rng = np.random.default_rng(8)
    x, y = rng.integers(0, 12, size=(2, 200)).astype(float)  # many ties
    front = set(pareto_front(x, y).tolist())
    for i in range(x.size):
        dominated = np.any((x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i])))
        assert (i in front) == (not dominated)
    idx = pareto_front(x, y)
    assert np.all(np.diff(x[idx]) >= 0) and np.all(np.diff(y[idx]) <= 0)


# -- figures ---------------------------------------------------------------------------------


def test_plots_written_and_not_blank(tmp_path: Path) -> None:
    import matplotlib.image

    rng = np.random.default_rng(2)
    points: list[dict[str, Any]] = []
    for i in range(12):
        pair = f"draw{i}"
        points.append(_point("aftfontsmc", pair, 0.01 * rng.lognormal(), delta_r=rng.uniform(1, 2)))
        # A baseline diverging to tens of metres: the box plot goes to log scale.
        points.append(_point("method1", pair, 30.0 * rng.lognormal(), x_g=rng.uniform(0.1, 1)))
    points.append(_point("remus", "draw0", error="timeout"))
    paths = write_plots(points, tmp_path / "figs")
    assert [p.name for p in paths] == ["sweep_mae_boxplots.png", "sweep_effort_pareto.png"]
    for path in paths:
        assert path.is_file() and path.stat().st_size > 10_000
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = matplotlib.image.imread(path)
        colours = np.unique(image.reshape(-1, image.shape[-1]), axis=0)
        assert len(colours) > 10


def test_plots_with_no_usable_runs(tmp_path: Path) -> None:
    paths = write_plots([_point("remus", "a", error="timeout")], tmp_path)
    assert all(p.is_file() for p in paths) and len(paths) == 2


def test_importing_plots_does_not_import_matplotlib() -> None:
    code = "import sys, ground_tools.sweep.plots; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
