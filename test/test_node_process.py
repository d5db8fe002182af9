"""planner_node as a subprocess from its console script, driven over real DDS (localhost)."""

from __future__ import annotations

import os
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from nodeproc import node_environment, stop_process
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.cli.goal import parse_sequence
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.ros.params import PARAMETER_SPECS
from bcr_hop_planner.robot.model import default_robot

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, '.venv', 'bin')
PARAMS_FILE = os.path.join(ROOT, 'config', 'planner.yaml')
TIMEOUT_S = 30.0


class Probe:
    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('node_process_probe', context=self.context)
        self.joint_states: list[JointState] = []
        self.com: list[PointStamped] = []
        self.markers: list[MarkerArray] = []
        self.diagnostics: list[dict[str, str]] = []
        n = self.node
        n.create_subscription(JointState, 'joint_states', self.joint_states.append, 100)
        n.create_subscription(PointStamped, 'com_reference', self.com.append, 100)
        n.create_subscription(MarkerArray, 'zmp_markers', self.markers.append, 100)
        n.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda msg: self.diagnostics.append({kv.key: kv.value
                                                 for kv in msg.status[0].values}), 100)
        self.goal = n.create_publisher(PoseStamped, 'hop_goal', 10)
        self.com_state = n.create_publisher(Odometry, 'com_state', 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(n)

    def spin_until(self, condition, what: str, process: subprocess.Popen) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        next_com = 0.0
        while not condition():
            assert process.poll() is None, f'planner_node exited while waiting for {what}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)
            if self.com and time.monotonic() > next_com:  # a COM estimate at ~20 Hz
                odometry = Odometry()
                odometry.header = rm.header(0, 'world')
                odometry.pose.pose.position = self.com[-1].point
                self.com_state.publish(odometry)
                next_com = time.monotonic() + 0.05
            # keep memory bounded: only the recent messages matter
            for items in (self.joint_states, self.com, self.markers):
                del items[:-200]

    def command(self, args: list[str], process: subprocess.Popen, code: int = 0) -> str:
        """Run a command while spinning (the COM estimate keeps flowing); return its output."""
        command = subprocess.Popen(args, env=node_environment(), stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
        try:
            self.spin_until(lambda: command.poll() is not None, ' '.join(args), process)
        finally:
            stop_process(command)
        output = command.stdout.read()
        assert command.returncode == code, output
        return output

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.mark.ros
def test_the_node_process_hops_to_goals_and_survives_a_bad_one():
    process = subprocess.Popen(
        [os.path.join(BIN, 'planner_node'), '--ros-args', '--params-file', PARAMS_FILE,
         '-p', 'com_state_timeout_s:=0.2'],
        env=node_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Probe()
    output = ''
    code = None
    try:
        probe.spin_until(lambda: probe.joint_states and probe.goal.get_subscription_count(),
                         'joint_states', process)
        assert tuple(probe.joint_states[-1].name) == default_robot().joint_names
        assert len(probe.joint_states[-1].position) == len(default_robot().joint_names)
        # a goal in the wrong frame: a diagnostic with the reason, and the node goes on
        probe.goal.publish(PoseStamped(header=rm.header(0, 'map'),
                                       pose=rm.goal_poses([(0.05, 0.0, 0.0)])[0]))
        probe.spin_until(lambda: probe.diagnostics
                         and probe.diagnostics[-1]['rejected_invalid'] == '1',
                         'the rejection diagnostic', process)
        assert 'frame' in probe.diagnostics[-1]['last_rejection']
        last = probe.joint_states[-1]  # the list keeps the last 200: wait for 20 newer ones
        probe.spin_until(lambda: all(m is not last for m in probe.joint_states[-21:]), 'ticks',
                         process)
        # two goals sent by the user command, one by one and as a sequence
        out = probe.command([os.path.join(BIN, 'bcr-hop'), 'goal', '--x', '0.04'], process)
        assert 'sent 1 goal' in out and 'goal 1 (x=+0.040 y=+0.000 yaw=+0.00): started' in out
        out = probe.command([os.path.join(BIN, 'bcr-hop'), 'goal', '--sequence',
                             '0.07,0.01,0;0.09,0.01,0.1', '--wait-landed'], process)
        assert 'sent 2 goal' in out and 'goal 1 (x=+0.070' in out and 'goal 2 (x=+0.090' in out
        assert out.count(': landed (hop') == 2, out
        probe.spin_until(lambda: probe.diagnostics
                         and probe.diagnostics[-1]['hops_completed'] == '3'
                         and probe.diagnostics[-1]['mode'] == 'idle', 'three hops', process)
        final = probe.com[-1]
        np.testing.assert_allclose([final.point.x, final.point.y], [0.09, 0.01], atol=3e-3)
        # a goal out of reach: the sender gets the full reason and exit code 1
        out = probe.command([os.path.join(BIN, 'bcr-hop'), 'goal', '--x', '0.6'], process,
                            code=1)
        assert 'goal 1 (x=+0.600 y=+0.000 yaw=+0.00): rejected (infeasible): hop distance' in out
        assert 'exceeds max_hop_distance=0.06 m' in out
        assert probe.diagnostics[-1]['planned_from'] == 'estimate'
        for array in probe.markers:
            assert array.markers
            for marker in array.markers:
                assert marker.header.frame_id == 'world' and marker.ns
                assert marker.action in (Marker.ADD, Marker.DELETE)
                if marker.action == Marker.ADD:
                    assert marker.scale.x > 0 and marker.color.a > 0
    finally:
        probe.close()
        code = stop_process(process)
        output = process.stdout.read() if process.stdout else ''
    assert code == 0, output
    assert 'goal rejected (invalid)' in output


def test_the_goal_command_parses_sequences_and_refuses_bad_ones():
    assert parse_sequence('0.05,0,0; 0.10,0,0.2;') == [(0.05, 0.0, 0.0), (0.1, 0.0, 0.2)]
    for bad in ('', '0.05,0', 'a,b,c', '0,0,nan'):
        with pytest.raises(ConfigError):
            parse_sequence(bad)


def test_the_goal_command_gives_up_when_no_node_listens():
    env = node_environment()
    env['ROS_DOMAIN_ID'] = str((int(env['ROS_DOMAIN_ID']) + 50) % 100 or 1)  # nobody there
    sent = subprocess.run([os.path.join(BIN, 'bcr-hop'), 'goal', '--x', '0.05', '--timeout',
                           '0.5'], env=env, capture_output=True, text=True, timeout=60)
    assert sent.returncode == 1 and 'no subscriber' in sent.stdout


def test_a_bad_parameter_stops_the_node_at_start_with_the_reason():
    result = subprocess.run(
        [os.path.join(BIN, 'planner_node'), '--ros-args', '--params-file', PARAMS_FILE,
         '-p', 'hop.T2:=0.1'], env=node_environment(), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert 'T2' in result.stdout and 'T1' in result.stdout


def test_planner_node_help_prints_every_parameter_and_starts_no_node():
    result = subprocess.run([os.path.join(BIN, 'planner_node'), '--help'], env=node_environment(),
                            capture_output=True, text=True, timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith('usage: planner_node')
    words = ' '.join(result.stdout.split())
    for spec in PARAMETER_SPECS:
        assert f'\n  {spec.name} = {spec.default!r} [{spec.unit}' in result.stdout, spec.name
        assert ' '.join(spec.description.split()) in words, spec.name
    assert '[planner_node]' not in result.stdout + result.stderr  # no node, no log line


@pytest.mark.ros
@pytest.mark.parametrize('sim_time', [False, True])
def test_sigint_stops_the_node_with_exit_code_0_and_no_traceback(sim_time):
    """Sim time: the SIGINT lands while /clock messages wait to be taken (a pybind11
    RuntimeError from executor.spin and exit code 1 at the end of `make demo`)."""
    process = subprocess.Popen(
        [os.path.join(BIN, 'planner_node'), '--ros-args', '--params-file', PARAMS_FILE,
         '-p', f'use_sim_time:={str(sim_time).lower()}'],
        env=node_environment(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Probe()
    clock = probe.node.create_publisher(Clock, '/clock', 10)
    stamp_ns = 10 ** 9
    started = time.monotonic()
    deadline = started + TIMEOUT_S
    try:
        while len(probe.joint_states) < 50 or time.monotonic() < started + 1.0:
            assert process.poll() is None and time.monotonic() < deadline, 'no ticks'
            if sim_time:
                stamp_ns += 10 ** 7  # 5 ticks at 500 Hz
                clock.publish(Clock(clock=rm.time_from_ns(stamp_ns)))
            probe.executor.spin_once(timeout_sec=0.001)
        for _ in range(100 if sim_time else 0):  # a backlog the node has not taken yet
            stamp_ns += 10 ** 7
            clock.publish(Clock(clock=rm.time_from_ns(stamp_ns)))
            probe.com_state.publish(Odometry(header=rm.header(stamp_ns, 'world')))
        process.send_signal(signal.SIGINT)
        while process.poll() is None and time.monotonic() < deadline:
            probe.executor.spin_once(timeout_sec=0.001)
    finally:
        probe.close()
        code = stop_process(process)
        output = process.stdout.read() if process.stdout else ''
    assert code == 0, output
    assert 'Traceback' not in output and 'Error' not in output, output
    assert 'planner_node stopped: ' in output and ' ticks, 0 hops completed' in output, output
