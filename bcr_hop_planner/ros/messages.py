"""Pure conversions between ROS 2 messages and the planner's types (no node, no clock).

Outgoing: :func:`joint_state`, :func:`point_stamped`, :func:`pose_stamped`, :func:`zmp_markers`,
:func:`diagnostic_array`. Incoming, validated (a bad message raises
:class:`~bcr_hop_planner.exceptions.ConfigError` naming the bad value):
:func:`com_state_from_odometry`, :func:`goal_from_pose_stamped`, :func:`goals_from_pose_array`,
:func:`foot_pose_from_pose_stamped`, :func:`sole_force_from_wrench`.
Stamps are integer nanoseconds of the node clock (``0`` in an incoming stamp means "now").
The marker ``ns``/``id`` scheme is documented in ``msg_docs/zmp_markers.md``.
"""

from __future__ import annotations

import array
import math
from typing import Mapping, Optional, Sequence

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    Point, PointStamped, Pose, PoseArray, PoseStamped, WrenchStamped)
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from rclpy.serialization import serialize_message

from bcr_hop_planner.planning.config import ComState, FootPose, HopGoal
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.ros.raw_messages import (  # noqa: F401 - the stamp limits, used here too
    MarkerPairTemplate, MAX_STAMP_NS, NS_PER_S, stamp_values)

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
    """Return a ``builtin_interfaces/Time`` for ``stamp_ns`` in [0, 2^31 s) [ns]."""
    sec, nanosec = stamp_values(stamp_ns)
    return Time(sec=sec, nanosec=nanosec)


def ns_from_time(stamp: Time) -> int:
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def header(stamp_ns: int, frame_id: str) -> Header:
    """Return a header with the given stamp [ns] and frame."""
    return Header(stamp=time_from_ns(stamp_ns), frame_id=frame_id)


def set_stamp(msg_header: Header, stamp_ns: int) -> None:
    """Set ``msg_header.stamp`` to ``stamp_ns`` [ns] in place (no allocation)."""
    msg_header.stamp.sec, msg_header.stamp.nanosec = stamp_values(stamp_ns)


def _doubles(values: np.ndarray) -> array.array:
    out = array.array('d')
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def fill_joint_state(msg: JointState, stamp_ns: int, names: Sequence[str],
                     positions: np.ndarray, velocities: np.ndarray) -> JointState:
    """Fill ``msg`` with names, positions [rad] and velocities [rad/s]; effort stays empty.

    Raises:
        ConfigError: The arrays do not all have ``len(names)`` entries.
    """
    positions = np.asarray(positions, dtype=float)
    velocities = np.asarray(velocities, dtype=float)
    if positions.shape != (len(names),) or velocities.shape != (len(names),):
        raise ConfigError(f'joint_state needs {len(names)} positions and velocities, got '
                          f'{positions.shape=} {velocities.shape=}')
    set_stamp(msg.header, stamp_ns)
    if len(msg.name) != len(names) or tuple(msg.name) != tuple(names):
        msg.name = list(names)
    msg.position = _doubles(positions)
    msg.velocity = _doubles(velocities)
    return msg


def joint_state(stamp_ns: int, names: Sequence[str], positions: np.ndarray,
                velocities: np.ndarray) -> JointState:
    """Return a JointState with names, positions [rad] and velocities [rad/s]; effort empty."""
    return fill_joint_state(JointState(), stamp_ns, names, positions, velocities)


def _point(xyz: Sequence[float]) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def _set_point(point: Point, xyz: Optional[Sequence[float]]) -> None:
    if xyz is None:
        point.x = point.y = point.z = float('nan')
    else:
        point.x, point.y, point.z = float(xyz[0]), float(xyz[1]), float(xyz[2])


def fill_point_stamped(msg: PointStamped, stamp_ns: int, frame_id: str,
                       xyz: Optional[Sequence[float]]) -> PointStamped:
    """Fill a PointStamped [m]; ``xyz=None`` (undefined, e.g. the ZMP in flight) gives NaNs."""
    set_stamp(msg.header, stamp_ns)
    if msg.header.frame_id != frame_id:
        msg.header.frame_id = frame_id
    _set_point(msg.point, xyz)
    return msg


