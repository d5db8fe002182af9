"""Sole trajectories and support polygons of one hop.

Both soles stay fixed on [0, T1] (take-off placements) and on [T2, T] (landing placements).
In flight each sole moves with the quintic blend ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``,
``tau = (t - T1) / (T2 - T1)`` (zero velocity and acceleration at T1 and T2), in x, y, yaw
(shortest angle) and in the ground height, plus a lift bump ``c * 64 tau^3 (1 - tau)^3``
(also zero velocity and acceleration at both ends) whose size c puts the sole exactly
``lift_height`` above the higher of the two grounds at mid-flight (tau = 1/2).
"""

from __future__ import annotations

import math

import numpy as np

from bcr_hop_planner.planning.config import FootGeometry, FootPose


def wrap_angle(angle: float) -> float:
    """Return angle wrapped to [-pi, pi) [rad]."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _corners(pose: FootPose, feet: FootGeometry) -> list[tuple[float, float]]:
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    hl, hw = 0.5 * feet.length, 0.5 * feet.width
    x, y = float(pose.position_in_world[0]), float(pose.position_in_world[1])
    return [(x + c * a - s * b, y + s * a + c * b)
            for a, b in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]


def sole_corners(pose: FootPose, feet: FootGeometry) -> np.ndarray:
    """Return the 4 corners (x, y) of a sole rectangle in the world, CCW [m]."""
    return np.array(_corners(pose, feet))


def convex_hull(points) -> np.ndarray:
    """Return the convex hull of 2-D points, counter-clockwise, no repeated vertex."""
    pts = sorted(set((round(float(p[0]), 12), round(float(p[1]), 12)) for p in points))
    if len(pts) <= 2:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-15:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-15:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def support_polygon(left: FootPose, right: FootPose, feet: FootGeometry) -> np.ndarray:
    """Return the CCW convex hull (N, 2) of both sole rectangles [m]."""
    return convex_hull(_corners(left, feet) + _corners(right, feet))


def blend(tau: float) -> tuple[float, float, float]:
    """Return the quintic blend s, ds/dtau, d2s/dtau2 at tau in [0, 1]."""
    t2 = tau * tau
    t3 = t2 * tau
    return (t3 * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - tau) ** 2,
            60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau))


def _bump(tau: float) -> float:
    u = tau * (1.0 - tau)
    return 64.0 * u * u * u


def swing_pose(start: FootPose, goal: FootPose, t: float, T1: float, T2: float,
               lift_height: float) -> tuple[np.ndarray, float]:
    """Return (sole position [m], yaw [rad]) of one foot at time t.

    Args:
        start: Take-off placement.
        goal: Landing placement.
        t: Time [s]; fixed at ``start`` for t <= T1 and at ``goal`` for t >= T2.
        T1: Lift-off [s].
        T2: Landing [s].
        lift_height: hK [m].
    """
    if t <= T1:
        return start.position_in_world, start.yaw
    if t >= T2:
        return goal.position_in_world, goal.yaw
    tau = (t - T1) / (T2 - T1)
    s = blend(tau)[0]
    p0 = start.position_in_world
    p1 = goal.position_in_world
    pos = p0 + (p1 - p0) * s
    peak = max(p0[2], p1[2]) + lift_height
    pos[2] += (peak - 0.5 * (p0[2] + p1[2])) * _bump(tau)
    yaw = start.yaw + wrap_angle(goal.yaw - start.yaw) * s
    return pos, yaw
