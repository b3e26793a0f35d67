"""The path a mission becomes: a C2 spline at the commanded speeds, against known curves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_core.mission.path import MissionPath, MissionPathError
from auv_core.trajectories import SCENARIO2_REFERENCE


def test_sampled_helix_reproduces_the_analytic_reference() -> None:
    ref = SCENARIO2_REFERENCE
    points = [ref.sample(t).eta_d[:3] for t in np.arange(0.0, 1001.0, 10.0)]
    speed = float(np.linalg.norm(ref.sample(0.0).eta_d_dot[:3]))
    path = MissionPath(points, [speed] * (len(points) - 1))
    assert path.duration_s == pytest.approx(1000.0, abs=0.05)  # the helix's own time law
    worst = np.zeros(4)
    for t in np.arange(0.0, 999.0, 0.37):
        a, b = ref.sample(t), path.sample(t)
        d_att = a.eta_d[3:] - b.eta_d[3:]
        d_att[2] = math.remainder(d_att[2], 2 * math.pi)
        worst = np.maximum(worst, [
            np.max(np.abs(a.eta_d[:3] - b.eta_d[:3])), np.max(np.abs(d_att)),
            np.max(np.abs(a.eta_d_dot[:3] - b.eta_d_dot[:3])), np.max(np.abs(a.p_ddot - b.p_ddot)),
        ])  # fmt: skip
    assert worst[0] < 1e-3  # m
    assert worst[1] < 1e-3  # rad
    assert worst[2] < 1e-3  # m/s
    assert worst[3] < 1e-3  # m/s^2 (the helix's is 0.01)


def test_straight_legs_at_their_speeds() -> None:
    path = MissionPath([(0, 0, 1), (10, 0, 1), (20, 0, 1)], [0.5, 2.0])
    assert path.duration_s == pytest.approx(20.0 + 5.0, rel=1e-9)
    s = path.sample(10.0)
    np.testing.assert_allclose(s.eta_d[:3], [5.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(s.eta_d_dot[:3], [0.5, 0.0, 0.0], atol=1e-9)
    assert path.sample(22.5).eta_d[0] == pytest.approx(15.0)
    assert path.sample(22.5).eta_d_dot[0] == pytest.approx(2.0)
    end = path.sample(100.0)  # after the last waypoint: hold there, at rest
    np.testing.assert_allclose(end.eta_d[:3], [20.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_array_equal(end.eta_d_dot[:3], 0.0)
    assert end.eta_d[5] == pytest.approx(0.0)  # still heading along the path (north)


def test_descent_gives_nose_down_pitch_and_east_gives_heading() -> None:
    s = MissionPath([(0, 0, 0), (0, 10, 1)], [1.0]).sample(3.0)
    assert s.eta_d[5] == pytest.approx(math.pi / 2)  # heading east
    assert s.eta_d[4] == pytest.approx(-math.atan2(1.0, 10.0))  # descending: nose down


@pytest.mark.parametrize(
    ("points", "speeds"),
    [
        ([(0, 0, 0)], []),
        ([(0, 0, 0), (1, 0, 0)], [0.0]),
        ([(0, 0, 0), (1, 0, 0)], [1.0, 1.0]),
        ([(0, 0, 0), (0, 0, 0)], [1.0]),
        ([(0, 0, 0), (1, float("nan"), 0)], [1.0]),
    ],
)
def test_bad_paths_are_refused(points: list, speeds: list) -> None:  # type: ignore[type-arg]
    with pytest.raises(MissionPathError):
        MissionPath(points, speeds)


# -- straight legs, blended corners ----------------------------------------------------------
#: A survey as a user clicks it: a 60 m descent at 9.5 deg (10 m over 60 m), a 100 m level leg,
#: a 180-degree turn on a 20 m radius (three points of its semicircle), 100 m back, a climb.
SURVEY = [(0, 0, 2), (60, 0, 12), (160, 0, 12), (180, 20, 12), (160, 40, 12), (60, 40, 12),
          (0, 40, 2)]  # fmt: skip
R_MIN = 10.0  # m: the AUV2000's minimum turn radius (auv_core/data/auv2000.toml)


def _series(path: MissionPath, dt: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                          np.ndarray]:  # fmt: skip
    t = np.arange(-1.0, path.duration_s + 1.0, dt)
    samples = [path.sample(float(x)) for x in t]
    return (t, np.array([s.eta_d for s in samples]), np.array([s.eta_d_dot for s in samples]),
            np.array([s.p_ddot for s in samples]))  # fmt: skip


def _straight_parts(path: MissionPath, eta: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """For each leg: the samples on its straight part (outside the blends at its ends)."""
    p, out = path.points, []
    tangent = {c.point: c.tangent_m for c in path.corners}
    for k, t in enumerate(path.tangents):
        rel = eta[:, :3] - p[k]
        along = rel @ t
        length = float(np.linalg.norm(p[k + 1] - p[k]))
        lo, hi = tangent.get(k, 0.0) + 1e-6, length - tangent.get(k + 1, 0.0) - 1e-6
        near = np.linalg.norm(rel - np.outer(along, t), axis=1) < 1.0  # this leg, not another
        out.append((k, (along > lo) & (along < hi) & near))
    return out


def test_straight_legs_are_straight_and_level_legs_exactly_level() -> None:
    path = MissionPath(SURVEY, [1.0] * 6, acceptance_m=2.0, min_turn_radius_m=R_MIN)
    _, eta, _, _ = _series(path)
    p = path.points
    for k, on in _straight_parts(path, eta):
        assert on.sum() > 100, k  # every leg has a straight part
        rel = eta[on, :3] - p[k]
        cross = rel - np.outer(rel @ path.tangents[k], path.tangents[k])
        assert np.max(np.linalg.norm(cross, axis=1)) < 1e-9, k  # on the segment
        if p[k][2] == p[k + 1][2]:
            assert np.all(eta[on, 2] == p[k][2]), k  # a level leg: exactly, not nearly
    # The depth band of the mission, everywhere (blends included): 2 m to 12 m.
    assert eta[:, 2].min() >= 2.0 - 1e-12 and eta[:, 2].max() <= 12.0 + 1e-12


def test_the_survey_flies_its_legs() -> None:
    """Before: the spline bowed 9.7 m off the 100 m leg, started the descent at -15 deg and
    dived 1.6 m below the descent's line."""
    path = MissionPath(SURVEY, [1.0] * 6, acceptance_m=2.0, min_turn_radius_m=R_MIN)
    t, eta, _, _ = _series(path)
    assert eta[0, 4] == pytest.approx(-math.atan2(10.0, 60.0), abs=1e-12)  # -9.46 deg
    first = (t >= 0.0) & (t <= path.arrive_s[1])  # the descent, to the middle of its blend
    line = 2.0 + eta[first, 0] / 60.0 * 10.0
    assert np.max(eta[first, 2] - line) < 1e-9  # never below the planned line
    second = (t >= path.arrive_s[1]) & (t <= path.arrive_s[2])
    assert np.max(np.abs(eta[second, 1])) < 1.0  # the 100 m leg: only the turn's blend leaves it
    assert eta[:, 2].max() <= 12.0 + 1e-12
    kinds = [c.kind for c in path.corners]
    assert kinds == ["blend"] * 5


