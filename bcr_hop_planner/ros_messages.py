"""Pure conversions between ROS 2 messages and the planner's types (no node, no clock).

Outgoing: :func:`joint_state`, :func:`point_stamped`, :func:`pose_stamped`, :func:`zmp_markers`,
:func:`diagnostic_array`. Incoming, validated (a bad message raises
:class:`~bcr_hop_planner.exceptions.ConfigError` naming the bad value):
:func:`com_state_from_odometry`, :func:`goal_from_pose_stamped`, :func:`goals_from_pose_array`.
Stamps are integer nanoseconds of the node clock (``0`` in an incoming stamp means "now").
The marker ``ns``/``id`` scheme is documented in ``msg_docs/zmp_markers.md``.
"""

from __future__ import annotations

import math
from typing import Mapping, Optional, Sequence

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from bcr_hop_planner.config import ComState, HopGoal
from bcr_hop_planner.exceptions import ConfigError

NS_PER_S = 1_000_000_000
# Largest roll/pitch accepted in a goal orientation [rad]: goals are flat landing poses.
MAX_GOAL_TILT_RAD = 0.01

# Marker namespaces (id 0 unless noted); see msg_docs/zmp_markers.md.
NS_ZMP_NOW = 'zmp_now'
NS_COM_NOW = 'com_now'
NS_SUPPORT_POLYGON = 'support_polygon'
NS_ZMP_TRAJECTORY = 'zmp_trajectory'
NS_COM_TRAJECTORY = 'com_trajectory'
DIAGNOSTIC_NAME = 'bcr_hop_planner: planner_node'
DIAGNOSTIC_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN,
                     'error': DiagnosticStatus.ERROR, 'stale': DiagnosticStatus.STALE}


