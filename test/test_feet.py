"""Sole trajectories and support polygons."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcr_hop_planner.planning.config import FootGeometry, FootPose, HopGoal, standing_start
from bcr_hop_planner.planning.feet import (
    blend, convex_hull, sole_corners, support_polygon, swing_pose,
)
from bcr_hop_planner.planning.feet import wrap_angle
from bcr_hop_planner.planning.horizontal import polygon_margin

T1, T2 = 0.2, 0.3


def test_blend_has_zero_velocity_and_acceleration_at_both_ends():
    assert blend(0.0) == (0.0, 0.0, 0.0)
    assert blend(1.0) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    eps = 1e-6
    for tau in (0.2, 0.5, 0.8):
        s, ds, dds = blend(tau)
        assert (blend(tau + eps)[0] - blend(tau - eps)[0]) / (2 * eps) == pytest.approx(ds,
                                                                                     abs=1e-6)
        assert (blend(tau + eps)[1] - blend(tau - eps)[1]) / (2 * eps) == pytest.approx(dds,
                                                                                      abs=1e-5)


def _fd(start, goal, t, eps=1e-5, lift=0.02):
    def pos(tt):
        p, yaw = swing_pose(start, goal, tt, T1, T2, lift)
        return np.array([*p, yaw])
    return (pos(t + eps) - pos(t - eps)) / (2 * eps), (pos(t + eps) - 2 * pos(t)
                                                      + pos(t - eps)) / eps ** 2


def test_soles_are_fixed_in_support_and_smooth_at_liftoff_and_landing():
    start = FootPose(np.array([0.0, 0.05, 0.0]), 0.1)
    goal = FootPose(np.array([0.06, 0.08, 0.03]), 0.5)
    for t in (0.0, 0.1, T1):
        p, yaw = swing_pose(start, goal, t, T1, T2, 0.02)
        assert np.allclose(p, start.position_in_world) and yaw == start.yaw
    for t in (T2, 0.4, 0.5):
        p, yaw = swing_pose(start, goal, t, T1, T2, 0.02)
        assert np.allclose(p, goal.position_in_world) and yaw == goal.yaw
    for edge in (T1 + 1e-4, T2 - 1e-4):
        vel, acc = _fd(start, goal, edge, eps=1e-5)
        assert np.max(np.abs(vel)) < 1e-3
        assert np.max(np.abs(acc)) < 30.0  # acc ~ 1e-4 * jerk: vanishes at the edge
    for edge in (T1 + 1e-3, T2 - 1e-3):
        near = _fd(start, goal, edge)[1]
        nearer = _fd(start, goal, T1 + 1e-4 if edge < 0.25 else T2 - 1e-4)[1]
        assert np.max(np.abs(nearer)) < np.max(np.abs(near))


@pytest.mark.parametrize('g0, g1', [(0.0, 0.0), (0.0, 0.03), (0.03, 0.0)])
def test_lift_height_is_reached_above_the_higher_ground(g0, g1):
    start = FootPose(np.array([0.0, 0.05, g0]))
    goal = FootPose(np.array([0.05, 0.05, g1]))
    p, _ = swing_pose(start, goal, 0.5 * (T1 + T2), T1, T2, 0.02)
    assert p[2] == pytest.approx(max(g0, g1) + 0.02, abs=1e-12)
    heights = [swing_pose(start, goal, t, T1, T2, 0.02)[0][2]
               for t in np.linspace(T1, T2, 101)]
    assert min(heights) >= min(g0, g1) - 1e-12
    assert max(heights) >= max(g0, g1) + 0.02 - 1e-12


def test_yaw_takes_the_short_way_round():
    start = FootPose(np.zeros(3), math.pi - 0.1)
    goal = FootPose(np.ones(3) * [0.05, 0, 0], -math.pi + 0.1)
    yaws = [swing_pose(start, goal, t, T1, T2, 0.02)[1] for t in np.linspace(T1, T2, 11)]
    assert all(abs(wrap_angle(y - math.pi)) <= 0.1 + 1e-12 for y in yaws)


def test_support_polygon_is_the_ccw_hull_of_both_soles():
    feet = FootGeometry()
    start = standing_start(feet)
    poly = support_polygon(start.left_foot, start.right_foot, feet)
    assert poly.shape == (4, 2)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(0.1 * (2 * 0.0485 + 0.055))  # CCW: positive area
    for foot in (start.left_foot, start.right_foot):
        for corner in sole_corners(foot, feet):
            assert polygon_margin(poly, corner) >= -1e-12
    turned = HopGoal(np.array([0.0, 0.0]), yaw=0.4).foot_poses(feet)
    poly = support_polygon(*turned, feet)
    assert 4 <= len(poly) <= 8
    assert polygon_margin(poly, np.zeros(2)) > 0.04


def test_convex_hull_drops_interior_and_duplicate_points():
    pts = [(0, 0), (1, 0), (1, 1), (0, 1), (0.5, 0.5), (1, 1), (0.5, 0.0)]
    hull = convex_hull(pts)
    assert len(hull) == 4