def test_blends_inside_the_acceptance_radius_and_no_tighter_than_the_turn_radius() -> None:
    for radius in (13.0, 2.0):  # 13 m: room for every turn (12.7 m at 90 deg) on 28 m legs
        path = MissionPath(SURVEY, [1.0] * 6, acceptance_m=radius, min_turn_radius_m=R_MIN)
        t, eta, eta_dot, acc = _series(path)
        for c in path.corners:
            assert c.needed_m == pytest.approx(R_MIN * _per_radius(c.turn_rad))
            assert c.tangent_m == pytest.approx(max(radius, c.needed_m))
            assert c.radius_m >= R_MIN * (1 - 1e-9)
        blends = [(a, b) for kind, a, b in path.pieces() if kind == "blend"]
        for c, (a, b) in zip(path.corners, blends, strict=True):
            on = (t >= path.time_at(a)) & (t <= path.time_at(b))
            d = np.linalg.norm(eta[on, :3] - path.points[c.point], axis=1)
            assert d.max() == pytest.approx(c.tangent_m, abs=0.05)  # its ends, on the legs
            assert d.min() == pytest.approx(c.closest_m, abs=0.05)  # its middle
            if radius == 13.0:  # room for every turn: each blend inside its waypoint's sphere
                assert d.max() <= radius + 1e-9
        # Curvature |a| / v^2 from the reference itself: never above 1 / R_min.
        v2 = np.sum(eta_dot[:, :3] ** 2, axis=1)
        moving = v2 > 0.5
        kappa = np.linalg.norm(acc[moving], axis=1) / v2[moving]
        assert kappa.max() <= 1.0 / R_MIN * (1 + 1e-6)
        if radius == 2.0:  # the corners that need more than 2 m turn at the minimum radius
            assert kappa.max() == pytest.approx(1.0 / R_MIN, rel=1e-3)