def point_stamped(stamp_ns: int, frame_id: str, xyz: Optional[Sequence[float]]) -> PointStamped:
    """Return a PointStamped [m]; ``xyz=None`` (undefined, e.g. the ZMP in flight) gives NaNs."""
    return fill_point_stamped(PointStamped(), stamp_ns, frame_id, xyz)


def fill_pose_stamped(msg: PoseStamped, stamp_ns: int, frame_id: str,
                      position: Sequence[float], quaternion_xyzw: Sequence[float]
                      ) -> PoseStamped:
    """Fill a PoseStamped from a position [m] and a quaternion (x, y, z, w)."""
    set_stamp(msg.header, stamp_ns)
    if msg.header.frame_id != frame_id:
        msg.header.frame_id = frame_id
    _set_point(msg.pose.position, position)
    orientation = msg.pose.orientation
    orientation.x, orientation.y, orientation.z, orientation.w = (
        float(value) for value in quaternion_xyzw)
    return msg


def pose_stamped(stamp_ns: int, frame_id: str, position: Sequence[float],
                 quaternion_xyzw: Sequence[float]) -> PoseStamped:
    """Return a PoseStamped from a position [m] and a quaternion (x, y, z, w)."""
    return fill_pose_stamped(PoseStamped(), stamp_ns, frame_id, position, quaternion_xyzw)


def _marker(ns: str, marker_type: int, scale: float,
            rgba: tuple[float, float, float, float]) -> Marker:
    marker = Marker()
    marker.ns = ns
    marker.id = 0
    marker.type = marker_type
    marker.action = Marker.ADD
    marker.scale.x = scale
    marker.scale.y = scale
    marker.scale.z = scale
    marker.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    marker.lifetime = Duration(sec=0, nanosec=0)
    marker.frame_locked = False
    return marker


