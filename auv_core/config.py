"""Typed, frozen configuration sections read from TOML tables, validated at the edge.

A section is a frozen dataclass whose fields carry their constraint in ``metadata`` (use
:func:`num`, :func:`vec`, :func:`flag`, :func:`choice`; their keyword arguments declare a field
as a tunable parameter, :class:`Exposed`). :func:`build_section` checks that every key is
present, no unknown key is there, and every value has the right type, is finite and has the
right sign; the error names the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any

NEG = "negative"
POS = "positive"
NONPOS = "non-positive"
NONNEG = "non-negative"
ANY = "any"

_SIGN_OK = {
    NEG: lambda x: x < 0.0,
    POS: lambda x: x > 0.0,
    NONPOS: lambda x: x <= 0.0,
    NONNEG: lambda x: x >= 0.0,
    ANY: lambda x: True,
}


def sign_ok(sign: str, x: float) -> bool:
    """Whether ``x`` meets the sign constraint ``sign`` (one of NEG, POS, ... ANY)."""
    return bool(_SIGN_OK[sign](x))


class ConfigError(ValueError):
    """A configuration file is malformed; the message names the file and the key."""


@dataclass(frozen=True)
class Exposed:
    """How a field is exposed as a tunable parameter (e.g. the controller's MAVLink table).

    ``key`` names it (the table adds a section prefix and, for a vector, the element), ``text``
    says what it is and ``unit`` in what (empty: a pure number, or a unit per element that the
    text names); ``hi`` is its upper bound (``hi_open``: excluded), the lower bound being the
    field's sign. ``rebuild``: a change needs a new consumer (it cannot be swapped in while
    running). ``on``: for a 6-vector, whether it acts on "eta" (pose) or "nu" (body velocity),
    which names its elements. ``note``: where its default comes from or why (the paper's
    table, "not given in the paper", ...). The default itself is the field's dataclass default.
    ``slot``: the named slot of a consumer's flat configuration that takes the value as it is
    (the controller's ``CFG``, generated from these declarations), empty if none does.
    """

    key: str
    text: str
    hi: float | None = None
    hi_open: bool = False
    rebuild: bool = False
    on: str | None = None
    unit: str = ""
    note: str = ""
    slot: str = ""


def _exposed(
    kind: str,
    key: str | None,
    text: str | None,
    hi: float | None,
    hi_open: bool,
    rebuild: bool,
    on: str | None,
    n: int | None = None,
    unit: str = "",
    note: str = "",
    slot: str = "",
) -> Exposed | None:
    if key is None:
        if text is not None or hi is not None or hi_open or rebuild or on is not None or unit \
                or note or slot:  # fmt: skip
            raise TypeError("a parameter declaration needs its key= (text=, hi=, ... without it)")
        return None
    if not text:
        raise TypeError(f"parameter {key}: text= (what it is, with its unit) is required")
    if kind in ("num", "vec") and hi is None:
        raise TypeError(f"parameter {key}: hi= (its upper bound) is required for a number")
    if (on is not None or n == 6) and (n != 6 or on not in ("eta", "nu")):
        raise TypeError(f"parameter {key}: on= must be 'eta' or 'nu' for a 6-vector (only)")
    return Exposed(key, text, hi, hi_open, rebuild, on, unit, note, slot)


def _declared(meta: dict[str, Any], default: Any) -> Any:
    """The dataclass field of ``meta``, with ``default`` checked as a value from a file is."""
    if default is MISSING:
        return field(metadata=meta)
    spec: Exposed | None = meta["param"]
    what = spec.key if spec is not None else "a field"
    if meta["kind"] == "vec" and isinstance(default, tuple):
        default = list(default)
    try:
        value = _value(default, meta, what, "declaration", TypeError)
    except TypeError as exc:
        raise TypeError(f"default of {exc}") from None
    if spec is not None and spec.hi is not None:
        for x in value if isinstance(value, tuple) else (value,):
            if x > spec.hi or (spec.hi_open and x == spec.hi):
                raise TypeError(f"default of {what}: {x} is above its bound {spec.hi}")
    return field(default=value, metadata=meta)


def num(
    sign: str = ANY,
    *,
    key: str | None = None,
    text: str | None = None,
    hi: float | None = None,
    hi_open: bool = False,
    rebuild: bool = False,
    unit: str = "",
    note: str = "",
    slot: str = "",
    default: Any = MISSING,
) -> Any:
    """A finite number with a sign constraint; ``key=`` ... expose it (:class:`Exposed`)."""
    param = _exposed("num", key, text, hi, hi_open, rebuild, None, None, unit, note, slot)
    return _declared({"kind": "num", "sign": sign, "param": param}, default)


def vec(
    n: int,
    sign: str = ANY,
    *,
    key: str | None = None,
    text: str | None = None,
    hi: float | None = None,
    rebuild: bool = False,
    on: str | None = None,
    unit: str = "",
    note: str = "",
    slot: str = "",
    default: Any = MISSING,
) -> Any:
    """A list of ``n`` finite numbers, each with the sign constraint; stored as a tuple."""
    param = _exposed("vec", key, text, hi, False, rebuild, on, n, unit, note, slot)
    return _declared({"kind": "vec", "n": n, "sign": sign, "param": param}, default)


def flag(
    *,
    key: str | None = None,
    text: str | None = None,
    rebuild: bool = False,
    note: str = "",
    slot: str = "",
    default: Any = MISSING,
) -> Any:
    """A boolean (a slot takes it as 0.0 or 1.0)."""
    param = _exposed("bool", key, text, None, False, rebuild, None, None, "", note, slot)
    return _declared({"kind": "bool", "param": param}, default)


def choice(
    *options: str,
    key: str | None = None,
    text: str | None = None,
    rebuild: bool = False,
    note: str = "",
    default: Any = MISSING,
) -> Any:
    """A string from ``options``."""
    param = _exposed("str", key, text, None, False, rebuild, None, None, "", note)
    return _declared({"kind": "str", "options": options, "param": param}, default)


def table_at(data: dict[str, Any], path: tuple[str, ...], src: str, error: type[ValueError]) -> Any:
    """The sub-table at ``path`` (e.g. ("damping", "linear")), or a clear error."""
    table: Any = data
    for part in path:
        if not isinstance(table, dict) or part not in table:
            raise error(f"{src}: missing table [{'.'.join(path)}]")
        table = table[part]
    if not isinstance(table, dict):
        raise error(f"{src}: [{'.'.join(path)}] must be a table")
    return table


def build_section(
    table: dict[str, Any], name: str, cls: type, src: str, error: type[ValueError] = ConfigError
) -> Any:
    """Validate ``table`` against the fields of ``cls`` and build it (module docstring)."""
    expected = {f.name: f for f in fields(cls)}
    for key in table:
        if key not in expected:
            raise error(f"{src}: unknown key {name}.{key}")
    values: dict[str, Any] = {}
    for key, f in expected.items():
        if key not in table:
            raise error(f"{src}: missing key {name}.{key}")
        values[key] = _value(table[key], f.metadata, f"{name}.{key}", src, error)
    return cls(**values)


def _value(raw: Any, meta: Any, key: str, src: str, error: type[Exception]) -> Any:
    kind = meta["kind"]
    if kind == "bool":
        if not isinstance(raw, bool):
            raise error(f"{src}: {key} must be true or false, got {raw!r}")
        return raw
    if kind == "str":
        if raw not in meta["options"]:
            raise error(f"{src}: {key} must be one of {', '.join(meta['options'])}; got {raw!r}")
        return raw
    if kind == "vec":
        n = meta["n"]
        if not isinstance(raw, list) or len(raw) != n:
            raise error(f"{src}: {key} must be a list of {n} numbers")
        return tuple(_number(v, f"{key}[{i}]", meta["sign"], src, error) for i, v in enumerate(raw))
    return _number(raw, key, meta["sign"], src, error)


def _number(value: Any, key: str, sign: str, src: str, error: type[Exception]) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise error(f"{src}: {key} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise error(f"{src}: {key} = {value!r} is not finite")
    if not _SIGN_OK[sign](out):
        raise error(f"{src}: {key} = {value!r} must be {sign}")
    return out
