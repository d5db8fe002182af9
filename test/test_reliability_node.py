"""Reliability of planner_node with real rclpy: bad input on every entry point, floods, ROS
fuzz, and output safety over all of them.

In-process tests drive the node in sim-time lockstep (private ``rclpy.Context``): one /clock
step per tick, and the harness waits for that tick's ``joint_states``, so "the node keeps its
rate" means every tick is published, stamped on its schedule, whatever arrives. The floods run
the node as a subprocess (``planner_node`` console script, wall clock) so that they are
cross-process, and read the node's own tick statistics from /diagnostics; their timing tests
run the control thread at SCHED_FIFO, as a robot does (see ``realtime_params``).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
import lockstep
from lockstep import DT_NS, RATE_HZ
from nodeproc import node_environment, stop_process
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.robot.model import default_robot, default_urdf_path
from bcr_hop_planner.robot.safety import check_joint_states

T0_NS = 7_000_000_000
HOP_TICKS = int(HopParams().T * RATE_HZ) + 10
ROBOT = default_robot()
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, '.venv', 'bin')
PARAMS_FILE = os.path.join(ROOT, 'config', 'planner.yaml')


class Lockstep(lockstep.Lockstep):
    """The shared harness, plus checks of the node's rate and of its output safety."""

    def __init__(self, context, overrides=()):
        super().__init__(context, overrides, t0_ns=T0_NS, driver_name='reliability_driver')

    def assert_kept_its_rate(self) -> None:
        """One joint_states per tick, stamped t0 + k dt, since the start."""
        stamps = [rm.ns_from_time(m.header.stamp) for m in self.joint_states]
        assert stamps == [T0_NS + k * DT_NS for k in range(len(stamps))]
        assert self.node.ticks == len(stamps)

    def output_check(self):
        return check_joint_states(
            ROBOT, [rm.ns_from_time(m.header.stamp) * 1e-9 for m in self.joint_states],
            [list(m.name) for m in self.joint_states], [m.position for m in self.joint_states],
            [m.velocity for m in self.joint_states])

    def assert_outputs_safe(self, velocity: bool = True) -> None:
        """No NaN, positions inside the URDF limits (and velocities within theirs)."""
        check = self.output_check()
        kinds = {'nan', 'position', 'format'} | ({'velocity', 'reported_velocity'}
                                                  if velocity else set())
        bad = [v for v in check.violations if v.kind in kinds]
        assert not bad, check.summary()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.driver.destroy_node()


@pytest.fixture()
def run(context):
    harness = Lockstep(context)
    yield harness
    harness.close()


@pytest.fixture()
def limited(context):
    harness = Lockstep(context, overrides=[Parameter('limit_output', value=True)])
    yield harness
    harness.close()


def goal_msg(x: float, y: float = 0.0, yaw: float = 0.0, frame: str = 'world',
             stamp_ns: int = 0) -> PoseStamped:
    return PoseStamped(header=rm.header(stamp_ns, frame), pose=rm.goal_poses([(x, y, yaw)])[0])


def odometry(x: float = 0.0, y: float = 0.0, z: float = 0.26, vx: float = 0.0,
             frame: str = 'world', stamp_ns: int = 0) -> Odometry:
    msg = Odometry()
    msg.header = rm.header(stamp_ns, frame)
    p = msg.pose.pose.position
    p.x, p.y, p.z = x, y, z
    msg.twist.twist.linear.x = vx
    return msg


# ------------------------------------------------------------------ NaN / inf, frames, reach
@pytest.mark.parametrize('field', ['x', 'y', 'z', 'vx'])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_com_states_are_ignored_with_a_reason_and_the_node_goes_on(run, field,
                                                                             value):
    values = {'x': 0.0, 'y': 0.0, 'z': 0.26, 'vx': 0.0, field: value}
    run.send(run.com_state, odometry(**values, stamp_ns=run.now_ns), 'com_state')
    run.step(10)
    assert 'com_state ignored' in run.values()['last_error']
    assert 'finite' in run.values()['last_error']
    assert run.values()['com_estimate'] == 'none'  # the bad estimate was not taken
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    assert run.node.controller._planned_from == 'reference'
    run.assert_kept_its_rate()
    run.assert_outputs_safe()


