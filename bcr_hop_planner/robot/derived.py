"""Robot-specific planner inputs derived from the model: sole size, stance, hop heights.

A new robot should need only its frame names and a posture; what the planner needs besides is
derived here from the URDF (the node does it for every parameter given as 0,
:mod:`bcr_hop_planner.ros.params`):

* :func:`sole_size`: length and width of the sole rectangle, centred on the sole frame, from
  the collision primitives (box, sphere, cylinder) of the sole's link that reach down to the
  sole plane (within :data:`SOLE_PLANE_TOLERANCE`): ``2 max |x|`` and ``2 max |y|`` of their
  lowest points, in the sole frame (a sphere touches at its centre's x, y; a box at its
  bottom corners; a cylinder at its rim). Meshes are not read.
* :func:`standing_com_height`: COM height above the soles at the reference posture (base
  upright, soles at their mean height).
* :func:`half_separation`: half the lateral distance between the two sole frames at the
  reference posture.
* :func:`scaled_heights`: the node's shipped ``z1, z2, zT`` (``SHIPPED_HOP_PARAMS``) scaled by the
  ratio of the standing COM heights (``com_height / 0.26``); exactly the shipped numbers at
  0.26 m.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import ModelError
from bcr_hop_planner.planning.config import shipped_hop_params

#: Standing COM height of the shipped robot (``start.com_height``), the reference of
#: :func:`scaled_heights` [m].
SHIPPED_COM_HEIGHT = 0.26
#: A collision point within this distance of the sole plane supports the sole [m].
SOLE_PLANE_TOLERANCE = 0.002
_CYLINDER_RIM_POINTS = 16


def scaled_heights(com_height: float) -> dict[str, float]:
    """Return ``{'z1', 'z2', 'zT'}``: the shipped robot's, times ``com_height / 0.26``.

    Args:
        com_height: Standing COM height of the robot above the ground [m], > 0.

    Raises:
        ModelError: ``com_height`` not a positive finite number.
    """
    com_height = float(com_height)
    if not np.isfinite(com_height) or com_height <= 0.0:
        raise ModelError(f'com_height must be > 0 m to scale the hop heights, got '
                         f'{com_height=}')
    ratio = com_height / SHIPPED_COM_HEIGHT
    shipped = shipped_hop_params()
    return {name: getattr(shipped, name) * ratio for name in ('z1', 'z2', 'zT')}


def standing_configuration_guess(robot) -> np.ndarray:
    """The reference posture with the base upright and the soles' mean height at z = 0."""
    q = robot.reference_configuration()
    left = robot.left_sole_transform(q)[2, 3]
    right = robot.right_sole_transform(q)[2, 3]
    q[2] -= 0.5 * (left + right)
    return q


def standing_com_height(robot) -> float:
    """COM height above the soles at the reference posture, base upright [m].

    Raises:
        ModelError: The COM is not above the soles (wrong sole frames or posture).
    """
    q = standing_configuration_guess(robot)
    height = float(robot.com_position(q)[2])
    if not height > 0.0:
        raise ModelError(f'the COM is {height:.4f} m above the soles at the reference posture:'
                         ' check the sole frames and the posture')
    return height


def half_separation(robot) -> float:
    """Half the lateral distance between the sole frames at the reference posture [m].

    Raises:
        ModelError: The soles are not side by side (left sole not on the base's +y side).
    """
    q = standing_configuration_guess(robot)
    rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    left = rotation.T @ robot.left_sole_transform(q)[:3, 3]
    right = rotation.T @ robot.right_sole_transform(q)[:3, 3]
    half = 0.5 * float(left[1] - right[1])
    if not half > 0.0:
        raise ModelError(f'the left sole must be on the +y side of the right one at the '
                         f'reference posture, got half separation {half:.4f} m')
    return half


def _links_on_joint(robot, joint_id: int) -> dict[str, pin.SE3]:
    """URDF links whose body frame moves with ``joint_id``: name -> placement in the joint."""
    return {frame.name: frame.placement for frame in robot.model.frames
            if frame.type == pin.FrameType.BODY and int(frame.parentJoint) == joint_id}


