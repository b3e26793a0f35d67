"""Monte Carlo sweeps: spec expansion and validation, the start generators, the runner (the
numbers of reproduce, local and Dask alike, resume, failures, budgets) and `auv-ground sweep`.

Every closed-loop run here is short (60-100 s simulated, a few tenths of a CPU second); the
one 1000 s run is stopped by its wall-time budget long before the end.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
import os
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import auv_ground

import controller_service.gains as gains_config
from auv_core.kinematics import eta_dot
from auv_core.vehicle import ParameterError, load_vehicle_params
from controller_service.gains import load_gains
from controller_service.nominal import load_nominal_model, load_perturbation, perturbed
from ground_tools.studies import StudySpec, run_study
from ground_tools.sweep import runner
from ground_tools.sweep.setup import initial_state, parse_factors, parse_start, setup
from ground_tools.sweep.spec import (
    Point,
    SpecError,
    Sweep,
    initial_state_from,
    load_sweep,
    sweep_from_dict,
)

DATA = Path(__file__).parent / "data" / "sweep"
#: A guard against a hung child process (scaled), not a timing assertion.
CHILD_TIMEOUT_S = 600.0

DOF_TOTAL = {"x", "y", "z", "phi", "theta", "psi", "total"}
INPUTS = {"T_prop", "delta_R", "x_G", "y_G"}
ZERO6 = (0.0,) * 6
#: Both helices at t = 0 (x = R sin wt, y = R cos wt - c, z = v_z t): p = (0, R - c, 0) = (0, 5, 0),
#: v = (R w, 0, v_z), so the tangent has psi = 0, theta = -atan(v_z / (R w)), speed |v|.
#: Scenario 2: R = 100 m, w = 0.01 rad/s, c = 95 m; Scenario 1: R = 30 m, w = 0.04 rad/s, c = 25 m.
THETA2, SPEED2 = -math.atan2(0.1, 1.0), math.hypot(1.0, 0.1)
THETA1, SPEED1 = -math.atan2(0.1, 1.2), math.hypot(1.2, 0.1)


def _sweep(axes: dict[str, Any] | None = None, **settings: Any) -> Sweep:
    return sweep_from_dict({"sweep": settings, "axes": axes or {}}, source="test.toml", base=DATA)


def _spec_dict(name: str) -> dict[str, Any]:
    return tomllib.loads((DATA / name).read_text(encoding="utf-8"))


def _without_wall(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]


def _run(
    points: Any, out_dir: Path, stream: io.StringIO | None = None, **kwargs: Any
) -> tuple[list[dict[str, Any]], dict[str, Any], list[dict[str, Any]]]:
    """run_points on the local backend: (records, info, the records that ran, in order)."""
    ran: list[dict[str, Any]] = []
    records, info = runner.run_points(
        points, out_dir=out_dir, workers=2, progress=ran.append, stream=stream, **kwargs
    )
    return records, info, ran


# --- 1. expansion -------------------------------------------------------------------------


def test_the_sweep_is_the_product_of_its_axes() -> None:
    sweep = load_sweep(DATA / "axes.toml")
    points = sweep.points
    # method 2 x seed 3 x gains 2 x start 3 x current 2 x vehicle 1 x param 2 x draws 2
    assert len(points) == 2 * 3 * 2 * 3 * 2 * 1 * 2 * 2 == sweep.describe()["points"]
    combos = {(p.method, p.seed, p.gains, p.initial.label, p.current_n, p.vehicle, p.params,
               p.perturbation_draw) for p in points}  # fmt: skip
    assert len(combos) == len(points)  # every combination exactly once
    assert len({p.key for p in points}) == len(points)
    assert {p.method for p in points} == {"aftfontsmc", "method1"}
    assert sorted({p.seed for p in points}) == [1, 2, 3]
    assert {p.gains for p in points} == {"default", str((DATA / "tuned.toml").resolve())}
    assert {p.initial.label for p in points} == {"paper", "on_reference", "on_reference_depth+3m"}
    assert {p.current_n for p in points} == {(0.0, 0.0, 0.0), (0.2, 0.0, 0.0)}
    assert {p.vehicle for p in points} == {(("pitch_shifter.rate_max_m_s", 0.1),)}
    assert {p.params for p in points} == {(("KIN_KETA_THETA", 0.25),), (("KIN_KETA_THETA", 1.0),)}
    assert {p.perturbation_draw for p in points} == {0, 1}
    assert {(p.scenario, p.subcase, p.dt_s, p.duration_s, p.window_s) for p in points} == {
        (2, 1, 0.01, 120.0, 60.0)
    }


def test_seed_range_is_inclusive() -> None:
    assert [p.seed for p in _sweep({"seed": {"from": 3, "to": 6}}).points] == [3, 4, 5, 6]
    assert [p.seed for p in _sweep({"seed": {"from": 5, "to": 5}}).points] == [5]
    assert [p.seed for p in _sweep().points] == [1]  # no seed axis: seed 1, as reproduce


def test_sample_draws_distinct_points_reproducibly() -> None:
    data = _spec_dict("axes.toml")
    full = [p.key for p in sweep_from_dict(data, source="axes.toml", base=DATA).points]

    def points(seed: int) -> list[Point]:
        spec = {**data, "sweep": {**data["sweep"], "sample": 20, "sample_seed": seed}}
        return list(sweep_from_dict(spec, source="axes.toml", base=DATA).points)

    def sampled(seed: int) -> list[str]:
        return [p.key for p in points(seed)]

    first = sampled(1)
    # 20 combinations of the other axes, each with both methods (paired comparisons need it)
    assert len(first) == len(set(first)) == 40
    by_pair: dict[str, set[str]] = {}
    for p in points(1):
        by_pair.setdefault(p.pair, set()).add(p.method)
    assert len(by_pair) == 20 and all(m == {"aftfontsmc", "method1"} for m in by_pair.values())
    assert set(first) <= set(full)
    assert sampled(1) == first
    assert set(sampled(2)) != set(first)


START_CASES = [
    # (axes.initial_state entry, scenario, subcase, eta, nu)
    ("paper", 2, 1, (0.0, 0.0, 2.0, 0.0, 0.0, 0.0), ZERO6),
    ("paper", 1, 3, (0.0, 3.0, 2.0, 0.0, 0.0, 0.0), ZERO6),
    ("on_reference", 2, 1, (0.0, 5.0, 0.0, 0.0, THETA2, 0.0), ZERO6),
    ("on_reference_moving", 2, 1, (0.0, 5.0, 0.0, 0.0, THETA2, 0.0), (SPEED2, *ZERO6[1:])),
    ("on_reference_moving", 1, 2, (0.0, 5.0, 0.0, 0.0, THETA1, 0.0), (SPEED1, *ZERO6[1:])),
    ({"from": "reference", "depth_offset_m": 3}, 2, 1, (0.0, 5.0, 3.0, 0.0, THETA2, 0.0), ZERO6),
    ({"from": "paper", "depth_offset_m": -1.5}, 2, 1, (0.0, 0.0, 0.5, 0.0, 0.0, 0.0), ZERO6),
    ({"from": "reference", "heading_offset_deg": 180, "moving": True}, 2, 1,
     (0.0, 5.0, 0.0, 0.0, THETA2, math.pi), (SPEED2, *ZERO6[1:])),
    ({"from": "paper", "heading_offset_deg": 270}, 2, 1,
     (0.0, 0.0, 2.0, 0.0, 0.0, -0.5 * math.pi), ZERO6),
    ({"from": "paper", "heading_offset_deg": -540}, 2, 1,
     (0.0, 0.0, 2.0, 0.0, 0.0, math.pi), ZERO6),
    ({"paper_subcase": 2}, 2, 1, (0.0, 7.0, 2.0, 0.0, 0.0, 0.0), ZERO6),
    ({"paper_subcase": 4, "depth_offset_m": 1}, 1, 1, (0.0, 9.0, 2.0, 0.0, 0.0, 0.0), ZERO6),
    ({"label": "mine", "eta": [1, 2, 3, 0.1, 0.2, 0.3], "nu": [0.5, 0, 0, 0, 0, 0.01]}, 2, 1,
     (1.0, 2.0, 3.0, 0.1, 0.2, 0.3), (0.5, 0.0, 0.0, 0.0, 0.0, 0.01)),
    ({"eta": [4, 0, 1, 0, 0, -1]}, 1, 4, (4.0, 0.0, 1.0, 0.0, 0.0, -1.0), ZERO6),
]  # fmt: skip


@pytest.mark.parametrize(("entry", "scenario", "subcase", "eta", "nu"), START_CASES)
def test_start_generators_give_the_expected_state(
    entry: Any, scenario: int, subcase: int, eta: tuple[float, ...], nu: tuple[float, ...]
) -> None:
    (point,) = _sweep({"initial_state": [entry], "subcase": [subcase]}, scenario=scenario).points
    state = initial_state(point.initial, point.scenario, point.subcase)
    np.testing.assert_allclose(state.eta[0:5], eta[0:5], rtol=0.0, atol=1e-12)
    # Heading wraps to [-pi, pi]; at exactly +-pi either sign is the same heading.
    assert -math.pi <= state.eta[5] <= math.pi
    assert math.remainder(state.eta[5] - eta[5], 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(state.nu, nu, rtol=0.0, atol=1e-12)
    assert runner.flat_axes(point)["initial_state"] == [float(v) for v in (*state.eta, *state.nu)]


def test_moving_start_moves_with_the_reference() -> None:
    (point,) = _sweep({"initial_state": ["on_reference_moving"]}).points
    state = initial_state(point.initial, point.scenario, point.subcase)
    # v_n = J(eta) nu of the start is the helix velocity (R w, 0, v_z) at t = 0.
    np.testing.assert_allclose(eta_dot(state.eta, state.nu)[0:3], (1.0, 0.0, 0.1), atol=1e-12)


def test_command_line_starts_and_factors() -> None:
    table = '{from = "reference", heading_offset_deg = 180, moving = true}'
    from_spec = {"from": "reference", "heading_offset_deg": 180, "moving": True}
    assert parse_start(table) == initial_state_from(from_spec, "w", "s")
    assert parse_start(" on_reference_moving ").moving is True
    assert parse_start("paper").origin == "paper"
    assert parse_factors("mass=1.2, damping=0.8") == (("mass", 1.2), ("damping", 0.8))
    assert parse_factors("") == ()
    for bad in ("upside_down", "{from = ", "{from = 'nowhere'}"):
        with pytest.raises(SpecError, match="initial"):
            parse_start(bad)
    for bad, named in (("mass=20", "mass"), ("inertia=1.1", "inertia"), ("bg=x", "'x'")):
        with pytest.raises(SpecError, match=named):
            parse_factors(bad)


def test_perturbation_draws_are_shared_by_the_methods_and_reproducible() -> None:
    pert = {"draws": 4, "seed": 7, "mass": [0.8, 1.2], "bg": [0.5, 2.0]}
    axes = {"method": ["aftfontsmc", "method1", "method2"], "perturbation": pert}
    points = _sweep(axes).points
    assert len(points) == 12
    by_draw: dict[int | None, list[Point]] = {}
    for p in points:
        by_draw.setdefault(p.perturbation_draw, []).append(p)
    assert sorted(by_draw, key=str) == [0, 1, 2, 3]
    for group in by_draw.values():
        assert sorted(p.method for p in group) == ["aftfontsmc", "method1", "method2"]
        assert len({p.perturbation for p in group}) == 1  # one draw for every method
        assert len({p.pair for p in group}) == 1
        factors = dict(group[0].perturbation)
        assert list(factors) == ["mass", "bg"]
        assert 0.8 <= factors["mass"] <= 1.2 and 0.5 <= factors["bg"] <= 2.0
    assert len({p.perturbation for p in points}) == 4  # the draws differ from each other
    assert len({p.pair for p in points}) == 4

    assert [p.perturbation for p in _sweep(axes).points] == [p.perturbation for p in points]
    # A draw is keyed by (seed, draw) only: asking for more draws keeps the first four.
    more = _sweep({**axes, "perturbation": {**pert, "draws": 6}}).points
    first_four = {(p.perturbation_draw, p.perturbation) for p in more
                  if p.perturbation_draw is not None and p.perturbation_draw < 4}  # fmt: skip
    assert first_four == {(p.perturbation_draw, p.perturbation) for p in points}
    reseeded = _sweep({**axes, "perturbation": {**pert, "seed": 8}}).points
    assert not {p.perturbation for p in reseeded} & {p.perturbation for p in points}

    listed = _sweep({"perturbation": [{"mass": 1.1}, {"damping": 0.9, "bg": 1.5}]}).points
    assert [(p.perturbation_draw, p.perturbation) for p in listed] == [
        (0, (("mass", 1.1),)), (1, (("damping", 0.9), ("bg", 1.5)))]  # fmt: skip


def test_setup_applies_a_point_to_the_plant_the_model_and_the_gains() -> None:
    axes = {"vehicle": {"pitch_shifter.rate_max_m_s": [0.05]}, "param": {"KIN_KETA_THETA": [0.25]},
            "perturbation": [{"mass": 1.2, "damping": 0.5, "bg": 2.0}]}  # fmt: skip
    (point,) = _sweep(axes).points
    parts = setup(point)
    shipped, nominal, gains = load_vehicle_params(), load_nominal_model(), load_gains()
    assert parts["plant_params"].pitch_shifter.rate_max_m_s == 0.05
    assert parts["plant_params"].rigid_body == shipped.rigid_body  # model errors: not the plant's
    rb, rb0 = parts["model"].rigid_body, nominal.rigid_body
    for name in ("mass_kg", "buoyancy_N", "Ixx_kg_m2", "Iyy_kg_m2", "Izz_kg_m2"):
        assert getattr(rb, name) == pytest.approx(1.2 * getattr(rb0, name))
    trim, trim0 = rb.buoyancy_N / rb.mass_kg, rb0.buoyancy_N / rb0.mass_kg
    assert trim == pytest.approx(trim0)  # still as trimmed as the shipped model
    z_b = rb0.r_b_m[2]
    assert rb.r_g_m[2] - z_b == pytest.approx(2.0 * (rb0.r_g_m[2] - z_b))
    for section in ("linear", "quadratic"):
        got, ref = dataclasses.asdict(getattr(parts["model"], section)), dataclasses.asdict(
            getattr(nominal, section))  # fmt: skip
        assert got == pytest.approx({k: 0.5 * v for k, v in ref.items()})
    assert parts["model"].added_mass == nominal.added_mass  # no factor: untouched
    kappa = list(gains.kinematic.kappa_eta)
    kappa[4] = 0.25
    assert parts["gains"].kinematic.kappa_eta == tuple(kappa)


def test_a_vehicle_axis_sets_one_element_of_a_vector_and_refuses_an_unstable_vehicle() -> None:
    """``rigid_body.r_g_m[2]``, the CG's depth (so BG = z_G - z_B), for the plant and the
    controller's model; a CG above the CB is a point that fails with the reason, not a run."""
    shipped = load_vehicle_params()
    z_b = shipped.rigid_body.r_b_m[2]
    points = _sweep({"vehicle": {"rigid_body.r_g_m[2]": [z_b + 0.03, z_b - 0.01]}}).points
    parts = setup(points[0])
    rb = parts["plant_params"].rigid_body
    assert rb.r_g_m[2] - rb.r_b_m[2] == pytest.approx(0.03)
    assert rb.r_g_m[:2] == shipped.rigid_body.r_g_m[:2]
    # The model is the plant with the shipped nominal errors, as for every point.
    assert parts["model"] == perturbed(parts["plant_params"], load_perturbation())
    with pytest.raises(ParameterError, match="statically stable"):
        setup(points[1])


