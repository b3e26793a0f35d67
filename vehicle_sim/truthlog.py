"""Ground-truth log of a simulation run, one row per control period, streamed as the run goes.

The columns are :data:`COLUMNS` (by field, :data:`TRUTH`); the storage is
:mod:`auv_core.tablelog`: an Arrow IPC stream (``.arrows``, crash-safe: a killed simulator
loses at most its last half second), CSV, or NPZ (converted at the end). :func:`open_truth_log`
is the writer the simulator appends to, :func:`read_table` the one reader of every format.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from auv_core.kinematics import FloatArray
from auv_core.layout import Layout
from auv_core.tablelog import TableLog, read_columns
from vehicle_sim.disturbances import Disturbance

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


def open_truth_log(
    path: Path | None, disturbance: Disturbance | None = None, *, what: str = "truth log"
) -> TableLog:
    """The truth log to append rows (len(COLUMNS),) to, and close at the end of the run.

    ``disturbance`` fills the tau_d columns of each batch from its t column as it is written
    (the rows leave them unset); without it the rows carry their own. ``path`` None counts the
    rows and keeps none. OutputPathError at once if the file cannot be made.
    """
    prepare = None
    if disturbance is not None:
        dist = disturbance

        def prepare(block: FloatArray) -> None:
            block[:, TRUTH["tau_d"]] = dist.tau_d_series(block[:, TRUTH.index("t")])

    return TableLog(path, COLUMNS, what=what, prepare=prepare)


def read_table(path: Path) -> dict[str, FloatArray]:
    """A truth log in any of its formats (a killed run's too) as named columns (n,)."""
    return read_columns(path, COLUMNS)
