"""The REMUS-class baseline (method "remus"): compiled against the oracle, the ILOS geometry on
constructed states, the depth loop's sign, the anti-windup, and a closed loop with a current."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from auv_core.trajectories import ReferenceSample, scenario_initial_eta, scenario_reference
from auv_core.vehicle import load_vehicle_params
from controller_service.controller import OUTPUT, REMUS_INTEGRALS, Controller
from controller_service.gains import load_gains
from controller_service.nominal import load_nominal_model
from ground_tools.closed_loop import RunRecord, run_closed_loop
from oracle.controller import OracleController, make_remus
from oracle.remus import INTEGRALS, line_of_sight
from vehicle_sim import plant
from vehicle_sim.disturbances import make_disturbance

P = load_vehicle_params()
GAINS = load_gains()
NOMINAL = load_nominal_model()
DT = 0.01
DATA = Path(__file__).resolve().parents[1] / "controller_service" / "data"
DELTA, KAPPA = GAINS.remus.lookahead_m, GAINS.remus.k_y


def _straight(chi: float, speed: float = 1.0, t: float = 0.0) -> ReferenceSample:
    """A level straight path through the origin at course chi, the point reached at t."""
    v = np.array([speed * math.cos(chi), speed * math.sin(chi), 0.0])
    eta_d = np.array([v[0] * t, v[1] * t, 10.0, 0.0, 0.0, chi])
    return ReferenceSample(eta_d, np.concatenate([v, np.zeros(3)]), np.zeros(3))


def _at(
    ref: ReferenceSample, along: float, cross: float, psi: float, z: float = 10.0
) -> np.ndarray:
    """eta at (along, cross) in the path frame of ref's point, with heading psi."""
    chi = float(ref.eta_d[5])
    c, s = math.cos(chi), math.sin(chi)
    x = ref.eta_d[0] + along * c - cross * s
    y = ref.eta_d[1] + along * s + cross * c
    return np.array([x, y, z, 0.0, 0.0, psi])


# --- the ILOS geometry ----------------------------------------------------------------------


@pytest.mark.parametrize("chi", [0.0, 0.7, -2.0, math.pi - 0.1])
def test_on_the_path_the_heading_is_the_path_course(chi: float) -> None:
    ref = _straight(chi)
    for along in (-4.0, 0.0, 3.0):  # ahead or behind, but on the line
        los = line_of_sight(_at(ref, along, 0.0, chi), ref, 0.0, DELTA, KAPPA)
        assert los.y_e == pytest.approx(0.0, abs=1e-12)
        assert los.x_e == pytest.approx(along, abs=1e-12)
        assert los.psi_d == pytest.approx(chi, abs=1e-12)
        assert los.y_int_dot == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("chi", [0.0, 1.2, -2.5])
def test_a_cross_track_error_steers_back(chi: float) -> None:
    """Starboard of the path (y_e > 0) the heading turns to port by atan(y_e / Delta)."""
    ref = _straight(chi)
    for y_e in (0.5, 3.0, 40.0):
        right = line_of_sight(_at(ref, 0.0, y_e, chi), ref, 0.0, DELTA, KAPPA)
        left = line_of_sight(_at(ref, 0.0, -y_e, chi), ref, 0.0, DELTA, KAPPA)
        assert right.y_e == pytest.approx(y_e)
        assert right.psi_d == pytest.approx(chi - math.atan(y_e / DELTA), abs=1e-12)
        assert left.psi_d == pytest.approx(chi + math.atan(y_e / DELTA), abs=1e-12)
        assert right.y_int_dot > 0.0 > left.y_int_dot  # the integral winds toward the error
        assert abs(right.psi_d - chi) < math.pi / 2  # never past the normal to the path
    # The integral adds to the error: a wound-up integral crabs into a current.
    wound = line_of_sight(_at(ref, 0.0, 0.0, chi), ref, 2.0, DELTA, KAPPA)
    assert wound.psi_d == pytest.approx(chi - math.atan(KAPPA * 2.0 / DELTA), abs=1e-12)


def test_the_autopilot_turns_the_vehicle_toward_the_path() -> None:
    ref = _straight(0.0)
    for cross, sign in ((3.0, -1.0), (-3.0, 1.0)):
        ctl = make_remus(GAINS, NOMINAL, DT)
        out = ctl.step(ref, _at(ref, 0.0, cross, 0.0), np.array([1.0, 0, 0, 0, 0, 0]),
                       np.zeros(6))  # fmt: skip
        assert math.copysign(1.0, out.nu_c[5]) == sign  # r_c toward the path
        assert math.copysign(1.0, out.tau[5]) == sign


