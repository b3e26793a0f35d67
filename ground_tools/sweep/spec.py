"""A sweep spec (TOML) and the points it expands to.

A spec names axes and their values; the sweep is their Cartesian product, or a seeded random
sample of it (``[sweep] sample = N``). Every point is resolved here to plain numbers (the
initial state as 12 floats, the model factors as numbers), so that a point is self-contained,
JSON-serialisable, and reproducible on its own on any worker::

    [sweep]
    scenario = 2            # 1 or 2: the reference, and the disturbance (eq. 57 or 58)
    duration_s = 1000.0
    dt_s = 0.01             # the control period (also an axis: [axes] dt_s = [...])
    window_s = 100.0        # steady-state metrics from this time on
    budget_s = 600.0        # wall seconds a point may take before it is stopped and marked
    sample = 0              # 0: the whole product; N: N combinations of the other axes drawn
                            # with sample_seed, each run with every method

    [axes]
    method = ["aftfontsmc", "method1"]
    seed = { from = 1, to = 30 }        # or a list; keys eq. 58's random term
    gains = ["default", "tuned.toml"]    # gains files, relative to the spec (or, instead,
                                         # [sweep.method_gains] method = "file" per method)
    subcase = [1]                        # Scenario 1's paper start for initial_state "paper"
    current_n = [[0, 0, 0], [0.2, 0, 0]] # constant current, m/s NED
    dt_s = [0.01]
    initial_state = [
        "paper",                         # the scenario's own start (subcase), at rest
        "on_reference",                  # exactly on eta_d(0), at rest
        "on_reference_moving",           # on eta_d(0) at the path speed
        { from = "reference", depth_offset_m = 3 },
        { from = "reference", heading_offset_deg = 180, moving = true },
        { paper_subcase = 2 },           # Scenario 1's subcase-2 start (in any scenario)
        { label = "mine", eta = [0, 0, 2, 0, 0, 0], nu = [0.5, 0, 0, 0, 0, 0] },
    ]
    [axes.vehicle]                       # the simulated vehicle (and the controller's model)
    "pitch_shifter.rate_max_m_s" = [0.05, 0.1, 0.2]
    [axes.param]                         # any id of docs/parameters.md
    KIN_KETA_THETA = [0.25, 1.0]
    [axes.perturbation]                  # nominal-model errors drawn per point
    draws = 30                           # (or a list of tables of factors)
    seed = 7
    mass = [0.8, 1.2]                    # uniform factor ranges
    added_mass = [0.8, 1.2]
    damping = [0.8, 1.2]
    bg = [0.8, 1.2]

Model factors multiply the controller's shipped nominal model (``mass``: mass and inertias,
with the buoyancy, so the model stays trimmed; ``added_mass``; ``damping``: linear and
quadratic; ``bg``: the metacentric height z_G - z_B). 1.0 everywhere is the shipped model.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import asdict, dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np

from controller_service.gains import METHODS


class SpecError(ValueError):
    """A sweep spec is malformed; the message names the file and the key."""


FACTOR_NAMES = ("mass", "added_mass", "damping", "bg")
DEFAULTS = {"scenario": 2, "duration_s": 1000.0, "dt_s": 0.01, "window_s": 100.0,
            "budget_s": 600.0, "sample": 0, "sample_seed": 0}  # fmt: skip
_SWEEP_KEYS = {*DEFAULTS, "name", "method_gains"}
_AXES = {"method", "seed", "gains", "subcase", "current_n", "dt_s", "initial_state", "vehicle",
         "param", "perturbation"}  # fmt: skip


@dataclass(frozen=True)
class InitialState:
    """How a point starts: from the paper's start or the reference, with offsets, or given."""

    label: str
    origin: str = "paper"  # "paper", "reference", "explicit"
    paper_subcase: int | None = None  # Scenario 1's start, whatever the scenario
    depth_offset_m: float = 0.0
    heading_offset_deg: float = 0.0
    moving: bool = False
    eta: tuple[float, ...] | None = None
    nu: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Point:
    """One closed-loop run: every axis resolved to plain values."""

    method: str
    scenario: int
    subcase: int
    seed: int
    gains: str  # "default" or the file's resolved path (what is loaded)
    gains_digest: str  # hash of the resolved gains (resuming must notice any edit, overlays too)
    initial: InitialState
    current_n: tuple[float, float, float]
    dt_s: float
    duration_s: float
    window_s: float
    vehicle: tuple[tuple[str, float], ...] = ()
    params: tuple[tuple[str, float], ...] = ()
    perturbation: tuple[tuple[str, float], ...] = ()
    perturbation_draw: int | None = None
    budget_s: float = field(default=600.0, compare=False)
    # The gains belong to the method ([sweep.method_gains]): pairs then ignore them.
    gains_by_method: bool = field(default=False, compare=False)

    def axes(self) -> dict[str, Any]:
        """The values that define the run (JSON-able); the budget is not one of them."""
        out = asdict(self)
        out.pop("budget_s")
        out.pop("gains_by_method")
        # The gains count by content, not by where the file lies (a moved checkout resumes).
        out["gains"] = "default" if self.gains == "default" else Path(self.gains).name
        out["initial"] = {k: v for k, v in out["initial"].items() if v is not None}
        for name in ("vehicle", "params", "perturbation"):
            out[name] = dict(out[name])
        out["current_n"] = list(out["current_n"])
        return out

    @property
    def key(self) -> str:
        """A stable id of the run: the file name of its result in the output folder."""
        return _digest(self.axes())

    @property
    def pair(self) -> str:
        """The same for every method run at the same other axes (paired comparisons)."""
        axes = self.axes()
        axes.pop("method")
        if self.gains_by_method:  # each method on its own (tuned) gains: same pair regardless
            axes.pop("gains")
            axes.pop("gains_digest")
        return _digest(axes)

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Point:
        d = dict(d)
        ini = dict(d.pop("initial"))
        for k in ("eta", "nu"):
            if ini.get(k) is not None:
                ini[k] = tuple(ini[k])
        for k in ("vehicle", "params", "perturbation"):
            d[k] = tuple((str(a), float(b)) for a, b in d.get(k, ()))
        d["current_n"] = tuple(d["current_n"])
        return cls(initial=InitialState(**ini), **d)


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Sweep:
    """A parsed spec: its settings, and the points in a stable order."""

    path: str
    name: str
    settings: dict[str, Any]
    axes: dict[str, Any]
    points: tuple[Point, ...]

    def describe(self) -> dict[str, Any]:
        """The spec as JSON (what ``--json`` stores under "spec")."""
        return {"path": self.path, "name": self.name, **self.settings, "axes": self.axes,
                "points": len(self.points)}  # fmt: skip


