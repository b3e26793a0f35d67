"""Every controller gain and limit as a named MAVLink parameter (the parameter protocol's table).

The table is built from the :class:`~controller_service.gains.Gains` dataclasses alone, one
parameter per scalar leaf: each field's declaration in ``gains.py`` (``num``/``vec``/``flag``/
``choice`` of ``auv_core/config.py``) carries its key, upper bound, description, whether it
needs a rebuild, its unit, its default and, for a 6-vector, whether it acts on eta or nu. A
field declared without a key fails at import. The wire side is
``auv_core/link/param_protocol.py``. Generated from the same declarations, by ``python -m
controller_service.parameters`` (a test checks that both are current): ``docs/parameters.md``
(every id with its range, unit and default, :func:`parameters_markdown`) and the reference file
``data/gains.toml`` (:func:`shipped_gains_toml`).

Naming: ``<SECTION>_<KEY>[_<ELEMENT>]``, upper case, ``[A-Z0-9_]``, at most 16 characters
(MAVLink's ``param_id`` is char[16]).

- SECTION: kinematic KIN, fontsm FNT, reaching RCH, adaptive ADP, guidance GDN,
  allocation ALC, method1 M1, method2 M2, method3 M3, remus RMS.
- KEY (``key=``): a short abbreviation of the field (``kappa_eta`` KETA, ``dead_zone`` DZONE,
  ``u_max_m_s`` UMAX, ...); the paper's symbols stay as they are (``alpha`` ALPHA, ``X1``).
- ELEMENT, for vectors: the DOF of a 6-vector in the coordinates it acts in (``on=``), X Y Z
  PHI THETA PSI for those on eta (``kinematic.*``, ``guidance.integral_limit``) and U V W P Q R
  for those on nu (the inner-loop gains); the index k = 0, 1, 2 of the adaptive 3-vectors
  (phi_k, lam_k(0)). E.g. KIN_KETA_THETA, FNT_X1_R, ADP_PHI_2, GDN_UMAX, M2_GAMMA1.

Types: REAL32 for numbers; INT32 for booleans (0 false, 1 true) and for ``guidance.mode`` as an
enum (0 velocity, 1 literal). Ranges: the lower bound is the field's constraint in gains.py
(POS: > 0, NONNEG: >= 0); the upper bound (``hi=``) is an engineering sanity limit chosen per
kind of gain (the ``_HI_*`` constants in gains.py say why), far above any tuning that makes
sense and low enough that a slipped digit is refused. Cross-checks between fields (0 < alpha < 1,
u_min <= u_max) are those of :func:`~controller_service.gains.gains_from_dict`, which every
:meth:`ParamTable.set` goes through.

How the controller wires it to the protocol's ``apply(id, value)``
(controller_service/param_apply.py): call :meth:`ParamTable.set` and refuse with the
:class:`ParamError` text; refuse, while armed, a change for which :func:`needs_rebuild` holds
(disarmed, build a new controller); otherwise hand the new gains to ``controller.set_gains``;
then store them in ``table.gains`` and, to keep them across restarts, :func:`write_gains_overlay`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from auv_core.config import NONNEG, POS, Exposed
from auv_core.files import write_atomic
from controller_service.gains import (
    SECTIONS,
    Gains,
    GainsError,
    default_gains_path,
    gains_from_dict,
    gains_table,
    shipped_gains,
)

#: MAV_PARAM_TYPE values (the MAVLink common dialect; only the link package imports pymavlink).
REAL32 = 9
INT32 = 6
TYPE_NAMES = {REAL32: "REAL32", INT32: "INT32"}

MAX_ID_LENGTH = 16
ID_PATTERN = re.compile(r"[A-Z0-9_]{1,16}")

SECTION_PREFIX = {
    "kinematic": "KIN",
    "fontsm": "FNT",
    "reaching": "RCH",
    "adaptive": "ADP",
    "guidance": "GDN",
    "allocation": "ALC",
    "method1": "M1",
    "method2": "M2",
    "method3": "M3",
    "remus": "RMS",
    "battery": "BAT",
}
ETA_DOF = ("X", "Y", "Z", "PHI", "THETA", "PSI")
NU_DOF = ("U", "V", "W", "P", "Q", "R")


class ParamError(ValueError):
    """A parameter cannot be set; the message (at most 50 characters) says why."""


@dataclass(frozen=True)
class Param:
    """One parameter: where it lives in Gains, its wire type, range and description."""

    id: str
    section: str
    field: str
    index: int | None  # element of a vector field, None for a scalar
    type: int  # REAL32 or INT32
    lo: float
    hi: float
    lo_open: bool
    hi_open: bool
    description: str
    options: tuple[str, ...] = ()  # the labels of an enum (a config choice), by value
    rebuild: bool = False  # a change needs a new controller (needs_rebuild)
    unit: str = ""  # empty: a pure number, or one the description names

    @property
    def range_text(self) -> str:
        lo, hi = f"{self.lo:g}", f"{self.hi:g}"
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def in_range(self, value: float) -> bool:
        above = value > self.lo if self.lo_open else value >= self.lo
        below = value < self.hi if self.hi_open else value <= self.hi
        return above and below


def _build(sections: dict[str, type]) -> tuple[Param, ...]:
    """The table from the declarations of the ``sections``' fields (module docstring)."""
    params: list[Param] = []
    for section, cls in sections.items():
        for f in fields(cls):
            meta = f.metadata
            spec: Exposed | None = meta.get("param")
            if spec is None:
                raise TypeError(
                    f"controller_service/gains.py: {section}.{f.name} has no parameter key "
                    "(declare it with key=, text= and, for a number, hi=)"
                )
            base = f"{SECTION_PREFIX[section]}_{spec.key}"
            kind = meta["kind"]
            if kind in ("bool", "str"):
                options = tuple(meta["options"]) if kind == "str" else ()
                hi = float(len(options) - 1) if options else 1.0
                params.append(Param(base, section, f.name, None, INT32, 0.0, hi, False, False,
                                    spec.text, options, spec.rebuild))  # fmt: skip
                continue
            sign = meta["sign"]
            if sign not in (POS, NONNEG):
                raise TypeError(f"no parameter range rule for {section}.{f.name} ({sign})")
            assert spec.hi is not None  # config._exposed requires it of a number
            if kind == "num":
                elements: tuple[tuple[str, int | None, str], ...] = ((base, None, spec.text),)
            else:
                n = meta["n"]
                if n == 6:
                    names: tuple[str, ...] = ETA_DOF if spec.on == "eta" else NU_DOF
                else:
                    names = tuple(str(k) for k in range(n))
                elements = tuple(
                    (f"{base}_{dof}", i, f"{spec.text}, {dof.lower() if n == 6 else 'k = ' + dof}")
                    for i, dof in enumerate(names)
                )
            for pid, index, text in elements:
                params.append(Param(pid, section, f.name, index, REAL32, 0.0, spec.hi,
                                    sign == POS, spec.hi_open, text, (), spec.rebuild,
                                    spec.unit))  # fmt: skip
    return tuple(params)