# --- depth -> pitch -------------------------------------------------------------------------


def test_too_deep_pitches_nose_up_and_too_shallow_nose_down() -> None:
    ref = _straight(0.0)
    nu = np.array([1.0, 0, 0, 0, 0, 0])
    for dz, sign in ((2.0, 1.0), (-2.0, -1.0)):
        ctl = make_remus(GAINS, NOMINAL, DT)
        out = ctl.step(ref, _at(ref, 0.0, 0.0, 0.0, z=10.0 + dz), nu, np.zeros(6))
        g = GAINS.remus
        assert out.theta_d == pytest.approx(math.atan(g.k_z * dz + g.k_iz * dz * DT))
        assert math.copysign(1.0, out.theta_d) == sign
        assert math.copysign(1.0, out.nu_c[4]) == sign  # q_c nose up when too deep
        assert math.copysign(1.0, out.tau[4]) == sign  # and the moment pitches up (M > 0)


def test_the_pitch_command_stays_inside_the_glide_slope() -> None:
    ref = _straight(0.0)
    ctl = make_remus(GAINS, NOMINAL, DT)
    for _ in range(50):
        out = ctl.step(ref, _at(ref, 0.0, 0.0, 0.0, z=200.0), np.array([1.0, 0, 0, 0, 0, 0]),
                       np.zeros(6))  # fmt: skip
    assert out.theta_d == pytest.approx(ctl.theta_max)
    assert ctl.integrals["depth"] == 0.0  # not integrated while theta_d is at the glide slope


# --- anti-windup ----------------------------------------------------------------------------


def test_a_saturated_channel_freezes_its_integrals_and_only_those() -> None:
    ref = _straight(0.0)
    eta = _at(ref, -2.0, 1.0, 0.02, z=10.3)  # behind, to starboard, too deep, a small heading error
    nu = np.array([0.8, 0, 0, 0, 0, 0])
    free = make_remus(GAINS, NOMINAL, DT)
    free.step(ref, eta, nu, np.zeros(6))
    assert all(free.integrals[name] != 0.0 for name in INTEGRALS)
    for row, names in ((0, {"along", "surge"}), (5, {"cross", "heading"}), (4, {"depth", "pitch"})):
        frozen = np.zeros(6)
        frozen[row] = 1.0
        ctl = make_remus(GAINS, NOMINAL, DT)
        ctl.step(ref, eta, nu, frozen)
        for name in INTEGRALS:
            assert (ctl.integrals[name] == 0.0) == (name in names), (row, name)


def test_the_integrals_stay_within_their_bounds() -> None:
    ref = _straight(0.0)
    ctl = make_remus(GAINS, NOMINAL, DT)
    eta = _at(ref, -30.0, 2.0, 0.05, z=10.5)
    for _ in range(20000):  # 200 s of a constant error
        ctl.step(ref, eta, np.array([0.5, 0, 0, 0, 0, 0]), np.zeros(6))
    g = GAINS.remus
    terms = {
        "along": (g.k_ix, g.along_int_max_m_s),
        "surge": (g.k_iu, g.surge_int_max_m_s2),
        "cross": (g.k_y, g.cross_int_max_m),
        "heading": (g.k_ipsi, g.heading_int_max_rad_s2),
        "depth": (g.k_iz, g.depth_int_max),
        "pitch": (g.k_itheta, g.pitch_int_max_rad_s2),
    }
    for name, (gain, bound) in terms.items():
        assert abs(gain * ctl.integrals[name]) <= bound * (1 + 1e-12), name
    assert abs(g.k_ix * ctl.integrals["along"]) == pytest.approx(g.along_int_max_m_s)


# --- compiled against the oracle ------------------------------------------------------------


def _random_rows(ctl: Controller | OracleController, seed: int, n: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n):
        ref = scenario_reference(2).sample(5.0 + k * DT)
        eta = ref.eta_d + rng.normal(0.0, [2.0, 2.0, 1.0, 0.05, 0.1, 0.5])
        nu = np.array([1.0, 0, 0, 0, 0, 0]) + rng.normal(0.0, [0.3, 0.05, 0.05, 0.05, 0.05, 0.1])
        row = np.empty(OUTPUT.size)
        ctl.step_into(ref, eta, nu, row)
        rows.append(row)
    return np.array(rows)