def _per_radius(turn: float) -> float:
    from auv_core.mission.path import blend_tangent_per_radius

    return blend_tangent_per_radius(turn)


def test_a_corner_too_short_for_the_turn_radius_is_blended_tighter_and_said() -> None:
    square = [(0, 0, 2), (20, 0, 2), (20, 20, 2), (0, 20, 2)]  # 90 deg corners, 20 m legs
    path = MissionPath(square, [1.0] * 3, acceptance_m=1.0, min_turn_radius_m=R_MIN)
    for c in path.corners:
        assert c.needed_m == pytest.approx(12.68, abs=0.01)  # 1.27 R at 90 deg
        assert c.tangent_m == pytest.approx(10.0)  # half of each 20 m leg
        assert c.radius_m == pytest.approx(R_MIN * 10.0 / 12.6836, rel=1e-4)  # 7.9 m


@pytest.mark.parametrize("speeds", [[1.0] * 6, [0.7, 1.2, 1.2, 1.2, 0.9, 0.9]])
def test_position_and_velocity_are_continuous_at_every_junction(speeds: list[float]) -> None:
    path = MissionPath(SURVEY, speeds, acceptance_m=2.0, min_turn_radius_m=R_MIN)
    steps = set(np.flatnonzero(np.diff(path.speeds)) + 1)  # stations where the speed steps
    assert len(path.junction_s) == 10  # 6 lines and 5 blends meet
    for s in path.junction_s:
        t = path.time_at(float(s))
        a, b = path.sample(t - 1e-7), path.sample(t + 1e-7)
        v = float(np.linalg.norm(a.eta_d_dot[:3]))
        np.testing.assert_allclose(a.eta_d[:3], b.eta_d[:3], atol=1e-6)
        np.testing.assert_allclose(a.eta_d_dot, b.eta_d_dot, atol=1e-6)  # incl. theta, psi rates
        np.testing.assert_allclose(a.p_ddot, b.p_ddot, atol=1e-6 * v)  # curvature too: C2
    # Where the speed changes (a station) the velocity's size steps, never its direction.
    for k in steps:
        t = float(path.arrive_s[k])
        a, b = path.sample(t - 1e-7), path.sample(t + 1e-7)
        np.testing.assert_allclose(a.eta_d[3:], b.eta_d[3:], atol=1e-6)
        assert np.linalg.norm(a.eta_d_dot[:3]) == pytest.approx(speeds[k - 1])
        assert np.linalg.norm(b.eta_d_dot[:3]) == pytest.approx(speeds[k])


def test_the_reference_is_its_own_derivative() -> None:
    """Velocity, acceleration and attitude rates against finite differences of the samples."""
    path = MissionPath(SURVEY, [1.0] * 6, acceptance_m=2.0, min_turn_radius_m=R_MIN)
    dt = 1e-3
    for t in np.linspace(0.5, path.duration_s - 0.5, 997):
        a, b = path.sample(t - dt), path.sample(t + dt)
        mid = path.sample(t)
        np.testing.assert_allclose((b.eta_d[:3] - a.eta_d[:3]) / (2 * dt), mid.eta_d_dot[:3],
                                   atol=1e-6)  # fmt: skip
        np.testing.assert_allclose((b.eta_d_dot[:3] - a.eta_d_dot[:3]) / (2 * dt), mid.p_ddot,
                                   atol=1e-4)  # fmt: skip
        d_att = b.eta_d[4:6] - a.eta_d[4:6]
        d_att[1] = math.remainder(d_att[1], 2 * math.pi)
        np.testing.assert_allclose(d_att / (2 * dt), mid.eta_d_dot[4:6], atol=1e-5)


def test_the_time_law_runs_at_the_leg_speeds() -> None:
    speeds = [0.5, 1.5, 1.5, 1.0, 1.0, 0.8]
    path = MissionPath(SURVEY, speeds, acceptance_m=2.0, min_turn_radius_m=R_MIN)
    t, _, eta_dot, _ = _series(path, dt=0.05)
    v = np.linalg.norm(eta_dot[:, :3], axis=1)
    for k, speed in enumerate(speeds):
        leg = (t > path.depart_s[k] + 1e-9) & (t < path.arrive_s[k + 1] - 1e-9)
        np.testing.assert_allclose(v[leg], speed, rtol=1e-9)
    lengths = np.diff(path.station_s)
    np.testing.assert_allclose(np.diff(path.arrive_s), lengths / speeds, rtol=1e-12)
    assert path.duration_s == pytest.approx(float(np.sum(lengths / speeds)))
    assert path.length_m == pytest.approx(path.station_s[-1])
    assert path.length_m < sum(np.linalg.norm(np.diff(path.points, axis=0), axis=1))  # cut


