"""What a plan says at one instant: the contract between the planner, the IK and the node.

:class:`PlanSample` is produced by ``HopPlan.sample(t)`` (and by :func:`standing_sample` when
idle) and consumed by the weighted IK (:mod:`bcr_hop_planner.robot.ik`) and the ROS adapter.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import FootGeometry, StartState
from bcr_hop_planner.planning.feet import support_polygon, wrap_angle

PHASES = ('takeoff_support', 'flight', 'landing_support', 'settled')


def sole_transform(position_in_world: np.ndarray, yaw: float) -> np.ndarray:
    """Return the 4x4 homogeneous transform sole -> world for a flat sole with a yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    transform = np.eye(4)
    transform[:2, :2] = [[c, -s], [s, c]]
    transform[:3, 3] = position_in_world
    return transform


@dataclass(frozen=True)
class PlanSample:
    """The planned state at time ``t`` of a hop.

    Attributes:
        t: Time since the start of the hop [s].
        phase: One of :data:`PHASES`.
        com_position_in_world: Planned COM position [m].
        com_velocity_in_world: Planned COM velocity [m/s].
        com_acceleration_in_world: Planned COM acceleration [m/s^2].
        zmp_in_world: Planned ZMP (x, y, ground z) [m]; ``None`` in flight (undefined).
        transform_left_sole_to_world: 4x4 pose of the left sole centre.
        transform_right_sole_to_world: 4x4 pose of the right sole centre.
        left_in_contact: Whether the left sole is on the ground.
        right_in_contact: Whether the right sole is on the ground.
        trunk_yaw: Reference trunk yaw (roll and pitch references are 0) [rad].
        weight_trunk_attitude: w_W0 of eq. 24, in [0, 1].
        weight_angular_momentum: The bracket of eq. 25, in [0, 1]; the IK divides it by m l^2.
        support_polygon_in_world: (N, 2) vertices of the convex support polygon,
            counter-clockwise; shape (0, 2) in flight.
    """

    t: float
    phase: str
    com_position_in_world: np.ndarray
    com_velocity_in_world: np.ndarray
    com_acceleration_in_world: np.ndarray
    zmp_in_world: Optional[np.ndarray]
    transform_left_sole_to_world: np.ndarray
    transform_right_sole_to_world: np.ndarray
    left_in_contact: bool
    right_in_contact: bool
    trunk_yaw: float
    weight_trunk_attitude: float
    weight_angular_momentum: float
    support_polygon_in_world: np.ndarray

    def __post_init__(self) -> None:
        """Freeze every array so that no consumer can modify the plan through a sample."""
        for name in ('com_position_in_world', 'com_velocity_in_world',
                     'com_acceleration_in_world', 'zmp_in_world',
                     'transform_left_sole_to_world', 'transform_right_sole_to_world',
                     'support_polygon_in_world'):
            value = getattr(self, name)
            if value is not None:
                value = np.array(value, dtype=float)
                value.setflags(write=False)
                object.__setattr__(self, name, value)


def sample_time(t: Any) -> float:
    """``t`` as a float time of a sample [s].

    Raises:
        ConfigError: t is not a number, NaN, infinite or negative.
    """
    try:
        t = float(t)
    except (TypeError, ValueError) as exn:
        raise ConfigError(f'sample time must be a number, got t={t!r}') from exn
    if not t >= 0.0 or t == math.inf:
        raise ConfigError(f'sample time must be finite and >= 0 s, got t={t}')
    return t


def standing_sample(start: StartState, t: float = 0.0,
                    feet: FootGeometry = FootGeometry()) -> PlanSample:
    """Return an idle hold sample: COM held at its start position at rest, ZMP under it.

    Args:
        start: The state to hold (its COM velocity is ignored: the hold is at rest).
        t: Time stamp of the sample [s], finite and >= 0.
        feet: Foot geometry (for the support polygon).

    Raises:
        ConfigError: t is negative or not finite.
    """
    t = sample_time(t)
    pos = start.com.position_in_world
    left, right = start.left_foot, start.right_foot
    return PlanSample(
        t, 'settled', pos, np.zeros(3), np.zeros(3),
        np.array([pos[0], pos[1], start.ground_height]),
        sole_transform(left.position_in_world, left.yaw),
        sole_transform(right.position_in_world, right.yaw), True, True,
        left.yaw + 0.5 * wrap_angle(right.yaw - left.yaw), 1.0, 0.0,
        support_polygon(left, right, feet))

