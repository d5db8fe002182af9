"""planner_node takes the sole wrenches: touchdowns follow them; bad wrenches are refused."""

from __future__ import annotations

from geometry_msgs.msg import PoseArray, WrenchStamped
from lockstep import DT_NS, Lockstep, RATE_HZ
import pytest
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data

from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.ros import messages as rm

P = HopParams()
WEIGHT = float(default_robot().mass) * P.gravity

pytestmark = pytest.mark.ros


def publishers(run):
    return {side: run.driver.create_publisher(WrenchStamped, f'{side}_foot_wrench',
                                              qos_profile_sensor_data)
            for side in ('left', 'right')}


def send_wrench(run, pubs, side, fz, frame=None, stamp_ns=None):
    frame = frame or {'left': 'l_sole', 'right': 'r_sole'}[side]
    stamp = run.now_ns if stamp_ns is None else stamp_ns
    run.send(pubs[side], rm.wrench_stamped(stamp, frame, (0.0, 0.0, fz, 0.0, 0.0, 0.0)),
             f'{side}_foot_wrench')


def test_a_hop_with_measured_forces_lands_on_the_measured_touchdown(context):
    run = Lockstep(context, overrides=[Parameter('contact_sensing', value=True)])
    try:
        pubs = publishers(run)
        poses = rm.goal_poses([(0.04, 0.0, 0.0)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        t_start = None
        touchdown = P.T2 + 0.012  # 12 ms late
        for _ in range(int(0.75 * RATE_HZ)):
            values = run.values() if run.diagnostics else {}
            if t_start is None and run.node.controller.busy:
                t_start = run.now_ns
            s = 0.0 if t_start is None else (run.now_ns - t_start) / 1e9
            loaded = t_start is None or s < P.T1 + 0.004 or s >= touchdown
            for side in ('left', 'right'):
                send_wrench(run, pubs, side, 0.5 * WEIGHT if loaded else 0.0)
            run.step(1)
        counts = run.node.controller.contact_counts
        assert counts == {'touchdowns': 1, 'late_timeouts': 0, 'liftoff_failures': 0}, values
        assert run.node.controller.hops_completed == 1
        assert run.node.received_counts['left_foot_wrench'] >= int(0.7 * RATE_HZ)
        run.step(10)
        assert run.values()['touchdowns'] == '1'
    finally:
        run.close()


@pytest.mark.parametrize('frame, fz, age_ns, reason', [
    ('world', 10.0, 0, "must be in its sole frame 'l_sole'"),
    (None, float('nan'), 0, 'must be finite'),
    (None, 10.0, 50 * DT_NS, 'stale'),
])
def test_a_bad_wrench_is_refused_with_its_reason_and_the_node_goes_on(context, frame, fz,
                                                                      age_ns, reason):
    run = Lockstep(context, overrides=[Parameter('contact_sensing', value=True)])
    try:
        pubs = publishers(run)
        run.step(60)
        send_wrench(run, pubs, 'left', fz, frame, run.now_ns - age_ns)
        run.step(60)
        assert run.node._intake.wrenches_rejected == 1
        assert reason in run.node.status.last_error
        assert run.node.controller._touchdown.monitor.samples == 0
        assert run.joint_states[-1].header.stamp.sec * 10**9 + run.joint_states[
            -1].header.stamp.nanosec == run.now_ns  # still ticking
    finally:
        run.close()


def test_without_contact_sensing_the_node_does_not_take_the_wrenches(context):
    run = Lockstep(context, overrides=[Parameter('contact_sensing', value=False)])
    try:
        pubs = publishers(run)
        run.step(20)
        assert pubs['left'].get_subscription_count() == 0
        assert run.node.received_counts['left_foot_wrench'] == 0
    finally:
        run.close()


def test_in_wall_clock_mode_the_wrenches_are_polled_by_the_control_thread(context):
    """Wall clock: the sole wrenches are polled by the control thread every tick."""
    import time

    import rclpy

    from bcr_hop_planner.ros.node import HopPlannerNode
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200), Parameter('lookahead', value=False),
        Parameter('contact_sensing', value=True)])
    probe = rclpy.create_node('wrench_probe', context=context)
    try:
        pubs = {side: probe.create_publisher(WrenchStamped, f'{side}_foot_wrench',
                                             qos_profile_sensor_data)
                for side in ('left', 'right')}
        deadline = time.monotonic() + 10.0
        while not all(pub.get_subscription_count() for pub in pubs.values()):
            assert time.monotonic() < deadline, 'the reader never subscribed'
            time.sleep(0.01)
        monitor = node.controller._touchdown.monitor
        while monitor.samples < 10:  # stamp 0: "at the last tick", so always fresh
            assert time.monotonic() < deadline, 'no wrench taken in'
            for side, frame in (('left', 'l_sole'), ('right', 'r_sole')):
                pubs[side].publish(rm.wrench_stamped(0, frame, (0, 0, 0.5 * WEIGHT, 0, 0, 0)))
            time.sleep(0.01)
        assert monitor.in_contact('left') and monitor.in_contact('right')
        assert node.received_counts['left_foot_wrench'] >= 5
        pubs['left'].publish(rm.wrench_stamped(0, 'world', (0, 0, 1.0, 0, 0, 0)))
        while node._intake.wrenches_rejected == 0:
            assert time.monotonic() < deadline, 'the wrong frame was never refused'
            time.sleep(0.01)
        assert "must be in its sole frame 'l_sole'" in node.status.last_error
    finally:
        probe.destroy_node()
        node.destroy_node()


def test_contact_sensing_is_on_by_default_and_without_wrenches_the_timing_lands(context):
    """The default node subscribes to the sole wrenches; none arrive, so the hop lands on the
    plan timing alone: the same joint states as with contact_sensing off."""
    positions = {}
    for sensing in (None, False):
        run = Lockstep(context, overrides=[] if sensing is None else [
            Parameter('contact_sensing', value=sensing)])
        try:
            assert run.node.config.contact_sensing == (sensing is None)
            pubs = publishers(run)
            run.step(5)
            assert pubs['left'].get_subscription_count() == (1 if sensing is None else 0)
            poses = rm.goal_poses([(0.03, 0.0, 0.0)])
            run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses),
                     'hop_goals')
            run.step(int(0.7 * RATE_HZ))
            assert run.node.controller.hops_completed == 1
            positions[sensing] = [tuple(m.position) for m in run.joint_states]
        finally:
            run.close()
    assert positions[None] == positions[False]
