"""The named-layout helper, and the layouts built on it."""

from __future__ import annotations

import numpy as np
import pytest

from auv_core import kernels
from auv_core.kernels import STATE
from auv_core.layout import Layout
from auv_core.vehicle import load_vehicle_params
from vehicle_sim.truthlog import COLUMNS, field
from vehicle_sim.truthlog import TRUTH as TRUTH_LOG

TRUTH = Layout((("t", 1), ("x", 16), ("command", 4), ("tau_d", 6)))


def test_fields_are_laid_end_to_end() -> None:
    assert TRUTH["t"] == slice(0, 1)
    assert TRUTH["x"] == slice(1, 17)
    assert TRUTH["command"] == slice(17, 21)
    assert TRUTH["tau_d"] == slice(21, 27)
    assert TRUTH.size == 27
    assert TRUTH.names == ("t", "x", "command", "tau_d")
    assert TRUTH.start("tau_d") == 21 and TRUTH.width("tau_d") == 6
    assert TRUTH.index("t") == 0
    assert TRUTH.starts("x", "command") == (1, 17)
    assert list(TRUTH.items()) == [("t", 1), ("x", 16), ("command", 4), ("tau_d", 6)]
    assert "x" in TRUTH and "y" not in TRUTH


def test_bad_tables_and_names_are_refused() -> None:
    with pytest.raises(ValueError, match="twice"):
        Layout((("a", 1), ("a", 2)))
    with pytest.raises(ValueError, match="not a positive int"):
        Layout((("a", 0),))
    with pytest.raises(ValueError, match="not a positive int"):
        Layout((("a", 1.5),))  # type: ignore[arg-type]
    with pytest.raises(KeyError, match="no field 'y'"):
        TRUTH["y"]
    with pytest.raises(ValueError, match="not a scalar"):
        TRUTH.index("x")


def test_split_and_pack_round_trip() -> None:
    rows = np.arange(3 * 27, dtype=np.float64).reshape(3, 27)
    parts = TRUTH.split(rows)
    assert parts["t"].shape == (3,)  # a scalar field is a column
    np.testing.assert_array_equal(parts["t"], rows[:, 0])
    np.testing.assert_array_equal(parts["tau_d"], rows[:, 21:])
    assert np.shares_memory(parts["x"], rows)  # views, not copies
    row = TRUTH.pack({name: parts[name][1] for name in TRUTH})
    np.testing.assert_array_equal(row, rows[1])
    with pytest.raises(ValueError, match="width 27"):
        TRUTH.split(np.zeros(26))


def test_pack_wants_every_field_unless_a_default_fills_them() -> None:
    with pytest.raises(KeyError, match="no value for x, command, tau_d"):
        TRUTH.pack({"t": 1.0})
    with pytest.raises(KeyError, match="not fields"):
        TRUTH.pack({"t": 1.0, "s": 2.0}, default=0.0)
    row = TRUTH.pack({"t": 1.0, "command": [1, 2, 3, 4]}, default=0.0)
    np.testing.assert_array_equal(row[TRUTH["command"]], [1, 2, 3, 4])
    assert row[TRUTH["t"]][0] == 1.0 and np.all(row[TRUTH["x"]] == 0.0)
    with pytest.raises(ValueError):
        TRUTH.pack({"command": [1, 2, 3]}, default=0.0)  # the wrong width


def test_the_packed_parameters_hold_the_vehicle_by_name() -> None:
    p = load_vehicle_params()
    packed = kernels.pack_params(p)
    assert packed.shape == (kernels.PARAMS.size,)
    named = kernels.PARAMS.split(packed)
    np.testing.assert_array_equal(named["m_inv"].reshape(6, 6), p.mass_matrix_inv)
    np.testing.assert_array_equal(named["r_g"], p.rigid_body.r_g_m)
    assert named["mass"] == p.rigid_body.mass_kg
    assert named["rudder_lever"] == p.rudder.lever_m
    assert packed[kernels.P_D_LEVER] == p.rudder.lever_m  # the kernels' constants agree
    assert kernels.STATE.size == kernels.N_STATE == 16
    assert kernels.STATE["nu"] == kernels.NU == slice(6, 12)


def test_the_truth_log_names_its_columns_by_field() -> None:
    assert TRUTH_LOG.size == len(COLUMNS)
    assert COLUMNS[TRUTH_LOG["eta"]][0] == "x_m" and COLUMNS[TRUTH_LOG["nu"]][-1] == "r_rad_s"
    assert COLUMNS[TRUTH_LOG["actuators"]] == ("thrust_N", "rudder_rad", "shifter_m",
                                               "roll_mass_rad")  # fmt: skip
    assert COLUMNS[TRUTH_LOG["tau_d"]][0] == "tau_d_X_N"
    state = STATE.names  # the plant state, field for field
    widths = [TRUTH_LOG.width(n) for n in ("eta", "nu", "actuators")]
    assert sum(widths) == STATE.size and state[:2] == ("eta", "nu")
    table = {c: np.full(3, float(i)) for i, c in enumerate(COLUMNS)}
    np.testing.assert_array_equal(field(table, "t"), 0.0)
    np.testing.assert_array_equal(field(table, "command")[0], [17, 18, 19, 20])
