"""The MuJoCo robot driven by the ROS planner node, in sim-time lockstep (imports rclpy).

The node (:class:`bcr_hop_planner.ros.node.HopPlannerNode`, ``use_sim_time=true``) runs in this
process on a private ``rclpy.Context``; a driver node on the same executor plays the robot:

1. at tick ``k`` (sim time ``t_k = t0 + k dt``) it publishes the simulator's COM estimate
   (whole-body COM position and velocity, ``nav_msgs/Odometry`` on ``com_state``, stamped
   ``t_k``) and the soles' measured poses (the sole boxes' bottom-face centres and
   orientations, ``geometry_msgs/PoseStamped`` on ``left_foot_pose`` / ``right_foot_pose``,
   world frame), and waits until the node has taken them in (``node.received_counts``);
2. it publishes ``/clock = t_k`` and waits for the node's ``joint_states`` and ``base_pose``
   stamped ``t_k``;
3. it tracks that reference (PD + inverse-dynamics feed-forward, the same tracker as the
   in-process loop) for one control period of physics, then moves on to ``k + 1``.

So each hop is planned by the node from the measured state (COM and take-off soles), and the
simulation runs as fast
as the node and the physics allow. Goals go to ``hop_goals`` (``geometry_msgs/PoseArray``)
as the robot consumes them (at most ``GOAL_WINDOW`` ahead; the node chains them without
stopping), in batches split at each push: the goals before a push, then the push while the
robot stands, then the next batch.

Hop boundaries and the plan of each hop are read from the node's tick outputs (this driver
wraps ``node.run_tick`` in-process); the measurements themselves come from the simulator only
(:class:`bcr_hop_planner.sim.monitor.HopMonitor`).
"""

from __future__ import annotations

import math
import os
import time
from typing import Callable, Optional, Sequence

import numpy as np

from bcr_hop_planner.planning.config import FootGeometry, HopGoal
from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.ros.replay import ros_domain_id
from bcr_hop_planner.sim.closed_loop import ClosedLoopSim, PushSpec, SimResult
from bcr_hop_planner.sim.mujoco_model import SimConfig

#: The IkWeights fields that an ``IkWeights`` given to :func:`run_ros_sim` passes to the node.
_PASSED_IK_WEIGHTS = ('trunk_attitude', 'angular_momentum', 'upper_body_motion_cost')

T0_NS = 1_000_000_000     # sim time of tick 0 [ns] (a zero stamp would mean "now")
NS_PER_S = 1_000_000_000
GOAL_WINDOW = 4  # goals sent ahead of the hop in flight (the node queues up to 16)