def test_keys_are_stable_and_pairs_match_across_methods() -> None:
    points = load_sweep(DATA / "axes.toml").points
    assert [p.key for p in load_sweep(DATA / "axes.toml").points] == [p.key for p in points]
    for p in points[::17]:  # a point reaches its worker as JSON, and keeps its identity
        back = Point.from_dict(json.loads(json.dumps(p.to_dict())))
        assert back == p and back.key == p.key and back.pair == p.pair
    p0 = points[0]
    assert dataclasses.replace(p0, budget_s=1.0).key == p0.key  # the budget is not the run
    assert dataclasses.replace(p0, window_s=30.0).key != p0.key

    by_pair: dict[str, list[Point]] = {}
    for p in points:
        by_pair.setdefault(p.pair, []).append(p)
    assert len(by_pair) == len(points) // 2
    for a, b in by_pair.values():
        assert {a.method, b.method} == {"aftfontsmc", "method1"}
        assert dataclasses.replace(a, method="-") == dataclasses.replace(b, method="-")
    other_seeds = [p for p in points if p.seed != p0.seed and dataclasses.replace(p, seed=0)
                   == dataclasses.replace(p0, seed=0)]  # fmt: skip
    assert len(other_seeds) == 2
    assert p0.pair not in {p.pair for p in other_seeds}