PARAMS = _build(SECTIONS)
IDS = tuple(p.id for p in PARAMS)
_BY_ID = {p.id: p for p in PARAMS}
_BY_PATH = {(p.section, p.field, p.index): p for p in PARAMS}
#: Fields whose change needs a new controller (declared with rebuild=True in gains.py).
_REBUILD = tuple(dict.fromkeys((p.section, p.field) for p in PARAMS if p.rebuild))


def _fmt(value: float) -> str:
    return f"{value:.9g}"


def _id_of(section: str, name: str) -> str:
    """The id of a field: its own for a scalar, the common stem of its elements for a vector."""
    p = _BY_PATH.get((section, name, None))
    return p.id if p is not None else _BY_PATH[(section, name, 0)].id.rsplit("_", 1)[0]


_SOURCE_SUFFIX = " + PARAM_SET"


class ParamTable:
    """The parameters of one set of gains (module docstring).

    ``gains`` is the set the vehicle runs; :meth:`set` never changes it (it returns the new
    set), the caller stores the new set once the controller has taken it.
    """

    def __init__(self, gains: Gains) -> None:
        self.gains = gains

    @classmethod
    def from_gains(cls, gains: Gains) -> ParamTable:
        return cls(gains)

    @property
    def ids(self) -> tuple[str, ...]:
        """Every id, in the stable order of the Gains sections and fields (param_index)."""
        return IDS

    def spec(self, param_id: str) -> Param:
        p = _BY_ID.get(param_id)
        if p is None:
            raise ParamError(f"unknown parameter {param_id[:MAX_ID_LENGTH]}")
        return p

    def type_of(self, param_id: str) -> int:
        return self.spec(param_id).type

    def value(self, param_id: str) -> float:
        """The current value as a number (booleans 0/1, an enum its index)."""
        p = self.spec(param_id)
        raw = getattr(getattr(self.gains, p.section), p.field)
        if p.index is not None:
            raw = raw[p.index]
        if p.options:
            return float(p.options.index(raw))
        return float(raw)

    def set(self, param_id: str, value: float) -> Gains:
        """New, validated gains with ``param_id`` = ``value``; ParamError says why not."""
        p = self.spec(param_id)
        value = float(value)
        if not math.isfinite(value):
            raise ParamError(f"{p.id}: {value} is not finite")
        if p.type == INT32 and value != math.floor(value):
            raise ParamError(f"{p.id}: {_fmt(value)} is not an integer")
        if not p.in_range(value):
            raise ParamError(f"{p.id} = {_fmt(value)} not in {p.range_text}")
        data = gains_table(self.gains)
        new: Any
        if p.options:
            new = p.options[int(value)]
        elif p.type == INT32:
            new = bool(value)
        else:
            new = value
        if p.index is not None:
            data[p.section][p.field][p.index] = new
        else:
            data[p.section][p.field] = new
        src = self.gains.source
        source = src if src.endswith(_SOURCE_SUFFIX) else src + _SOURCE_SUFFIX
        try:
            return gains_from_dict(data, source=source)
        except GainsError as exc:
            if exc.keys:  # a cross-check: name the fields it is about by their ids
                raise ParamError(exc.template.format(*(_id_of(*k) for k in exc.keys))) from exc
            raise ParamError(str(exc).removeprefix(f"{source}: ")) from exc