class ZmpMarkers:
    """Builds the ``zmp_markers`` MarkerArray of each tick, reusing its message objects.

    Scheme (every marker has id 0, ``header.frame_id`` = world frame, infinite lifetime):

    - ``zmp_now`` (SPHERE, red, 0.02 m): planned ZMP now; DELETE in flight. Every tick.
    - ``com_now`` (SPHERE, green, 0.03 m): planned COM now. Every tick.
    - ``support_polygon`` (LINE_STRIP, blue, closed): support polygon at the ground height;
      DELETE in flight. Sent when it changes and at least every ``resend_s``.
    - ``com_trajectory`` (LINE_STRIP, green) and ``zmp_trajectory`` (POINTS, red): the COM path
      and the ZMP points of the current hop; DELETE when idle. Sent when the plan changes and
      at least every ``resend_s``.

    Args:
        frame_id: World frame.
        resend_s: Longest interval between two copies of the markers sent on change [s].
    """

    def __init__(self, frame_id: str, resend_s: float = 1.0) -> None:
        self.frame_id = frame_id
        self.resend_ns = int(resend_s * NS_PER_S)
        self._zmp = _marker(NS_ZMP_NOW, Marker.SPHERE, 0.02, (1.0, 0.1, 0.1, 1.0))
        self._com = _marker(NS_COM_NOW, Marker.SPHERE, 0.03, (0.1, 0.8, 0.1, 1.0))
        self._polygon = _marker(NS_SUPPORT_POLYGON, Marker.LINE_STRIP, 0.004,
                                (0.2, 0.4, 1.0, 1.0))
        self._com_path = _marker(NS_COM_TRAJECTORY, Marker.LINE_STRIP, 0.003,
                                 (0.1, 0.8, 0.1, 0.8))
        self._zmp_path = _marker(NS_ZMP_TRAJECTORY, Marker.POINTS, 0.006, (1.0, 0.1, 0.1, 0.8))
        for marker in (self._zmp, self._com, self._polygon, self._com_path, self._zmp_path):
            marker.header.frame_id = frame_id
        self._polygon_key: Optional[bytes] = None
        self._polygon_sent_ns: Optional[int] = None
        self._paths_key: Optional[int] = None
        self._paths_sent_ns: Optional[int] = None
        self._array = MarkerArray()
        self._templates: dict[int, MarkerPairTemplate] = {}

    def build(self, stamp_ns: int, com_in_world: Sequence[float],
              zmp_in_world: Optional[Sequence[float]], support_polygon_in_world: np.ndarray,
              ground_z: float, trajectories: Optional[tuple[np.ndarray, np.ndarray]],
              trajectories_key: Optional[int]) -> MarkerArray:
        """Return this tick's MarkerArray (the same object, refilled).

        Args:
            stamp_ns: Stamp [ns].
            com_in_world: Planned COM now [m].
            zmp_in_world: Planned ZMP now [m], None in flight.
            support_polygon_in_world: (N, 2) CCW vertices [m]; N < 3 deletes the marker.
            ground_z: Height at which the polygon is drawn [m].
            trajectories: (COM (N, 3), ZMP (M, 3)) of the current hop [m], None when idle.
            trajectories_key: Changes whenever ``trajectories`` change (e.g. ``id(plan)``).
        """
        markers = [self._zmp, self._com]
        stamp = self._com.header.stamp
        set_stamp(self._com.header, stamp_ns)
        _set_point(self._com.pose.position, com_in_world)
        self._zmp.header.stamp = stamp
        if zmp_in_world is None:
            self._zmp.action = Marker.DELETE  # (its pose keeps the last ZMP: ignored)
        else:
            self._zmp.action = Marker.ADD
            _set_point(self._zmp.pose.position, zmp_in_world)
        polygon = np.asarray(support_polygon_in_world, dtype=float).reshape(-1, 2)
        # no polygon (flight): the DELETE does not depend on the (moving) sole height
        key = (polygon.tobytes() + np.float64(ground_z).tobytes() if polygon.shape[0] >= 3
               else b'')
        if (key != self._polygon_key or self._polygon_sent_ns is None
                or stamp_ns - self._polygon_sent_ns >= self.resend_ns):
            if key != self._polygon_key:
                self._polygon_key = key
                if polygon.shape[0] < 3:
                    self._polygon.action = Marker.DELETE
                    self._polygon.points = []
                else:
                    self._polygon.action = Marker.ADD
                    self._polygon.points = [Point(x=float(x), y=float(y), z=float(ground_z))
                                            for x, y in (*polygon, polygon[0])]
            self._polygon.header.stamp = stamp
            self._polygon_sent_ns = stamp_ns
            markers.append(self._polygon)
        if (trajectories_key != self._paths_key or self._paths_sent_ns is None
                or stamp_ns - self._paths_sent_ns >= self.resend_ns):
            if trajectories_key != self._paths_key:
                self._paths_key = trajectories_key
                for marker in (self._com_path, self._zmp_path):
                    marker.action = Marker.DELETE if trajectories is None else Marker.ADD
                if trajectories is None:
                    self._com_path.points = []
                    self._zmp_path.points = []
                else:
                    com_points, zmp_points = trajectories
                    self._com_path.points = [_point(p) for p in np.asarray(com_points)]
                    self._zmp_path.points = [_point(p) for p in np.asarray(zmp_points)]
            self._com_path.header.stamp = stamp
            self._zmp_path.header.stamp = stamp
            self._paths_sent_ns = stamp_ns
            markers.extend((self._com_path, self._zmp_path))
        self._array.markers = markers
        return self._array


    def build_raw(self, stamp_ns: int, com_in_world: Sequence[float],
                  zmp_in_world: Optional[Sequence[float]], support_polygon_in_world: np.ndarray,
                  ground_z: float, trajectories: Optional[tuple[np.ndarray, np.ndarray]],
                  trajectories_key: Optional[int]) -> bytes:
        """Like :meth:`build`, serialized (CDR) for ``Publisher.publish(bytes)``.

        The common tick (only ``zmp_now`` and ``com_now``) is patched into a cached template:
        no Python-to-C message conversion, which is most of the cost of a publish.
        """
        array_msg = self.build(stamp_ns, com_in_world, zmp_in_world, support_polygon_in_world,
                               ground_z, trajectories, trajectories_key)
        if len(array_msg.markers) != 2:
            return serialize_message(array_msg)
        key = self._zmp.action
        template = self._templates.get(key)
        if template is None:
            template = MarkerPairTemplate(array_msg)
            self._templates[key] = template
        zmp = self._zmp.pose.position  # on DELETE: the last ZMP, as in the message path
        return template.encode(stamp_ns, com_in_world, (zmp.x, zmp.y, zmp.z))


