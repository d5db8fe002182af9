"""planner_node takes the measured sole poses: hops planned from them; bad poses are refused."""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseArray, PoseStamped
from lockstep import DT_NS, Lockstep, RATE_HZ
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from bcr_hop_planner.planning.config import FootGeometry, HopParams, standing_start
from bcr_hop_planner.ros import messages as rm

START = standing_start(FootGeometry())
SIDES = ('left', 'right')
SOLES = {'left': START.left_foot, 'right': START.right_foot}

pytestmark = pytest.mark.ros


def publishers(run):
    return {side: run.driver.create_publisher(PoseStamped, f'{side}_foot_pose',
                                              qos_profile_sensor_data) for side in SIDES}


def pose_msg(side, stamp_ns, offset=(0.0, 0.0), yaw=0.0, frame='world'):
    sole = SOLES[side]
    x, y = sole.position_in_world[:2] + np.asarray(offset)
    msg = PoseStamped(header=rm.header(stamp_ns, frame))
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.5 * yaw), math.cos(0.5 * yaw)
    return msg


def send_poses(run, pubs, offset=(0.0, 0.0), yaw=0.0):
    for side in SIDES:
        run.send(pubs[side], pose_msg(side, run.now_ns, offset, yaw), f'{side}_foot_pose')


def test_a_hop_is_planned_from_the_measured_soles_and_the_diagnostics_say_so(context):
    run = Lockstep(context, overrides=[Parameter('plan_ahead_s', value=0.0)])
    try:
        pubs = publishers(run)
        run.step(10)
        assert run.values()['foot_poses'] == 'none' and run.values()['footholds'] == ''
        send_poses(run, pubs, offset=(0.002, -0.001), yaw=0.01)
        poses = rm.goal_poses([(0.04, 0.0, 0.0)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(1)
        plan = run.node.controller._plan
        assert plan is not None and run.node.controller._hops.footholds_from == 'measured'
        left = plan.start.left_foot
        np.testing.assert_allclose(left.position_in_world[:2],
                                   SOLES['left'].position_in_world[:2] + [0.002, -0.001],
                                   atol=1e-12)
        assert left.yaw == pytest.approx(0.01, abs=1e-12)
        # the published soles start on the reference ones: the first sample is the standing's
        first = plan.sample(0.0)
        np.testing.assert_allclose(first.transform_left_sole_to_world[:3, 3],
                                   SOLES['left'].position_in_world, atol=1e-12)
        run.step(int(HopParams().T * RATE_HZ))
        values = run.values()
        assert values['footholds'] == 'measured' and values['foot_poses_rejected'] == '0'
        assert values['foot_poses'] == 'stale'  # sent once, 0.5 s ago (> 0.1 s)
        assert values['foot_poses_refused'] == '0'
    finally:
        run.close()


def test_without_measured_soles_hops_are_planned_from_the_reference_ones(context):
    run = Lockstep(context, overrides=[Parameter('plan_ahead_s', value=0.0)])
    try:
        poses = rm.goal_poses([(0.04, 0.0, 0.0)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(11)
        assert run.values()['footholds'] == 'reference' and run.values()['foot_poses'] == 'none'
        assert run.node.controller._plan.start.left_foot is run.node.config.start.left_foot
    finally:
        run.close()


def _bad(kind):
    msg = pose_msg('left', 0)
    if kind == 'frame':
        msg.header.frame_id = 'l_sole'
    elif kind == 'nan':
        msg.pose.position.y = float('nan')
    elif kind == 'zero quaternion':
        msg.pose.orientation.w = 0.0
    elif kind == 'vertical':  # the sole's x axis pointing up: no heading
        msg.pose.orientation.y, msg.pose.orientation.w = -math.sqrt(0.5), math.sqrt(0.5)
    return msg


@pytest.mark.parametrize('kind, age_ns, reason', [
    ('frame', 0, "left_foot_pose must be in the world frame 'world'"),
    ('nan', 0, 'left_foot_pose position must be finite'),
    ('zero quaternion', 0, 'quaternion is zero'),
    ('vertical', 0, 'x axis (nearly) vertical'),
    ('good', 11 * DT_NS, 'stale: stamped 0.110 s before the last tick'),
])
def test_a_bad_sole_pose_is_refused_with_its_reason_counted_and_the_node_goes_on(
        context, kind, age_ns, reason):
    run = Lockstep(context)
    try:
        pubs = publishers(run)
        run.step(20)
        msg = _bad(kind)
        msg.header.stamp = rm.time_from_ns(run.now_ns - age_ns)
        run.send(pubs['left'], msg, 'left_foot_pose')
        run.step(10)
        assert run.node._intake.foot_poses_refused == 1
        assert reason in run.node.status.last_error, run.node.status.last_error
        assert run.node.controller._intake.foot_poses['left'] is None
        assert run.values()['foot_poses_refused'] == '1'
        assert rm.ns_from_time(run.joint_states[-1].header.stamp) == run.now_ns  # ticking
    finally:
        run.close()


def test_an_implausible_sole_pose_is_ignored_and_counted_in_the_diagnostics(context):
    run = Lockstep(context)
    try:
        pubs = publishers(run)
        run.step(10)
        run.send(pubs['right'], pose_msg('right', run.now_ns, offset=(0.0, -0.08)),
                 'right_foot_pose')
        run.step(10)
        values = run.values()
        assert values['foot_poses_rejected'] == '1' and values['foot_poses'] == 'none'
        assert run.node.controller._intake.foot_poses['right'] is None
    finally:
        run.close()


def test_in_wall_clock_mode_the_sole_poses_are_polled_by_the_control_thread(context):
    import time

    import rclpy

    from bcr_hop_planner.ros.node import HopPlannerNode
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200), Parameter('lookahead', value=False)])
    probe = rclpy.create_node('foot_pose_probe', context=context)
    try:
        pubs = {side: probe.create_publisher(PoseStamped, f'{side}_foot_pose',
                                             qos_profile_sensor_data) for side in SIDES}
        deadline = time.monotonic() + 10.0
        while not all(pub.get_subscription_count() for pub in pubs.values()):
            assert time.monotonic() < deadline, 'the reader never subscribed'
            time.sleep(0.01)
        intake = node.controller._intake
        while any(pose is None for pose in intake.foot_poses.values()):
            assert time.monotonic() < deadline, 'no sole pose taken in'
            for side in SIDES:  # stamp 0: "now"
                pubs[side].publish(pose_msg(side, 0))
            time.sleep(0.01)
        assert node.received_counts['left_foot_pose'] >= 1
        pubs['left'].publish(pose_msg('left', 0, frame='map'))
        while node._intake.foot_poses_refused == 0:
            assert time.monotonic() < deadline, 'the wrong frame was never refused'
            time.sleep(0.01)
        assert "left_foot_pose must be in the world frame 'world'" in node.status.last_error
    finally:
        probe.destroy_node()
        node.destroy_node()


def test_a_rocking_sole_pose_gives_the_heading_of_its_x_axis():
    """Rz(yaw) Ry(pitch) Rx(roll): the sole's x axis points along yaw whatever roll and pitch;
    a quaternion of any norm is the same orientation."""
    rng = np.random.default_rng(7)
    for _ in range(50):
        yaw, pitch, roll = rng.uniform(-3.0, 3.0), rng.uniform(-1.2, 1.2), rng.uniform(-1, 1)
        cy, sy, cp, sp = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(pitch / 2), \
            math.sin(pitch / 2)
        cr, sr = math.cos(roll / 2), math.sin(roll / 2)
        quaternion = (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                      cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
        scale = rng.uniform(1e-3, 1e3)
        msg = PoseStamped(header=rm.header(7, 'world'))
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 0.1, -0.2, 0.003
        o = msg.pose.orientation
        o.x, o.y, o.z, o.w = (scale * value for value in quaternion)
        pose, stamp = rm.foot_pose_from_pose_stamped(msg, 'world', 'left_foot_pose')
        assert stamp == 7 and pose.yaw == pytest.approx(yaw, abs=1e-12)
        np.testing.assert_array_equal(pose.position_in_world, [0.1, -0.2, 0.003])
