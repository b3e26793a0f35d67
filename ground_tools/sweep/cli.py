"""``auv-ground sweep``: its subparser and what it prints and writes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

DESCRIPTION = """\
Run every point of a sweep spec (TOML: axes and their values; see studies/ and
ground_tools/sweep/spec.py) as an in-process closed-loop run, the code path of reproduce,
and print per method: how often it settles (binomial 95% CI), the steady-state and whole-run
total MAE (median, mean, std, bootstrap 95% CI of the median) and the paired comparison
against aftfontsmc (same seed, start and model draw).

Every finished point is stored at once in OUT/points/; run the same command again to resume
(finished points are skipped). A failing, diverging or over-budget point is recorded with
its error and the others go on. Exit 0 when every point ran (failures included), 2 for a
bad spec.
"""


def register(sub: Any) -> None:
    p = sub.add_parser(
        "sweep",
        help="Monte Carlo sweep of closed-loop runs (seeds, starts, model errors...) with "
        "statistics",
        description=DESCRIPTION,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    p.add_argument("spec", type=Path, metavar="SPEC.toml", help="the sweep spec")
    add_backend_args(p)
    p.add_argument("--json", type=Path, metavar="FILE", help="write points and summary as JSON")
    p.add_argument("--csv", type=Path, metavar="FILE", help="write one row per point as CSV")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder; finished points are kept here (default "
                   "sweep-out/<spec name>)")  # fmt: skip
    p.add_argument("--plots", type=Path, metavar="DIR",
                   help="box plots per method and error against control effort (PNG)")  # fmt: skip
    p.add_argument("--retry-failed", action="store_true",
                   help="run the points that failed last time again")  # fmt: skip
    p.add_argument("--budget", type=float, metavar="S",
                   help="wall seconds per point (overrides the spec's sweep.budget_s)")  # fmt: skip
    p.add_argument(
        "--window",
        type=float,
        metavar="S",
        help="steady-state window start, s (overrides sweep.window_s; default 100)",
    )
    p.set_defaults(func=_cmd_sweep)


def add_backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=("local", "dask"), default="local",
                   help="local: worker processes on this machine (default); dask: Dask "
                   "distributed,\na local cluster or the scheduler at --address "
                   "(pip install '.[cluster]')")  # fmt: skip
    p.add_argument(
        "--address",
        metavar="URL",
        help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (dask backend)",
    )
    p.add_argument("--workers", type=int, metavar="N",
                   help="worker processes (default: one per core)")  # fmt: skip


def _cmd_sweep(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ground_tools.sweep.runner import run_points
    from ground_tools.sweep.spec import load_sweep
    from ground_tools.sweep.stats import format_table, summarize, write_csv

    if args.address and args.backend != "dask":
        raise ValueError("--address is for --backend dask")
    sweep = load_sweep(args.spec)
    points = list(sweep.points)
    if args.budget is not None:
        if not args.budget > 0:
            raise ValueError("--budget must be positive")
        points = [replace(p, budget_s=args.budget) for p in points]
    if args.window is not None:
        if not args.window >= 0:
            raise ValueError("--window must be at least 0")
        points = [replace(p, window_s=args.window) for p in points]
    out = args.out or Path("sweep-out") / sweep.name
    print(f"sweep {sweep.name}: {len(points)} points, backend {args.backend}, results in {out}/",
          file=sys.stderr)  # fmt: skip
    records, info = run_points(points, out_dir=out, backend=args.backend, workers=args.workers,
                               address=args.address, retry_failed=args.retry_failed)  # fmt: skip
    summary = summarize(records)
    doc = sweep_document(sweep.describe(), info, records, summary)
    print(format_table(summary))
    failed = [r for r in records if r.get("error")]
    for r in failed[:10]:
        print(f"  failed: {r['method']} seed {r['seed']} {r['initial_label']}: {r['error']}")
    if len(failed) > 10:
        print(f"  ... and {len(failed) - 10} more failures (see the JSON)")
    print(f"\n{info['points_run']} points run, {info['points_skipped']} resumed, in "
          f"{info['wall_s']:.1f} s on {info['workers']} workers ({info['backend']})")  # fmt: skip
    from auv_core.files import write_atomic

    write_atomic(out / "sweep.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    write_csv(out / "points.csv", records)
    if args.json is not None:
        write_atomic(args.json, json.dumps(doc, indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    if args.csv is not None:
        write_csv(args.csv, records)
        print(f"wrote {args.csv}")
    if args.plots is not None:
        from ground_tools.sweep.plots import write_plots

        for path in write_plots(records, args.plots):
            print(f"wrote {path}")
    return 0


def sweep_document(
    spec: dict[str, Any], info: dict[str, Any], records: list[dict[str, Any]],
    summary: dict[str, Any],
) -> dict[str, Any]:  # fmt: skip
    """The JSON of a sweep (issue 11's schema): spec, backend, workers, wall time, points."""
    return {"spec": spec, "backend": info["backend"], "workers": info["workers"],
            "address": info.get("address"), "wall_s": info["wall_s"],
            "points_run": info["points_run"], "points_skipped": info["points_skipped"],
            "points": records, "summary": summary}  # fmt: skip