def test_non_finite_goals_are_rejected_counted_and_the_node_goes_on(run):
    bad = []
    for part, axis, value in (('position', 'x', math.nan), ('position', 'y', math.inf),
                              ('position', 'z', -math.inf), ('orientation', 'w', math.nan),
                              ('orientation', 'z', math.inf), ('orientation', 'x', -math.inf),
                              ('orientation', 'w', 0.0)):
        msg = goal_msg(0.03)
        target = getattr(msg.pose, part)
        setattr(target, axis, value)
        if part == 'orientation' and value == 0.0:
            target.z = 0.0  # the zero quaternion
        bad.append(msg)
    for msg in bad:
        run.send(run.goal, msg, 'hop_goal')
    poses = rm.goal_poses([(0.03, 0.0, 0.0), (0.06, 0.0, 0.0)])
    poses[1].position.y = math.nan
    run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
    run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=[]), 'hop_goals')
    run.step(12)
    values = run.values()
    assert values['rejected_invalid'] == str(len(bad) + 2), values
    assert values['hop_index'] == '0' and values['queue_length'] == '0'
    assert run.level() == DiagnosticStatus.WARN
    assert 'hop_goals' in values['last_rejection']
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    run.assert_kept_its_rate()
    run.assert_outputs_safe()


@pytest.mark.parametrize('quaternion, yaw', [((1e308, 1e308, 0.0, 0.0), None),
                                             ((0.0, 0.0, 1e308, 1e308), math.pi / 2),
                                             ((0.0, 0.0, 1e200, 1e200), math.pi / 2)])
def test_huge_quaternion_components_give_the_right_yaw_or_a_rejection(quaternion, yaw):
    import warnings
    from bcr_hop_planner.exceptions import ConfigError
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            got = rm.yaw_from_quaternion(*quaternion)
        except ConfigError:
            return  # refusing a huge quaternion is fine too
    assert yaw is not None and got == pytest.approx(yaw)


@pytest.mark.parametrize('frame', ['map', '', 'odom', 'world2', 'World', '\u00e9\u4e16'])
def test_goals_in_an_unknown_frame_are_rejected_naming_the_frame(run, frame):
    run.send(run.goal, goal_msg(0.03, frame=frame), 'hop_goal')
    run.send(run.goals, PoseArray(header=rm.header(0, frame),
                                  poses=rm.goal_poses([(0.03, 0.0, 0.0)])), 'hop_goals')
    run.send(run.com_state, odometry(frame=frame), 'com_state')
    run.step(12)
    values = run.values()
    assert values['rejected_invalid'] == '2' and 'frame' in values['last_rejection']
    assert repr(frame) in values['last_rejection']
    assert values['com_estimate'] == 'none' and 'frame' in values['last_error']
    run.assert_kept_its_rate()


def test_goals_beyond_reach_or_timing_are_rejected_as_infeasible_and_the_node_goes_on(run):
    for msg in (goal_msg(1.5), goal_msg(0.0, 0.0, yaw=2.5),
                goal_msg(0.09), goal_msg(-0.14), goal_msg(0.0, 0.13)):  # beyond 0.06 m
        run.send(run.goal, msg, 'hop_goal')
    step_msg = goal_msg(0.03)
    step_msg.pose.position.z = 0.2  # a 20 cm step: beyond max_ground_change
    run.send(run.goal, step_msg, 'hop_goal')
    tilted = goal_msg(0.03)
    tilted.pose.orientation.x = 0.3  # a tilted landing pose
    run.send(run.goal, tilted, 'hop_goal')
    run.step(12)
    values = run.values()
    assert values['rejected_infeasible'] == '6', values  # distance x4, yaw, step
    assert values['rejected_invalid'] == '1' and values['hop_index'] == '0'
    assert run.level() == DiagnosticStatus.WARN
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    run.assert_kept_its_rate()
    run.assert_outputs_safe()