def time_from_ns(stamp_ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` for ``stamp_ns`` [ns] >= 0."""
    stamp_ns = int(stamp_ns)
    if stamp_ns < 0:
        raise ConfigError(f'stamp must be >= 0 ns, got {stamp_ns=}')
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def ns_from_time(stamp: Time) -> int:
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str) -> Header:
    """Return a header with the given stamp [ns] and frame."""
    return Header(stamp=time_from_ns(stamp_ns), frame_id=frame_id)


def joint_state(stamp_ns: int, names: Sequence[str], positions: np.ndarray,
                velocities: np.ndarray) -> JointState:
    """Return a JointState with names, positions [rad] and velocities [rad/s]; effort empty.

    Raises:
        ConfigError: The arrays do not all have ``len(names)`` entries.
    """
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    if positions.shape != (len(names),) or velocities.shape != (len(names),):
        raise ConfigError(f'joint_state needs {len(names)} positions and velocities, got '
                          f'{positions.shape=} {velocities.shape=}')
    msg = JointState()
    msg.header = header(stamp_ns, '')
    msg.name = list(names)
    msg.position = positions.tolist()
    msg.velocity = velocities.tolist()
    return msg


def _point(xyz: Sequence[float]) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def point_stamped(stamp_ns: int, frame_id: str, xyz: Optional[Sequence[float]]) -> PointStamped:
    """Return a PointStamped [m]; ``xyz=None`` (undefined, e.g. the ZMP in flight) gives NaNs."""
    nan = float('nan')
    return PointStamped(header=header(stamp_ns, frame_id),
                        point=_point((nan, nan, nan) if xyz is None else xyz))


def pose_stamped(stamp_ns: int, frame_id: str, position: Sequence[float],
                 quaternion_xyzw: Sequence[float]) -> PoseStamped:
    """Return a PoseStamped from a position [m] and a quaternion (x, y, z, w)."""
    msg = PoseStamped(header=header(stamp_ns, frame_id))
    msg.pose.position = _point(position)
    x, y, z, w = (float(value) for value in quaternion_xyzw)
    msg.pose.orientation.x, msg.pose.orientation.y = x, y
    msg.pose.orientation.z, msg.pose.orientation.w = z, w
    return msg


def _marker(stamp: Time, frame_id: str, ns: str, marker_id: int, marker_type: int,
            scale: float, rgba: tuple[float, float, float, float]) -> Marker:
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = frame_id
    marker.ns = ns
    marker.id = marker_id
    marker.type = marker_type
    marker.action = Marker.ADD
    marker.scale.x = scale
    marker.scale.y = scale
    marker.scale.z = scale
    marker.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    marker.lifetime = Duration(sec=0, nanosec=0)
    marker.frame_locked = False
    return marker


def _deleted(stamp: Time, frame_id: str, ns: str, marker_id: int = 0) -> Marker:
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = frame_id
    marker.ns = ns
    marker.id = marker_id
    marker.action = Marker.DELETE
    return marker


def zmp_markers(stamp_ns: int, frame_id: str, com_in_world: Sequence[float],
                zmp_in_world: Optional[Sequence[float]], support_polygon_in_world: np.ndarray,
                ground_z: float, trajectories: Optional[tuple[np.ndarray, np.ndarray]] = None,
                send_trajectories: bool = False) -> MarkerArray:
    """Return the visualisation markers of one tick.

    Args:
        stamp_ns: Stamp [ns].
        frame_id: World frame.
        com_in_world: Planned COM now [m].
        zmp_in_world: Planned ZMP now [m], None in flight (the marker is deleted).
        support_polygon_in_world: (N, 2) CCW vertices [m]; N < 3 deletes the marker.
        ground_z: Height at which the polygon is drawn [m].
        trajectories: (com (N, 3), zmp (M, 3)) polylines of the current hop [m], or None
            (idle: the trajectory markers are deleted).
        send_trajectories: Include the trajectory markers (they change only with the plan).

    Returns:
        The MarkerArray (``zmp_now``, ``com_now``, ``support_polygon`` every tick, plus
        ``com_trajectory`` and ``zmp_trajectory`` when ``send_trajectories``).
    """
    stamp = time_from_ns(stamp_ns)
    markers = []
    if zmp_in_world is None:
        markers.append(_deleted(stamp, frame_id, NS_ZMP_NOW))
    else:
        zmp = _marker(stamp, frame_id, NS_ZMP_NOW, 0, Marker.SPHERE, 0.02, (1.0, 0.1, 0.1, 1.0))
        zmp.pose.position = _point(zmp_in_world)
        markers.append(zmp)
    com = _marker(stamp, frame_id, NS_COM_NOW, 0, Marker.SPHERE, 0.03, (0.1, 0.8, 0.1, 1.0))
    com.pose.position = _point(com_in_world)
    markers.append(com)
    polygon = np.asarray(support_polygon_in_world, dtype=float).reshape(-1, 2)
    if polygon.shape[0] < 3:
        markers.append(_deleted(stamp, frame_id, NS_SUPPORT_POLYGON))
    else:
        strip = _marker(stamp, frame_id, NS_SUPPORT_POLYGON, 0, Marker.LINE_STRIP, 0.004,
                        (0.2, 0.4, 1.0, 1.0))
        strip.points = [Point(x=float(x), y=float(y), z=float(ground_z))
                        for x, y in (*polygon, polygon[0])]
        markers.append(strip)
    if send_trajectories:
        if trajectories is None:
            markers.append(_deleted(stamp, frame_id, NS_COM_TRAJECTORY))
            markers.append(_deleted(stamp, frame_id, NS_ZMP_TRAJECTORY))
        else:
            com_points, zmp_points = trajectories
            line = _marker(stamp, frame_id, NS_COM_TRAJECTORY, 0, Marker.LINE_STRIP, 0.003,
                           (0.1, 0.8, 0.1, 0.8))
            line.points = [_point(p) for p in np.asarray(com_points, dtype=float)]
            markers.append(line)
            dots = _marker(stamp, frame_id, NS_ZMP_TRAJECTORY, 0, Marker.POINTS, 0.006,
                           (1.0, 0.1, 0.1, 0.8))
            dots.points = [_point(p) for p in np.asarray(zmp_points, dtype=float)]
            markers.append(dots)
    return MarkerArray(markers=markers)


def diagnostic_array(stamp_ns: int, level: str, message: str, values: Mapping[str, object],
                     name: str = DIAGNOSTIC_NAME, hardware_id: str = '') -> DiagnosticArray:
    """Return a DiagnosticArray with one status; ``values`` become KeyValue strings.

    Args:
        stamp_ns: Stamp [ns].
        level: 'ok', 'warn', 'error' or 'stale'.
        message: Status summary.
        values: Key -> value (formatted with ``str``; floats with ``repr``).
        name: Status name.
        hardware_id: Status hardware id.

    Raises:
        ConfigError: Unknown level.
    """
    if level not in DIAGNOSTIC_LEVELS:
        raise ConfigError(f'level must be one of {sorted(DIAGNOSTIC_LEVELS)}, got {level=}')
    status = DiagnosticStatus(level=DIAGNOSTIC_LEVELS[level], name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=str(key), value=repr(value) if isinstance(value, float)
                              else str(value)) for key, value in values.items()]
    return DiagnosticArray(header=header(stamp_ns, ''), status=[status])


def _check_frame(frame_id: str, world_frame: str, what: str) -> None:
    if frame_id.lstrip('/') != world_frame.lstrip('/'):
        raise ConfigError(f'{what} must be in the world frame {world_frame!r}, got '
                          f'frame_id={frame_id!r}')


def _finite3(name: str, x: float, y: float, z: float) -> np.ndarray:
    vector = np.array([x, y, z], dtype=float)
    if not np.all(np.isfinite(vector)):
        raise ConfigError(f'{name} must be finite, got {name}={vector.tolist()}')
    return vector


def com_state_from_odometry(msg: Odometry, world_frame: str) -> tuple[ComState, int]:
    """Return (COM state, stamp [ns]) from an Odometry (position and linear velocity).

    Raises:
        ConfigError: Frame is not ``world_frame`` or a value is not finite.
    """
    _check_frame(msg.header.frame_id, world_frame, 'com_state')
    p = msg.pose.pose.position
    v = msg.twist.twist.linear
    position = _finite3('com_state position', p.x, p.y, p.z)
    velocity = _finite3('com_state velocity', v.x, v.y, v.z)
    return ComState(position, velocity), ns_from_time(msg.header.stamp)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw [rad] of a flat orientation quaternion.

    Raises:
        ConfigError: Non-finite, (near) zero, or tilted by more than ``MAX_GOAL_TILT_RAD``.
    """
    quat = np.array([x, y, z, w], dtype=float)
    if not np.all(np.isfinite(quat)):
        raise ConfigError(f'goal orientation must be finite, got {quat.tolist()}')
    norm = float(np.linalg.norm(quat))
    if norm < 1e-6:
        raise ConfigError(f'goal orientation quaternion is zero: {quat.tolist()}')
    x, y, z, w = quat / norm
    # z axis of the rotated frame: its angle from the world z is the tilt
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)
    tilt = math.acos(max(-1.0, min(1.0, cos_tilt)))
    if tilt > MAX_GOAL_TILT_RAD:
        raise ConfigError(f'goal orientation must be a pure yaw (flat landing), got a tilt of '
                          f'{tilt=:.4f} rad > {MAX_GOAL_TILT_RAD} rad')
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def goal_from_pose(pose: Pose) -> HopGoal:
    """Return the hop goal of a landing pose: (x, y) midpoint, yaw, z = landing ground height."""
    position = _finite3('goal position', pose.position.x, pose.position.y, pose.position.z)
    o = pose.orientation
    yaw = yaw_from_quaternion(o.x, o.y, o.z, o.w)
    return HopGoal(position[:2], yaw=yaw, ground_height=float(position[2]))


def goal_from_pose_stamped(msg: PoseStamped, world_frame: str) -> tuple[HopGoal, int]:
    """Return (goal, stamp [ns]) of a ``hop_goal`` message.

    Raises:
        ConfigError: Other frame, non-finite values, zero or tilted quaternion.
    """
    _check_frame(msg.header.frame_id, world_frame, 'hop_goal')
    return goal_from_pose(msg.pose), ns_from_time(msg.header.stamp)


def goals_from_pose_array(msg: PoseArray, world_frame: str) -> tuple[list[HopGoal], int]:
    """Return (goals, stamp [ns]) of a ``hop_goals`` message; the whole array or nothing.

    Raises:
        ConfigError: Other frame, empty array, or any bad pose (its index is named).
    """
    _check_frame(msg.header.frame_id, world_frame, 'hop_goals')
    if not msg.poses:
        raise ConfigError('hop_goals is empty: send at least one pose')
    goals = []
    for index, pose in enumerate(msg.poses):
        try:
            goals.append(goal_from_pose(pose))
        except ConfigError as exn:
            raise ConfigError(f'hop_goals pose {index}: {exn}') from exn
    return goals, ns_from_time(msg.header.stamp)


def goal_poses(goals: Sequence[tuple[float, float, float]], ground_z: float = 0.0
               ) -> list[Pose]:
    """Return landing poses for (x [m], y [m], yaw [rad]) triples (used by ``bcr-hop goal``)."""
    poses = []
    for x, y, yaw in goals:
        pose = Pose()
        pose.position = Point(x=float(x), y=float(y), z=float(ground_z))
        pose.orientation.z = math.sin(0.5 * float(yaw))
        pose.orientation.w = math.cos(0.5 * float(yaw))
        poses.append(pose)
    return poses
