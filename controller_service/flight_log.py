"""The controller's flight log: one row per state answered, on disk and to the telemetry tap.

A row is t, the state (eta, nu), the reference eta_d (NaN while nothing is followed) and the law's
output row, laid out as :data:`FLIGHT_LOG`. The node collects the rows and writes them once, at
the end of the run (NPZ of named arrays, or CSV with a header); ``auv-ground run`` reads them
back with :func:`read_flight_log`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from auv_core.files import csv_text, npz_bytes, write_atomic
from auv_core.kinematics import FloatArray
from auv_core.layout import Layout
from controller_service.controller import OUTPUT
from controller_service.telemetry import Tap

#: Flight-log arrays, one row per state answered: t, the state, the reference, the output row.
FLIGHT_LOG = Layout((("t", 1), ("eta", 6), ("eta_d", 6), ("nu", 6), *OUTPUT.fields))

ROW_WIDTH = FLIGHT_LOG.size


def write_flight_log(path: Path, rows: FloatArray) -> None:
    """Named arrays (NPZ) or one CSV with a header, written atomically."""
    if path.suffix.lower() == ".csv":
        header = []
        for name, width in FLIGHT_LOG.items():
            header += [name] if width == 1 else [f"{name}_{i}" for i in range(width)]
        write_atomic(path, csv_text(rows, header))
    else:
        write_atomic(path, npz_bytes(columns(rows)))


def columns(rows: FloatArray) -> dict[str, FloatArray]:
    """Flight-log rows (n, width) split into the named arrays of FLIGHT_LOG."""
    return FLIGHT_LOG.split(rows)


def read_flight_log(path: Path) -> dict[str, FloatArray]:
    """The arrays of a flight log written by :func:`write_flight_log`."""
    if path.suffix.lower() == ".csv":
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    else:
        with np.load(path) as data:
            return {name: np.asarray(data[name]) for name in FLIGHT_LOG}
    return columns(rows)


def send_block(tap: Tap, run: str, rows: list[FloatArray]) -> None:
    """Flight-log rows (each (ROW_WIDTH,)) to the telemetry tap in one go, as its arrays."""
    cols = columns(np.array(rows))
    out = np.column_stack([cols[k] for k in OUTPUT])
    tap.rows(run, cols["t"], cols["eta"], cols["eta_d"], cols["nu"], out)