def needs_rebuild(old: Gains, new: Gains) -> bool:
    """True when the change needs a new controller: fontsm.alpha or guidance.mode differ.

    alpha fixes the fractional operators (their weights and memory), mode the compiled kernel
    and the meaning of the outer integral; every other gain can be swapped between two steps.
    """
    return any(getattr(getattr(old, s), f) != getattr(getattr(new, s), f) for s, f in _REBUILD)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return repr(float(value))  # the shortest text that reads back to the same double


_OVERLAY_HEADER = """\
# Written by the MAVLink parameter protocol (controller_service/parameters.py): the gains set
# with PARAM_SET that differ from the shipped defaults (controller_service/gains.py).
# Rewritten on every accepted change; load it with --gains.
"""


def overlay_toml(gains: Gains) -> str:
    """An overlay file (``extends = "default"``) listing only what differs from the defaults."""
    base = shipped_gains()
    lines = [_OVERLAY_HEADER + 'extends = "default"']
    for name, cls in SECTIONS.items():
        new, old = getattr(gains, name), getattr(base, name)
        changed = [f.name for f in fields(cls) if getattr(new, f.name) != getattr(old, f.name)]
        if changed:
            lines.append(f"\n[{name}]")
            lines += [f"{key} = {_toml_value(getattr(new, key))}" for key in changed]
    return "\n".join(lines) + "\n"


def write_gains_overlay(path: str | Path, gains: Gains) -> Path:
    """Write :func:`overlay_toml` atomically (a temporary file renamed over ``path``)."""
    return write_atomic(path, overlay_toml(gains))


def default_doc_path() -> Path:
    return Path(__file__).resolve().parents[1] / "docs" / "parameters.md"


