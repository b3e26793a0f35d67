"""Statistics of a Monte Carlo sweep of closed-loop runs: per-method summaries, paired
comparisons against the reference law, a terminal/README table and a flat CSV.

A sweep is a list of point records (JSON-like dicts), one per closed-loop run, as the runner
writes them. The fields read here:

* ``method`` (str) and ``pair`` (str: equal for the runs that share every axis but the method,
  i.e. seed, initial state, model draw);
* ``error``: None, or the message of a run that failed. A failed run has no metrics: it is
  counted in ``n`` and ``n_failed``, left out of every metric statistic, and counted as *not*
  settled in the settled fraction (a law that blows up has not settled);
* ``settled`` (bool), ``mae``/``mse``/``mae_steady``/``mse_steady`` (per DOF x..psi and
  ``total``; the steady ones, over t >= window_s, may be None), ``input_total_variation``
  and ``saturation_fraction`` (per actuator ``T_prop``, ``delta_R``, ``x_G``, ``y_G``),
  ``final_position_error_m``, ``settling_time_s``.

Why medians. The baselines, as the paper prints them, can diverge to tens of metres on some
draws while AFtFoNTSMC stays at centimetres: one such run moves a mean (and its standard error)
by orders of magnitude, so a mean says more about the worst draw than about the law. The median
and a percentile-bootstrap interval of the median are robust to those tails, and so is the
paired comparison, which takes the median of the per-draw differences: each draw is its own
control, so the spread between draws (some initial states are just harder) cancels. The mean
and standard deviation are still reported, to show how heavy the tails are.

Every statistic that cannot be computed (no values) is None, never NaN, so a summary passes
``json.dumps(..., allow_nan=False)``. Non-finite metric values (NaN, inf) are treated as
missing for the same reason.
"""

from __future__ import annotations

import csv
import io
import math
import textwrap
import zlib
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from auv_core.files import write_atomic

#: Two-sided 95% standard normal quantile, Phi^-1(0.975).
Z95 = 1.959963984540054

DOF_KEYS = ("x", "y", "z", "phi", "theta", "psi", "total")
INPUT_KEYS = ("T_prop", "delta_R", "x_G", "y_G")
#: The per-DOF and per-actuator metric dicts, in the CSV's column order, with their keys.
METRIC_GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("mae", DOF_KEYS),
    ("mae_steady", DOF_KEYS),
    ("mse", DOF_KEYS),
    ("mse_steady", DOF_KEYS),
    ("input_total_variation", INPUT_KEYS),
    ("saturation_fraction", INPUT_KEYS),
)
#: Scalar outcomes, written after the metric dicts and never taken as sweep axes.
OUTCOME_FIELDS = ("final_position_error_m", "settling_time_s", "settled", "verdict", "error")

#: The summarized metrics: name -> path of the value in a point record.
METRICS: dict[str, tuple[str, ...]] = {
    "mae_total_steady": ("mae_steady", "total"),
    "mae_total": ("mae", "total"),
    "mse_total_steady": ("mse_steady", "total"),
    "mse_total": ("mse", "total"),
    "final_position_error_m": ("final_position_error_m",),
    "chattering_delta_R": ("input_total_variation", "delta_R"),
    "chattering_x_G": ("input_total_variation", "x_G"),
}

Point = Mapping[str, Any]


class SweepDataError(ValueError):
    """A point record that the statistics cannot use (no method, an ambiguous pair)."""


def is_failed(point: Point) -> bool:
    """A run that raised: it carries an ``error`` message and no metrics."""
    return point.get("error") is not None