def load_sweep(path: str | Path) -> Sweep:
    """Read, validate and expand a sweep spec.

    ``FILE.toml#NAME`` reads the spec in table ``[NAME]`` of a file that holds several (the
    train/test split of ``studies/tune_all.toml``: ``[train.sweep]``, ``[train.axes]``, ...).
    """
    text_path, _, section = str(path).partition("#")
    path = Path(text_path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise SpecError(f"{path}: cannot read the sweep spec: {exc}") from exc
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from exc
    source = str(path)
    if section:
        if not isinstance(data.get(section), dict):
            raise SpecError(f"{path}: no table [{section}] (tables: {', '.join(data)})")
        data, source = data[section], f"{path}#{section}"
    return sweep_from_dict(data, source=source, base=path.parent)


def sweep_from_dict(data: dict[str, Any], *, source: str, base: Path) -> Sweep:
    """Validate a parsed spec and expand it (``base`` resolves relative gains paths)."""
    for key in data:
        if key not in ("sweep", "axes"):
            raise SpecError(f"{source}: unknown table [{key}] (a spec has [sweep] and [axes])")
    raw = _table(data.get("sweep", {}), "sweep", source)
    for key in raw:
        if key not in _SWEEP_KEYS:
            raise SpecError(f"{source}: unknown key sweep.{key}")
    settings = {k: raw.get(k, v) for k, v in DEFAULTS.items()}
    scenario = settings["scenario"]
    if scenario not in (1, 2) or isinstance(scenario, bool):
        raise SpecError(f"{source}: sweep.scenario must be 1 or 2, got {scenario!r}")
    for key in ("duration_s", "dt_s", "budget_s"):
        settings[key] = _positive(settings[key], f"sweep.{key}", source)
    settings["window_s"] = _number(settings["window_s"], "sweep.window_s", source, lo=0.0)
    for key in ("sample", "sample_seed"):
        settings[key] = _count(settings[key], f"sweep.{key}", source)
    axes = _table(data.get("axes", {}), "axes", source)
    for key in axes:
        if key not in _AXES:
            raise SpecError(f"{source}: unknown axis axes.{key}; known: {', '.join(sorted(_AXES))}")
    lists = _axis_values(axes, settings, source, base)
    # The sample is drawn over every axis but the method, and each drawn combination runs with
    # every method: paired comparisons need each method at the same seed, start and model.
    names = [n for n in lists if n != "method"]
    combos = list(product(*(lists[n] for n in names)))
    if settings["sample"] and settings["sample"] < len(combos):
        rng = np.random.default_rng(settings["sample_seed"])
        chosen = np.sort(rng.choice(len(combos), size=settings["sample"], replace=False))
        combos = [combos[int(i)] for i in chosen]
    points = tuple(
        _point({"method": m, **dict(zip(names, c, strict=True))}, settings)
        for m in lists["method"] for c in combos
    )  # fmt: skip
    by_method = _table(raw.get("method_gains", {}), "sweep.method_gains", source)
    if by_method:
        if len(lists["gains"]) != 1:
            raise SpecError(f"{source}: sweep.method_gains replaces the gains axis: give one or "
                            "the other")  # fmt: skip
        resolved = {}
        for m, g in by_method.items():
            if m not in METHODS:
                raise SpecError(f"{source}: sweep.method_gains: unknown method {m!r}")
            resolved[m] = _gains(g, source, base)
        points = tuple(replace(p, gains=resolved[p.method][0], gains_digest=resolved[p.method][1],
                               gains_by_method=True)
                       if p.method in resolved else replace(p, gains_by_method=True)
                       for p in points)  # fmt: skip
    if not points:
        raise SpecError(f"{source}: the spec expands to no point")
    keys = [p.key for p in points]
    if len(set(keys)) != len(keys):
        raise SpecError(f"{source}: some axis values repeat: the same run appears twice")
    name = str(raw.get("name", Path(source.replace("#", "_")).stem))
    return Sweep(path=source, name=name, settings=settings, axes=axes, points=points)


def _point(values: dict[str, Any], settings: dict[str, Any]) -> Point:
    gains, digest = values["gains"]
    pert_draw, pert = values["perturbation"]
    vehicle = tuple((k[len("vehicle:"):], float(v)) for k, v in values.items()
                    if k.startswith("vehicle:"))  # fmt: skip
    params = tuple((k[len("param:"):], float(v)) for k, v in values.items()
                   if k.startswith("param:"))  # fmt: skip
    return Point(
        method=values["method"], scenario=settings["scenario"], subcase=values["subcase"],
        seed=values["seed"], gains=gains, gains_digest=digest, initial=values["initial_state"],
        current_n=values["current_n"], dt_s=values["dt_s"], duration_s=settings["duration_s"],
        window_s=settings["window_s"], vehicle=vehicle, params=params, perturbation=pert,
        perturbation_draw=pert_draw, budget_s=settings["budget_s"],
    )  # fmt: skip


def _axis_values(
    axes: dict[str, Any], settings: dict[str, Any], src: str, base: Path
) -> dict[str, list[Any]]:
    """Each axis as the list of its resolved values (a missing axis has one default value)."""
    out: dict[str, list[Any]] = {}
    methods = _list(axes.get("method", ["aftfontsmc"]), "axes.method", src)
    for m in methods:
        if m not in METHODS:
            raise SpecError(
                f"{src}: axes.method: unknown method {m!r}; known: {', '.join(METHODS)}"
            )
    out["method"] = methods
    out["seed"] = _seeds(axes.get("seed", [1]), src)
    out["gains"] = [_gains(g, src, base) for g in _list(axes.get("gains", ["default"]),
                                                        "axes.gains", src)]  # fmt: skip
    subs = [_count(s, "axes.subcase", src) for s in _list(axes.get("subcase", [1]),
                                                          "axes.subcase", src)]  # fmt: skip
    allowed = (1, 2, 3, 4) if settings["scenario"] == 1 else (1,)
    for s in subs:
        if s not in allowed:
            raise SpecError(f"{src}: axes.subcase {s} is not a subcase of Scenario "
                            f"{settings['scenario']} ({', '.join(map(str, allowed))})")  # fmt: skip
    out["subcase"] = subs
    out["current_n"] = [
        _vector(c, 3, "axes.current_n", src)
        for c in _list(axes.get("current_n", [[0.0, 0.0, 0.0]]), "axes.current_n", src)
    ]
    out["dt_s"] = [_positive(d, "axes.dt_s", src) for d in
                   _list(axes.get("dt_s", [settings["dt_s"]]), "axes.dt_s", src)]  # fmt: skip
    out["initial_state"] = [
        initial_state_from(v, f"axes.initial_state[{i}]", src)
        for i, v in enumerate(
            _list(axes.get("initial_state", ["paper"]), "axes.initial_state", src)
        )
    ]
    labels = [s.label for s in out["initial_state"]]
    if len(set(labels)) != len(labels):
        raise SpecError(f"{src}: axes.initial_state: two starts share a label ({labels})")
    for key, values in _table(axes.get("vehicle", {}), "axes.vehicle", src).items():
        sign = check_vehicle_key(key, f"{src}: axes.vehicle")
        out[f"vehicle:{key}"] = [_signed(v, sign, f"axes.vehicle.{key}", src)
                                 for v in _list(values, f"axes.vehicle.{key}", src)]  # fmt: skip
    for key, values in _table(axes.get("param", {}), "axes.param", src).items():
        check_param_id(key, f"{src}: axes.param")
        out[f"param:{key}"] = [_number(v, f"axes.param.{key}", src)
                               for v in _list(values, f"axes.param.{key}", src)]  # fmt: skip
        for v in out[f"param:{key}"]:
            check_param_id(key, f"{src}: axes.param", v)
    out["perturbation"] = _perturbations(axes.get("perturbation"), src)
    return out


def initial_state_from(value: Any, where: str, src: str) -> InitialState:
    """One entry of ``axes.initial_state`` (a name or a table), checked."""
    if isinstance(value, str):
        named = {
            "paper": InitialState(label="paper"),
            "on_reference": InitialState(label="on_reference", origin="reference"),
            "on_reference_moving": InitialState(
                label="on_reference_moving", origin="reference", moving=True
            ),
        }
        if value not in named:
            raise SpecError(f"{src}: {where}: unknown start {value!r}; use paper, on_reference, "
                            "on_reference_moving or a table")  # fmt: skip
        return named[value]
    table = _table(value, where, src)
    known = {"label", "from", "paper_subcase", "depth_offset_m", "heading_offset_deg", "moving",
             "eta", "nu"}  # fmt: skip
    for key in table:
        if key not in known:
            raise SpecError(
                f"{src}: {where}: unknown key {key!r}; known: {', '.join(sorted(known))}"
            )
    moving = table.get("moving", False)
    if not isinstance(moving, bool):
        raise SpecError(f"{src}: {where}.moving must be true or false")
    depth = _number(table.get("depth_offset_m", 0.0), f"{where}.depth_offset_m", src)
    heading = _number(table.get("heading_offset_deg", 0.0), f"{where}.heading_offset_deg", src)
    if "eta" in table:
        if set(table) - {"label", "eta", "nu"}:
            raise SpecError(f"{src}: {where}: an explicit eta takes only label and nu")
        eta = _vector(table["eta"], 6, f"{where}.eta", src)
        nu = _vector(table.get("nu", [0.0] * 6), 6, f"{where}.nu", src)
        if abs(eta[4]) >= 0.5 * math.pi - 0.1:
            raise SpecError(f"{src}: {where}.eta: pitch {eta[4]} rad is too near +-90 deg")
        label = str(table.get("label", "explicit " + " ".join(f"{v:g}" for v in eta)))
        return InitialState(label=label, origin="explicit", eta=eta, nu=nu)
    if "paper_subcase" in table:
        sub = _count(table["paper_subcase"], f"{where}.paper_subcase", src)
        if sub not in (1, 2, 3, 4):
            raise SpecError(f"{src}: {where}.paper_subcase must be 1-4 (Scenario 1's starts)")
        origin = "paper"
        default = f"paper_subcase{sub}"
    else:
        sub = None
        origin = table.get("from", "reference")
        if origin not in ("paper", "reference"):
            raise SpecError(f"{src}: {where}.from must be paper or reference, got {origin!r}")
        default = "on_reference" if origin == "reference" else "paper"
    parts = [default]
    if depth:
        parts.append(f"depth{depth:+g}m")
    if heading:
        parts.append(f"heading{heading:+g}deg")
    if moving:
        parts.append("moving")
    label = str(table.get("label", "_".join(parts)))
    return InitialState(label=label, origin=origin, paper_subcase=sub, depth_offset_m=depth,
                        heading_offset_deg=heading, moving=moving)  # fmt: skip


def _perturbations(value: Any, src: str) -> list[tuple[int | None, tuple[tuple[str, float], ...]]]:
    """(draw index, factors) per value of the perturbation axis; (None, ()) when absent."""
    if value is None:
        return [(None, ())]
    if isinstance(value, list):
        out: list[tuple[int | None, tuple[tuple[str, float], ...]]] = []
        for i, entry in enumerate(value):
            table = _table(entry, f"axes.perturbation[{i}]", src)
            out.append((i, tuple((k, _factor(table[k], f"axes.perturbation[{i}].{k}", src))
                                 for k in _factor_keys(table, src))))  # fmt: skip
        return out
    table = _table(value, "axes.perturbation", src)
    draws = _count(table.get("draws", 0), "axes.perturbation.draws", src)
    seed = _count(table.get("seed", 0), "axes.perturbation.seed", src)
    ranges = {k: v for k, v in table.items() if k not in ("draws", "seed")}
    if draws < 1:
        raise SpecError(f"{src}: axes.perturbation.draws must be at least 1")
    bounds = []
    for name in _factor_keys(ranges, src):
        lo, hi = (_factor(x, f"axes.perturbation.{name}", src) for x in
                  _pair(ranges[name], f"axes.perturbation.{name}", src))  # fmt: skip
        if lo > hi:
            raise SpecError(f"{src}: axes.perturbation.{name}: [lo, hi] with lo <= hi")
        bounds.append((name, lo, hi))
    return [(i, draw_factors(bounds, seed, i)) for i in range(draws)]


def draw_factors(
    bounds: list[tuple[str, float, float]], seed: int, draw: int
) -> tuple[tuple[str, float], ...]:
    """Draw ``draw`` of the model factors: uniform in each range, keyed by (seed, draw) only."""
    rng = np.random.default_rng([seed, draw])
    return tuple((name, round(float(rng.uniform(lo, hi)), 12)) for name, lo, hi in bounds)


def _factor_keys(table: dict[str, Any], src: str) -> list[str]:
    for key in table:
        if key not in FACTOR_NAMES:
            raise SpecError(f"{src}: axes.perturbation: unknown factor {key!r}; known: "
                            f"{', '.join(FACTOR_NAMES)}")  # fmt: skip
    return [k for k in FACTOR_NAMES if k in table]


def _factor(v: Any, where: str, src: str) -> float:
    x = _positive(v, where, src)
    if not 0.1 <= x <= 10.0:
        raise SpecError(f"{src}: {where} = {x}: a model factor must be in [0.1, 10]")
    return x


def _gains(value: Any, src: str, base: Path) -> tuple[str, str]:
    from controller_service.gains import load_gains

    if not isinstance(value, str):
        raise SpecError(f'{src}: axes.gains: each entry is a path or "default", got {value!r}')
    path = None if value == "default" else (base / value).resolve()
    try:
        gains = load_gains(path)  # a bad file fails here, before any run
    except ValueError as exc:
        raise SpecError(f"{src}: axes.gains: {exc}") from None
    # What runs, after an overlay's "extends": an edit of the shipped gains changes it too.
    resolved = {k: v for k, v in asdict(gains).items() if k != "source"}
    return ("default" if value == "default" else str(path)), _digest(resolved)


def check_vehicle_key(key: str, where: str) -> str:
    """``section.field`` (a number) or ``section.field[i]`` (an element of a vector, e.g.
    ``rigid_body.r_g_m[2]``, the CG's depth, which sets BG) of the vehicle parameters; its
    sign constraint (auv_core/config.py), or a SpecError naming what exists."""
    from dataclasses import fields as dc_fields
    from typing import get_type_hints

    from auv_core.vehicle import VehicleParams

    section, _, name = key.partition(".")
    sections = {f.name: f for f in dc_fields(VehicleParams) if f.name != "source"}
    if section not in sections:
        raise SpecError(f"{where}: unknown vehicle section {section!r} in {key!r}; known: "
                        f"{', '.join(sections)}")  # fmt: skip
    cls = get_type_hints(VehicleParams)[section]
    found = {f.name: f.metadata for f in dc_fields(cls)}
    elem, index = vehicle_key_parts(name)
    meta = found.get(elem)
    if index is None and meta is not None and meta.get("kind") == "num":
        return str(meta["sign"])
    if index is not None and meta is not None and meta.get("kind") == "vec":
        if not 0 <= index < meta["n"]:
            raise SpecError(f"{where}: {section}.{elem} has {meta['n']} elements, no [{index}]")
        return str(meta["sign"])
    known = [n if m.get("kind") == "num" else f"{n}[i]" for n, m in found.items()
             if m.get("kind") in ("num", "vec")]  # fmt: skip
    raise SpecError(f"{where}: {section} has no number {name!r}; known: {', '.join(known)}")


def vehicle_key_parts(name: str) -> tuple[str, int | None]:
    """``"r_g_m[2]"`` -> ("r_g_m", 2); ``"mass_kg"`` -> ("mass_kg", None)."""
    m = re.fullmatch(r"(\w+)\[(\d+)\]", name)
    return (m.group(1), int(m.group(2))) if m else (name, None)


def check_param_id(pid: str, where: str, value: float | None = None) -> None:
    """A known parameter id and, with ``value``, a value its range admits."""
    from controller_service.gains import load_gains
    from controller_service.parameters import IDS, ParamError, ParamTable

    if pid not in IDS:
        raise SpecError(f"{where}: unknown parameter id {pid!r} (see docs/parameters.md)")
    if value is not None:
        try:
            ParamTable.from_gains(load_gains()).set(pid, value)
        except ParamError as exc:
            raise SpecError(f"{where}: {exc}") from None


def _seeds(value: Any, src: str) -> list[int]:
    if isinstance(value, dict):
        if set(value) != {"from", "to"}:
            raise SpecError(f"{src}: axes.seed as a table is {{ from = A, to = B }}")
        lo, hi = _count(value["from"], "axes.seed.from", src), _count(value["to"], "axes.seed.to",
                                                                        src)  # fmt: skip
        if hi < lo:
            raise SpecError(f"{src}: axes.seed: to must not be below from")
        return list(range(lo, hi + 1))
    return [_count(s, "axes.seed", src) for s in _list(value, "axes.seed", src)]


def _table(v: Any, where: str, src: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise SpecError(f"{src}: {where} must be a table")
    return v


def _list(v: Any, where: str, src: str) -> list[Any]:
    if not isinstance(v, list) or not v:
        raise SpecError(f"{src}: {where} must be a non-empty list")
    return v


def _number(v: Any, where: str, src: str, lo: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise SpecError(f"{src}: {where} must be a finite number, got {v!r}")
    if lo is not None and v < lo:
        raise SpecError(f"{src}: {where} must be at least {lo:g}, got {v!r}")
    return float(v)


def _positive(v: Any, where: str, src: str) -> float:
    x = _number(v, where, src)
    if x <= 0.0:
        raise SpecError(f"{src}: {where} must be positive, got {v!r}")
    return x


def _signed(v: Any, sign: str, where: str, src: str) -> float:
    from auv_core.config import sign_ok

    x = _number(v, where, src)
    if not sign_ok(sign, x):
        raise SpecError(f"{src}: {where} must be {sign}, got {v!r}")
    return x


def _count(v: Any, where: str, src: str) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < 0 or v >= 2**63:
        raise SpecError(f"{src}: {where} must be a non-negative integer, got {v!r}")
    return int(v)


def _vector(v: Any, n: int, where: str, src: str) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise SpecError(f"{src}: {where} must be a list of {n} numbers, got {v!r}")
    return tuple(_number(x, where, src) for x in v)


def _pair(v: Any, where: str, src: str) -> tuple[Any, Any]:
    if not isinstance(v, list) or len(v) != 2:
        raise SpecError(f"{src}: {where} must be [lo, hi]")
    return v[0], v[1]
