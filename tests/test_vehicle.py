"""Vehicle parameter file: the shipped file loads, every malformed file is refused by name."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from auv_core.vehicle import (
    ParameterError,
    VehicleParams,
    default_params_path,
    load_vehicle_params,
)

SHIPPED = default_params_path().read_text(encoding="utf-8")


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "vehicle.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _set(text: str, key: str, value: str, *, table: str | None = None) -> str:
    """Replace the value of the first ``key = ...`` line (inside ``[table]`` if given)."""
    start = 0
    if table is not None:
        start = text.index(f"[{table}]")
    pattern = re.compile(rf"^{re.escape(key)}\s*=.*$", re.MULTILINE)
    m = pattern.search(text, start)
    assert m is not None, key
    return text[: m.start()] + f"{key} = {value}" + text[m.end() :]


def _delete_line(text: str, key: str) -> str:
    new, n = re.subn(rf"^{re.escape(key)}\s*=.*\n", "", text, count=1, flags=re.MULTILINE)
    assert n == 1, key
    return new


def _delete_table(text: str, table: str) -> str:
    new, n = re.subn(
        rf"^\[{re.escape(table)}\][^\n]*\n(?:(?!\[)[^\n]*\n)*", "", text, count=1, flags=re.M
    )
    assert n == 1, table
    return new


def _load_error(tmp_path: Path, text: str) -> str:
    with pytest.raises(ParameterError) as info:
        load_vehicle_params(_write(tmp_path, text))
    return str(info.value)


def test_parameter_error_is_value_error() -> None:
    assert issubclass(ParameterError, ValueError)


def test_shipped_file_loads() -> None:
    p = load_vehicle_params()
    assert isinstance(p, VehicleParams)
    assert p.rigid_body.mass_kg == 97.92
    assert p.added_mass.Y_vdot == -115.366
    assert p.rigid_body.r_g_m == (0.0, 0.0, 0.005)
    assert p.quadratic.X_uabsu == -10.5008
    assert p.wing_lift.Z_uq == -136.471
    assert p.mass_matrix.shape == (6, 6)
    assert not p.mass_matrix.flags.writeable
    assert not p.mass_matrix_inv.flags.writeable
    np.testing.assert_allclose(p.mass_matrix @ p.mass_matrix_inv, np.eye(6), atol=1e-12)


def test_unmodified_copy_loads(tmp_path: Path) -> None:
    """The helpers' round trip is faithful: the unmodified text loads to equal params."""
    p = load_vehicle_params(_write(tmp_path, SHIPPED))
    q = load_vehicle_params()
    assert dataclasses.replace(p, source="x") == dataclasses.replace(q, source="x")


def test_missing_key(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _delete_line(SHIPPED, "Y_vdot"))
    assert "added_mass.Y_vdot" in msg
    assert "missing" in msg


def test_unknown_key(tmp_path: Path) -> None:
    text = SHIPPED.replace("[rudder]\n", "[rudder]\nfoo = 1.0\n", 1)
    assert "foo = 1.0" in text
    msg = _load_error(tmp_path, text)
    assert "rudder.foo" in msg


def test_wrong_sign(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "X_uabsu", "10.5008"))
    assert "damping.quadratic.X_uabsu" in msg


def test_wrong_sign_positive_quantity(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "Ixx_kg_m2", "-1.41"))
    assert "rigid_body.Ixx_kg_m2" in msg


def test_nan(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "mass_kg", "nan", table="rigid_body"))
    assert "rigid_body.mass_kg" in msg


@pytest.mark.parametrize(
    ("table", "key", "value"),
    [
        ("rigid_body", "Iyy_kg_m2", "inf"),
        ("damping.linear", "X_u", "-inf"),
        ("lift.body", "N_uv", "inf"),
    ],
)
def test_infinity(tmp_path: Path, table: str, key: str, value: str) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, key, value, table=table))
    assert f"{table}.{key}" in msg


def test_nan_in_vector(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "r_b_m", "[0.0, nan, -0.01]"))
    assert "rigid_body.r_b_m" in msg


@pytest.mark.parametrize("value", ['"big"', "true", "[1.0]", "{ a = 1.0 }"])
def test_not_a_number(tmp_path: Path, value: str) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "Y_uudelta", value))
    assert "rudder.Y_uudelta" in msg