def parameters_markdown() -> str:
    """docs/parameters.md: every parameter with its type, range, default and meaning."""
    defaults = ParamTable(shipped_gains())
    out = [
        "# Controller parameters",
        "",
        "<!-- Generated by `python -m controller_service.parameters`; do not edit by hand. -->",
        "",
        "Every gain and limit of the controller, declared once in `controller_service/gains.py`,",
        "is a MAVLink parameter of the controller (sysid 1, compid 1), served by `ParamServer`",
        "(`auv_core/link/param_protocol.py`). The naming scheme, the types and the reasons for",
        "the upper bounds are in `controller_service/parameters.py`. INT32 values travel",
        "bytewise (the integer's bytes in the float field, as PX4 and MAVSDK encode them and",
        "AUTOPILOT_VERSION announces). FNT_ALPHA and GDN_MODE cannot change under a running",
        "controller (`set_gains` refuses them: the compiled kernel and the fractional memory",
        "must be rebuilt); every other parameter takes effect at the next control step.",
        "`write_gains_overlay` saves the changes as a gains file that starts with",
        '`extends = "default"`.',
        "",
        f"{len(PARAMS)} parameters.",
    ]
    for section in SECTIONS:
        out += [
            "",
            f"## [{section}] ({SECTION_PREFIX[section]}_)",
            "",
            "| id | type | range | unit | default | description |",
            "|---|---|---|---|---|---|",
        ]
        for p in PARAMS:
            if p.section != section:
                continue
            default = _fmt(defaults.value(p.id))
            if p.options:
                default += f" ({p.options[int(defaults.value(p.id))]})"
            text = p.description.replace("|", "\\|")  # a bare | would end the cell
            out.append(f"| `{p.id}` | {TYPE_NAMES[p.type]} | {p.range_text} | {p.unit} | {default} "
                       f"| {text} |")  # fmt: skip
    return "\n".join(out) + "\n"


_GAINS_HEADER = """\
# The controller's shipped gains: GENERATED from their declarations in controller_service/gains.py
# by `python -m controller_service.parameters`. Editing this file changes nothing; to run other
# gains, copy it (or write an overlay that starts with extends = "default" and lists only what
# it changes) and load it with --gains. Defaults are the paper's Table 1 (AFtFoNTSMC) and
# Table 2 (Methods 1-3), Xu et al., Drones 2026, 10(3), 198; where the paper is silent the line
# says so. Vectors are per DOF [u, v, w, p, q, r] (inner loop) or [x, y, z, phi, theta, psi]
# (outer); docs/parameters.md lists each element as a parameter with its range and unit.
"""
_COMMENT_AT = 37  # the column of the comments after a value
_WIDTH = 100


def _commented(code: str, comment: str) -> list[str]:
    """``code`` with ``# comment`` at column _COMMENT_AT, wrapped onto lines of their own."""
    if not comment:
        return [code]
    words, lines, line = comment.split(), [], code.ljust(_COMMENT_AT - 3) + "  #"
    for word in words:
        if len(line) + 1 + len(word) > _WIDTH and not line.endswith("#"):
            lines.append(line)
            line = " " * _COMMENT_AT + "#"
        line += " " + word
    return [*lines, line]


def shipped_gains_toml() -> str:
    """``data/gains.toml``: the shipped gains as a gains file, each line with its note."""
    gains = shipped_gains()
    out = [_GAINS_HEADER.rstrip("\n")]
    for name, cls in SECTIONS.items():
        doc = (cls.__doc__ or "").strip().split("\n")[0]
        out += ["", *_commented(f"[{name}]", doc)]
        for f in fields(cls):
            spec: Exposed = f.metadata["param"]
            out += _commented(f"{f.name} = {_toml_value(getattr(getattr(gains, name), f.name))}",
                              spec.note)  # fmt: skip
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    for target, text in ((default_doc_path(), parameters_markdown()),
                         (default_gains_path(), shipped_gains_toml())):  # fmt: skip
        write_atomic(target, text)
        print(f"wrote {target}")