def zmp_markers(stamp_ns: int, frame_id: str, com_in_world: Sequence[float],
                zmp_in_world: Optional[Sequence[float]], support_polygon_in_world: np.ndarray,
                ground_z: float, trajectories: Optional[tuple[np.ndarray, np.ndarray]] = None
                ) -> MarkerArray:
    """Return a complete, freshly built MarkerArray (every namespace of :class:`ZmpMarkers`)."""
    builder = ZmpMarkers(frame_id)
    return builder.build(stamp_ns, com_in_world, zmp_in_world, support_polygon_in_world,
                         ground_z, trajectories, None if trajectories is None else 1)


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


def foot_pose_from_pose_stamped(msg: PoseStamped, world_frame: str, what: str
                                ) -> tuple[FootPose, int]:
    """Return (sole placement, stamp [ns]) of a measured sole pose in the world frame.

    The position is the sole frame's origin (the sole centre, on the ground); the yaw is the
    heading of the sole's x axis (any roll and pitch are allowed: a measured sole may rock).

    Raises:
        ConfigError: Another frame, a value that is not finite, a (near) zero quaternion, or a
            sole x axis within 6 deg of the vertical (no heading).
    """
    _check_frame(msg.header.frame_id, world_frame, what)
    p, o = msg.pose.position, msg.pose.orientation
    position = (p.x, p.y, p.z)
    if not all(map(math.isfinite, position)):
        raise ConfigError(f'{what} position must be finite, got {list(position)}')
    quat = (o.x, o.y, o.z, o.w)
    if not all(map(math.isfinite, quat)):
        raise ConfigError(f'{what} orientation must be finite, got {list(quat)}')
    largest = max(map(abs, quat))
    if largest < 1e-6:
        raise ConfigError(f'{what} orientation quaternion is zero: {list(quat)}')
    x, y, z, w = (value / largest for value in quat)  # scaled first: no overflow
    norm2 = x * x + y * y + z * z + w * w
    # the sole's x axis in the world, scaled by the squared norm (its direction is the yaw)
    heading_x, heading_y = norm2 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z)
    if math.hypot(heading_x, heading_y) < 0.1 * norm2:
        raise ConfigError(f'{what} orientation has its x axis (nearly) vertical: no yaw '
                          f'(quaternion {list(quat)})')
    return FootPose(np.array(position), math.atan2(heading_y, heading_x)), \
        ns_from_time(msg.header.stamp)


def sole_force_from_wrench(msg: WrenchStamped, sole_frame: str) -> tuple[float, int]:
    """Return (normal force Fz [N], stamp [ns]) of a sole force-torque measurement.

    The wrench must be in the sole frame (z up, normal to the sole), the frame a ros2_control
    force-torque sensor broadcaster publishes for a sole sensor.

    Raises:
        ConfigError: Another frame, or a force or torque that is not finite.
    """
    if msg.header.frame_id.lstrip('/') != sole_frame.lstrip('/'):
        raise ConfigError(f'a foot wrench must be in its sole frame {sole_frame!r}, got '
                          f'frame_id={msg.header.frame_id!r}')
    f, m = msg.wrench.force, msg.wrench.torque
    force = _finite3(f'{sole_frame} wrench force', f.x, f.y, f.z)
    _finite3(f'{sole_frame} wrench torque', m.x, m.y, m.z)
    return float(force[2]), ns_from_time(msg.header.stamp)


def wrench_stamped(stamp_ns: int, frame_id: str, wrench: Sequence[float]) -> WrenchStamped:
    """A WrenchStamped from (fx, fy, fz, mx, my, mz) [N, N m]."""
    msg = WrenchStamped(header=header(stamp_ns, frame_id))
    f, m = msg.wrench.force, msg.wrench.torque
    f.x, f.y, f.z, m.x, m.y, m.z = (float(value) for value in wrench)
    return msg


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw [rad] of a flat orientation quaternion.

    Raises:
        ConfigError: Non-finite, (near) zero, or tilted by more than ``MAX_GOAL_TILT_RAD``.
    """
    quat = np.array([x, y, z, w], dtype=float)
    if not np.all(np.isfinite(quat)):
        raise ConfigError(f'goal orientation must be finite, got {quat.tolist()}')
    largest = float(np.max(np.abs(quat)))
    if largest < 1e-6:
        raise ConfigError(f'goal orientation quaternion is zero: {quat.tolist()}')
    quat = quat / largest  # scale first: the norm of huge finite components would overflow
    x, y, z, w = quat / float(np.linalg.norm(quat))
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