def test_an_edited_gains_file_changes_the_keys(tmp_path: Path) -> None:
    tuned = tmp_path / "tuned.toml"
    tuned.write_text((DATA / "tuned.toml").read_text(encoding="utf-8"), encoding="utf-8")
    spec = {"axes": {"gains": ["default", "tuned.toml"]}}
    before = sweep_from_dict(spec, source="s.toml", base=tmp_path).points
    tuned.write_text(tuned.read_text(encoding="utf-8").replace("m2 = 5.0", "m2 = 7.0"),
                     encoding="utf-8")  # fmt: skip
    after = sweep_from_dict(spec, source="s.toml", base=tmp_path).points
    assert load_gains(tuned).fontsm.m2 == 7.0
    assert after[0].key == before[0].key  # the default gains did not change
    assert after[1].key != before[1].key


def test_editing_the_shipped_gains_changes_the_keys_of_an_overlay(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "tuned.toml").write_text((DATA / "tuned.toml").read_text(encoding="utf-8"),
                                         encoding="utf-8")  # fmt: skip
    spec = {"axes": {"gains": ["default", "tuned.toml"]}}
    before = sweep_from_dict(spec, source="s.toml", base=tmp_path).points
    shipped = gains_config.shipped_gains()
    p1 = shipped.fontsm.p1
    edited = replace(shipped, fontsm=replace(shipped.fontsm, p1=p1 + 2.0))  # a new declaration
    monkeypatch.setattr(gains_config, "shipped_gains", lambda: edited)
    assert load_gains(tmp_path / "tuned.toml").fontsm.p1 == p1 + 2.0  # the edit reaches it
    after = sweep_from_dict(spec, source="s.toml", base=tmp_path).points
    assert after[0].key != before[0].key
    assert after[1].key != before[1].key  # the overlay's runs are new runs too


