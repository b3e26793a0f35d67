"""Ground-truth log of a simulation run as plain data: CSV (with a header) or NPZ."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from auv_core.files import csv_text, npz_bytes, write_atomic
from auv_core.kinematics import FloatArray
from auv_core.layout import Layout

COLUMNS = (
    "t_s",
    "x_m",
    "y_m",
    "z_m",
    "phi_rad",
    "theta_rad",
    "psi_rad",
    "u_m_s",
    "v_m_s",
    "w_m_s",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "thrust_N",
    "rudder_rad",
    "shifter_m",
    "roll_mass_rad",
    "cmd_thrust",
    "cmd_rudder",
    "cmd_x_g",
    "cmd_y_g",
    "tau_d_X_N",
    "tau_d_Y_N",
    "tau_d_Z_N",
    "tau_d_K_Nm",
    "tau_d_M_Nm",
    "tau_d_N_Nm",
    "cmd_state_t_s",
)
#: A row of the log by field: t, the plant state (eta, nu and the actuator positions thrust,
#: rudder, shifter, roll masses), the command the plant applied over [t, t + dt], and the
#: disturbance it felt at t, and the time of the state that command answered (the vehicle
#: link's reply it came from; NaN for the safe output or open loop: t - cmd_state_t is its age
#: when applied); COLUMNS name its slots one by one.
TRUTH = Layout((("t", 1), ("eta", 6), ("nu", 6), ("actuators", 4), ("command", 4), ("tau_d", 6),
                ("cmd_state_t", 1)))  # fmt: skip


def field(table: Mapping[str, FloatArray], name: str) -> FloatArray:
    """Field ``name`` of :data:`TRUTH` from a table of :func:`read_table`: (n,) or (n, width)."""
    names = COLUMNS[TRUTH[name]]
    return table[names[0]] if len(names) == 1 else np.column_stack([table[c] for c in names])


def write_table(path: Path, rows: FloatArray) -> None:
    """Write ``rows`` (n, len(COLUMNS)) to ``path``; the suffix picks the format (.csv, .npz).

    Written atomically (:func:`auv_core.files.write_atomic`): a reader never sees half a log.
    """
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != len(COLUMNS):
        raise ValueError(f"truth log rows must have shape (n, {len(COLUMNS)}), got {rows.shape}")
    suffix = path.suffix.lower()
    data: str | bytes
    if suffix == ".npz":
        data = npz_bytes({name: rows[:, i] for i, name in enumerate(COLUMNS)})
    elif suffix == ".csv":
        data = csv_text(rows, COLUMNS)
    else:
        raise ValueError(f"truth log {path}: use a .csv or .npz file name")
    write_atomic(path, data)


def read_table(path: Path) -> dict[str, FloatArray]:
    """Read a truth log written by :func:`write_table` into named columns."""
    if path.suffix.lower() == ".npz":
        with np.load(path) as data:
            return {name: np.asarray(data[name]) for name in COLUMNS}
    rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {name: rows[:, i] for i, name in enumerate(COLUMNS)}
