"""``bcr-hop status`` and two namespaced robots, against real planner_node subprocesses."""

from __future__ import annotations

import json
import os
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nodeproc import node_environment, stop_process
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from bcr_hop_planner.cli.status import format_status
from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.ros.status_client import PlannerStatus

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, '.venv', 'bin')
PARAMS_FILE = os.path.join(ROOT, 'config', 'planner.yaml')
TIMEOUT_S = 60.0  # two nodes start on a shared 2-core machine


def start_node(*ros_args: str) -> subprocess.Popen:
    """planner_node (wall clock, the shipped parameters) as a subprocess."""
    return subprocess.Popen(
        [os.path.join(BIN, 'planner_node'), '--ros-args', '--params-file', PARAMS_FILE,
         *ros_args], env=node_environment(), stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)


class Probe:
    """Records /diagnostics by status name and the joint states of the given namespaces."""

    def __init__(self, namespaces: tuple[str, ...] = ('',)):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('status_probe', context=self.context)
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.first_positions: dict[str, np.ndarray] = {}
        self.max_motion: dict[str, float] = {}  # largest |q - q_first| seen [rad]
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._diagnostics, 100)
        for namespace in namespaces:
            self.node.create_subscription(
                JointState, f'{namespace}/joint_states',
                lambda msg, namespace=namespace: self._joint_state(namespace, msg), 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.diagnostics[status.name] = {kv.key: kv.value for kv in status.values}

    def _joint_state(self, namespace: str, msg: JointState) -> None:
        position = np.array(msg.position)
        first = self.first_positions.setdefault(namespace, position)
        motion = float(np.max(np.abs(position - first)))
        self.max_motion[namespace] = max(self.max_motion.get(namespace, 0.0), motion)

    def reset_motion(self) -> None:
        """Measure the motion from the next joint states on."""
        self.first_positions.clear()
        self.max_motion.clear()

    def spin_until(self, condition, what: str, processes: list[subprocess.Popen]) -> None:
        deadline = time.monotonic() + TIMEOUT_S
        while not condition():
            assert all(p.poll() is None for p in processes), f'a node exited before {what}'
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            self.executor.spin_once(timeout_sec=0.01)

    def command(self, args: list[str], processes: list[subprocess.Popen],
                code: int = 0) -> tuple[str, str]:
        """Run ``bcr-hop ARGS`` while spinning; its stdout and stderr."""
        command = subprocess.Popen([os.path.join(BIN, 'bcr-hop'), *args], env=node_environment(),
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            self.spin_until(lambda: command.poll() is not None, ' '.join(args), processes)
        finally:
            stop_process(command)
        out, err = command.stdout.read(), command.stderr.read()
        assert command.returncode == code, out + err
        return out, err

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_the_status_text_shows_state_counters_and_the_full_rejection():
    status = PlannerStatus('/robot_a/planner_node', 'warn', 'idle settled', 5, {
        'mode': 'idle', 'phase': 'settled', 'hops_completed': '2', 'queue_length': '0',
        'rejected_total': '1', 'rejected_infeasible': '1', 'ticks': '900',
        'last_rejection': 'infeasible: hop distance 0.6 m exceeds max_hop_distance=0.15 m'})
    text = format_status(status)
    assert text.splitlines()[0] == '/robot_a/planner_node: WARN: idle settled'
    assert '  state: mode=idle phase=settled hops_completed=2 queue_length=0' in text
    assert 'rejected_total=1 rejected_infeasible=1' in text and 'ticks=900' in text
    assert ('  last rejection: infeasible: hop distance 0.6 m exceeds max_hop_distance=0.15 m'
            in text)


@pytest.mark.ros
def test_bcr_hop_status_prints_the_state_counters_and_rejection_of_a_running_node():
    process = start_node('-r', '__node:=hopper')
    probe = Probe()
    processes = [process]
    goal = probe.node.create_publisher(PoseStamped, 'hop_goal', 10)
    try:
        probe.spin_until(lambda: '/hopper' in probe.diagnostics
                         and goal.get_subscription_count(), 'diagnostics', processes)
        goal.publish(PoseStamped(header=rm.header(0, 'world'),
                                 pose=rm.goal_poses([(0.6, 0.0, 0.0)])[0]))  # out of reach
        probe.spin_until(lambda: probe.diagnostics['/hopper']['rejected_infeasible'] == '1',
                         'the rejection', processes)
        rejection = probe.diagnostics['/hopper']['last_rejection']
        assert rejection.startswith('infeasible: hop distance') and \
            'exceeds max_hop_distance=0.06 m' in rejection
        out, _ = probe.command(['status'], processes)  # the only planner on the domain
        assert out.startswith('/hopper: ') and '  state: mode=idle phase=' in out
        assert ' hops_completed=0 ' in out and 'rejected_infeasible=1' in out
        assert f'\n  last rejection: {rejection}\n' in out
        out, _ = probe.command(['status', '--node', 'hopper', '--json', '--timeout', '20'],
                               processes)
        status = json.loads(out)['/hopper']
        assert status['level'] in ('ok', 'warn') and status['stamp_ns'] > 0
        values = status['values']
        assert values['last_rejection'] == rejection and values['rejected_total'] == '1'
        assert values['mode'] == 'idle' and int(values['ticks']) > 0
        assert values['control_rate_hz'] == '500' and values['sim_time'] == 'False'
        # long enough to hear /hopper (discovery first) on a loaded machine
        _, err = probe.command(['status', '--node', '/nobody', '--timeout', '8'], processes,
                               code=1)
        assert 'no /diagnostics from /nobody within 8.0 s (planners heard: /hopper)' in err
    finally:
        probe.close()
        code = stop_process(process)
    assert code == 0, process.stdout.read()


@pytest.mark.ros
def test_two_namespaced_robots_hop_on_their_own_topics_side_by_side():
    names = ('/robot_a/planner_node', '/robot_b/planner_node')
    processes = [start_node('-r', '__ns:=/robot_a'), start_node('-r', '__ns:=/robot_b')]
    probe = Probe(('/robot_a', '/robot_b'))
    goal = probe.node.create_publisher(PoseStamped, '/robot_a/hop_goal', 10)
    node = probe.node

    def graph_ready() -> bool:
        nodes = node.get_node_names_and_namespaces()
        subscribed = {topic for topic, _ in node.get_subscriber_names_and_types_by_node(
            'planner_node', '/robot_a')} if ('planner_node', '/robot_a') in nodes else set()
        return ('planner_node', '/robot_b') in nodes and {
            '/robot_a/com_state', '/robot_a/hop_goal', '/robot_a/hop_goals'} <= subscribed

    try:
        probe.spin_until(lambda: set(names) <= set(probe.diagnostics) and graph_ready()
                         and goal.get_subscription_count() == 1
                         and len(probe.max_motion) == 2, 'both robots', processes)
        # one visible node per robot, in its namespace: no helper node of either
        assert sorted(node.get_node_names_and_namespaces()) == [
            ('planner_node', '/robot_a'), ('planner_node', '/robot_b'), ('status_probe', '/')]
        probe.reset_motion()
        goal.publish(PoseStamped(header=rm.header(0, 'world'),
                                 pose=rm.goal_poses([(0.05, 0.0, 0.0)])[0]))
        probe.spin_until(lambda: probe.diagnostics[names[0]]['hops_completed'] == '1'
                         and probe.diagnostics[names[0]]['mode'] == 'idle',
                         'the hop of robot_a', processes)
        assert probe.max_motion['/robot_a'] > 0.05  # the legs moved through a hop [rad]
        assert probe.max_motion['/robot_b'] < 1e-6  # robot_b stood still
        robot_b = probe.diagnostics[names[1]]
        assert robot_b['hops_completed'] == '0' and robot_b['hop_index'] == '0'
        assert robot_b['mode'] == 'idle' and robot_b['rejected_total'] == '0'
        out, _ = probe.command(['status', '--json'], processes)  # all of them
        statuses = json.loads(out)
        assert sorted(statuses) == list(names)
        assert statuses[names[0]]['values']['hops_completed'] == '1'
        assert statuses[names[1]]['values']['hops_completed'] == '0'
        out, _ = probe.command(['status', '--node', names[1]], processes)
        assert out.startswith(f'{names[1]}: ') and names[0] not in out
    finally:
        probe.close()
        codes = [stop_process(process) for process in processes]
    assert codes == [0, 0], [process.stdout.read() for process in processes]