# --- 2. bad specs -------------------------------------------------------------------------

BAD_SPECS = [
    # (spec, what the message must name besides the file)
    ({"axes": {"colour": ["red"]}}, ["axes.colour"]),
    ({"axes": {"method": ["aftfontsmc", "pid"]}}, ["axes.method", "'pid'"]),
    ({"axes": {"param": {"KIN_NOPE": [1.0]}}}, ["axes.param", "KIN_NOPE"]),
    ({"axes": {"param": {"GDN_UMAX": [1.0, 1e9]}}}, ["axes.param", "GDN_UMAX"]),
    ({"axes": {"vehicle": {"pitch_shifter.nope_m_s": [0.1]}}}, ["axes.vehicle", "nope_m_s"]),
    ({"axes": {"vehicle": {"keel.depth_m": [1.0]}}}, ["axes.vehicle", "keel.depth_m"]),
    # a vector field cannot take one value of an axis, only an element of it
    ({"axes": {"vehicle": {"rigid_body.r_g_m": [0.01]}}}, ["axes.vehicle", "r_g_m"]),
    ({"axes": {"vehicle": {"rigid_body.r_g_m[3]": [0.01]}}}, ["axes.vehicle", "no [3]"]),
    ({"axes": {"vehicle": {"rigid_body.mass_kg[0]": [97.0]}}}, ["axes.vehicle", "mass_kg[0]"]),
    ({"axes": {"vehicle": {"rigid_body.mass_kg": [-97.0]}}}, ["axes.vehicle.rigid_body.mass_kg",
                                                            "positive"]),
    ({"sweep": {"duration_s": -100.0}}, ["sweep.duration_s"]),
    ({"sweep": {"dt_s": 0}}, ["sweep.dt_s"]),
    ({"sweep": {"scenario": 3}}, ["sweep.scenario"]),
    ({"sweep": {"scenario": True}}, ["sweep.scenario"]),
    ({"sweep": {"budget": 10}}, ["sweep.budget"]),
    ({"sweep": {"sample": -1}}, ["sweep.sample"]),
    ({"runs": {}}, ["[runs]"]),
    ({"axes": {"perturbation": {"draws": 3, "mass": [0.05, 1.0]}}}, ["axes.perturbation.mass"]),
    ({"axes": {"perturbation": [{"damping": 11.0}]}}, ["axes.perturbation[0].damping"]),
    ({"axes": {"perturbation": {"draws": 2, "inertia": [0.9, 1.1]}}}, ["'inertia'"]),
    ({"axes": {"perturbation": {"draws": 0, "mass": [0.9, 1.1]}}}, ["axes.perturbation.draws"]),
    ({"axes": {"perturbation": {"draws": 2, "bg": [1.2, 0.8]}}}, ["axes.perturbation.bg"]),
    ({"axes": {"subcase": [2]}}, ["axes.subcase", "Scenario 2"]),
    ({"sweep": {"scenario": 1}, "axes": {"subcase": [5]}}, ["axes.subcase"]),
    ({"axes": {"initial_state": ["paper", {"label": "paper", "eta": [0, 0, 1, 0, 0, 0]}]}},
     ["axes.initial_state", "label"]),
    ({"axes": {"initial_state": ["upside_down"]}}, ["axes.initial_state[0]", "upside_down"]),
    ({"axes": {"initial_state": [{"eta": [0, 0, 1, 0, 1.55, 0]}]}},
     ["axes.initial_state[0].eta", "pitch"]),
    ({"axes": {"initial_state": [{"eta": [0, 0, 1], "nu": [0] * 6}]}},
     ["axes.initial_state[0].eta"]),
    ({"axes": {"initial_state": [{"from": "reference", "depth": 3}]}}, ["'depth'"]),
    ({"axes": {"initial_state": [{"paper_subcase": 5}]}}, ["axes.initial_state[0].paper_subcase"]),
    ({"axes": {"seed": {"from": 5, "to": 2}}}, ["axes.seed"]),
    ({"axes": {"seed": [1, -1]}}, ["axes.seed"]),
    ({"axes": {"seed": [1, 1]}}, ["repeat"]),
    ({"axes": {"method": []}}, ["axes.method"]),
    ({"axes": {"current_n": [[0.1, 0]]}}, ["axes.current_n"]),
    ({"axes": {"gains": [3]}}, ["axes.gains"]),
]  # fmt: skip