# ------------------------------------------------------------------ parameters at run time
@pytest.mark.parametrize('name, value', [
    ('hop.T2', 0.1),  # before T1
    ('hop.T1', math.nan), ('hop.T', math.inf), ('hop.gravity', -9.8), ('hop.beta', 1.0),
    ('hop.vertical_mode', 'bogus'), ('hop.zmp_mode', ''), ('hop.q', [1.0, 2.0]),
    ('hop.q', [1.0, -2.0, 0.2, 0.1]), ('hop.rkg_steps_per_phase', 1),
    ('hop.fz_window', 1.0), ('feet.width', 0.5), ('com_state_timeout_s', 0.0),
    ('control_rate_hz', 1000), ('world_frame', 'map'), ('goal_queue_size', 100000),
])
def test_bad_parameters_at_run_time_are_rejected_with_a_reason_and_nothing_changes(run, name,
                                                                                   value):
    before = run.node.config
    result = run.node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful and result.reason
    assert run.node.config is before
    run.step(3)
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    assert run.node.controller._plan is None or run.node.controller._plan.params == HopParams()
    run.assert_kept_its_rate()


def test_a_parameter_of_the_wrong_type_is_refused_and_the_node_goes_on(run):
    try:
        result = run.node.set_parameters([Parameter('hop.T1', value='fast')])[0]
    except Exception as exn:  # noqa: BLE001 - rclpy raises for a declared type mismatch
        assert 'T1' in str(exn) or 'type' in str(exn).lower()
    else:
        assert not result.successful
    run.step(5)
    run.assert_kept_its_rate()


# ------------------------------------------------------------------ COM estimate
def test_no_com_state_plans_from_the_reference_and_says_so(run):
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(12)
    values = run.values()
    assert values['com_estimate'] == 'none' and values['planned_from'] == 'reference'
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    run.assert_kept_its_rate()


def test_a_stale_com_state_warns_and_plans_from_the_reference(run):
    run.send(run.com_state, odometry(0.002, 0.0, 0.26, stamp_ns=run.now_ns), 'com_state')
    run.step(1)
    assert run.node.controller.com_estimate_state(0.01) == 'fresh'
    run.step(25)  # > com_state_timeout_s = 0.1 s
    assert run.values()['com_estimate'] == 'stale' and run.level() == DiagnosticStatus.WARN
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(12)
    assert run.values()['planned_from'] == 'reference'
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    run.assert_kept_its_rate()


def test_an_implausible_com_jump_is_rejected_and_the_hop_planned_from_the_reference(run):
    run.send(run.com_state, odometry(0.0, 0.0, 0.26, stamp_ns=run.now_ns), 'com_state')
    run.step(2)
    run.send(run.com_state, odometry(1.0, 0.0, 0.26, stamp_ns=run.now_ns), 'com_state')
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    run.assert_kept_its_rate()
    run.assert_outputs_safe()
    values = run.values()
    assert values['com_estimates_rejected'] == '1' and values['rejected_total'] == '0', values
    assert run.node.controller.hops_completed == 1
    plan_start = run.node.controller.reference_state  # the hop ended where it was planned to
    np.testing.assert_allclose(plan_start.com.position_in_world[:2], [0.03, 0.0], atol=3e-3)


# ------------------------------------------------------------------ robot_description
def broken_descriptions() -> dict[str, str]:
    with open(default_urdf_path(), encoding='utf-8') as stream:
        urdf = stream.read()
    return {
        'bad_xml': '<robot name="broken"><link',
        'empty': '',
        'not_urdf': 'hello world',
        'no_left_sole': urdf.replace('name="l_sole"', 'name="l_toe"'),
        'no_joints': '<robot name="r"><link name="base"/></robot>',
        'junk_1mb': '<robot>' + 'x' * 1_000_000,
        'binary': '\x00\x01\x02<robot name="x">\x7f',
    }


def test_malformed_robot_descriptions_are_rejected_and_the_model_kept(run):
    original = run.node.controller.robot
    for name, text in broken_descriptions().items():
        run.send(run.description, String(data=text), 'robot_description')
        run.step(2)
        assert run.node.controller.robot is original, name
        assert 'robot_description rejected' in run.node.status.last_error, name
        assert tuple(run.joint_states[-1].name) == ROBOT.joint_names
    run.step(12)
    assert 'robot_description rejected' in run.values()['last_error']
    run.send(run.goal, goal_msg(0.03), 'hop_goal')
    run.step(HOP_TICKS)
    assert run.node.controller.hops_completed == 1
    run.assert_kept_its_rate()
    run.assert_outputs_safe()


