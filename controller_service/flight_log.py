"""The controller's flight log: one row per state answered, on disk and to the telemetry tap.

A row is t, the state (eta, nu), the reference eta_d (NaN while nothing is followed) and the law's
output row, laid out as :data:`FLIGHT_LOG`; on disk each slot is a column of :data:`COLUMNS`
(``eta_0`` .. ``eta_5``, ...). The node appends the rows to :func:`open_flight_log` as it answers,
and the log streams them to disk in batches (:mod:`auv_core.tablelog`): an Arrow IPC stream
(``.arrows``, crash-safe: a killed controller loses at most its last half second), CSV, or NPZ
(named arrays by field, converted at the end). :func:`read_flight_log` is the one reader,
``auv-ground run`` and ``report`` read them back through it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.layout import Layout
from auv_core.tablelog import TableLog, read_columns
from controller_service.controller import OUTPUT
from controller_service.telemetry import Tap

#: Flight-log arrays, one row per state answered: t, the state, the reference, the output row.
FLIGHT_LOG = Layout((("t", 1), ("eta", 6), ("eta_d", 6), ("nu", 6), *OUTPUT.fields))

ROW_WIDTH = FLIGHT_LOG.size

#: One column per slot: a field's own name if it is a scalar, else ``name_i``.
COLUMNS = tuple(
    col
    for name, width in FLIGHT_LOG.items()
    for col in ([name] if width == 1 else [f"{name}_{i}" for i in range(width)])
)


def open_flight_log(path: Path | None, *, what: str = "flight log") -> TableLog:
    """The flight log to append rows (ROW_WIDTH,) to, and close at the end; ``path`` None
    keeps nothing. OutputPathError at once if the file cannot be made."""
    return TableLog(path, COLUMNS, what=what, npz_arrays=columns)


def write_flight_log(path: Path, rows: FloatArray) -> None:
    """A whole table ``rows`` (n, ROW_WIDTH) to ``path`` in one go."""
    log = open_flight_log(path)
    for row in np.asarray(rows, dtype=np.float64).reshape(-1, ROW_WIDTH):
        log.append(row)
    log.close()


def columns(rows: FloatArray) -> dict[str, FloatArray]:
    """Flight-log rows (n, width) split into the named arrays of FLIGHT_LOG."""
    return FLIGHT_LOG.split(rows)


def read_flight_log(path: Path) -> dict[str, FloatArray]:
    """The arrays of FLIGHT_LOG ((n,) or (n, width)) from a flight log in any of its formats,
    a killed run's included."""
    if path.suffix.lower() == ".npz" and path.exists():
        with np.load(path) as data:
            return {name: np.asarray(data[name]) for name in FLIGHT_LOG}
    table = read_columns(path, COLUMNS)
    return columns(np.column_stack([table[c] for c in COLUMNS]).reshape(-1, ROW_WIDTH))


def send_block(tap: Tap, run: str, rows: list[FloatArray]) -> None:
    """Flight-log rows (each (ROW_WIDTH,)) to the telemetry tap in one go, as its arrays."""
    cols = columns(np.array(rows))
    out = np.column_stack([cols[k] for k in OUTPUT])
    tap.rows(run, cols["t"], cols["eta"], cols["eta_d"], cols["nu"], out)