def _case_id(case: Any) -> str:
    """A readable test id: the most specific thing the message must name."""
    values: Any = getattr(case, "values", case)  # a pytest.param, or a plain tuple
    return str(values[1][-1])


@pytest.mark.parametrize(("data", "named"), BAD_SPECS, ids=[_case_id(c) for c in BAD_SPECS])
def test_bad_specs_raise_a_spec_error_naming_the_key(
    data: dict[str, Any], named: list[str]
) -> None:
    with pytest.raises(SpecError) as info:
        sweep_from_dict(data, source="bad.toml", base=DATA)
    message = str(info.value)
    assert "bad.toml" in message
    for word in named:
        assert word in message


def test_unreadable_specs_and_gains_files(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="cannot read"):
        load_sweep(tmp_path / "missing.toml")
    broken = tmp_path / "broken.toml"
    broken.write_text("[axes\nmethod = 1\n", encoding="utf-8")
    with pytest.raises(SpecError, match=r"broken\.toml: not valid TOML"):
        load_sweep(broken)
    # A missing gains file fails at load, before any run (a GainsError: a ValueError as well).
    with pytest.raises(ValueError, match=r"nowhere\.toml"):
        sweep_from_dict({"axes": {"gains": ["nowhere.toml"]}}, source="s.toml", base=tmp_path)


@pytest.mark.parametrize(
    ("text", "extra", "named"),
    [
        ('[axes]\ncolour = ["red"]\n', [], ["bad.toml", "axes.colour"]),
        ("[axes.param]\nGDN_UMAX = [1e9]\n", [], ["bad.toml", "axes.param", "GDN_UMAX"]),
        ("[sweep]\nduration_s = 60.0\n", ["--budget", "0"], ["--budget"]),
    ],
)
def test_cli_rejects_a_bad_spec(
    tmp_path: Path, text: str, extra: list[str], named: list[str]
) -> None:
    spec = tmp_path / "bad.toml"
    spec.write_text(text, encoding="utf-8")
    proc = auv_ground(
        "sweep",
        str(spec),
        "--out",
        str(tmp_path / "out"),
        *extra,
        cwd=tmp_path,
        timeout=CHILD_TIMEOUT_S,
    )
    assert proc.returncode == 2, proc.stderr
    assert "auv-ground: error:" in proc.stderr
    for word in named:
        assert word in proc.stderr
    assert not (tmp_path / "out").exists()  # nothing ran