# ------------------------------------------------------------------ unreachable IK targets
# COM heights the legs cannot reach; with the paper's fixed timing and a small vertical-force
# margin the planner takes them (with hop.timing 'auto' it refuses them: above max_com_height;
# with a larger fz_margin no vertical profile fits), so the IK is asked for them.
UNREACHABLE = [Parameter('hop.z1', value=0.45), Parameter('hop.z2', value=0.45),
               Parameter('hop.zT', value=0.45), Parameter('hop.timing', value='fixed'),
               Parameter('hop.fz_margin', value=0.5)]


def hop_to_an_unreachable_height(harness: Lockstep) -> None:
    result = harness.node.set_parameters(UNREACHABLE)
    assert all(r.successful for r in result)
    harness.send(harness.goal, goal_msg(0.03), 'hop_goal')
    harness.step(HOP_TICKS)
    residuals = [m for m in harness.diagnostics if any(
        kv.key == 'ik_converged' and kv.value == 'False' for kv in m.status[0].values)]
    assert residuals, 'the IK never reported a miss'  # reported in diagnostics


def test_an_unreachable_ik_target_limited_output_stays_safe_and_is_reported(limited):
    """limit_output (the node's default since 4d02e25; before, velocities 60x the limit)."""
    hop_to_an_unreachable_height(limited)
    limited.assert_kept_its_rate()
    limited.assert_outputs_safe(velocity=True)
    messages = [kv.value for m in limited.diagnostics for kv in m.status[0].values
                if kv.key == 'ik_converged']
    assert 'False' in messages


# ------------------------------------------------------------------ cancel service
def test_cancel_called_again_and_again_idle_or_hopping_keeps_the_node_consistent(run):
    from std_srvs.srv import Trigger
    client = run.driver.create_client(Trigger, '/planner_node/cancel')
    run.spin_until(client.service_is_ready)

    def cancel() -> str:
        future = client.call_async(Trigger.Request())
        run.spin_until(future.done)
        assert future.result().success
        return future.result().message

    for _ in range(5):
        assert 'dropped 0' in cancel()  # idle: nothing to drop
    poses = rm.goal_poses([(0.03, 0.0, 0.0), (0.0, 0.0, 0.0), (0.03, 0.0, 0.0)])
    run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
    run.step(3)
    messages = [cancel() for _ in range(20)]
    assert 'dropped 2' in messages[0] and all('dropped 0' in m for m in messages[1:])
    run.step(HOP_TICKS)
    values = run.values()
    assert values['hops_completed'] == '1' and values['cancelled_goals'] == '2', values
    assert accounted_goals(values) == 3
    run.assert_kept_its_rate()
    run.assert_outputs_safe(velocity=False)


# ------------------------------------------------------------------ inputs in the future
def test_inputs_stamped_ahead_are_bounded_and_counted(run):
    """Goals stamped 5 s ahead count against the queue; pending COM estimates are bounded."""
    from bcr_hop_planner.control.intake import MAX_PENDING_ESTIMATES
    ahead_ns = run.now_ns + 5 * 1_000_000_000
    for _ in range(200):
        run.send(run.goal, goal_msg(0.03, stamp_ns=ahead_ns), 'hop_goal')
    for k in range(200):
        run.com_state.publish(odometry(stamp_ns=ahead_ns + k * DT_NS))
    deadline = time.monotonic() + 3.0
    while run.node.received_counts['com_state'] < 200 and time.monotonic() < deadline:
        run.executor.spin_once(timeout_sec=0.01)  # best effort: a few may be lost
    run.step(12)
    values = run.values()
    assert accounted_goals(values) == 200, values
    assert int(values['pending_goals']) <= run.node.controller.settings.goal_queue_size
    assert int(values['rejected_queue_full']) == 200 - int(values['pending_goals'])
    pending = [item for item in run.node.controller._inputs if item.kind == 'com']
    assert len(pending) <= MAX_PENDING_ESTIMATES
    assert int(values['com_estimates_rejected']) >= run.node.received_counts['com_state'] - len(
        pending)