@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_equals_the_oracle_on_random_states(seed: int) -> None:
    ref, fast = (_random_rows(cls(method="remus", gains=GAINS, model=NOMINAL, dt=DT), seed, 400)
                 for cls in (OracleController, Controller))  # fmt: skip
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-9)
    out = OUTPUT.split(ref)
    assert np.any(out["saturated"] > 0)  # some steps saturated, so the frozen paths ran
    np.testing.assert_array_equal(out["sliding"], 0.0)  # no sliding variable
    np.testing.assert_array_equal(out["lam"], 0.0)  # nor adaptive estimates


def _closed(
    ctl: Controller | OracleController,
    duration: float,
    *,
    current: tuple[float, float, float] = (0.0, 0.0, 0.0),
    dist: str = "scenario2",
) -> RunRecord:
    return run_closed_loop(
        plant_params=P, controller=ctl, reference=scenario_reference(2), duration=duration,
        dt=DT, initial_state=plant.initial_state(eta=scenario_initial_eta(2, 1)),
        disturbance=make_disturbance(dist, seed=1, current_n=current),
    )  # fmt: skip


def test_compiled_equals_the_oracle_in_a_closed_loop() -> None:
    ref, fast = (_closed(cls(method="remus", gains=GAINS, model=NOMINAL, dt=DT), 30.0)
                 for cls in (OracleController, Controller))  # fmt: skip
    for name in ("eta", "command", "tau", "nu_c"):
        np.testing.assert_allclose(getattr(fast, name), getattr(ref, name), rtol=0, atol=1e-9)
    assert np.max(np.abs(ref.command - ref.command[0])) > 0.1  # the run really manoeuvred


def test_set_gains_keeps_the_integrals() -> None:
    new = replace(GAINS, remus=replace(GAINS.remus, k_psi=0.3))
    for cls in (OracleController, Controller):
        a = cls(method="remus", gains=GAINS, model=NOMINAL, dt=DT)
        b = cls(method="remus", gains=new, model=NOMINAL, dt=DT)
        rows_a = _random_rows(a, 7, 50)
        a.set_gains(new)
        _random_rows(b, 7, 50)
        b.set_gains(new)  # same state as a from here on
        np.testing.assert_array_equal(_random_rows(a, 8, 20), _random_rows(b, 8, 20))
        assert rows_a.shape == (50, OUTPUT.size)


# --- a current: the ILOS integral removes the offset ----------------------------------------


def test_the_ilos_integral_removes_the_offset_of_a_current() -> None:
    """A 0.2 m/s current to the east: plain LOS (kappa = 0) holds a cross-track offset of about
    Delta v_c / U, ILOS winds its integral up to the crab angle and brings the vehicle back."""
    helix = scenario_reference(2)
    cross, crab = {}, {}
    for kappa in (0.0, KAPPA):
        g = replace(GAINS, remus=replace(GAINS.remus, k_y=kappa))
        ctl = Controller(method="remus", gains=g, model=NOMINAL, dt=DT)
        rec = _closed(ctl, 400.0, current=(0.0, 0.2, 0.0), dist="none")
        y_e = []
        for k in range(len(rec.t) - 10000, len(rec.t), 100):  # the last 100 s, every second
            chi = float(helix.sample(float(rec.t[k])).eta_d[5])
            y_e.append(-rec.error[k, 0] * math.sin(chi) + rec.error[k, 1] * math.cos(chi))
        cross[kappa] = float(np.mean(np.abs(y_e)))
        crab[kappa] = float(ctl.state.integrals[0, REMUS_INTEGRALS.index("cross")])
    assert cross[0.0] > 0.7  # plain LOS: the current holds it off the path (1.1 m measured)
    assert cross[KAPPA] < 0.2 * cross[0.0]  # ILOS: 0.06 m measured
    assert abs(KAPPA * crab[KAPPA]) > 0.5  # the wound-up integral (m) does the work


def test_gains_remus_overlay_is_the_shipped_table() -> None:
    overlay = load_gains(DATA / "gains_remus.toml")
    assert overlay.remus == GAINS.remus
    assert replace(overlay, source=GAINS.source) == GAINS
