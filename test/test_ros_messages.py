"""Conversions between the planner's types and ROS messages (real message classes)."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Pose, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker

from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.ros import raw_messages as rmr
from bcr_hop_planner.exceptions import ConfigError

RNG_SEED = 11


def quaternion_of_yaw(yaw: float) -> tuple[float, float, float, float]:
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def test_stamps_round_trip_in_integer_nanoseconds():
    rng = np.random.default_rng(RNG_SEED)
    randoms = rng.integers(0, rm.MAX_STAMP_NS, 20).tolist()
    for stamp in [0, 1, 999_999_999, 1_000_000_000, rm.MAX_STAMP_NS - 1, *randoms]:
        assert rm.ns_from_time(rm.time_from_ns(stamp)) == stamp
    for bad in (-1, rm.MAX_STAMP_NS):
        with pytest.raises(ConfigError, match='stamp'):
            rm.time_from_ns(bad)


def test_joint_state_has_names_positions_velocities_and_no_effort():
    names = ('a', 'b', 'c')
    msg = rm.joint_state(5, names, np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 3.0]))
    assert list(msg.name) == list(names) and list(msg.position) == [0.1, 0.2, 0.3]
    assert list(msg.velocity) == [1.0, 2.0, 3.0] and len(msg.effort) == 0
    assert rm.ns_from_time(msg.header.stamp) == 5
    with pytest.raises(ConfigError, match='3 positions'):
        rm.joint_state(5, names, np.zeros(2), np.zeros(3))


def test_refilling_a_message_changes_only_what_it_must():
    msg = rm.joint_state(1, ('a', 'b'), np.zeros(2), np.zeros(2))
    names = msg.name
    rm.fill_joint_state(msg, 2, ('a', 'b'), np.ones(2), np.ones(2))
    assert msg.name is names and list(msg.position) == [1.0, 1.0]
    assert rm.ns_from_time(msg.header.stamp) == 2


def test_points_and_poses_carry_frame_stamp_and_values():
    point = rm.point_stamped(7, 'world', [1.0, 2.0, 3.0])
    assert point.header.frame_id == 'world' and (point.point.x, point.point.z) == (1.0, 3.0)
    undefined = rm.point_stamped(7, 'world', None)
    assert all(math.isnan(v) for v in (undefined.point.x, undefined.point.y, undefined.point.z))
    pose = rm.pose_stamped(9, 'world', [0.1, 0.2, 0.3], [0.0, 0.0, 0.6, 0.8])
    assert (pose.pose.orientation.z, pose.pose.orientation.w) == (0.6, 0.8)
    assert rm.ns_from_time(pose.header.stamp) == 9


def test_com_state_from_odometry_reads_position_and_linear_velocity():
    msg = Odometry()
    msg.header = rm.header(123, 'world')
    msg.pose.pose.position.x, msg.pose.pose.position.z = 0.01, 0.26
    msg.twist.twist.linear.x, msg.twist.twist.linear.y = 0.2, -0.1
    com, stamp = rm.com_state_from_odometry(msg, 'world')
    assert stamp == 123
    np.testing.assert_array_equal(com.position_in_world, [0.01, 0.0, 0.26])
    np.testing.assert_array_equal(com.velocity_in_world, [0.2, -0.1, 0.0])
    msg.header.frame_id = 'odom'
    with pytest.raises(ConfigError, match="'world'"):
        rm.com_state_from_odometry(msg, 'world')
    msg.header.frame_id = '/world'  # a leading slash names the same frame
    rm.com_state_from_odometry(msg, 'world')
    msg.twist.twist.linear.z = float('nan')
    with pytest.raises(ConfigError, match='velocity'):
        rm.com_state_from_odometry(msg, 'world')


def test_goal_yaw_round_trips_for_random_yaws():
    rng = np.random.default_rng(RNG_SEED)
    for yaw in rng.uniform(-math.pi + 1e-6, math.pi - 1e-6, 50):
        pose = rm.goal_poses([(0.1, -0.2, float(yaw))], ground_z=0.03)[0]
        msg = PoseStamped(header=rm.header(0, 'world'), pose=pose)
        goal, stamp = rm.goal_from_pose_stamped(msg, 'world')
        assert stamp == 0 and goal.yaw == pytest.approx(yaw, abs=1e-12)
        assert goal.ground_height == 0.03
        np.testing.assert_allclose(goal.landing_midpoint_in_world, [0.1, -0.2])


def test_bad_goals_are_rejected_with_a_reason():
    msg = PoseStamped(header=rm.header(0, 'map'), pose=rm.goal_poses([(0.05, 0.0, 0.0)])[0])
    with pytest.raises(ConfigError, match='frame'):
        rm.goal_from_pose_stamped(msg, 'world')
    msg.header.frame_id = 'world'
    msg.pose.orientation.x, msg.pose.orientation.w = math.sin(0.1), math.cos(0.1)  # rolled
    with pytest.raises(ConfigError, match='tilt'):
        rm.goal_from_pose_stamped(msg, 'world')
    msg.pose.orientation.x = msg.pose.orientation.w = 0.0
    with pytest.raises(ConfigError, match='zero'):
        rm.goal_from_pose_stamped(msg, 'world')
    msg.pose = rm.goal_poses([(float('inf'), 0.0, 0.0)])[0]
    with pytest.raises(ConfigError, match='finite'):
        rm.goal_from_pose_stamped(msg, 'world')


def test_a_pose_array_is_taken_whole_or_rejected_naming_the_bad_pose():
    poses = rm.goal_poses([(0.05, 0.0, 0.0), (0.1, 0.0, 0.2)])
    goals, _ = rm.goals_from_pose_array(PoseArray(header=rm.header(0, 'world'), poses=poses),
                                        'world')
    assert [g.landing_midpoint_in_world[0] for g in goals] == [0.05, 0.1]
    bad = Pose()
    bad.orientation.w = 0.0
    with pytest.raises(ConfigError, match='pose 2'):
        rm.goals_from_pose_array(PoseArray(header=rm.header(0, 'world'),
                                           poses=[*poses, bad]), 'world')
    with pytest.raises(ConfigError, match='empty'):
        rm.goals_from_pose_array(PoseArray(header=rm.header(0, 'world')), 'world')


def _by_ns(array) -> dict[str, Marker]:
    markers = {marker.ns: marker for marker in array.markers}
    assert len(markers) == len(array.markers)  # one marker per namespace
    return markers


def test_markers_have_a_stable_scheme_frame_and_are_deleted_when_undefined():
    polygon = np.array([[0.0, -0.1], [0.1, -0.1], [0.1, 0.1], [0.0, 0.1]])
    paths = (np.array([[0.0, 0.0, 0.26], [0.05, 0.0, 0.27]]), np.array([[0.0, 0.0, 0.0]]))
    builder = rm.ZmpMarkers('world', resend_s=1.0)
    first = _by_ns(builder.build(10, [0.0, 0.0, 0.26], [0.0, 0.0, 0.0], polygon, 0.0, paths, 1))
    assert set(first) == {rm.NS_ZMP_NOW, rm.NS_COM_NOW, rm.NS_SUPPORT_POLYGON,
                          rm.NS_COM_TRAJECTORY, rm.NS_ZMP_TRAJECTORY}
    for marker in first.values():
        assert marker.header.frame_id == 'world' and marker.id == 0
        assert marker.action == Marker.ADD and rm.ns_from_time(marker.header.stamp) == 10
        assert marker.scale.x > 0 and marker.color.a > 0
    polygon_points = first[rm.NS_SUPPORT_POLYGON].points
    assert len(polygon_points) == 5 and polygon_points[0] == polygon_points[-1]  # closed
    # unchanged polygon and plan: only the per-tick markers
    second = _by_ns(builder.build(20, [0.0, 0.0, 0.26], None, np.zeros((0, 2)), 0.0, paths, 1))
    assert second[rm.NS_ZMP_NOW].action == Marker.DELETE  # flight: no ZMP
    assert second[rm.NS_SUPPORT_POLYGON].action == Marker.DELETE  # changed: sent
    assert rm.NS_COM_TRAJECTORY not in second
    third = _by_ns(builder.build(30, [0.0, 0.0, 0.26], None, np.zeros((0, 2)), 0.0, paths, 1))
    assert set(third) == {rm.NS_ZMP_NOW, rm.NS_COM_NOW}
    # re-sent after resend_s, and deleted when idle
    late = _by_ns(builder.build(20 + 10**9, [0.0, 0.0, 0.26], None, np.zeros((0, 2)), 0.0,
                                None, None))
    assert late[rm.NS_COM_TRAJECTORY].action == Marker.DELETE
    assert rm.NS_SUPPORT_POLYGON in late


def test_diagnostics_have_level_name_and_string_values():
    msg = rm.diagnostic_array(5, 'warn', 'stale', {'queue_length': 2, 'zmp_margin_m': 0.01})
    status = msg.status[0]
    assert status.level == DiagnosticStatus.WARN and status.name == rm.DIAGNOSTIC_NAME
    assert {kv.key: kv.value for kv in status.values} == {'queue_length': '2',
                                                          'zmp_margin_m': '0.01'}
    with pytest.raises(ConfigError, match='level'):
        rm.diagnostic_array(5, 'fatal', '', {})


def same(raw: bytes, msg) -> bool:
    """raw deserializes to msg (rclpy's own serializer leaves garbage in the CDR padding, so
    bytes cannot be compared; NaNs are compared as NaNs)."""
    decoded = deserialize_message(raw, type(msg))
    reference = deserialize_message(serialize_message(msg), type(msg))  # float32 fields
    return str(decoded) == str(reference)


def test_raw_encoders_decode_to_the_same_messages():
    rng = np.random.default_rng(RNG_SEED)
    for count in (0, 1, 5, 20):
        names = tuple(f'joint_{i}' * (i % 3 + 1) for i in range(count))  # varied lengths
        raw = rmr.RawJointState(names)
        for _ in range(5):
            stamp = int(rng.integers(0, rm.MAX_STAMP_NS))
            positions, velocities = rng.normal(size=count), rng.normal(size=count)
            assert same(raw.encode(stamp, positions, velocities),
                        rm.joint_state(stamp, names, positions, velocities))
    for frame in ('world', 'w', 'a_long_world_frame'):
        point, pose = rmr.RawPointStamped(frame), rmr.RawPoseStamped(frame)
        for _ in range(5):
            stamp = int(rng.integers(0, rm.MAX_STAMP_NS))
            xyz, quaternion = rng.normal(size=3), rng.normal(size=4)
            assert same(point.encode(stamp, xyz), rm.point_stamped(stamp, frame, xyz))
            assert same(point.encode(stamp, None), rm.point_stamped(stamp, frame, None))
            assert same(pose.encode(stamp, xyz, quaternion),
                        rm.pose_stamped(stamp, frame, xyz, quaternion))
    with pytest.raises(ConfigError, match='positions'):
        rmr.RawJointState(('a',)).encode(0, np.zeros(2), np.zeros(2))


def test_raw_markers_match_the_message_path_on_every_kind_of_tick():
    rng = np.random.default_rng(RNG_SEED)
    polygon = np.array([[0.0, -0.1], [0.1, -0.1], [0.1, 0.1], [0.0, 0.1]])
    paths = (rng.normal(size=(10, 3)), rng.normal(size=(4, 3)))
    raw_builder, msg_builder = rm.ZmpMarkers('world'), rm.ZmpMarkers('world')
    stamp = 10**9
    for tick in range(40):
        stamp += 2_000_000
        com = rng.normal(size=3)
        flight = 10 <= tick < 20
        zmp = None if flight else rng.normal(size=3)
        shape = np.zeros((0, 2)) if flight else polygon
        key = None if tick < 5 else 1
        args = (stamp, com, zmp, shape, 0.0, None if key is None else paths, key)
        raw = raw_builder.build_raw(*args)
        assert same(raw, msg_builder.build(*args)), f'tick {tick}'


def test_a_sole_wrench_gives_its_normal_force_and_refuses_other_frames_and_nan():
    msg = rm.wrench_stamped(1_500_000_000, 'l_sole', (1.0, -2.0, 36.7, 0.1, -0.2, 0.0))
    assert rm.sole_force_from_wrench(msg, 'l_sole') == (36.7, 1_500_000_000)
    with pytest.raises(ConfigError, match="sole frame 'l_sole'"):
        rm.sole_force_from_wrench(rm.wrench_stamped(0, 'world', (0, 0, 1, 0, 0, 0)), 'l_sole')
    for bad in ((0, 0, float('nan'), 0, 0, 0), (0, 0, 1, float('inf'), 0, 0)):
        with pytest.raises(ConfigError, match='finite'):
            rm.sole_force_from_wrench(rm.wrench_stamped(0, 'l_sole', bad), 'l_sole')