# ------------------------------------------------------------------ /clock extremes
def test_clock_jumps_backwards_forwards_and_repeats_without_breaking_the_schedule(run):
    run.step(5)
    ticks = run.node.ticks
    for stamp in (run.now_ns - 5 * DT_NS, 0, run.now_ns):  # back, zero, repeated
        count = run.node.received_counts['clock'] + 1
        run.clock.publish(Clock(clock=rm.time_from_ns(stamp)))
        run.spin_until(lambda count=count: run.node.received_counts['clock'] >= count)
    run.executor.spin_once(timeout_sec=0.05)
    assert run.node.ticks == ticks  # no tick for a clock that did not advance
    jump_ns = run.now_ns + 3600 * 1_000_000_000  # one hour ahead: resynchronised, not replayed
    started = time.monotonic()
    run.clock.publish(Clock(clock=rm.time_from_ns(jump_ns)))
    run.spin_until(lambda: rm.ns_from_time(run.joint_states[-1].header.stamp) == jump_ns)
    assert time.monotonic() - started < 5.0 and run.node.ticks_skipped > 0
    stamps = [rm.ns_from_time(m.header.stamp) for m in run.joint_states]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    run.assert_outputs_safe()


# ------------------------------------------------------------------ ROS-level fuzz
EXTREMES = (0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf, -math.inf,
            1.7976931348623157e308, 5e-324, 0.26, 0.05, -0.05)
FRAMES = ('world', 'world', 'world', '/world', '', 'map', 'w\u00f6rld', 'x' * 300)


def random_float(rng: np.random.Generator) -> float:
    choice = rng.random()
    if choice < 0.4:
        return float(rng.choice(EXTREMES))
    if choice < 0.7:
        return float(rng.normal(scale=0.05))
    return float(rng.normal(scale=10.0 ** rng.integers(-3, 4)))


def random_stamp(rng: np.random.Generator, now_ns: int) -> int:
    kind = rng.integers(5)
    if kind == 0:
        return 0
    if kind == 1:
        return max(0, now_ns + int(rng.integers(-50, 50)) * DT_NS)
    if kind == 2:
        return int(rng.integers(0, 2 ** 31 - 1)) * 1_000_000_000 + int(rng.integers(0, 10 ** 9))
    return now_ns


def fill_header(msg, rng: np.random.Generator, now_ns: int) -> None:
    stamp = random_stamp(rng, now_ns)
    msg.header.stamp.sec = stamp // 1_000_000_000
    msg.header.stamp.nanosec = stamp % 1_000_000_000
    msg.header.frame_id = str(rng.choice(FRAMES))


def random_pose(rng: np.random.Generator, pose) -> None:
    near = rng.random() < 0.5
    pose.position.x = float(rng.uniform(-0.08, 0.08)) if near else random_float(rng)
    pose.position.y = float(rng.uniform(-0.05, 0.05)) if near else random_float(rng)
    pose.position.z = 0.0 if near else random_float(rng)
    yaw = float(rng.uniform(-0.3, 0.3))
    if near:
        pose.orientation.z, pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    else:
        o = pose.orientation
        o.x, o.y, o.z, o.w = (random_float(rng) for _ in range(4))


def fuzz_message(rng: np.random.Generator, topic: str, now_ns: int):
    if topic == 'com_state':
        msg = Odometry()
        fill_header(msg, rng, now_ns)
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        if rng.random() < 0.5:
            p.x, p.y, p.z = (float(rng.normal(scale=0.01)), float(rng.normal(scale=0.01)),
                             float(0.26 + rng.normal(scale=0.01)))
            v.x, v.y, v.z = (float(rng.normal(scale=0.05)) for _ in range(3))
        else:
            p.x, p.y, p.z, v.x, v.y, v.z = (random_float(rng) for _ in range(6))
        return msg
    if topic == 'hop_goal':
        msg = PoseStamped()
        fill_header(msg, rng, now_ns)
        random_pose(rng, msg.pose)
        return msg
    if topic == 'hop_goals':
        msg = PoseArray()
        fill_header(msg, rng, now_ns)
        count = int(rng.choice([0, 1, 2, 3, 20]))
        msg.poses = [PoseStamped().pose for _ in range(count)]
        for pose in msg.poses:
            random_pose(rng, pose)
        return msg
    texts = list(broken_descriptions().values())
    return String(data=str(rng.choice(texts)) if rng.random() < 0.8 else ''.join(
        chr(int(c)) for c in rng.integers(1, 0x2FF, size=int(rng.integers(0, 200)))))


TOPICS = ('com_state', 'hop_goal', 'hop_goals', 'robot_description')