class _Driver:
    """The simulator side of the lockstep: publishes inputs, collects the node's outputs."""

    def __init__(self, context, node, loop: ClosedLoopSim, frame: str, rate: int,
                 message_timeout: float):
        from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState

        driver = Node('bcr_sim_driver', context=context)
        self.node = node
        self.driver = driver
        self.loop = loop
        self.frame = frame
        self.rate = int(rate)
        self.message_timeout = float(message_timeout)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(node)
        self.executor.add_node(driver)
        self.pub_clock = driver.create_publisher(
            Clock, '/clock', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_com = driver.create_publisher(Odometry, 'com_state', qos_profile_sensor_data)
        # the soles' force-torque sensors, from MuJoCo's contact forces (sole frames)
        self.pub_wrenches = {side: driver.create_publisher(WrenchStamped, f'{side}_foot_wrench',
                                                           qos_profile_sensor_data)
                             for side in ('left', 'right')}
        self.sole_frames = {'left': loop.robot.config.left_sole_frame,
                            'right': loop.robot.config.right_sole_frame}
        self.publish_wrenches = True
        # the soles' measured poses (a kinematic estimator on a robot), world frame
        self.pub_foot_poses = {side: driver.create_publisher(PoseStamped, f'{side}_foot_pose',
                                                             qos_profile_sensor_data)
                               for side in ('left', 'right')}
        self.publish_foot_poses = True
        self._foot_pose_msgs = {side: PoseStamped() for side in ('left', 'right')}
        self.pub_goals = driver.create_publisher(
            PoseArray, 'hop_goals', QoSProfile(depth=16, reliability=ReliabilityPolicy.RELIABLE))
        self.joint_states: dict[int, JointState] = {}
        self.base_poses: dict[int, PoseStamped] = {}
        driver.create_subscription(JointState, 'joint_states', self._joint_state_callback, 50)
        driver.create_subscription(PoseStamped, 'base_pose', self._base_pose_callback, 50)
        self._odometry = Odometry()
        self._clock = Clock()
        self.outputs: list = []
        original = node.run_tick

        def run_tick(k, lateness_s):   # record the node's tick outputs (bookkeeping only)
            out = original(k, lateness_s)
            self.outputs.append(out)
            return out

        node.run_tick = run_tick
        robot = loop.robot
        self._joint_index = {name: i for i, name in enumerate(robot.joint_names)}

    def _joint_state_callback(self, msg) -> None:
        self.joint_states[int(msg.header.stamp.sec) * NS_PER_S + msg.header.stamp.nanosec] = msg

    def _base_pose_callback(self, msg) -> None:
        self.base_poses[int(msg.header.stamp.sec) * NS_PER_S + msg.header.stamp.nanosec] = msg

    def spin_until(self, condition: Callable[[], bool], what: str) -> None:
        """Spin the executor until ``condition()``; raise BcrError after the timeout."""
        deadline = time.monotonic() + self.message_timeout
        while not condition():
            self.executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise BcrError(f'ROS sim: timed out after {self.message_timeout} s waiting '
                               f'for {what}')

    def wait_for_discovery(self) -> None:
        """Wait until every publisher and subscription of the lockstep is matched."""
        node = self.node
        self.spin_until(lambda: (self.pub_clock.get_subscription_count() >= 1
                                 and self.pub_com.get_subscription_count() >= 1
                                 and self.pub_goals.get_subscription_count() >= 1
                                 and node.pub_joint_states.get_subscription_count() >= 1
                                 and node.pub_base.get_subscription_count() >= 1),
                        'discovery of the planner node topics')

    def stamp_ns(self, k: int) -> int:
        """Stamp of tick ``k`` [ns] (the node's formula)."""
        return T0_NS + (k * NS_PER_S) // self.rate

    def send_goals(self, goals: Sequence[HopGoal], stamp_ns: int) -> None:
        """Send goals on ``hop_goals`` and wait until the node has taken them in."""
        from geometry_msgs.msg import PoseArray

        from bcr_hop_planner.ros import messages as ros_messages
        msg = PoseArray()
        msg.header = ros_messages.header(stamp_ns, self.frame)
        msg.poses = ros_messages.goal_poses(
            [(*goal.landing_midpoint_in_world, goal.yaw) for goal in goals])
        count = self.node.received_counts['hop_goals']
        self.pub_goals.publish(msg)
        self.spin_until(lambda: self.node.received_counts['hop_goals'] > count, 'hop_goals')

    def ticks(self, k: int, count: int) -> list:
        """Run lockstep ticks ``k .. k + count - 1`` with one /clock step.

        The COM estimate (stamped ``t_k``) is published first and taken in; then ``/clock``
        advances to ``t_{k+count-1}`` and the node runs the ``count`` ticks due.

        Returns:
            The node's TickOutputs of these ticks (physics not stepped yet).
        """
        from bcr_hop_planner.ros import messages as ros_messages
        stamp = self.stamp_ns(k)
        last = self.stamp_ns(k + count - 1)
        com, velocity = self.loop.sim.com_state(self.loop.data)
        odometry = self._odometry
        odometry.header = ros_messages.header(stamp, self.frame)
        position = odometry.pose.pose.position
        position.x, position.y, position.z = (float(v) for v in com)
        odometry.pose.pose.orientation.w = 1.0
        linear = odometry.twist.twist.linear
        linear.x, linear.y, linear.z = (float(v) for v in velocity)
        received = self.node.received_counts['com_state']
        self.pub_com.publish(odometry)
        self.spin_until(lambda: self.node.received_counts['com_state'] > received,
                        'com_state')
        if self.publish_foot_poses:
            self.publish_sole_poses(stamp)
        if self.publish_wrenches:
            for side, wrench in zip(('left', 'right'),
                                    self.loop.sim.sole_wrenches(self.loop.data)):
                topic = f'{side}_foot_wrench'
                received = self.node.received_counts[topic]
                self.pub_wrenches[side].publish(
                    ros_messages.wrench_stamped(stamp, self.sole_frames[side], wrench))
                self.spin_until(lambda topic=topic, received=received:
                                self.node.received_counts[topic] > received, topic)
        n_outputs = len(self.outputs)
        self._clock.clock = ros_messages.time_from_ns(last)
        self.pub_clock.publish(self._clock)
        stamps = [self.stamp_ns(k + i) for i in range(count)]
        self.spin_until(lambda: all(s in self.joint_states and s in self.base_poses
                                    for s in stamps),
                        f'joint_states and base_pose stamped {stamp}..{last} ns')
        if len(self.outputs) != n_outputs + count:
            raise BcrError(f'ROS sim: the node ran {len(self.outputs) - n_outputs} ticks for '
                           f'a /clock step of {count} ticks at tick {k}')
        return self.outputs[n_outputs:]

    def publish_sole_poses(self, stamp: int) -> None:
        """Publish the soles' measured poses stamped ``stamp`` [ns]; wait until taken in."""
        import mujoco

        from bcr_hop_planner.ros import messages as ros_messages
        sim, data = self.loop.sim, self.loop.data
        quaternion = np.zeros(4)
        for side, geom_id in zip(('left', 'right'), sim.sole_geom_ids):
            rotation = data.geom_xmat[geom_id].reshape(3, 3)
            bottom = data.geom_xpos[geom_id] - rotation[:, 2] * 0.5 * sim.config.sole_thickness
            mujoco.mju_mat2Quat(quaternion, data.geom_xmat[geom_id])  # w, x, y, z
            msg = self._foot_pose_msgs[side]
            msg.header = ros_messages.header(stamp, self.frame)
            position, orientation = msg.pose.position, msg.pose.orientation
            position.x, position.y, position.z = (float(v) for v in bottom)
            orientation.w, orientation.x, orientation.y, orientation.z = (
                float(v) for v in quaternion)
            topic = f'{side}_foot_pose'
            received = self.node.received_counts[topic]
            self.pub_foot_poses[side].publish(msg)
            self.spin_until(lambda topic=topic, received=received:
                            self.node.received_counts[topic] > received, topic)

    def reference_configuration(self, stamp: int) -> np.ndarray:
        """Full pinocchio configuration from the node's base_pose + joint_states at ``stamp``."""
        robot = self.loop.robot
        joints = self.joint_states.pop(stamp)
        base = self.base_poses.pop(stamp)
        positions = np.zeros(len(robot.joint_names))
        for name, value in zip(joints.name, joints.position):
            positions[self._joint_index[name]] = value
        q = np.zeros(robot.nq)
        p, o = base.pose.position, base.pose.orientation
        q[0:7] = [p.x, p.y, p.z, o.x, o.y, o.z, o.w]
        q[np.asarray(robot.joint_q_indices)] = positions
        return q

    def close(self) -> None:
        """Destroy the driver node and the executor (not the planner node)."""
        self.executor.remove_node(self.node)
        self.driver.destroy_node()
        self.executor.shutdown()


def run_ros_sim(goals: Sequence[tuple[str, HopGoal]], feet: FootGeometry = FootGeometry(),
                sim_config: SimConfig = SimConfig(), pushes: Sequence[PushSpec] = (),
                settle_time: float = 0.3, frame_rate_hz: float = 0.0, on_frame=None,
                timeout: float = 120.0, node_ik_weights='node',
                message_timeout: float = 10.0, clock_step_ticks: int = 5,
                contact_sensing: bool = True, foot_poses: bool = True,
                node_parameters: Optional[dict] = None) -> SimResult:
    """Hop the simulated robot through ``goals`` with the ROS planner node in the loop.

    Args:
        goals: (name, HopGoal) pairs, sent to the node on ``hop_goals``.
        feet: Sole geometry of the sole boxes (the node uses its own parameters).
        sim_config: Physics and actuator settings.
        pushes: Trunk pushes, at most one per hop; the goals before a push are sent first,
            the push acts once the robot stands, then the goals after it go out.
        settle_time: Standing time before the first goal [s].
        frame_rate_hz: Keep qpos snapshots at this rate for rendering (0: none) [Hz].
        on_frame: Called with the MuJoCo data at each snapshot.
        timeout: Wall-clock budget for the whole run [s].
        node_ik_weights: ``'node'``: the node's shipped defaults (what ``bcr-hop sim``
            runs); or an ``IkWeights`` (its ``trunk_attitude``, ``angular_momentum`` and
            ``upper_body_motion_cost`` are passed as the node's ``ik.*`` parameters).
        message_timeout: Longest wait for one message of the lockstep [s].
        clock_step_ticks: Control ticks per /clock step (1: strict per-tick lockstep; more
            runs faster: the node computes that many ticks from the COM estimate published
            at the first of them, the simulator then executes them one per control period).
        contact_sensing: Publish the soles' wrenches (MuJoCo's contact forces) on
            ``left_foot_wrench`` / ``right_foot_wrench`` with each COM estimate, so that the
            node lands on the measured touchdown; False: the node runs on timing alone.
        foot_poses: Publish the soles' measured poses on ``left_foot_pose`` /
            ``right_foot_pose`` with each COM estimate, so that the node plans each hop from
            the measured take-off soles; False: from its reference soles (the planned
            landings).
        node_parameters: ``{name: value}`` for the node (a params file: another robot); the
            simulated robot is then the node's (its URDF, sole frames, ``feet.*`` and
            ``start.*``), ``sim_config`` as given.

    Returns:
        The per-hop metrics and the acceptance verdict (as :func:`run_closed_loop`).

    Raises:
        BcrError: The node failed to start, to answer in time, or the run exceeded
            ``timeout``.
    """
    import rclpy
    from rclpy.parameter import Parameter

    from bcr_hop_planner.ros.node import HopPlannerNode

    if isinstance(clock_step_ticks, bool) or int(clock_step_ticks) != clock_step_ticks \
            or clock_step_ticks < 1:
        raise BcrError(f'clock_step_ticks must be an integer >= 1, got {clock_step_ticks!r}')
    goals = list(goals)
    indices = [push.hop_index for push in pushes]
    if len(set(indices)) != len(indices) or not all(0 <= i < len(goals) for i in indices):
        raise BcrError(f'push hop indices must be distinct hops of the sequence '
                       f'(0..{len(goals) - 1}), got {indices}')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=ros_domain_id())
    node = driver = None
    began = time.monotonic()
    try:
        overrides = [Parameter('use_sim_time', Parameter.Type.BOOL, True),
                     Parameter('contact_sensing', Parameter.Type.BOOL, bool(contact_sensing))]
        weights = None
        if node_ik_weights != 'node':
            weights = node_ik_weights
            overrides += [Parameter(f'ik.{name}', value=getattr(weights, name))
                          for name in _PASSED_IK_WEIGHTS]
        overrides += [Parameter(name, value=value) for name, value in
                      (node_parameters or {}).items() if not (
                          weights is not None and name[len('ik.'):] in _PASSED_IK_WEIGHTS)]
        node = HopPlannerNode(context=context, parameter_overrides=overrides)
        config = node.config
        if weights is not None and getattr(config, 'ik_weights', None) is not None:
            for name in _PASSED_IK_WEIGHTS:
                if getattr(config.ik_weights, name) != getattr(weights, name):
                    raise BcrError(f'the node did not take ik.{name}={getattr(weights, name)}:'
                                   f' it runs with {getattr(config.ik_weights, name)}')
        params = config.params
        rate = int(round(config.control_rate_hz))
        if abs(rate - sim_config.control_rate_hz) > 1e-9:
            sim_config = SimConfig(**{**sim_config.__dict__, 'control_rate_hz': float(rate)})
        start = None
        if node_parameters:
            feet, start = config.feet, config.start
        loop = ClosedLoopSim(params, feet, sim_config, robot=node.controller.robot,
                             frame_rate_hz=frame_rate_hz, on_frame=on_frame, start=start)
        driver = _Driver(context, node, loop, config.world_frame, rate, message_timeout)
        driver.publish_wrenches = bool(config.contact_sensing)  # a params file may say no
        driver.publish_foot_poses = bool(foot_poses)
        driver.wait_for_discovery()
        result = _lockstep(driver, loop, goals, params, pushes, settle_time, began, timeout,
                           clock_step_ticks)
    finally:
        if driver is not None:
            driver.close()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return result