def _origin(element) -> pin.SE3:
    origin = element.find('origin')
    xyz = [0.0, 0.0, 0.0] if origin is None else [
        float(v) for v in origin.get('xyz', '0 0 0').split()]
    rpy = [0.0, 0.0, 0.0] if origin is None else [
        float(v) for v in origin.get('rpy', '0 0 0').split()]
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz))


def _lowest_points(geometry, placement: pin.SE3) -> np.ndarray:
    """Points of a primitive that can touch a plane below it, in the placement's parent frame."""
    shape = next(iter(geometry), None)
    if shape is None:
        return np.zeros((0, 3))
    rotation, origin = placement.rotation, placement.translation
    if shape.tag == 'sphere':
        radius = float(shape.get('radius'))
        return (origin - np.array([0.0, 0.0, radius]))[None, :]
    if shape.tag == 'box':
        half = 0.5 * np.array([float(v) for v in shape.get('size').split()])
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return origin + (local * half) @ rotation.T
    if shape.tag == 'cylinder':
        radius, length = float(shape.get('radius')), float(shape.get('length'))
        angles = np.linspace(0.0, 2.0 * np.pi, _CYLINDER_RIM_POINTS, endpoint=False)
        local = np.array([[radius * np.cos(a), radius * np.sin(a), sz * 0.5 * length]
                          for a in angles for sz in (-1, 1)])
        return origin + local @ rotation.T
    return np.zeros((0, 3))   # meshes are not read


def sole_contact_points(robot, side: str) -> np.ndarray:
    """Collision points of one sole's link on the sole plane, in the sole frame (N, 3) [m].

    Args:
        robot: A :class:`~bcr_hop_planner.robot.model.RobotModel` with its URDF text.
        side: ``'left'`` or ``'right'``.

    Raises:
        ModelError: No URDF text, or no collision primitive of the sole's link reaches the
            sole plane (the message gives the lowest point found).
    """
    if robot.model_urdf_xml is None:
        raise ModelError('the sole size from the collision geometry needs the URDF text')
    frame_id = robot.left_sole_frame_id if side == 'left' else robot.right_sole_frame_id
    sole = robot.model.frames[frame_id]
    joint_to_sole = sole.placement.inverse()
    links = _links_on_joint(robot, int(sole.parentJoint))
    root = ElementTree.fromstring(robot.model_urdf_xml.encode('utf-8'))
    points = []
    for link in root.iter('link'):
        name = link.get('name')
        if name not in links:
            continue
        for collision in link.findall('collision'):
            geometry = collision.find('geometry')
            if geometry is None:
                continue
            in_joint = links[name] * _origin(collision)
            found = _lowest_points(geometry, in_joint)
            if len(found):
                points.append(found @ joint_to_sole.rotation.T + joint_to_sole.translation)
    where = f'{sole.name!r} (links {sorted(links)})'
    if not points:
        raise ModelError(f'no box, sphere or cylinder collision geometry moves with sole '
                         f'frame {where}: give the sole size as parameters '
                         '(feet.length, feet.width)')
    points = np.vstack(points)
    touching = points[np.abs(points[:, 2]) <= SOLE_PLANE_TOLERANCE]
    if len(touching) < 3:
        raise ModelError(f'{len(touching)} collision point(s) of {where} lie on the sole plane '
                         f'(lowest at z = {points[:, 2].min():+.4f} m in the sole frame): move '
                         'the sole frame onto the sole (robot.sole_offset_xyz) or give the '
                         'sole size as parameters (feet.length, feet.width)')
    return touching


def sole_size(robot) -> tuple[float, float]:
    """Length and width [m] of the sole rectangle, centred on the sole frames (both feet).

    ``2 max |x|`` and ``2 max |y|`` of :func:`sole_contact_points` over both soles.

    Raises:
        ModelError: As :func:`sole_contact_points`.
    """
    points = np.vstack([sole_contact_points(robot, side) for side in ('left', 'right')])
    return 2.0 * float(np.abs(points[:, 0]).max()), 2.0 * float(np.abs(points[:, 1]).max())
