"""One in-process sim-time harness for the node tests: a HopPlannerNode and a driver node.

The driver publishes /clock in steps of one control period and waits for that tick's
``joint_states``; it publishes every input (goals, COM state, robot_description) and records
what the node publishes. ``send`` waits until the node has taken the message in.
"""

from __future__ import annotations

import time
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.ros.node import HopPlannerNode

RATE_HZ = 100
DT_NS = 1_000_000_000 // RATE_HZ
TIMEOUT_S = 10.0
DESCRIPTION_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                             reliability=ReliabilityPolicy.RELIABLE)


class Lockstep:
    """Drives a node in sim time: /clock in steps of dt, waits for each tick's joint_states."""

    def __init__(self, context, overrides=(), t0_ns: int = 5_000_000_000,
                 driver_name: str = 'lockstep_driver'):
        self.node = HopPlannerNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('control_rate_hz', value=RATE_HZ),
            *overrides])
        self.driver = rclpy.create_node(driver_name, context=context)
        self.t0_ns = t0_ns
        self.joint_states: list[JointState] = []
        self.com: list[PointStamped] = []
        self.zmp: list[PointStamped] = []
        self.markers: list[MarkerArray] = []
        self.diagnostics: list[DiagnosticArray] = []
        d = self.driver
        d.create_subscription(JointState, 'joint_states', self.joint_states.append, 1000)
        d.create_subscription(PointStamped, 'com_reference', self.com.append, 1000)
        d.create_subscription(PointStamped, 'zmp_reference', self.zmp.append, 1000)
        d.create_subscription(MarkerArray, 'zmp_markers', self.markers.append, 1000)
        d.create_subscription(DiagnosticArray, '/diagnostics', self.diagnostics.append, 100)
        self.clock = d.create_publisher(Clock, '/clock', 10)
        self.goal = d.create_publisher(PoseStamped, 'hop_goal', 10)
        self.goals = d.create_publisher(PoseArray, 'hop_goals', 10)
        self.com_state = d.create_publisher(Odometry, 'com_state', 10)
        self.description = d.create_publisher(String, 'robot_description', DESCRIPTION_QOS)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.executor.add_node(d)
        self.now_ns = t0_ns
        self.spin_until(lambda: all(p.get_subscription_count() > 0 for p in (
            self.clock, self.goal, self.goals, self.com_state, self.description))
            and d.count_publishers('joint_states') > 0)
        self.publish_clock()  # t0: tick 0

    def spin_until(self, condition: Callable[[], bool], timeout_s: float = TIMEOUT_S) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, 'timed out waiting in lockstep'
            self.executor.spin_once(timeout_sec=0.01)

    def publish_clock(self) -> None:
        self.clock.publish(Clock(clock=rm.time_from_ns(self.now_ns)))
        self.spin_until(lambda: self.joint_states
                        and rm.ns_from_time(self.joint_states[-1].header.stamp) == self.now_ns)

    def step(self, ticks: int) -> None:
        for _ in range(ticks):
            self.now_ns += DT_NS
            self.publish_clock()

    def send(self, publisher, msg, topic: str) -> None:
        before = self.node.received_counts[topic]
        publisher.publish(msg)
        self.spin_until(lambda: self.node.received_counts[topic] > before)

    def values(self) -> dict[str, str]:
        """Key-values of the last /diagnostics status."""
        return {kv.key: kv.value for kv in self.diagnostics[-1].status[0].values}

    def level(self) -> int:
        """Level of the last /diagnostics status."""
        return self.diagnostics[-1].status[0].level

    def last_diagnostics(self) -> tuple[int, dict[str, str]]:
        return self.level(), self.values()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.driver.destroy_node()