class _Sequencer:
    """Goal batches, the pushes, and hop bookkeeping of one ROS run (driver-side state).

    The goals are split into batches at the pushes: ``batches[i + 1]`` starts with the hop
    that ``pushes[i]`` comes before.
    """

    def __init__(self, loop: ClosedLoopSim, goals, params, pushes: Sequence[PushSpec] = ()):
        self.loop = loop
        self.goals = goals
        self.params = params
        self.pushes = sorted(pushes, key=lambda push: push.hop_index)
        bounds = [0, *(push.hop_index for push in self.pushes), len(goals)]
        self.batches = [goals[start:end] for start, end in zip(bounds[:-1], bounds[1:])]
        self.hops: list = []
        self.applied: list = []
        self.next_goal = 0       # index in `goals` of the next hop the node will start
        self.active = False
        self.sent = 0            # batches opened (their goals go out a window at a time)
        self.batch_sent = 0      # goals of the open batch sent
        self.goals_sent = 0      # goals sent in all
        self.fell = False
        self.t_push_start = math.inf
        self.t_push_end = math.inf
        self.force = np.zeros(3)
        self.velocity_before = np.zeros(3)
        self.idle_since: Optional[float] = None

    @property
    def pending_push(self) -> Optional[PushSpec]:
        """The push before the next batch, while a batch is open and another follows."""
        return self.pushes[self.sent - 1] if 0 < self.sent < len(self.batches) else None

    def goals_to_send(self, t: float, settle_time: float) -> Optional[list]:
        """The goals to send at sim time ``t``, if any are due.

        Goals go out as the robot consumes them: at most ``GOAL_WINDOW`` sent and not yet
        started (or rejected), so that a long run never overflows the node's goal queue.
        """
        if self.sent == 0 and t >= settle_time - 1e-9:
            self.sent, self.batch_sent = 1, 0
        elif (self.pending_push is not None and t >= self.t_push_end - 1e-9
              and self.batch_sent == len(self.batches[self.sent - 1])):
            push = self.pending_push
            after = self.loop.sim.com_state(self.loop.data)[1]
            self.applied.append({
                'hop_index': push.hop_index,
                'velocity_change_in_world': list(push.velocity_change_in_world),
                'force_in_world': self.force.tolist(), 'duration': push.duration,
                'com_velocity_before': self.velocity_before.tolist(),
                'com_velocity_after': after.tolist()})
            self.force = np.zeros(3)
            self.t_push_start = self.t_push_end = math.inf
            self.sent, self.batch_sent = self.sent + 1, 0
        if self.sent == 0:
            return None
        batch = self.batches[self.sent - 1]
        room = GOAL_WINDOW - (self.goals_sent - self.next_goal)
        count = min(room, len(batch) - self.batch_sent)
        if count <= 0:
            return None
        goals = [goal for _, goal in batch[self.batch_sent:self.batch_sent + count]]
        self.batch_sent += count
        self.goals_sent += count
        return goals

    def after_tick(self, out, t: float) -> None:
        """Book-keep one node tick at sim time ``t`` (before its physics period)."""
        loop, monitor = self.loop, self.loop.monitor
        if self.active and (out.new_plan or out.plan is None or out.rejections):
            self.hops.append(monitor.end(loop.data))
            self.active = False
            self.fell = self.fell or self.hops[-1].fell
        for rejection in out.rejections:   # a goal the node refused is a failed hop
            if self.next_goal >= len(self.goals):
                break
            name, goal = self.goals[self.next_goal]
            monitor.begin(loop.data, self.next_goal, name, goal, self.params, np.zeros(3),
                          np.zeros(0), plan_error=f'{rejection.reason}: {rejection.message}')
            self.hops.append(monitor.end(loop.data))
            self.next_goal += 1
        if out.new_plan and self.next_goal < len(self.goals):
            name, goal = self.goals[self.next_goal]
            monitor.begin(loop.data, self.next_goal, name, goal, out.plan.params,
                          out.plan.start.com.velocity_in_world,
                          out.plan.end_state.position_in_world)
            self.active = True
            self.next_goal += 1
        idle = not self.active and out.plan is None
        self.idle_since = (t if self.idle_since is None else self.idle_since) if idle else None
        push = self.pending_push
        if push is not None and not math.isfinite(self.t_push_start) \
                and self.next_goal >= push.hop_index and idle:
            self.t_push_start = t + push.hold_before
            self.t_push_end = self.t_push_start + push.duration
        if self.t_push_start - 1e-9 <= t < self.t_push_end - 1e-9:
            if not self.force.any():
                self.force = loop.robot.mass * np.asarray(push.velocity_change_in_world) \
                    / push.duration
                self.velocity_before = loop.sim.com_state(loop.data)[1]
            loop.external_force_in_world = self.force
        else:
            loop.external_force_in_world = np.zeros(3)

    def finished(self, t: float) -> bool:
        """All goals handled, the robot idle for 0.2 s (or it fell)."""
        done = (self.sent == len(self.batches)
                and self.batch_sent == len(self.batches[-1])
                and self.next_goal >= len(self.goals) and not self.active)
        return self.fell or (done and self.idle_since is not None
                             and t - self.idle_since >= 0.2)


