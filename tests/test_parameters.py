"""The parameter table over the gains: names, values, validated changes, the overlay file and
gains swapped into a running controller."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from auv_core.config import POS, flag, num, vec
from auv_core.trajectories import scenario_reference
from controller_service import gains as gains_module
from controller_service import parameters
from controller_service.controller import Controller
from controller_service.gains import METHODS, Gains, GainsError, gains_from_dict, load_gains
from controller_service.nominal import load_nominal_model
from controller_service.parameters import (
    ID_PATTERN,
    IDS,
    INT32,
    PARAMS,
    REAL32,
    SECTIONS,
    ParamError,
    ParamTable,
    _build,
    default_doc_path,
    needs_rebuild,
    overlay_toml,
    parameters_markdown,
    write_gains_overlay,
)
from oracle.controller import OracleController

GAINS = load_gains()
NOMINAL = load_nominal_model()
DT = 0.01


def _leaves(gains: Gains) -> dict[tuple[str, str, int | None], Any]:
    """Every scalar of the gains, keyed (section, field, element or None)."""
    out: dict[tuple[str, str, int | None], Any] = {}
    for name in SECTIONS:
        section = getattr(gains, name)
        for f in fields(section):
            v = getattr(section, f.name)
            if isinstance(v, tuple):
                out.update({(name, f.name, i): x for i, x in enumerate(v)})
            else:
                out[(name, f.name, None)] = v
    return out


def test_ids_fit_param_id_and_are_unique() -> None:
    assert all(len(pid) <= 16 and ID_PATTERN.fullmatch(pid) for pid in IDS)
    assert len(set(IDS)) == len(IDS)
    assert ParamTable.from_gains(GAINS).ids == IDS  # a stable order: param_index


def test_every_gains_leaf_is_one_parameter() -> None:
    covered = Counter((p.section, p.field, p.index) for p in PARAMS)
    assert set(covered) == set(_leaves(GAINS))
    assert max(covered.values()) == 1
    assert len(IDS) == 163  # 138 for the paper's methods, 23 for the REMUS-class baseline, 2 for
    # the low-battery failsafe (BAT_LOW_THR, BAT_CRIT_THR)


def test_a_field_without_a_parameter_key_fails_at_import() -> None:
    @dataclass(frozen=True)
    class Undeclared:
        named: float = num(POS, key="NAMED", hi=1.0, text="a declared gain")
        bare: float = num(POS)

    with pytest.raises(TypeError, match=r"gains\.py: kinematic\.bare has no parameter key"):
        _build({"kinematic": Undeclared})


@pytest.mark.parametrize(
    ("make", "reason"),
    [
        (lambda: num(POS, key="K", text="a gain"), "hi= .* is required"),
        (lambda: num(POS, key="K", hi=1.0), "text= .* is required"),
        (lambda: vec(6, POS, key="K", hi=1.0, text="a gain"), "on= must be 'eta' or 'nu'"),
        (lambda: vec(3, POS, key="K", hi=1.0, text="a gain", on="nu"), "on= must be"),
        (lambda: num(POS, hi=1.0), "needs its key="),
        (lambda: flag(text="a flag"), "needs its key="),
    ],
)
def test_an_incomplete_declaration_fails_where_it_is_made(make: Any, reason: str) -> None:
    with pytest.raises(TypeError, match=reason):
        make()


@pytest.mark.parametrize(
    ("pid", "path"),
    [
        ("KIN_KETA_THETA", ("kinematic", "kappa_eta", 4)),  # eta-space vector: DOF theta
        ("FNT_X1_R", ("fontsm", "X1", 5)),  # nu-space vector: DOF r
        ("ADP_PHI_2", ("adaptive", "phi", 2)),  # 3-vector: k
        ("GDN_ILIM_Z", ("guidance", "integral_limit", 2)),
        ("M2_GAMMA1", ("method2", "gamma1", None)),
        ("M3_BLAYER", ("method3", "boundary_layer", None)),
        ("GDN_MODE", ("guidance", "mode", None)),
        ("RMS_KPSI", ("remus", "k_psi", None)),
        ("RMS_DELTA", ("remus", "lookahead_m", None)),
    ],
)
def test_naming_scheme(pid: str, path: tuple[str, str, int | None]) -> None:
    p = ParamTable(GAINS).spec(pid)
    assert (p.section, p.field, p.index) == path


def test_types_are_the_mavlink_ones() -> None:
    assert (REAL32, INT32) == (mavlink.MAV_PARAM_TYPE_REAL32, mavlink.MAV_PARAM_TYPE_INT32)
    table = ParamTable(GAINS)
    leaves = _leaves(GAINS)
    for p in PARAMS:
        raw = leaves[(p.section, p.field, p.index)]
        expected = REAL32 if isinstance(raw, float) else INT32
        assert table.type_of(p.id) == expected, p.id


def test_value_matches_the_gains() -> None:
    table = ParamTable(GAINS)
    leaves = _leaves(GAINS)
    for p in PARAMS:
        raw = leaves[(p.section, p.field, p.index)]
        want = float(p.options.index(raw)) if p.options else float(raw)
        assert table.value(p.id) == want, p.id
    assert table.value("GDN_MODE") == 0.0  # velocity
    assert table.value("GDN_ANTIWINDUP") == 1.0
    assert table.value("FNT_ALPHA") == 0.5
    assert table.value("RCH_X4_P") == 4.0


def _new_value(table: ParamTable, pid: str) -> float:
    p, cur = table.spec(pid), table.value(pid)
    if p.type == INT32:
        return 1.0 - cur
    return cur / 2.0 if cur > 0.0 else p.hi / 10.0


@pytest.mark.parametrize("pid", IDS)
def test_set_returns_new_gains_with_exactly_that_change(pid: str) -> None:
    table = ParamTable(GAINS)
    value = _new_value(table, pid)
    new = table.set(pid, value)
    assert table.gains is GAINS and load_gains() == GAINS  # nothing changed in place
    assert ParamTable(new).value(pid) == value
    p = table.spec(pid)
    before, after = _leaves(GAINS), _leaves(new)
    changed = [k for k in before if before[k] != after[k]]
    assert changed == [(p.section, p.field, p.index)]
    assert "PARAM_SET" in new.source


@pytest.mark.parametrize(
    ("pid", "value", "reason"),
    [
        ("FNT_ALPHA", 1.0, "FNT_ALPHA = 1 not in (0, 1)"),
        ("FNT_ALPHA", 0.0, "FNT_ALPHA = 0 not in (0, 1)"),
        ("KIN_KETA_X", 0.0, "KIN_KETA_X = 0 not in (0, 10]"),
        ("KIN_KETA_X", 10.5, "KIN_KETA_X = 10.5 not in (0, 10]"),
        ("ADP_LAM0_0", -0.001, "ADP_LAM0_0 = -0.001 not in [0, 10000]"),
        ("GDN_THETAMAX", 1.6, "GDN_THETAMAX = 1.6 not in (0, 1.5]"),
        ("RCH_X3_U", math.nan, "RCH_X3_U: nan is not finite"),
        ("RCH_X3_U", -math.inf, "RCH_X3_U: -inf is not finite"),
        ("NO_SUCH_PARAM", 1.0, "unknown parameter NO_SUCH_PARAM"),
        ("GDN_ANTIWINDUP", 0.5, "GDN_ANTIWINDUP: 0.5 is not an integer"),
        ("GDN_MODE", 2.0, "GDN_MODE = 2 not in [0, 1]"),
        ("GDN_MODE", -1.0, "GDN_MODE = -1 not in [0, 1]"),
        ("GDN_UMIN", 2.0, "GDN_UMIN must not exceed GDN_UMAX"),  # the cross-check
        ("GDN_UMAX", 0.0, "GDN_UMAX = 0 not in (0, 5]"),
    ],
)
def test_refusals_keep_the_gains_and_say_why(pid: str, value: float, reason: str) -> None:
    table = ParamTable(GAINS)
    with pytest.raises(ParamError) as info:
        table.set(pid, value)
    assert str(info.value) == reason
    assert len(reason) <= 50  # fits a STATUSTEXT
    assert table.gains is GAINS and load_gains() == GAINS


def test_cross_check_holds_after_a_change_of_the_other_bound() -> None:
    table = ParamTable(GAINS)
    table.gains = table.set("GDN_UMIN", 1.0)
    with pytest.raises(ParamError, match="GDN_UMIN must not exceed GDN_UMAX"):
        table.set("GDN_UMAX", 0.5)
    assert table.set("GDN_UMAX", 1.0).guidance.u_max_m_s == 1.0  # equal bounds are fine


@pytest.mark.parametrize(
    ("changes", "keys", "text"),
    [
        ({("guidance", "u_min_m_s"): 3.0}, (("guidance", "u_min_m_s"), ("guidance", "u_max_m_s")),
         "guidance.u_min_m_s must not exceed guidance.u_max_m_s"),
        ({("fontsm", "alpha"): 1.0}, (("fontsm", "alpha"),),
         "fontsm.alpha = 1.0 must be in (0, 1)"),
        ({("guidance", "pitch_hold_fraction"): 0.7, ("guidance", "pitch_accel_fraction"): 0.7},
         (("guidance", "pitch_hold_fraction"), ("guidance", "pitch_accel_fraction")),
         "guidance.pitch_hold_fraction + guidance.pitch_accel_fraction must not exceed 1"),
    ],
)  # fmt: skip
def test_cross_check_errors_carry_the_fields_they_are_about(
    changes: dict[tuple[str, str], float], keys: tuple[tuple[str, str], ...], text: str
) -> None:
    data = gains_module.gains_table(GAINS)
    for (section, name), value in changes.items():
        data[section][name] = value
    with pytest.raises(GainsError) as info:
        gains_from_dict(data, source="x.toml")
    assert str(info.value) == f"x.toml: {text}"  # the file's message, as before
    assert info.value.keys == keys  # and the fields as data, for the parameter ids
    assert info.value.template.format(*(f"{s}.{f}" for s, f in keys)) == text


def test_needs_rebuild_only_for_alpha_and_mode() -> None:
    table = ParamTable(GAINS)
    assert needs_rebuild(GAINS, table.set("FNT_ALPHA", 0.6))
    assert needs_rebuild(GAINS, table.set("GDN_MODE", 1.0))
    assert not needs_rebuild(GAINS, table.set("FNT_X1_U", 2.0))
    assert not needs_rebuild(GAINS, table.set("GDN_ANTIWINDUP", 0.0))
    assert not needs_rebuild(GAINS, GAINS)


def test_overlay_round_trips_through_load_gains(tmp_path: Path) -> None:
    table = ParamTable(GAINS)
    changes = [("FNT_X1_U", 2.25), ("RCH_DELTA", 0.03), ("GDN_MODE", 1.0), ("M1_MSCALE", 1.0),
               ("KIN_KETA_THETA", 0.7), ("ADP_LAM0_2", 1e-5)]  # fmt: skip
    for pid, value in changes:
        table.gains = table.set(pid, value)
    path = write_gains_overlay(tmp_path / "gains_params.toml", table.gains)
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# Written by the MAVLink parameter protocol")
    body = [ln for ln in text.splitlines() if ln and not ln.startswith("#")]
    assert body[0] == 'extends = "default"'
    keys = [ln.split(" = ")[0] for ln in body if " = " in ln][1:]
    assert sorted(keys) == sorted(["X1", "delta_s", "mode", "scale_by_mass", "kappa_eta", "lam0"])
    back = load_gains(path)
    assert replace(back, source=table.gains.source) == table.gains
    assert back.guidance.mode == "literal" and back.reaching.delta_s == 0.03
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gains_params.toml"]  # no temp left


def test_overlays_never_read_a_gains_file(monkeypatch: pytest.MonkeyPatch) -> None:
    table = ParamTable(GAINS)

    def no_read(*_: Any) -> Gains:
        raise AssertionError("overlay_toml read a gains file")

    monkeypatch.setattr(gains_module, "_read", no_read)
    for value in (2.0, 2.5, 3.0):  # as the node's PARAM_SET path does on each accepted change
        table.gains = table.set("FNT_X1_U", value)
        assert f"X1 = [{value!r}," in parameters.overlay_toml(table.gains)


def test_the_shipped_gains_are_the_declared_defaults_and_their_file_is_generated() -> None:
    assert GAINS is gains_module.shipped_gains() and GAINS.source == gains_module.SHIPPED
    for name, cls in SECTIONS.items():  # every field has its default on its declaration
        assert getattr(GAINS, name) == cls()
    path = gains_module.default_gains_path()
    assert path.read_text(encoding="utf-8") == parameters.shipped_gains_toml(), (
        "data/gains.toml is stale: run .venv/bin/python -m controller_service.parameters"
    )
    assert replace(load_gains(path), source=GAINS.source) == GAINS
    assert '# printed as a second "X2" in Table 1' in path.read_text(encoding="utf-8")


@pytest.mark.parametrize(
    ("declare", "text"),
    [
        (lambda: num(POS, key="K", text="k", hi=1.0, default=0.0), "must be positive"),
        (lambda: num(POS, key="K", text="k", hi=1.0, default=2.0), "above its bound"),
        (lambda: vec(3, POS, key="K", text="k", hi=1.0, default=(0.5, 0.5)), "list of 3"),
        (lambda: flag(key="K", text="k", default=1), "true or false"),
    ],
)
def test_a_default_is_checked_where_it_is_declared(declare: Any, text: str) -> None:
    with pytest.raises(TypeError, match=text):
        declare()


def test_overlay_of_the_defaults_changes_nothing(tmp_path: Path) -> None:
    assert [ln for ln in overlay_toml(GAINS).splitlines() if not ln.startswith("#")] == [
        'extends = "default"'
    ]
    back = load_gains(write_gains_overlay(tmp_path / "g.toml", GAINS))
    assert replace(back, source=GAINS.source) == GAINS


def test_doc_lists_every_parameter_and_is_current() -> None:
    text = parameters_markdown()
    assert all(f"| `{pid}` |" in text for pid in IDS)
    assert default_doc_path().read_text(encoding="utf-8") == text, (
        "docs/parameters.md is stale: run .venv/bin/python -m controller_service.parameters"
    )


# --- set_gains on a running controller ---------------------------------------------------


def _inputs(k: int) -> tuple[Any, np.ndarray, np.ndarray]:
    """A reference sample and a measured state near it, varying with step k."""
    t = 5.0 + k * DT
    ref = scenario_reference(2).sample(t)
    offset = np.array([0.5 * math.sin(t), 0.3 * math.cos(t), 0.2, 0.05 * math.sin(2 * t), 0.05,
                       0.1 * math.cos(t)])  # fmt: skip
    nu = np.array([1.0 + 0.1 * math.sin(t), 0.05, 0.02, 0.01, 0.02 * math.cos(t), 0.03])
    return ref, ref.eta_d + offset, nu


def _run(ctl: Controller | OracleController, ks: range) -> np.ndarray:
    rows = []
    for k in ks:
        out = ctl.step(*_inputs(k))
        rows.append(np.concatenate([out.command, out.tau, out.sliding, out.lam, out.nu_c]))
    return np.array(rows)


def _copy_state(src: Controller, dst: Controller) -> None:
    a, b = src.state, dst.state
    b.outer[:], b.frozen[:], b.integrals[:] = a.outer, a.frozen, a.integrals
    for x, y in ((a.d_alpha, b.d_alpha), (a.i_shaping, b.i_shaping), (a.i_lam, b.i_lam)):
        for name in ("_ring", "_hist", "_x0", "_meta"):
            getattr(y, name)[...] = getattr(x, name)


CHANGES = [
    ("aftfontsmc", "FNT_X1_U", 2.5), ("aftfontsmc", "RCH_X4_R", 6.0),
    ("aftfontsmc", "ADP_PHI_0", 0.3), ("aftfontsmc", "ADP_LAM0_1", 2.0),
    # An outer gain of the attitude rows would not show on these states: their heading and
    # pitch errors ask for more than the actuators can stop, so the envelope of the outer
    # loop (guidance.rate_bound) binds whatever kappa_eta is; the shares that set the
    # envelope do show, and so does a position gain.
    ("aftfontsmc", "KIN_KETA_Z", 2.0), ("aftfontsmc", "GDN_ANTIWINDUP", 0.0),
    ("aftfontsmc", "GDN_YACC", 0.6), ("aftfontsmc", "GDN_PACC", 0.2),
    ("method1", "M1_L4_U", 1.6), ("method2", "M2_L3_R", 2.4), ("method3", "M3_EPS", 3.0),
    ("method1", "M1_BLAYER", 5.0), ("method2", "M2_BLAYER", 5.0), ("method3", "M3_BLAYER", 5.0),
]  # fmt: skip


@pytest.mark.parametrize(("method", "pid", "value"), CHANGES)
def test_set_gains_acts_like_a_fresh_controller_in_the_same_state(
    method: str, pid: str, value: float
) -> None:
    new = ParamTable(GAINS).set(pid, value)
    live = Controller(method=method, gains=GAINS, model=NOMINAL, dt=DT)
    _run(live, range(50))
    fresh = Controller(method=method, gains=new, model=NOMINAL, dt=DT)
    unchanged = Controller(method=method, gains=GAINS, model=NOMINAL, dt=DT)
    _copy_state(live, fresh)
    _copy_state(live, unchanged)
    if not new.guidance.anti_windup:
        fresh.state.frozen[:] = 0.0  # the saturation mask is anti-windup state: none without it
    live.set_gains(new)
    assert live.gains is new
    after = _run(live, range(50, 60))
    np.testing.assert_array_equal(after, _run(fresh, range(50, 60)))
    assert np.max(np.abs(after - _run(unchanged, range(50, 60)))) > 1e-6  # it took effect


@pytest.mark.parametrize(("method", "pid", "value"), CHANGES)
def test_the_oracle_takes_new_gains_as_the_controller(method: str, pid: str, value: float) -> None:
    new = ParamTable(GAINS).set(pid, value)
    ctls = [cls(method=method, gains=GAINS, model=NOMINAL, dt=DT)
            for cls in (OracleController, Controller)]  # fmt: skip
    for ctl in ctls:
        _run(ctl, range(50))
        ctl.set_gains(new)
    ref, fast = (_run(ctl, range(50, 60)) for ctl in ctls)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("cls", [OracleController, Controller])
@pytest.mark.parametrize(("pid", "value"), [("FNT_ALPHA", 0.6), ("GDN_MODE", 1.0)])
def test_set_gains_refuses_what_needs_a_rebuild(
    cls: type[OracleController] | type[Controller], pid: str, value: float
) -> None:
    ctl = cls(method="aftfontsmc", gains=GAINS, model=NOMINAL, dt=DT)
    before = _run(ctl, range(5))
    with pytest.raises(ValueError, match="build a new controller"):
        ctl.set_gains(ParamTable(GAINS).set(pid, value))
    assert ctl.gains is GAINS
    twin = cls(method="aftfontsmc", gains=GAINS, model=NOMINAL, dt=DT)
    np.testing.assert_array_equal(before, _run(twin, range(5)))
    np.testing.assert_array_equal(_run(ctl, range(5, 8)), _run(twin, range(5, 8)))


def test_every_method_takes_new_gains() -> None:
    new = ParamTable(GAINS).set("ALC_UFLOOR", 0.8)
    for method in METHODS:
        ctl = Controller(method=method, gains=GAINS, model=NOMINAL, dt=DT)
        ctl.set_gains(new)
        assert ctl.gains.allocation.speed_floor_m_s == 0.8
