"""The path a mission becomes: a C2 spline at the commanded speeds, against known curves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from auv_core.mission_path import MissionPathError, SplinePath
from auv_core.trajectories import SCENARIO2_REFERENCE


def test_sampled_helix_reproduces_the_analytic_reference() -> None:
    ref = SCENARIO2_REFERENCE
    points = [ref.sample(t).eta_d[:3] for t in np.arange(0.0, 1001.0, 10.0)]
    speed = float(np.linalg.norm(ref.sample(0.0).eta_d_dot[:3]))
    path = SplinePath(points, [speed] * (len(points) - 1))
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
    path = SplinePath([(0, 0, 1), (10, 0, 1), (20, 0, 1)], [0.5, 2.0])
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
    s = SplinePath([(0, 0, 0), (0, 10, 1)], [1.0]).sample(3.0)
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
        SplinePath(points, speeds)