def _lockstep(driver: _Driver, loop: ClosedLoopSim, goals, params, pushes, settle_time,
              began, timeout, clock_step_ticks: int) -> SimResult:
    sequencer = _Sequencer(loop, goals, params, pushes)
    dt = 1.0 / driver.rate
    k = 0
    loop_began = time.monotonic()
    while not sequencer.finished(k * dt):
        if time.monotonic() - began > timeout:
            raise BcrError(f'ROS sim: wall-clock timeout ({timeout} s) at sim time '
                           f'{k * dt:.3f} s after {len(sequencer.hops)} hops')
        batch = sequencer.goals_to_send(k * dt, settle_time)
        if batch:
            driver.send_goals(batch, driver.stamp_ns(k))
        # the node's t0 is the first /clock it sees: tick 0 alone, then steps
        for out in driver.ticks(k, clock_step_ticks if k else 1):
            sequencer.after_tick(out, k * dt)
            loop.track_configuration(driver.reference_configuration(driver.stamp_ns(k)))
            k += 1
    lockstep_wall = time.monotonic() - loop_began
    hops = sequencer.hops
    failures = [reason for hop in hops for reason in hop.failures()]
    if len(hops) < len(goals):
        failures.append(f'stopped after hop {len(hops) - 1}: {len(goals) - len(hops)} hop(s) '
                        f'not run')
    frames = np.array(loop.frames) if loop.frames else np.zeros((0, loop.sim.model.nq))
    timing = {'lockstep_wall_s': lockstep_wall,
              'lockstep_real_time_factor': k * dt / lockstep_wall if lockstep_wall > 0 else 0.0,
              'clock_step_ticks': clock_step_ticks, 'node_ticks': len(driver.outputs)}
    return SimResult(tuple(hops), float(loop.data.time), loop.ticks, tuple(failures),
                     tuple(sequencer.applied), frames, loop.frame_rate_hz, timing)
