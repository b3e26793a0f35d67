"""``auv-ground tune``: one common, seeded search of every method's gains, judged on held-out runs.

The same search for every method, so that a comparison is of laws and not of who tuned more:

- **Search:** Optuna's TPE sampler, seeded (``--seed``), ``--budget`` trials. Each trial sets a
  candidate's parameters (ids of docs/parameters.md) on every point of the ``--train`` spec
  (its method axis replaced by METHOD) and runs them through the sweep runner.
- **Space:** :data:`SHARED` (the outer loop every method uses: the attitude gain kappa_eta
  for theta and psi, the position-gain scale, the guidance bounds) plus the method's own
  gains in :data:`OWN`, each searched as a factor on its shipped value (log-uniform; the
  shipped gains are factor 1 and the first trial). Vector gains are two groups, the linear
  (u, v, w) and the angular (p, q, r) elements, each with one factor; exponents stay as the
  paper gives them. The baselines may also choose the smoothing AFtFoNTSMC has (a boundary
  layer instead of sign, searched as a value in [0, 0.5], and scaling by M, 0 or 1).
- **Objective** (lower is better), over the points of one spec:
  ``J = median steady-state total MAE (x 10^-2) + 10 x unsettled fraction + chattering``,
  where a failed point counts as unsettled with a steady MAE of :data:`FAILED_MAE`, and
  chattering is the median over points of the rudder's and the shifter's total variation in
  full strokes per 100 s of run (``TV / (2 limit) / duration x 100``): a law that bangs its
  actuators from stop to stop pays for it.
- **Report:** the best candidate's objective on the training points and on the ``--test``
  points (never seen by the search), beside the defaults' on the same test points; the best
  candidate is written as a gains overlay (``--write``) that ``--gains`` loads.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

UNSETTLED_PENALTY = 10.0
FAILED_MAE = 100.0  # x 10^-2: a failed run scores as a 1 m / 1 rad mean error


@dataclass(frozen=True)
class Knob:
    """One searched number, applied to every id in ``ids``.

    ``scale`` knobs are factors on the shipped value of each id (1.0 is the shipped gains
    exactly, also for a vector whose elements differ); the others set the value itself (a
    boundary layer whose shipped value is 0, a 0/1 switch).
    """

    name: str
    ids: tuple[str, ...]
    low: float
    high: float
    scale: bool = True
    log: bool = True
    integer: bool = False  # 0/1 switches


def _vec(prefix: str, name: str, low: float, high: float) -> tuple[Knob, Knob]:
    return (Knob(f"{name}_lin", tuple(f"{prefix}_{d}" for d in "UVW"), low, high),
            Knob(f"{name}_ang", tuple(f"{prefix}_{d}" for d in "PQR"), low, high))  # fmt: skip


SHARED: tuple[Knob, ...] = (
    Knob("kappa_eta_attitude", ("KIN_KETA_THETA", "KIN_KETA_PSI"), 0.1, 1.5),
    Knob("position_gain_scale", ("GDN_PSCALE",), 1 / 3, 2.0),
    Knob("max_correction", ("GDN_MAXCORR",), 0.4, 2.0),
    Knob("rate_max", ("GDN_RATEMAX",), 0.25, 2.0),
)


def _smoothing(prefix: str) -> tuple[Knob, ...]:
    """The switching gains, and the smoothing AFtFoNTSMC has: a boundary layer, scaling by M."""
    return (
        Knob(f"{prefix}_eps", (f"{prefix}_EPS",), 0.01, 100.0),
        Knob(f"{prefix}_ls", (f"{prefix}_LS",), 0.01, 100.0),
        Knob(f"{prefix}_blayer", (f"{prefix}_BLAYER",), 0.0, 0.5, scale=False, log=False),
        Knob(f"{prefix}_mscale", (f"{prefix}_MSCALE",), 0, 1, scale=False, log=False, integer=True),
    )


OWN: dict[str, tuple[Knob, ...]] = {
    "aftfontsmc": (*_vec("FNT_X1", "X1", 0.2, 5.0), *_vec("FNT_X2", "X2", 0.2, 5.0),
                   *_vec("RCH_X3", "X3", 0.2, 5.0), *_vec("RCH_X4", "X4", 0.2, 5.0),
                   Knob("phi", ("ADP_PHI_0", "ADP_PHI_1", "ADP_PHI_2"), 0.1, 10.0)),
    "method1": (*_vec("M1_L4", "l4", 0.1, 10.0), *_vec("M1_L5", "l5", 0.1, 10.0),
                *_vec("M1_L6", "l6", 0.1, 10.0), *_smoothing("M1")),
    "method2": (*_vec("M2_L2", "l2", 0.1, 10.0), *_vec("M2_L3", "l3", 0.1, 10.0),
                *_smoothing("M2")),
    "method3": (*_vec("M3_L1", "l1", 0.1, 10.0), *_smoothing("M3")),
    # Its own guidance (ILOS, the depth loop) replaces SHARED's outer loop: the loops' gains as
    # factors, P and D together per loop (their ratio is the rate loop's bandwidth) and the I
    # gains on their own.
    "remus": (Knob("rms_surge", ("RMS_KU", "RMS_KX"), 0.2, 5.0),
              Knob("rms_lookahead", ("RMS_DELTA",), 0.5, 2.0),
              Knob("rms_ilos", ("RMS_KY",), 0.1, 10.0),
              Knob("rms_heading", ("RMS_KPSI", "RMS_KR"), 0.2, 5.0),
              Knob("rms_depth", ("RMS_KZ",), 0.2, 5.0),
              Knob("rms_pitch", ("RMS_KTH", "RMS_KQ"), 0.2, 5.0),
              Knob("rms_roll", ("RMS_KPHI", "RMS_KP"), 0.2, 5.0),
              Knob("rms_integral", ("RMS_KIX", "RMS_KIU", "RMS_KIPSI", "RMS_KIZ", "RMS_KITH"),
                   0.1, 10.0)),
}  # fmt: skip
#: Methods that fly their own guidance: SHARED (the outer loop of the paper's methods) does
#: nothing for them, so their space is their own.
OWN_GUIDANCE = ("remus",)


def space(method: str) -> tuple[Knob, ...]:
    if method not in OWN:
        raise ValueError(f"no search space for method {method!r}; known: {', '.join(OWN)}")
    return OWN[method] if method in OWN_GUIDANCE else SHARED + OWN[method]


def objective(records: list[dict[str, Any]]) -> dict[str, float]:
    """The tuning objective of a set of runs (module docstring) and its parts."""
    import numpy as np  # here, not at the top: `auv-ground --help` registers this module

    if not records:
        raise ValueError("no runs to score")
    maes, unsettled, strokes = [], 0, []
    for r in records:
        if r.get("error") is not None:
            maes.append(FAILED_MAE)
            unsettled += 1
            continue
        steady = r["mae_steady"]["total"]
        maes.append(100.0 * steady if steady is not None else FAILED_MAE)
        unsettled += not r["settled"]
        strokes.append(_strokes_per_100s(r))
    mae = float(np.median(maes))
    frac = unsettled / len(records)
    chat = float(np.median(strokes)) if strokes else 0.0
    return {"objective": mae + UNSETTLED_PENALTY * frac + chat, "mae_steady_median_e2": mae,
            "unsettled_fraction": frac, "chattering_strokes_per_100s": chat}  # fmt: skip


def _strokes_per_100s(record: dict[str, Any]) -> float:
    from ground_tools.sweep.setup import _vehicle

    v = _vehicle(None)
    tv = record["input_total_variation"]
    strokes = tv["delta_R"] / (2 * v.rudder.angle_max_rad) + tv["x_G"] / (2 * v.x_g_max_m)
    return float(100.0 * strokes / record["duration_s"])


def candidate_params(knobs: tuple[Knob, ...], values: dict[str, float]) -> dict[str, float]:
    """Parameter ids and values of one candidate (factors applied to the shipped values)."""
    from controller_service.gains import load_gains
    from controller_service.parameters import ParamTable

    shipped = ParamTable.from_gains(load_gains())
    out = {}
    for k in knobs:
        for pid in k.ids:
            v = float(values[k.name])
            out[pid] = shipped.value(pid) * v if k.scale else v
    return out


def _with_params(points: list[Any], method: str, params: dict[str, float]) -> list[Any]:
    out = []
    for p in points:
        merged = {**dict(p.params), **params}
        out.append(replace(p, method=method, params=tuple(sorted(merged.items()))))
    return out


def _unique_by_key(points: list[Any]) -> list[Any]:
    seen, out = set(), []
    for p in points:
        if p.key not in seen:
            seen.add(p.key)
            out.append(p)
    return out


def _scene(point: Any) -> tuple[Any, ...]:
    """What a run meets, whatever its length or gains: a test point with the same scene as a
    training point replays it (the disturbance depends on the seed only), so it is not held
    out."""
    return (point.scenario, point.subcase, point.seed, point.initial, point.current_n,
            point.perturbation, point.vehicle)  # fmt: skip


def tune(
    *,
    method: str,
    budget: int,
    train: Path,
    test: Path,
    seed: int,
    out_dir: Path,
    backend: str,
    workers: int | None,
    address: str | None,
    write: Path | None,
) -> dict[str, Any]:
    """Search, report on held-out points, write the overlay; the JSON document of the run."""
    import optuna

    from auv_core.files import write_atomic
    from controller_service.gains import load_gains
    from controller_service.parameters import overlay_toml
    from ground_tools.sweep.runner import run_points
    from ground_tools.sweep.setup import with_params
    from ground_tools.sweep.spec import load_sweep

    if budget < 1:
        raise ValueError("--budget must be at least 1 trial")
    knobs = space(method)
    train_pts = _unique_by_key(_with_params(list(load_sweep(train).points), method, {}))
    test_pts = _unique_by_key(_with_params(list(load_sweep(test).points), method, {}))
    overlap = {_scene(p) for p in train_pts} & {_scene(p) for p in test_pts}
    if overlap:
        raise ValueError(f"{len(overlap)} test points share a disturbance seed and a start with "
                         "training points: hold them out")  # fmt: skip
    store = out_dir / method

    def evaluate(points: list[Any], params: dict[str, float]) -> tuple[dict[str, float], list]:
        records, _ = run_points(_with_params(points, method, params), out_dir=store,
                                backend=backend, workers=workers, address=address,
                                stream=None)  # fmt: skip
        return objective(records), records

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=seed))  # fmt: skip
    default_params = _defaults(knobs)
    # The shipped gains are the first trial: the search starts from what ships.
    study.enqueue_trial({k.name: int(default_params[k.name]) if k.integer else
                         default_params[k.name] for k in knobs})  # fmt: skip
    history = []

    def trial_fn(trial: Any) -> float:
        values: dict[str, float] = {}
        for k in knobs:
            if k.integer:
                values[k.name] = float(trial.suggest_int(k.name, int(k.low), int(k.high)))
            else:
                values[k.name] = trial.suggest_float(k.name, k.low, k.high, log=k.log)
        score, _ = evaluate(train_pts, candidate_params(knobs, values))
        history.append({"trial": trial.number, "values": values, **score})
        best = min(h["objective"] for h in history)
        print(f"trial {trial.number + 1}/{budget}: J = {score['objective']:.3f} "
              f"(best {best:.3f})", file=sys.stderr, flush=True)  # fmt: skip
        return score["objective"]

    study.optimize(trial_fn, n_trials=budget)
    best_values = dict(study.best_trial.params)
    best = candidate_params(knobs, {k: float(v) for k, v in best_values.items()})
    defaults = candidate_params(knobs, default_params)
    train_best, _ = evaluate(train_pts, best)
    test_best, _ = evaluate(test_pts, best)
    test_default, _ = evaluate(test_pts, defaults)
    doc = {
        "method": method, "budget": budget, "seed": seed, "train_spec": str(train),
        "test_spec": str(test),
        "train_points": len(train_pts), "test_points": len(test_pts),
        "objective_definition": "median steady total MAE x1e2 + 10 x unsettled fraction + "
                                "median rudder and shifter strokes per 100 s",
        "best_params": best, "train": train_best, "test_tuned": test_best,
        "test_default": test_default, "trials": history,
    }  # fmt: skip
    write_atomic(store / "tune.json", json.dumps(doc, indent=1, allow_nan=False) + "\n")
    if write is not None:
        body = overlay_toml(with_params(load_gains(), best.items()))
        body = body[body.index("extends") :]  # our own header, not the parameter protocol's
        header = (
            f"# Tuned by `auv-ground tune {method} --budget {budget} --train {train} "
            f"--test {test} --seed {seed}`\n# (ground_tools/tune.py: the search, its space "
            f"and objective). Test objective {test_best['objective']:.3f}\n# against "
            f"{test_default['objective']:.3f} with the shipped gains. Load with --gains.\n"
        )
        write_atomic(write, header + body)
    return doc


def _defaults(knobs: tuple[Knob, ...]) -> dict[str, float]:
    """The knob values that give the shipped gains: factor 1, or the shipped value itself."""
    from controller_service.gains import load_gains
    from controller_service.parameters import ParamTable

    table = ParamTable.from_gains(load_gains())
    out = {}
    for k in knobs:
        v = 1.0 if k.scale else table.value(k.ids[0])
        if not k.low <= v <= k.high:
            raise ValueError(f"knob {k.name}: the shipped value {v:g} lies outside its box")
        out[k.name] = float(round(v)) if k.integer else v
    return out


def format_tune(doc: dict[str, Any]) -> str:
    def row(name: str, s: dict[str, float]) -> str:
        return (f"  {name:<22} J {s['objective']:8.3f}   steady MAE median "
                f"{s['mae_steady_median_e2']:8.3f} x10^-2   unsettled "
                f"{100 * s['unsettled_fraction']:5.1f}%   strokes/100 s "
                f"{s['chattering_strokes_per_100s']:7.2f}")  # fmt: skip

    lines = [f"tune {doc['method']}: {doc['budget']} trials on {doc['train_points']} training "
             f"points, judged on {doc['test_points']} held-out points", row("train (tuned)",
             doc["train"]), row("test (tuned)", doc["test_tuned"]),
             row("test (shipped gains)", doc["test_default"]), "", "best parameters:"]  # fmt: skip
    for pid, v in doc["best_params"].items():
        lines.append(f"  {pid:<16} {v:.6g}")
    return "\n".join(lines)


def register(sub: Any) -> None:
    from ground_tools.sweep.cli import add_backend_args

    p = sub.add_parser(
        "tune",
        help="tune one method's gains on training runs, report on held-out runs (Optuna)",
        description=(__doc__ or "").split("\n\n", 1)[-1].replace("**", "").replace(":data:", ""),
        formatter_class=argparse.RawTextHelpFormatter,
    )
    p.add_argument("method", help="aftfontsmc, method1, method2, method3 or remus")
    p.add_argument("--budget", type=int, default=30, metavar="N", help="trials (default 30)")
    p.add_argument(
        "--train",
        type=Path,
        required=True,
        metavar="SPEC.toml",
        help="sweep spec of the training points (its method axis is ignored);\n"
        "FILE#NAME for table [NAME] of a split file, e.g. studies/tune_all.toml#train",
    )
    p.add_argument(
        "--test",
        type=Path,
        required=True,
        metavar="SPEC.toml",
        help="sweep spec of the held-out points, e.g. studies/tune_all.toml#test",
    )
    p.add_argument("--seed", type=int, default=0, help="the sampler's seed (default 0)")
    p.add_argument(
        "--out",
        type=Path,
        default=Path("tune-out"),
        metavar="DIR",
        help="runs and tune.json per method (default tune-out/; resumable)",
    )
    p.add_argument("--write", type=Path, metavar="GAINS.toml",
                   help="write the best gains as an overlay that --gains loads")  # fmt: skip
    add_backend_args(p)
    p.set_defaults(func=_cmd_tune)


def _cmd_tune(args: argparse.Namespace) -> int:
    if not math.isfinite(args.seed) or args.seed < 0:
        raise ValueError("--seed must be a non-negative integer")
    doc = tune(method=args.method, budget=args.budget, train=args.train, test=args.test,
               seed=args.seed, out_dir=args.out, backend=args.backend, workers=args.workers,
               address=args.address, write=args.write)  # fmt: skip
    print(format_tune(doc))
    if args.write is not None:
        print(f"wrote {args.write} (load it with --gains {args.write})")
    return 0