# --- 3. the code path of reproduce -----------------------------------------------------------


def test_a_point_gives_the_numbers_of_reproduce() -> None:
    methods = ("aftfontsmc", "method2")
    study = run_study(StudySpec(scenario=2, methods=methods, duration_s=100.0, dt_s=0.01, seed=1),
                      plant_params=load_vehicle_params(), gains=load_gains(),
                      model=load_nominal_model())  # fmt: skip
    sweep = _sweep({"method": list(methods), "seed": [1, 2], "initial_state": ["paper"]},
                   scenario=2, duration_s=100.0)  # fmt: skip
    by_seed = {(p.method, p.seed): runner.run_point(p.to_dict()) for p in sweep.points}
    for run in study["runs"]:
        rec = by_seed[(run["method"], 1)]
        assert rec["error"] is None
        assert rec["mae"] == run["mae"]
        assert rec["mse"] == run["mse"]
        assert rec["input_total_variation"] == run["input_total_variation"]
        assert rec["final_position_error_m"] == run["final_position_error_m"]
        # and the seed reaches eq. 58's random term
        assert by_seed[(run["method"], 2)]["mae"] != run["mae"]


def test_scenario1_subcases_give_the_numbers_of_reproduce() -> None:
    study = run_study(StudySpec(scenario=1, methods=("aftfontsmc",), duration_s=60.0, dt_s=0.01,
                                seed=1),
                      plant_params=load_vehicle_params(), gains=load_gains(),
                      model=load_nominal_model())  # fmt: skip
    sweep = _sweep({"subcase": [1, 2, 3, 4]}, scenario=1, duration_s=60.0)
    records = [runner.run_point(p.to_dict()) for p in sweep.points]
    assert [r["subcase"] for r in records] == [r["subcase"] for r in study["runs"]] == [1, 2, 3, 4]
    for rec, run in zip(records, study["runs"], strict=True):
        assert (rec["mae"], rec["mse"]) == (run["mae"], run["mse"])


# --- 5. resume ------------------------------------------------------------------------------