def ros_fuzz(harness: Lockstep, seed: int, ticks: int) -> dict[str, int]:
    """Random and extreme messages on every subscribed topic, interleaved with the ticks."""
    rng = np.random.default_rng(seed)
    publishers = {'com_state': harness.com_state, 'hop_goal': harness.goal,
                  'hop_goals': harness.goals, 'robot_description': harness.description}
    sent = dict.fromkeys(TOPICS, 0)
    goals_sent = 0
    for _ in range(ticks):
        for topic, probability in (('com_state', 0.6), ('hop_goal', 0.15), ('hop_goals', 0.05),
                                   ('robot_description', 0.01)):
            if rng.random() < probability:
                msg = fuzz_message(rng, topic, harness.now_ns)
                harness.send(publishers[topic], msg, topic)
                sent[topic] += 1
                goals_sent += (topic == 'hop_goal') + (len(msg.poses) > 0 if topic == 'hop_goals'
                                                       else 0)
        harness.step(1)
    sent['goal_messages'] = goals_sent
    return sent


def test_ros_fuzz_on_every_topic_keeps_the_node_ticking_with_safe_outputs(limited):
    sent = ros_fuzz(limited, seed=11, ticks=400)
    assert all(sent[topic] > 0 for topic in TOPICS), sent
    limited.step(HOP_TICKS)
    limited.assert_kept_its_rate()
    limited.assert_outputs_safe(velocity=True)
    assert limited.node.received_counts['com_state'] == sent['com_state']
    values = limited.values()
    assert int(values['rejected_total']) > 0 and int(values['hops_completed']) > 0, values
    assert values['mode'] in ('idle', 'hopping'), values


def test_ros_fuzz_with_the_default_parameters_keeps_joint_velocities_within_limits(run):
    """Another seed, the node's defaults (limit_output on)."""
    ros_fuzz(run, seed=12, ticks=400)
    run.step(HOP_TICKS)
    run.assert_kept_its_rate()
    run.assert_outputs_safe(velocity=True)


# ------------------------------------------------------------------ floods (subprocess)
def start_node(*params: str) -> subprocess.Popen:
    """planner_node with the shipped params file; its log goes to a file (a flood of warnings
    must not fill a pipe nobody reads and block the node)."""
    args = [os.path.join(BIN, 'planner_node'), '--ros-args', '--params-file', PARAMS_FILE]
    for param in params:
        args += ['-p', param]
    log = tempfile.TemporaryFile(mode='w+')
    process = subprocess.Popen(args, env=node_environment(), stdout=log, stderr=subprocess.STDOUT,
                               text=True)
    process.log = log
    return process


def stop_node(process: subprocess.Popen) -> str:
    """SIGINT (then kill), and return the node's log."""
    stop_process(process)
    process.log.seek(0)
    output = process.log.read()
    process.log.close()
    return output


def flood(publisher, raw: bytes, count: int, rate_hz: float, duration_s: float = math.inf
          ) -> tuple[int, float]:
    """Publish ``raw`` (serialized) ``count`` times at ``rate_hz`` in bursts of 1 ms.

    Pre-serialized messages and sleeping between bursts keep the sender at ~10 % of a core at
    10 kHz, so that the flood measures the node, not CPU starvation by the sender.
    """
    started = time.monotonic()
    sent = 0
    while sent < count:
        elapsed = time.monotonic() - started
        if elapsed >= duration_s:
            break
        due = min(count, int(elapsed * rate_hz) + max(1, int(rate_hz / 1000)))
        while sent < due:
            publisher.publish(raw)
            sent += 1
        time.sleep(0.001)
    return sent, time.monotonic() - started