def metric_value(point: Point, metric: str) -> float | None:
    """The value of one of :data:`METRICS` in a point, None if failed, absent or non-finite."""
    if is_failed(point):
        return None
    node: Any = point
    for key in METRICS[metric]:
        if not isinstance(node, Mapping):
            return None
        node = node.get(key)
    # bool is an int: a stray flag must not pass for a metric of 0 or 1.
    if node is None or isinstance(node, bool) or not isinstance(node, int | float):
        return None
    value = float(node)
    return value if math.isfinite(value) else None


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n.

    The set of p for which the score test |k/n - p| <= z sqrt(p (1 - p) / n) does not reject:

        (k + z^2/2) / (n + z^2)  -/+  z / (n + z^2) * sqrt(k (n - k) / n + z^2 / 4)

    Unlike the Wald interval it stays inside [0, 1] and does not collapse to a point at k = 0
    or k = n, which matters here: a robust law settles in every run of a small sweep.
    With no trials, every proportion is possible: (0.0, 1.0).
    """
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"Wilson interval needs 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z / (n + z2) * math.sqrt(k * (n - k) / n + z2 / 4.0)
    # At k = 0 and k = n the bound is exactly 0 or 1; rounding would leave 1 - 1e-16.
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


#: Resampled values held in memory at once by the bootstrap (float64: 64 MB).
_BOOT_BLOCK = 8_000_000


def bootstrap_median_ci(
    values: npt.ArrayLike, *, n_boot: int, rng: np.random.Generator, level: float = 0.95
) -> tuple[float, float] | None:
    """Percentile-bootstrap confidence interval of the median; None if there are no values.

    Draws ``n_boot`` resamples of size n with replacement as one (n_boot, n) index array and
    takes the ``(1 - level)/2`` and ``(1 + level)/2`` percentiles of their medians. Resamples
    are drawn in blocks only to bound memory for very large sweeps; the same ``rng`` state
    gives the same interval.
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        return None
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    per_block = max(1, _BOOT_BLOCK // x.size)
    medians = np.empty(n_boot)
    for start in range(0, n_boot, per_block):
        stop = min(n_boot, start + per_block)
        idx = rng.integers(0, x.size, size=(stop - start, x.size))
        medians[start:stop] = np.median(x[idx], axis=1)
    tail = 50.0 * (1.0 - level)
    lo, hi = np.percentile(medians, [tail, 100.0 - tail])
    return float(lo), float(hi)


def _stream(seed: int, *labels: str) -> np.random.Generator:
    # One stream per (method, statistic), keyed by name rather than position: adding a method
    # to a sweep, or a statistic to the summary, leaves every other interval unchanged.
    key = zlib.crc32("\0".join(labels).encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence([seed, key]))


def describe(values: Sequence[float], *, n_boot: int, rng: np.random.Generator) -> dict[str, Any]:
    """``{"n", "median", "mean", "std", "ci95"}`` of finite values; None where undefined.

    ``std`` is the sample standard deviation (ddof = 1), None below two values; ``ci95`` is
    :func:`bootstrap_median_ci`.
    """
    x = np.asarray(values, dtype=float)
    if x.size == 0:
        return {"n": 0, "median": None, "mean": None, "std": None, "ci95": None}
    ci = bootstrap_median_ci(x, n_boot=n_boot, rng=rng)
    return {
        "n": int(x.size),
        "median": float(np.median(x)),
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size >= 2 else None,
        "ci95": None if ci is None else [ci[0], ci[1]],
    }


def _values_by_pair(points: Iterable[Point], metric: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for p in points:
        pair, value = p.get("pair"), metric_value(p, metric)
        if pair is None or value is None:
            continue
        if pair in out:
            raise SweepDataError(
                f"method {p['method']!r} has two usable runs with pair {pair!r}: the paired "
                "comparison would be ambiguous"
            )
        out[str(pair)] = value
    return out


def paired_comparison(
    reference_points: Sequence[Point],
    method_points: Sequence[Point],
    *,
    metric: str = "mae_total_steady",
    n_boot: int,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """The method against the reference on the draws both ran, matched by ``pair`` only.

    A pair enters when neither run failed and both have the metric. diff = method - reference,
    so a positive difference means the reference is better (lower). ``win_fraction`` is the
    fraction of pairs where the reference is strictly lower, a tie counting half (the
    estimate of P(reference < method) that a sign test would use); ``diff_median`` and
    ``diff_ci95`` are the median paired difference and its bootstrap interval.
    """
    ref = _values_by_pair(reference_points, metric)
    other = _values_by_pair(method_points, metric)
    common = [pair for pair in other if pair in ref]
    diff = np.array([other[pair] - ref[pair] for pair in common], dtype=float)
    if diff.size == 0:
        win, median = None, None
    else:
        win = float((np.sum(diff > 0.0) + 0.5 * np.sum(diff == 0.0)) / diff.size)
        median = float(np.median(diff))
    ci = bootstrap_median_ci(diff, n_boot=n_boot, rng=rng)
    return {
        "metric": metric,
        "n_pairs": int(diff.size),
        "win_fraction": win,
        "diff_median": median,
        "diff_ci95": None if ci is None else [ci[0], ci[1]],
    }


def group_by_method(points: Iterable[Point]) -> dict[str, list[Point]]:
    """Points per method, methods in first-seen order."""
    groups: dict[str, list[Point]] = {}
    for i, p in enumerate(points):
        method = p.get("method") if isinstance(p, Mapping) else None
        if not isinstance(method, str):
            raise SweepDataError(f"point {i} has no 'method' string")
        groups.setdefault(method, []).append(p)
    return groups


def summarize(
    points: Sequence[Point],
    *,
    reference: str = "aftfontsmc",
    paired_metric: str = "mae_total_steady",
    n_boot: int = 2000,
    seed: int = 0,
) -> dict[str, dict[str, Any]]:
    """Per-method statistics of a sweep, keyed by method in first-seen order.

    Each entry::

        {"n": runs, "n_failed": runs with an error, "n_settled": settled runs,
         "settled_fraction": n_settled / n, "settled_ci95": [lo, hi] (Wilson, 95%),
         "mae_total_steady" | "mae_total" | "mse_total_steady" | "mse_total"
         | "final_position_error_m" | "chattering_delta_R" | "chattering_x_G":
             {"n", "median", "mean", "std", "ci95": [lo, hi]},
         "paired_vs_<reference>": {"reference", "metric", "n_pairs", "win_fraction",
                                   "diff_median", "diff_ci95": [lo, hi]}
                                  (None for the reference itself)}

    Failed runs count as unsettled and enter no metric statistic. Intervals are percentile
    bootstraps of the median (see the module docstring for why the median), each from its
    own stream seeded by ``seed`` and the method and statistic names, so a summary is
    reproducible and one method's intervals do not depend on which others are in the sweep.
    Undefined statistics are None, never NaN.
    """
    if paired_metric not in METRICS:
        raise ValueError(f"unknown paired metric {paired_metric!r}; one of {sorted(METRICS)}")
    groups = group_by_method(points)
    reference_points = groups.get(reference, [])
    paired_key = f"paired_vs_{reference}"
    summary: dict[str, dict[str, Any]] = {}
    for method, runs in groups.items():
        n = len(runs)
        n_failed = sum(is_failed(p) for p in runs)
        n_settled = sum((not is_failed(p)) and p.get("settled") is True for p in runs)
        lo, hi = wilson_interval(n_settled, n)
        entry: dict[str, Any] = {
            "n": n,
            "n_failed": n_failed,
            "n_settled": n_settled,
            "settled_fraction": n_settled / n,
            "settled_ci95": [lo, hi],
        }
        for metric in METRICS:
            values = [v for p in runs if (v := metric_value(p, metric)) is not None]
            entry[metric] = describe(values, n_boot=n_boot, rng=_stream(seed, method, metric))
        if method == reference:
            entry[paired_key] = None
        else:
            paired = paired_comparison(
                reference_points,
                runs,
                metric=paired_metric,
                n_boot=n_boot,
                rng=_stream(seed, method, paired_key, paired_metric),
            )
            entry[paired_key] = {"reference": reference, **paired}
        summary[method] = entry
    return summary


# -- the table --------------------------------------------------------------------------------


def _num(value: float | None, digits: int = 3) -> str:
    """``digits`` significant digits in fixed point (tables are read, not parsed)."""
    if value is None:
        return "n/a"
    if value == 0.0:
        return "0"
    magnitude = math.floor(math.log10(abs(value)))
    if magnitude < -3:
        return f"{value:.{digits - 1}e}"
    return f"{value:.{max(0, digits - 1 - magnitude)}f}"


def _scaled(value: float | None, scale: float) -> float | None:
    return None if value is None else value * scale


def _ci(ci: Sequence[float] | None, scale: float = 1.0, fmt: Callable[..., str] = _num) -> str:
    return "" if ci is None else f" [{fmt(ci[0] * scale)}, {fmt(ci[1] * scale)}]"


def _paired_key(summary: Mapping[str, Mapping[str, Any]]) -> tuple[str, str]:
    for entry in summary.values():
        for key, value in entry.items():
            if key.startswith("paired_vs_"):
                ref = value["reference"] if isinstance(value, Mapping) else key[len("paired_vs_") :]
                return key, str(ref)
    return "paired_vs_aftfontsmc", "aftfontsmc"


def format_table(summary: Mapping[str, Mapping[str, Any]]) -> str:
    """A markdown pipe table of :func:`summarize`, one row per method, with a legend below.

    Aligned so that it reads in a terminal as it is and renders when pasted in a README.
    MAE are x 10^-2 as in the paper's Table 3.
    """
    key, ref = _paired_key(summary)
    headers = [
        "method",
        "runs (failed)",
        "settled % [95% CI]",
        "steady MAE x10^-2 median [CI]",
        "steady MAE x10^-2 mean ± std",
        "MAE x10^-2 median",
        "δR TV [rad] median",
        "x_G TV [m] median",
        f"{ref} wins",
        "Δ steady MAE x10^-2 median [CI]",
    ]
    rows: list[list[str]] = []
    for method, e in summary.items():
        steady, whole = e["mae_total_steady"], e["mae_total"]
        lo, hi = e["settled_ci95"]
        spread = f"{_num(_scaled(steady['mean'], 100.0))}"
        if steady["std"] is not None:
            spread += f" ± {_num(steady['std'] * 100.0)}"
        paired = e.get(key)
        if paired is None:
            wins, delta = "(reference)" if method == ref else "n/a", ""
        elif paired["n_pairs"] == 0:
            wins, delta = "no pairs", "n/a"
        else:
            wins = f"{100.0 * paired['win_fraction']:.0f}% of {paired['n_pairs']}"
            d = 100.0 * paired["diff_median"]
            delta = ("+" if d > 0 else "") + _num(d) + _ci(paired["diff_ci95"], 100.0)
        rows.append(
            [
                method,
                f"{e['n']} ({e['n_failed']})",
                f"{100.0 * e['settled_fraction']:.0f} [{100.0 * lo:.0f}, {100.0 * hi:.0f}]",
                _num(_scaled(steady["median"], 100.0)) + _ci(steady["ci95"], 100.0),
                spread,
                _num(_scaled(whole["median"], 100.0)),
                _num(e["chattering_delta_R"]["median"]),
                _num(e["chattering_x_G"]["median"]),
                wins,
                delta,
            ]
        )
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        first = cells[0].ljust(widths[0])
        rest = [c.rjust(w) for c, w in zip(cells[1:], widths[1:], strict=True)]
        return "| " + " | ".join([first, *rest]) + " |"

    # Method names left-aligned, numbers right-aligned, in the terminal and once rendered.
    rule = (
        "|"
        + "|".join(
            ":" + "-" * (w + 1) if i == 0 else "-" * (w + 1) + ":" for i, w in enumerate(widths)
        )
        + "|"
    )
    legend = (
        "MAE: the mean of the six |e| (x, y, z in m; phi, theta, psi in rad) as in Table 3, "
        "x 10^-2; steady: over the steady window t >= window_s. TV: total variation of the "
        "command, the chattering index. Settled: failed runs count as unsettled. "
        f"Wins: the fraction of pairs (same seed, initial state, model draw) where {ref}'s "
        f"steady MAE is lower, ties half; Δ = method - {ref} per pair, positive when {ref} is "
        "better. CI: 95%, Wilson for settled, percentile bootstrap of the median otherwise."
    )
    table = [line(headers), rule, *(line(r) for r in rows)]
    return "\n".join([*table, "", *textwrap.wrap(legend, width=100)])


# -- the CSV ----------------------------------------------------------------------------------

_NOT_AXES = {group for group, _ in METRIC_GROUPS} | set(OUTCOME_FIELDS)


def _axis_cell(value: Any) -> tuple[bool, Any]:
    """(is an axis, cell) of a top-level field: scalars as they are, lists space-joined."""
    if value is None or isinstance(value, str | int | float | bool):
        return True, value
    if isinstance(value, list | tuple):
        return True, " ".join(str(v) for v in value)
    return False, None


_KEYED_AXES = ("vehicle", "params", "perturbation")


def _sections(point: Point) -> tuple[dict[str, Any], dict[str, dict[str, Any]], dict[str, Any]]:
    """(axes, metrics per group, outcomes) of one point, as CSV cells."""
    axes: dict[str, Any] = {}
    for name, value in point.items():
        if name in _NOT_AXES:
            continue
        if name in _KEYED_AXES and isinstance(value, Mapping):
            # {key: value} axes (a vehicle field, a parameter id, a model factor): a column each.
            axes.update({f"{name}:{k}": v for k, v in value.items()})
            continue
        is_axis, cell = _axis_cell(value)
        if is_axis:
            axes[name] = cell
    metrics: dict[str, dict[str, Any]] = {}
    for group, _ in METRIC_GROUPS:
        values = point.get(group)
        if isinstance(values, Mapping):
            metrics[group] = dict(values)
    outcomes: dict[str, Any] = {}
    for name in OUTCOME_FIELDS:
        if name in point:
            value = point[name]
            if name == "verdict" and isinstance(value, Mapping):
                value = value.get("verdict")
            outcomes[name] = value
    return axes, metrics, outcomes


def write_csv(path: str | Path, points: Iterable[Point]) -> Path:
    """One row per point: the scalar axes, then the flattened metrics and the outcome.

    Axes are the top-level fields that are str, int, float, bool or None (lists, such as
    ``initial_state``, space-joined), and one column ``vehicle:KEY``, ``params:ID`` or
    ``perturbation:FACTOR`` per key of those tables; other nested fields are left out. Metrics
    follow as ``mae_x .. mae_total, mae_steady_*, mse_*, mse_steady_*, input_total_variation_*,
    saturation_fraction_*``, then ``final_position_error_m, settling_time_s, settled, verdict``
    (the point's ``verdict["verdict"]``) and ``error``. Columns are the union over the points:
    axes in first-seen order, each metric group's keys in the order above and then any other
    key the runner added. A cell a point does not have, or whose value is None, is empty.
    Returns the path written.
    """
    sections = [_sections(p) for p in points]
    axis_cols: dict[str, None] = {}
    group_keys: dict[str, dict[str, None]] = {group: {} for group, _ in METRIC_GROUPS}
    outcome_cols: set[str] = set()
    for axes, metrics, outcomes in sections:
        axis_cols.update(dict.fromkeys(axes))
        for group, values in metrics.items():
            group_keys[group].update(dict.fromkeys(values))
        outcome_cols.update(outcomes)
    metric_cols: list[str] = []
    for group, canonical in METRIC_GROUPS:
        seen = group_keys[group]
        keys = [k for k in canonical if k in seen] + [k for k in seen if k not in canonical]
        metric_cols += [f"{group}_{k}" for k in keys]
    columns = [*axis_cols, *metric_cols, *(c for c in OUTCOME_FIELDS if c in outcome_cols)]

    buf = io.StringIO(newline="")  # the csv module's own line ends (\r\n), untranslated
    writer = csv.DictWriter(buf, fieldnames=columns, restval="")
    writer.writeheader()
    for axes, metrics, outcomes in sections:
        row = dict(axes)
        for group, values in metrics.items():
            row.update({f"{group}_{k}": v for k, v in values.items()})
        row.update(outcomes)
        writer.writerow(row)
    return write_atomic(path, buf.getvalue())


# -- Pareto front -----------------------------------------------------------------------------


def pareto_front(x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.intp]:
    """Indices of the non-dominated points when both x and y are minimised, by increasing x.

    Point i is dominated if some j has x_j <= x_i and y_j <= y_i with one strict. Exact
    duplicates of a front point do not dominate each other and are all returned. Points with
    a non-finite coordinate are ignored. Along the returned order y strictly decreases (or
    repeats, for duplicates), so ``step(x[idx], y[idx], where="post")`` draws the front.
    """
    xa = np.asarray(x, dtype=float).ravel()
    ya = np.asarray(y, dtype=float).ravel()
    if xa.shape != ya.shape:
        raise ValueError(f"x and y differ in length: {xa.size} and {ya.size}")
    candidates = np.flatnonzero(np.isfinite(xa) & np.isfinite(ya))
    # Sorted by x, then y: a point is on the front iff it beats every y to its left.
    order = candidates[np.lexsort((ya[candidates], xa[candidates]))]
    front: list[int] = []
    for i in order:
        if front:
            j = front[-1]
            duplicate = xa[i] == xa[j] and ya[i] == ya[j]
            if not (ya[i] < ya[j] or duplicate):
                continue
        front.append(int(i))
    return np.asarray(front, dtype=np.intp)