def test_resume_runs_only_what_is_missing_or_damaged(tmp_path: Path) -> None:
    axes = {"method": ["aftfontsmc", "method1"], "seed": [1, 2, 3]}
    points = _sweep(axes, duration_s=60.0).points
    store = tmp_path / "points"
    first, info, ran = _run(points, tmp_path)
    assert (info["points_run"], info["points_skipped"]) == (6, 0)
    assert sorted(r["key"] for r in ran) == sorted(p.key for p in points)
    assert [r["key"] for r in first] == [p.key for p in points]  # in the points' order
    assert sorted(f.stem for f in store.glob("*.json")) == sorted(p.key for p in points)
    for rec in first:
        assert rec["error"] is None
        assert json.loads((store / f"{rec['key']}.json").read_text(encoding="utf-8")) == rec

    gone = [points[1].key, points[4].key]
    for key in gone:
        (store / f"{key}.json").unlink()
    log = io.StringIO()
    second, info, ran = _run(points, tmp_path, stream=log)
    assert (info["points_run"], info["points_skipped"]) == (2, 4)
    assert sorted(r["key"] for r in ran) == sorted(gone)
    assert "resuming: 4 of 6 points" in log.getvalue()
    assert _without_wall(second) == _without_wall(first)

    truncated = store / f"{points[2].key}.json"
    text = truncated.read_text(encoding="utf-8")
    truncated.write_text(text[: len(text) // 2], encoding="utf-8")
    # A file that holds another point's record is not taken for this point either.
    other = (store / f"{points[0].key}.json").read_text(encoding="utf-8")
    (store / f"{points[3].key}.json").write_text(other, encoding="utf-8")
    third, info, ran = _run(points, tmp_path)
    assert info["points_run"] == 2
    assert sorted(r["key"] for r in ran) == sorted([points[2].key, points[3].key])
    assert _without_wall(third) == _without_wall(first)
    assert json.loads(truncated.read_text(encoding="utf-8")) == third[2]

    fourth, info, ran = _run(points, tmp_path)
    assert (info["points_run"], info["points_skipped"], ran) == (0, 6, [])
    assert fourth == third


# --- 6. failures and budgets -------------------------------------------------------------------


def test_a_failing_point_is_recorded_and_the_others_complete(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    points = _sweep({"seed": [1, 2, 3, 4]}, duration_s=60.0).points
    original = runner._metrics_of

    def flaky(point: Point, wall0: float) -> dict[str, Any]:
        if point.seed == 3:
            raise RuntimeError("injected failure of seed 3")
        return original(point, wall0)

    # The local backend forks its workers after this, so they run the patched function.
    monkeypatch.setattr(runner, "_metrics_of", flaky)
    records, info, _ = _run(points, tmp_path)
    assert info["points_run"] == 4
    assert [r["seed"] for r in records] == [1, 2, 3, 4]
    bad = records[2]
    assert "RuntimeError: injected failure of seed 3" in bad["error"]
    assert bad["settled"] is None and bad["timed_out"] is False
    assert "mae" not in bad and "injected failure of seed 3" in bad["traceback"]
    assert bad["key"] == points[2].key and bad["pair"] == points[2].pair
    for rec in records[:2] + records[3:]:
        assert rec["error"] is None and rec["timed_out"] is False
        assert isinstance(rec["settled"], bool)
        assert set(rec["mae"]) == DOF_TOTAL and math.isfinite(rec["mae"]["total"])
    stored = json.loads((tmp_path / "points" / f"{bad['key']}.json").read_text(encoding="utf-8"))
    assert stored["error"] == bad["error"]

    monkeypatch.setattr(runner, "_metrics_of", original)
    again, info, ran = _run(points, tmp_path)  # a plain rerun keeps the stored failure
    assert (info["points_run"], ran) == (0, [])
    assert again[2]["error"] == bad["error"]
    retried, info, ran = _run(points, tmp_path, retry_failed=True)
    assert info["points_run"] == 1 and [r["key"] for r in ran] == [bad["key"]]
    assert all(r["error"] is None for r in retried)
    assert isinstance(retried[2]["settled"], bool) and math.isfinite(retried[2]["mae"]["total"])
    assert retried[:2] + retried[3:] == records[:2] + records[3:]  # loaded, not rerun


def test_a_point_over_its_wall_time_budget_is_stopped() -> None:
    (point,) = _sweep(duration_s=1000.0).points
    rec = runner.run_point(dataclasses.replace(point, budget_s=0.05).to_dict())
    assert rec["timed_out"] is True and rec["settled"] is None
    assert rec["error"].startswith("PointTimeout: stopped after")
    assert "budget 0.05 s" in rec["error"]
    assert "mae" not in rec and "traceback" not in rec
    assert rec["key"] == point.key  # the same run: only its budget differs


def test_a_worker_that_dies_fails_only_its_point(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    points = _sweep({"seed": [1, 2, 3, 4, 5]}, duration_s=60.0).points
    original = runner._metrics_of

    def dies(point: Point, wall0: float) -> dict[str, Any]:
        if point.seed == 2:
            os._exit(70)  # in the forked worker: the process is gone, as after a crash
        return original(point, wall0)

    monkeypatch.setattr(runner, "_metrics_of", dies)
    records, _ = runner.run_points(points, out_dir=tmp_path, workers=1, stream=None)
    assert [r["seed"] for r in records] == [1, 2, 3, 4, 5]
    assert "worker failed" in records[1]["error"]
    assert all(r["error"] is None for r in records if r["seed"] != 2)


# --- 7. the command line ----------------------------------------------------------------------


def test_cli_sweep_end_to_end_and_resume(tmp_path: Path) -> None:
    out, doc_path, csv_path = tmp_path / "out", tmp_path / "sweep.json", tmp_path / "points.csv"
    args = ["sweep", str(DATA / "tiny.toml"), "--out", str(out), "--json", str(doc_path),
            "--csv", str(csv_path), "--workers", "2"]  # fmt: skip
    first = auv_ground(*args, cwd=tmp_path, timeout=CHILD_TIMEOUT_S)
    assert first.returncode == 0, first.stderr
    doc = json.loads(doc_path.read_text(encoding="utf-8"))
    assert {"spec", "backend", "workers", "wall_s", "points", "summary"} <= set(doc)
    assert (doc["backend"], doc["workers"], doc["points_run"]) == ("local", 2, 4)
    assert doc["spec"]["name"] == "tiny" and doc["spec"]["points"] == 4
    assert doc["wall_s"] >= 0.0
    points = doc["points"]
    assert [(p["method"], p["seed"]) for p in points] == [
        ("aftfontsmc", 1), ("aftfontsmc", 2), ("method1", 1), ("method1", 2)]  # fmt: skip
    for p in points:
        assert p["error"] is None
        assert all(isinstance(v, float) for v in p["initial_state"])
        assert p["initial_state"] == [0.0, 0.0, 2.0, *[0.0] * 9]  # Scenario 2's start, at rest
        assert isinstance(p["settled"], bool)
        for group in ("mae", "mae_steady", "mse", "mse_steady"):
            assert set(p[group]) == DOF_TOTAL
            dofs = [p[group][k] for k in ("x", "y", "z", "phi", "theta", "psi")]
            assert p[group]["total"] == pytest.approx(np.mean(dofs))
        if p["method"] == "aftfontsmc":  # it converges from its 5 m start: that error is left out
            assert p["mae_steady"]["total"] < 0.2 * p["mae"]["total"]
        assert math.isfinite(p["final_position_error_m"]) and p["final_position_error_m"] >= 0.0
        assert 0.0 <= p["settling_time_s"] <= 100.0
        assert set(p["input_total_variation"]) == INPUTS
        assert set(p["saturation_fraction"]) == INPUTS
        assert all(0.0 <= v <= 1.0 for v in p["saturation_fraction"].values())
        assert (out / "points" / f"{p['key']}.json").exists()

    summary = doc["summary"]
    assert list(summary) == ["aftfontsmc", "method1"]
    for method, s in summary.items():
        runs = [p for p in points if p["method"] == method]
        settled = sum(p["settled"] for p in runs)
        assert s["n"] == 2 and s["settled_fraction"] == settled / 2
        lo, hi = s["settled_ci95"]
        assert 0.0 <= lo <= settled / 2 <= hi <= 1.0 and hi - lo > 0.3  # wide on two runs
        steady = [p["mae_steady"]["total"] for p in runs]
        m = s["mae_total_steady"]
        assert m["median"] == pytest.approx(np.median(steady))
        assert m["mean"] == pytest.approx(np.mean(steady))
        assert m["std"] == pytest.approx(np.std(steady, ddof=1))
        assert min(steady) <= m["ci95"][0] <= m["ci95"][1] <= max(steady)
        assert s["mae_total"]["median"] == pytest.approx(np.median([p["mae"]["total"]
                                                                    for p in runs]))  # fmt: skip
    assert summary["aftfontsmc"]["paired_vs_aftfontsmc"] is None
    paired = summary["method1"]["paired_vs_aftfontsmc"]
    ref = {p["pair"]: p["mae_steady"]["total"] for p in points if p["method"] == "aftfontsmc"}
    diffs = [p["mae_steady"]["total"] - ref[p["pair"]] for p in points if p["method"] == "method1"]
    assert len(diffs) == 2
    wins = [1.0 if d > 0 else 0.5 if d == 0 else 0.0 for d in diffs]  # reference lower: a win
    assert paired["win_fraction"] == pytest.approx(np.mean(wins))
    assert min(diffs) <= paired["diff_ci95"][0] <= paired["diff_ci95"][1] <= max(diffs)

    with csv_path.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["key"] for r in rows] == [p["key"] for p in points]
    assert [float(r["mae_total"]) for r in rows] == [p["mae"]["total"] for p in points]
    assert [r["method"] for r in rows] == [p["method"] for p in points]
    assert json.loads((out / "sweep.json").read_text(encoding="utf-8")) == doc

    second = auv_ground(*args, cwd=tmp_path, timeout=CHILD_TIMEOUT_S)
    assert second.returncode == 0, second.stderr
    assert "resuming: 4 of 4 points" in second.stderr
    assert "0 points run, 4 resumed" in second.stdout
    again = json.loads(doc_path.read_text(encoding="utf-8"))
    assert (again["points_run"], again["points_skipped"]) == (0, 4)
    assert again["points"] == points and again["summary"] == summary


# --- 4. backends (last: the Dask cluster leaves threads behind in this process) -------------


def test_local_and_dask_backends_give_the_same_records(tmp_path: Path) -> None:
    axes = {"method": ["aftfontsmc", "method1"], "seed": [1, 2],
            "initial_state": ["paper", "on_reference_moving"]}  # fmt: skip
    points = _sweep(axes, duration_s=100.0).points
    local, info_local = runner.run_points(points, out_dir=tmp_path / "local", backend="local",
                                          workers=2, stream=None)  # fmt: skip
    dask, info_dask = runner.run_points(points, out_dir=tmp_path / "dask", backend="dask",
                                        workers=2, stream=None)  # fmt: skip
    assert (info_local["backend"], info_local["points_run"]) == ("local", 8)
    assert (info_dask["backend"], info_dask["workers"], info_dask["points_run"]) == ("dask", 2, 8)
    assert all(r["error"] is None for r in local)
    assert len({r["mae"]["total"] for r in local}) == 8  # eight different runs
    assert [r["key"] for r in dask] == [p.key for p in points]
    assert _without_wall(dask) == _without_wall(local)
    for rec in dask:
        path = tmp_path / "dask" / "points" / f"{rec['key']}.json"
        assert json.loads(path.read_text(encoding="utf-8")) == rec


def test_method_gains_give_each_method_its_gains_and_keep_the_pairs(tmp_path: Path) -> None:
    (tmp_path / "tuned.toml").write_text((DATA / "tuned.toml").read_text(encoding="utf-8"),
                                         encoding="utf-8")  # fmt: skip
    spec = {"sweep": {"method_gains": {"method1": "tuned.toml"}},
            "axes": {"method": ["aftfontsmc", "method1"], "seed": [1, 2]}}  # fmt: skip
    points = sweep_from_dict(spec, source="s.toml", base=tmp_path).points
    by = {(p.method, p.seed): p for p in points}
    assert by[("aftfontsmc", 1)].gains == "default"
    assert by[("method1", 1)].gains == str((tmp_path / "tuned.toml").resolve())
    assert by[("aftfontsmc", 1)].pair == by[("method1", 1)].pair  # the gains go with the method
    assert by[("aftfontsmc", 1)].pair != by[("aftfontsmc", 2)].pair
    plain = sweep_from_dict({"axes": spec["axes"]}, source="s.toml", base=tmp_path).points
    assert by[("aftfontsmc", 1)].key == plain[0].key  # the same run: stored results are reused
    with pytest.raises(SpecError, match="method_gains"):
        sweep_from_dict({**spec, "axes": {**spec["axes"], "gains": ["default", "tuned.toml"]}},
                        source="s.toml", base=tmp_path)  # fmt: skip
    with pytest.raises(SpecError, match="unknown method"):
        sweep_from_dict({"sweep": {"method_gains": {"pid": "tuned.toml"}}}, source="s.toml",
                        base=tmp_path)  # fmt: skip
