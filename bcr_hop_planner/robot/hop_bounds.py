"""The auto-timing bounds of ``HopParams`` derived from a robot's legs and joint limits.

The planning layer cannot see the robot, so the bounds within which ``timing='auto'`` chooses a
hop (``max_takeoff_duration``, ``max_landing_duration``, ``max_flight_apex``,
``min_com_height``, ``max_com_height``, ``max_com_offset``, ``max_hop_distance``) are
``HopParams`` fields whose defaults are :func:`hop_bounds` of the shipped robot, rounded. For
another robot: ``HopParams(**hop_bounds(robot))``.

The derivation, from the left leg at the neutral configuration (legs straight) of the model:
the ankle is the leg's last joint (the sole frame's), the knee the joint nearest to halfway
between the ankle and the leg's first joint, the hip the knee's parent joint; ``L`` is the
hip-ankle distance, ``e`` the height of the ankle above the sole, ``c`` the height of the COM
above the hip.

* ``max_com_height = c + e + L cos(0.25)``: the knee bent at least 0.5 rad (a straight knee is
  singular for the IK).
* ``min_com_height = c + e + L cos(phi)`` with ``phi = 0.75 * knee range / 2``: the squat with
  thigh and shank symmetric, a quarter of the knee range kept for the IK.
* ``max_flight_apex``: half that stroke (the COM is thrown over the stroke).
* ``max_com_offset = sqrt((L cos 0.25)^2 - (z - c - e)^2)`` at the COM height ``z`` of lift-off:
  how far the ankle reaches horizontally from under the hip.
* ``max_takeoff_duration = max_landing_duration = 2.5 / w``, ``w = sqrt(g / z)``: after 2.5 time
  constants of the inverted pendulum a longer support only lets the COM diverge.
* ``max_hop_distance``: the leg, hip to sole.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import ModelError

_MIN_KNEE_BEND = 0.5  # [rad]
_SQUAT_FRACTION = 0.75
_SUPPORT_TIME_CONSTANTS = 2.5


def hop_bounds(robot, com_height: float = 0.27, gravity: float = 9.8) -> dict[str, float]:
    """Return the auto-timing bounds of ``HopParams`` for ``robot`` (module docstring).

    Args:
        robot: A :class:`~bcr_hop_planner.robot.model.RobotModel`.
        com_height: COM height above the ground at lift-off (``HopParams.z1``) [m].
        gravity: g [m/s^2].

    Returns:
        ``{field: value}`` for the HopParams fields named in the module docstring.

    Raises:
        ModelError: The left leg has fewer than three joints, or the COM height is out of
            the leg's reach.
    """
    model = robot.model
    data = model.createData()
    q = pin.neutral(model)
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    sole_frame = model.frames[robot.left_sole_frame_id]
    chain = []
    joint = sole_frame.parentJoint
    while joint > 1:  # 1 is the floating base
        chain.append(joint)
        joint = model.parents[joint]
    if len(chain) < 3:
        raise ModelError(f'the left leg needs hip, knee and ankle joints, got {len(chain)} '
                         f'joint(s) above {sole_frame.name!r}')
    position = {j: np.array(data.oMi[j].translation) for j in chain}
    ankle = position[chain[0]]
    middle = 0.5 * (ankle + position[chain[-1]])
    knee = min(chain[1:-1], key=lambda j: float(np.linalg.norm(position[j] - middle)))
    hip = position[model.parents[knee]]
    sole = np.array(data.oMf[robot.left_sole_frame_id].translation)
    com = np.array(pin.centerOfMass(model, data, q, False))
    knee_range = float(model.upperPositionLimit[model.joints[knee].idx_q]
                       - model.lowerPositionLimit[model.joints[knee].idx_q])
    leg = float(np.linalg.norm(hip - ankle))
    ankle_height = float(ankle[2] - sole[2])
    com_above_hip = float(com[2] - hip[2])
    extended = leg * math.cos(0.5 * _MIN_KNEE_BEND)
    squat = leg * math.cos(_SQUAT_FRACTION * 0.5 * knee_range)
    high = com_above_hip + ankle_height + extended
    low = com_above_hip + ankle_height + squat
    vertical = com_height - com_above_hip - ankle_height
    if not 0.0 < vertical < extended:
        raise ModelError(f"com_height={com_height} m is out of the leg's reach (hip-ankle "
                         f'{leg:.4f} m, ankle {ankle_height:.4f} m, COM {com_above_hip:.4f} m '
                         'above the hip)')
    support = _SUPPORT_TIME_CONSTANTS / math.sqrt(gravity / com_height)
    return {
        'max_takeoff_duration': support,
        'max_landing_duration': support,
        'max_flight_apex': 0.5 * (high - low),
        'min_com_height': low,
        'max_com_height': high,
        'max_com_offset': math.sqrt(extended * extended - vertical * vertical),
        'max_hop_distance': float(np.linalg.norm(hip - sole)),
    }