class Probe:
    """A separate rclpy context in the test process: publishers and a diagnostics listener."""

    def __init__(self, goal_depth: int = 10):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('reliability_probe', context=self.context)
        self.diagnostics: list[dict[str, str]] = []
        self.joint_states = 0
        self.recorded: list[JointState] = []
        self.node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda msg: self.diagnostics.append({kv.key: kv.value
                                                 for kv in msg.status[0].values}), 100)
        self.node.create_subscription(JointState, 'joint_states', self._count, 10)
        self.goal = self.node.create_publisher(
            PoseStamped, 'hop_goal', QoSProfile(depth=goal_depth,
                                                reliability=ReliabilityPolicy.RELIABLE,
                                                history=HistoryPolicy.KEEP_LAST))
        self.goals = self.node.create_publisher(PoseArray, 'hop_goals', 10)
        self.com_state = self.node.create_publisher(Odometry, 'com_state', 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _count(self, msg: JointState) -> None:
        self.joint_states += 1
        self.recorded.append(msg)  # converted in output_check (keep the callback cheap)

    def output_check(self):
        """check_joint_states over every joint_states message received."""
        messages = self.recorded
        return check_joint_states(
            ROBOT, [rm.ns_from_time(m.header.stamp) * 1e-9 for m in messages],
            [list(m.name) for m in messages], [m.position for m in messages],
            [m.velocity for m in messages])

    def spin_until(self, condition, what: str, process: subprocess.Popen,
                   timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert process.poll() is None, f'planner_node exited while waiting for {what}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def accounted_goals(values: dict[str, str]) -> int:
    """Goals the node knows of: started + queued + rejected + cancelled (+ pending)."""
    return (int(values['hop_index']) + int(values['queue_length'])
            + int(values['rejected_total']) + int(values['cancelled_goals'])
            + int(values.get('pending_goals', 0)))


FLOOD_GOALS = 10_000


def tick_stats(before: dict[str, str], after: dict[str, str]) -> tuple[int, int, int]:
    """(ticks, late, skipped) between two diagnostics messages of the node."""
    return tuple(int(after[key]) - int(before[key])
                 for key in ('ticks', 'ticks_late', 'ticks_skipped'))


def goal_flood(probe: Probe, process: subprocess.Popen) -> tuple[dict, dict, float]:
    """10,000 in-place goals in one second; return diagnostics before, after, and the time."""
    probe.spin_until(lambda: probe.diagnostics and probe.goal.get_subscription_count()
                     and probe.diagnostics[-1]['lookahead'] == 'running',
                     'the node and its lookahead process', process)
    probe.spin_for(0.3)
    before = dict(probe.diagnostics[-1])
    sent, elapsed = flood(probe.goal, serialize_message(goal_msg(0.0)), FLOOD_GOALS,
                          FLOOD_GOALS / 0.7)
    assert sent == FLOOD_GOALS and elapsed < 1.0, (sent, elapsed)
    probe.spin_for(1.5)
    return before, dict(probe.diagnostics[-1]), elapsed


@pytest.mark.ros
def test_ten_thousand_goals_in_one_second_are_bounded_counted_and_all_accounted_for():
    """10,000 goals in 1 s: the queue stays bounded, the overflow is rejected as queue_full
    (policy: reject the newest) and counted, and every goal sent is accounted for: received =
    started + queued + pending + rejected (none silently dropped)."""
    process = start_node('goal_queue_size:=16')
    probe = Probe(goal_depth=FLOOD_GOALS)
    try:
        _, values, _ = goal_flood(probe, process)
        probe.spin_until(lambda: accounted_goals(probe.diagnostics[-1]) >= FLOOD_GOALS,
                         'every goal accounted for', process, timeout_s=90.0)
        probe.spin_for(1.0)  # the outputs after the intake too (it takes ~1 s since b77f4ce)
        values = probe.diagnostics[-1]
        print(f'goal flood: {values}')
        assert accounted_goals(values) == FLOOD_GOALS, values
        assert int(values['queue_length']) <= 16
        assert int(values['rejected_queue_full']) >= FLOOD_GOALS - 16 - int(values['hop_index'])
        assert 'queue_full' in values['last_rejection'] and 'newest dropped' in values[
            'last_rejection']
        check = probe.output_check()  # through the flood: finite, inside the position limits
        assert check.samples > 1000
        assert not [v for v in check.violations if v.kind in ('nan', 'position', 'format')], (
            check.summary())
    finally:
        probe.close()
        output = stop_node(process)
    assert 'goal rejected (queue_full)' in output


# On-time percentages are timing claims: on this shared 2-core machine they depend on the other
# load (STYLE: speed is measured in benchmarks, not in timed unit tests). The suite checks what
# the floods must never do (lose an input, stop the ticks, skip ticks); the on-time claims are
# asserted with BCR_STRICT_TIMING=1 (`make bench-floods`), on a quiet machine.
STRICT_TIMING = os.environ.get('BCR_STRICT_TIMING') == '1'


def realtime_params() -> tuple[str, ...]:
    """``realtime_priority:=50`` for the timing tests, or skip where SCHED_FIFO is refused.

    On time is a real-time property: without SCHED_FIFO the control thread waits for the CPU
    whenever the flood's sender and DDS threads keep both cores busy (measured here: 1-3 %
    late ticks from scheduling alone, 0.1-0.3 % with it; see docs/readme_reliability.md).
    """
    probe = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler(0, '
                            'os.SCHED_FIFO, os.sched_param(50))'], capture_output=True)
    if probe.returncode != 0:
        pytest.skip('SCHED_FIFO is refused here (needs CAP_SYS_NICE or an rtprio limit)')
    return ('realtime_priority:=50',)


@pytest.mark.ros
def test_ten_thousand_goals_in_one_second_keep_the_ticks_on_time():
    """Goals are taken in by the control thread in the slack after each tick (a callback per
    goal in the executor thread would hold the GIL the ticks need), and the full queue's
    rejections are counted without converting the goals: no tick skipped; >= 99 % of the ticks
    on time with BCR_STRICT_TIMING=1."""
    process = start_node('goal_queue_size:=16', *realtime_params())
    probe = Probe(goal_depth=FLOOD_GOALS)
    try:
        before, values, _ = goal_flood(probe, process)
        ticks, late, skipped = tick_stats(before, values)
        print(f'goal flood: ticks {ticks}, late {late}, skipped {skipped}')
        assert ticks > 0 and skipped == 0, (ticks, late, skipped)
        if STRICT_TIMING:
            assert late <= 0.01 * ticks, (ticks, late, skipped)
    finally:
        probe.close()
        stop_node(process)


COM_FLOOD_HZ = 10_000
COM_FLOOD_S = 1.0
COM_FLOOD_ROUNDS = 4


@pytest.mark.ros
def test_com_states_at_10_khz_keep_99_percent_of_the_ticks_on_time():
    """Same sender, same hops, alternating 1 s on an unsubscribed topic (the machine's
    baseline: other load on these 2 cores) and 1 s on com_state, 4 times. During the flood
    no tick is skipped; with BCR_STRICT_TIMING=1, >= 99 % of the ticks are on time (the
    requirement) and the flood itself adds <= 1 %."""
    process = start_node('com_state_timeout_s:=0.2', *realtime_params())
    probe = Probe()
    control = probe.node.create_publisher(Odometry, 'com_state_unsubscribed', 10)
    try:
        probe.spin_until(lambda: probe.diagnostics and probe.com_state.get_subscription_count()
                         and probe.goals.get_subscription_count()
                         and probe.diagnostics[-1]['lookahead'] == 'running',
                         'the node and its lookahead process', process)
        probe.goals.publish(PoseArray(header=rm.header(0, 'world'), poses=rm.goal_poses(
            [(0.02 * (k % 3), 0.0, 0.0) for k in range(16)])))  # hopping through the flood
        probe.spin_for(0.3)
        raw = serialize_message(odometry(0.0, 0.0, 0.26))
        stats = {'baseline': np.zeros(3, dtype=int), 'com_state': np.zeros(3, dtype=int)}
        for _ in range(COM_FLOOD_ROUNDS):
            for name, publisher in (('baseline', control), ('com_state', probe.com_state)):
                probe.spin_for(0.12)  # a fresh diagnostics message (10 Hz)
                before = dict(probe.diagnostics[-1])
                sent, elapsed = flood(publisher, raw, 10 ** 9, COM_FLOOD_HZ, COM_FLOOD_S)
                assert sent / elapsed >= 0.9 * COM_FLOOD_HZ, sent / elapsed
                probe.spin_for(0.12)
                stats[name] += tick_stats(before, dict(probe.diagnostics[-1]))
        after = probe.diagnostics[-1]
        print(f'com flood at {COM_FLOOD_HZ} Hz, {COM_FLOOD_ROUNDS} x {COM_FLOOD_S} s: (ticks, '
              f'late, skipped) {stats}; hops {after["hops_completed"]}')
        (ticks0, late0, skipped0), (ticks, late, skipped) = stats['baseline'], stats['com_state']
        assert int(after['hops_completed']) > 0 and after['com_estimate'] == 'fresh'
        added = (late + skipped) - (late0 + skipped0) * ticks / max(ticks0, 1)
        assert ticks > 0 and skipped == 0, stats
        if STRICT_TIMING:
            assert late + skipped <= 0.01 * ticks and added <= 0.01 * ticks, stats
    finally:
        probe.close()
        stop_node(process)
