"""Named fields of a flat array, laid end to end from one (name, width) table (STYLE.md 12).

Compiled kernels pass their parameters, state and results as flat float64 arrays; a
:class:`Layout` is the one place that says where each quantity sits, so readers ask for
``layout["eta"]`` rather than writing ``1:7``::

    TRUTH = Layout((("t", 1), ("x", 16), ("command", 4), ("tau_d", 6)))
    TRUTH["x"]          # slice(1, 17)
    TRUTH.start("x")    # 1: a kernel's offset (numba reads module-level ints as constants)
    TRUTH.size          # 27

Fields of width 1 are scalars: :meth:`index` gives their slot, and :meth:`split` returns them
as 1-D columns.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from auv_core.kinematics import FloatArray


class Layout:
    """Slots of a flat array, from a sequence of (name, width) rows in storage order."""

    def __init__(self, fields: Sequence[tuple[str, int]]) -> None:
        self._slices: dict[str, slice] = {}
        at = 0
        for name, width in fields:
            if name in self._slices:
                raise ValueError(f"layout field {name!r} appears twice")
            if int(width) != width or width < 1:
                raise ValueError(f"layout field {name!r}: width {width!r} is not a positive int")
            self._slices[name] = slice(at, at + int(width))
            at += int(width)
        self.fields: tuple[tuple[str, int], ...] = tuple((n, int(w)) for n, w in fields)
        self.size = at

    def __getitem__(self, name: str) -> slice:
        """The slots of ``name``: ``row[layout[name]]`` is its value."""
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no field {name!r} in the layout ({', '.join(self.names)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._slices

    def __iter__(self) -> Iterator[str]:
        return iter(self._slices)

    def __repr__(self) -> str:
        return f"Layout({self.fields!r})"

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._slices)

    def items(self) -> Iterator[tuple[str, int]]:
        """The (name, width) rows of the table, in storage order."""
        return iter(self.fields)

    def start(self, name: str) -> int:
        """The first slot of ``name``."""
        start: int = self[name].start
        return start

    def width(self, name: str) -> int:
        s = self[name]
        return int(s.stop - s.start)

    def index(self, name: str) -> int:
        """The slot of a scalar field (width 1)."""
        if self.width(name) != 1:
            raise ValueError(f"field {name!r} is {self.width(name)} wide, not a scalar")
        return self.start(name)

    def starts(self, *names: str) -> tuple[int, ...]:
        """:meth:`start` of each of ``names``, for unpacking into a kernel's constants."""
        return tuple(self.start(n) for n in names)

    def split(self, rows: Any) -> dict[str, FloatArray]:
        """Views of ``rows`` (..., size) by field along the last axis; scalars lose that axis."""
        a = np.asarray(rows)
        if a.shape[-1:] != (self.size,):
            raise ValueError(f"rows of width {self.size} expected, got shape {a.shape}")
        return {
            name: a[..., s.start] if s.stop - s.start == 1 else a[..., s]
            for name, s in self._slices.items()
        }

    def pack(self, values: Mapping[str, Any], *, default: float | None = None) -> FloatArray:
        """A new row (size,) from ``values`` by name, each broadcast to its field's width.

        Every field needs a value unless ``default`` fills the missing ones; a name that is not
        a field is an error.
        """
        unknown = set(values) - set(self._slices)
        if unknown:
            raise KeyError(f"not fields of the layout: {', '.join(sorted(unknown))}")
        if default is None:
            missing = [n for n in self._slices if n not in values]
            if missing:
                raise KeyError(f"no value for {', '.join(missing)}")
        out = np.full(self.size, np.nan if default is None else default, dtype=np.float64)
        for name, value in values.items():
            out[self._slices[name]] = value
        return out