@pytest.mark.parametrize("value", ["[0.0, 0.0]", "[0.0, 0.0, 0.0, 0.0]", "0.0"])
def test_vector_wrong_length(tmp_path: Path, value: str) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "r_g_m", value))
    assert "rigid_body.r_g_m" in msg


def test_mass_matrix_not_positive_definite(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "Y_rdot", "500.0"))
    assert "positive definite" in msg


def test_missing_table(tmp_path: Path) -> None:
    text = _delete_table(SHIPPED, "propeller")
    assert "thrust_forward_max_N" not in text
    msg = _load_error(tmp_path, text)
    assert "propeller" in msg
    assert "missing" in msg


def test_missing_sub_table(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _delete_table(SHIPPED, "lift.wing"))
    assert "lift.wing" in msg


def test_unknown_table(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, SHIPPED + "\n[ballast]\nmass_kg = 1.0\n")
    assert "ballast" in msg


def test_unknown_sub_table(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, SHIPPED + "\n[damping.cubic]\nX_uuu = -1.0\n")
    assert "damping.cubic" in msg


def test_invalid_toml(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, SHIPPED.replace("[hull]", "[hull", 1))
    assert "TOML" in msg


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "does_not_exist.toml"
    with pytest.raises(ParameterError) as info:
        load_vehicle_params(path)
    assert "does_not_exist.toml" in str(info.value)


def test_cg_above_cb_is_unstable(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "r_g_m", "[0.0, 0.0, -0.02]"))
    assert "r_g_m" in msg


def test_cg_at_cb_is_refused(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "r_g_m", "[0.0, 0.0, -0.010]"))
    assert "r_g_m" in msg


def test_roll_mass_angle_at_right_angle_refused(tmp_path: Path) -> None:
    msg = _load_error(tmp_path, _set(SHIPPED, "angle_max_rad", "1.6", table="roll_masses"))
    assert "roll_masses.angle_max_rad" in msg


def _wing_power_form_max_eig(z_uw: float, z_uq: float, m_uw: float, m_uq: float) -> float:
    """Largest eigenvalue of the power form w Z + q M = |u| [w q] A [w q]^T of the wing."""
    a = np.array([[z_uw, 0.5 * (z_uq + m_uw)], [0.5 * (z_uq + m_uw), m_uq]])
    return float(np.linalg.eigvalsh(a)[-1])


@pytest.mark.parametrize("z_uq", [500.0, -300.0, 1000.0])
def test_non_dissipative_wing_refused(tmp_path: Path, z_uq: float) -> None:
    assert _wing_power_form_max_eig(-468.126, z_uq, -136.471, -39.785) > 1.0  # feeds energy
    msg = _load_error(tmp_path, _set(SHIPPED, "Z_uq", str(z_uq), table="lift.wing"))
    assert "lift.wing" in msg
    assert "dissipative" in msg


def test_wing_with_z_uq_100_is_dissipative_and_accepted(tmp_path: Path) -> None:
    """Z_uq = +100 with M_uw = -136.471 gives a negative definite power form: no energy is fed
    in, so the file is (correctly) accepted even though it is not the point-lift value."""
    assert _wing_power_form_max_eig(-468.126, 100.0, -136.471, -39.785) < 0.0
    p = load_vehicle_params(_write(tmp_path, _set(SHIPPED, "Z_uq", "100.0", table="lift.wing")))
    assert p.wing_lift.Z_uq == 100.0


def test_params_are_frozen() -> None:
    p = load_vehicle_params()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.rigid_body = p.rigid_body  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.rigid_body.mass_kg = 1.0  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.added_mass.Y_vdot = 0.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        p.mass_matrix[0, 0] = 1.0


def test_replace_builds_new_mass_matrix() -> None:
    p = load_vehicle_params()
    q = dataclasses.replace(p, rigid_body=dataclasses.replace(p.rigid_body, mass_kg=200.0))
    assert q.mass_matrix[0, 0] == pytest.approx(200.0 - p.added_mass.X_udot, abs=1e-12)
    assert p.mass_matrix[0, 0] == pytest.approx(97.92 - p.added_mass.X_udot, abs=1e-12)


def test_derived_actuator_limits() -> None:
    p = load_vehicle_params()
    assert p.x_g_max_m == pytest.approx(7.388 * 0.2 / 97.92, rel=1e-15)
    assert p.y_g_max_m == pytest.approx(2 * 5.554 * 0.0626 * math.sin(0.53) / 97.92, rel=1e-15)