def test_a_dwell_at_a_corner_waits_on_the_waypoint_and_turns_on_the_spot() -> None:
    pts = [(0, 0, 3), (30, 0, 3), (30, 30, 3)]
    path = MissionPath(pts, [1.0, 1.0], [0.0, 40.0, 0.0], acceptance_m=2.0,
                       min_turn_radius_m=R_MIN)  # fmt: skip
    assert path.corners[0].kind == "stop"
    assert path.arrive_s[1] == pytest.approx(30.0) and path.depart_s[1] == pytest.approx(70.0)
    psi = []
    for t in np.arange(30.0, 70.0, 0.01):
        s = path.sample(float(t))
        np.testing.assert_array_equal(s.eta_d[:3], [30.0, 0.0, 3.0])
        np.testing.assert_array_equal(s.eta_d_dot[:3], 0.0)
        psi.append((s.eta_d[5], s.eta_d_dot[5]))
    heading = np.array(psi)
    assert heading[0, 0] == pytest.approx(0.0, abs=1e-9)  # arrives heading north
    assert heading[-1, 0] == pytest.approx(math.pi / 2, abs=1e-6)  # leaves heading east
    np.testing.assert_allclose(np.diff(heading[:, 0]) / 0.01,
                               0.5 * (heading[1:, 1] + heading[:-1, 1]), atol=1e-6)  # fmt: skip
    assert heading[:, 1].max() == pytest.approx(1.5 * (math.pi / 2) / 40.0, rel=1e-3)
    after = path.sample(85.0)
    np.testing.assert_allclose(after.eta_d[:3], [30.0, 15.0, 3.0], atol=1e-9)


def test_the_depth_step_levels_off_without_a_dip() -> None:
    """Before: the spline's 'level' leg dipped to 5.28 m after a 3 m descent over 20 m."""
    for pts in ([(0, 0, 2), (20, 0, 5), (40, 0, 5)],
                [(0, 0, 2), (10, 0, 3.5), (20, 0, 5), (30, 0, 5), (40, 0, 5)]):  # fmt: skip
        path = MissionPath(pts, [1.0] * (len(pts) - 1), acceptance_m=1.0,
                           min_turn_radius_m=R_MIN)  # fmt: skip
        _, eta, _, _ = _series(path, dt=0.01)
        assert eta[:, 2].max() <= 5.0 + 1e-12
        for k, on in _straight_parts(path, eta):
            if pts[k][2] == pts[k + 1][2] == 5:
                assert on.sum() > 0 and np.all(eta[on, 2] == 5.0)


def test_a_sampled_helix_stays_a_spline_and_a_clicked_circle_becomes_one() -> None:
    ref = SCENARIO2_REFERENCE
    points = [ref.sample(t).eta_d[:3] for t in np.arange(0.0, 1001.0, 10.0)]
    path = MissionPath(points, [1.0] * 100, acceptance_m=1.0, min_turn_radius_m=R_MIN)
    assert [k for k, _, _ in path.pieces()] == ["spline"]  # the whole helix, as before
    assert {c.kind for c in path.corners} == {"curve"}
    # A straight leg into a circle clicked every 20 deg, and out along its tangent: the circle
    # is one spline tangent to both legs, within a few cm of the circle between the clicks.
    centre, r = np.array([100.0, 30.0]), 30.0
    arc = [(centre[0] + r * math.sin(a), centre[1] - r * math.cos(a), 4.0)
           for a in np.radians(np.arange(0.0, 181.0, 20.0))]  # fmt: skip
    pts = [(0.0, 0.0, 4.0), *arc, (0.0, 60.0, 4.0)]
    path = MissionPath(pts, [1.0] * (len(pts) - 1), acceptance_m=2.0, min_turn_radius_m=R_MIN)
    assert [k for k, _, _ in path.pieces()] == ["line", "spline", "line"]
    t, eta, _, _ = _series(path)
    on_arc = (t > path.arrive_s[1]) & (t < path.arrive_s[len(arc)])
    radial = np.linalg.norm(eta[on_arc, :2] - centre, axis=1)
    assert np.max(np.abs(radial - r)) < 0.05
    assert np.all(eta[:, 2] == 4.0)  # a level circle is exactly level
