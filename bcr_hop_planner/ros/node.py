"""ROS 2 node ``planner_node``: a thin rclpy adapter over :class:`HopController`.

Callbacks only convert messages (:mod:`bcr_hop_planner.ros.messages`) and hand them to the
controller; the tick (:meth:`HopPlannerNode.run_tick`) steps the controller and publishes.
Topics, QoS, rates, frames and markers are documented in ``msg_docs/``.

Timing:

- **Wall clock** (``use_sim_time`` false): a dedicated control thread runs tick ``k`` at
  ``t0 + k * 1e9 // control_rate_hz`` ns (absolute schedule on the monotonic clock, ``t0`` =
  node clock at start), so there is no drift and a late tick does not shift later ones. If the
  thread falls more than ``MAX_BACKLOG_S`` behind it drops the backlog (counted in
  ``ticks_skipped``). Each period: the plan worker is parked ``GATE_LEAD_NS`` before the
  tick; the tick (``controller.step`` + publishing) mostly takes an IK computed ahead by the
  lookahead process (:mod:`bcr_hop_planner.control.lookahead`); then, in the slack, each only if
  enough of the period is left: deferred diagnostics and log lines, the lookahead feed, the
  GC (automatic GC off in :func:`main`), and, with the worker running again, the goals
  (``hop_goal``/``hop_goals`` and ``com_state`` are polled by the control thread, not
  callbacks). Services, parameters and ``robot_description`` are served by the executor
  thread.
- **Sim time** (``use_sim_time`` true): lockstep with ``/clock``; on each message every tick
  with ``t_k = t0 + k * dt <= clock`` runs (``t0`` = first clock seen), stamped ``t_k``.

Inputs are applied at the first tick with ``t_k >= header.stamp`` (zero stamp: the next tick).
``received_counts`` counts the messages taken in per subscription.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import gc
import math
import os
import sys
import threading
import time
from typing import Any, Optional

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, qos_profile_sensor_data,
                       ReliabilityPolicy)

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from bcr_hop_planner.ros import messages as ros_messages
from bcr_hop_planner.ros import params as ros_params
from bcr_hop_planner.control.controller import HopController, TickOutput
from bcr_hop_planner.planning.polylines import plan_polylines, PolylineSampler
from bcr_hop_planner.exceptions import BcrError

NS_PER_S = 1_000_000_000
MAX_BACKLOG_S = 0.1  # wall mode: drop the backlog when this far behind [s]
SWITCH_INTERVAL_S = 2e-4  # Python GIL switch interval set by main() [s]
MAX_FUTURE_STAMP_S = 10.0  # inputs stamped further ahead than this are applied at once [s]
TRAJECTORY_RESEND_S = 1.0  # trajectory markers are re-sent at least this often [s]
TRAJECTORY_POINTS = 60
REJECTION_WARN_S = 5.0  # /diagnostics is WARN for this long after a rejected goal [s]
TRAJECTORY_SAMPLES_PER_TICK = 3  # the markers are complete 20 ticks after a plan starts
DEFERRED_SLACK_S = 4e-4  # wall mode: deferred work runs if this much of the period is left [s]
MAX_DEFERRED = 4  # deferred diagnostics waiting at most (more are dropped)
GATE_LEAD_NS = 250_000  # wall mode: the plan worker is parked this long before a tick [ns]
GOAL_SLACK_S = 4e-4  # wall mode: goals are taken in until this much of the period is left [s]
GOAL_FORCE_TICKS = 10  # wall mode: a goal is taken in at least every so many ticks
GC_SLACK_NS = (300_000, 1_500_000, 5_000_000)  # wall mode: slack a GC generation needs [ns]
GC_FORCE_FACTOR = 20  # collect anyway when this many times the threshold is waiting
LOOKAHEAD_TICKS = 60  # wall mode: the tracking of up to this many ticks is computed ahead
LOOKAHEAD_CHUNK = 20  # ticks per lookahead request
LOOKAHEAD_SLACK_S = 5e-4  # wall mode: the lookahead is fed if this much of the period is left [s]
LOOKAHEAD_FORCE_TICKS = 4  # wall mode: and at least every so many ticks
SUBSCRIPTIONS = ('com_state', 'hop_goal', 'hop_goals', 'robot_description', 'clock')


class HopPlannerNode(Node):
    """The hop planner node (see the module docstring and ``msg_docs/``).

    Args:
        node_name: Node name.
        **kwargs: Passed to ``rclpy.node.Node`` (``context``, ``parameter_overrides``, ...).

    Raises:
        BcrError: The parameters or the robot model are invalid at start-up.
    """

    def __init__(self, node_name: str = 'planner_node', **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        config = ros_params.declare_parameters(self)
        robot = ros_params.load_configured_robot(config)
        _warm_up_planner(config)
        self.use_sim_time = bool(self.get_parameter('use_sim_time').value)
        # The hop plans (1-2 ms each) run in this worker, launched plan_ahead_s before the hop
        # boundary, so that no tick pays for one (the tick that starts the hop waits for it).
        worker = PlanWorker(gated=not self.use_sim_time)
        # not in the tick that launches the first hop; real-time below the control thread (a
        # starved worker makes the tick that starts the hop wait for its plan), and gated, so
        # it never runs during a tick
        refused = worker.start(config.realtime_priority - 2 if not self.use_sim_time else 0)
        if refused:
            self.get_logger().warning(refused)
        controller = HopController(robot, config.params, config.feet, config.settings,
                                   config.start, ik_weights=config.ik_weights,
                                   plan_runner=self._run_plan)
        # Instance attributes
        self.config = config
        self.controller = controller
        self.received_counts: dict[str, int] = {name: 0 for name in SUBSCRIPTIONS}
        self.ticks = 0
        self.ticks_skipped = 0
        self.last_tick_stamp_ns: Optional[int] = None
        self._lock = threading.Lock()
        self._rate = config.control_rate_hz
        self._t0_ns: Optional[int] = None
        self._next_k = 0
        self._frame = config.world_frame
        self._trajectory_plan: Any = None
        self._trajectories: Optional[tuple] = None
        self._sampler: Optional[PolylineSampler] = None
        self._markers = ros_messages.ZmpMarkers(config.world_frame, TRAJECTORY_RESEND_S)
        self._raw_joint_state = ros_messages.RawJointState(robot.joint_names)
        self._raw_point = ros_messages.RawPointStamped(config.world_frame)
        self._raw_pose = ros_messages.RawPoseStamped(config.world_frame)
        self._timing = _TimingWindow()
        self._last_start: Optional[float] = None
        self._late_ticks = 0
        self._timing_log_path = str(self.get_parameter('timing_log_path').value)
        self._timing_log: list[tuple[int, float, float, float, int, int]] = []
        self._last_error = ''
        self._last_rejection = ''
        self._last_rejection_ns: Optional[int] = None
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._worker = worker
        self._worker_polylines: Optional[tuple] = None  # (plan, (COM, ZMP)) from the worker
        self._deferred: list = []  # (function, args) run after the tick's outputs are out
        self._lookahead: Any = None  # LookaheadProcess (wall clock, parameter lookahead)
        self._lookahead_stopped = False
        self._lookahead_announced = False  # 'lookahead process ... running' logged
        self._lookahead_stall_logged = False
        self._goals_polled_k = 0  # last tick that took in a goal (or tried when forced)
        self._lookahead_fed_k = 0  # last tick that fed the lookahead
        self._log_state: dict[str, tuple[float, int]] = {}  # key: (last logged, held back)
        self._manage_gc = False
        self._gc_threshold = 700
        self.gc_collections = [0, 0, 0]  # by generation, run by the control thread

        self.pub_joint_states = self.create_publisher(JointState, 'joint_states', 10)
        self.pub_markers = self.create_publisher(MarkerArray, 'zmp_markers', 10)
        self.pub_com = self.create_publisher(PointStamped, 'com_reference', 10)
        self.pub_zmp = self.create_publisher(PointStamped, 'zmp_reference', 10)
        self.pub_base = self.create_publisher(PoseStamped, 'base_pose', 10)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # KEEP_ALL: a burst of goals is never overwritten in the reader history (reliable flow
        # control throttles the sender instead), so every goal sent is queued or rejected.
        goal_qos = QoSProfile(depth=max(10, config.settings.goal_queue_size),
                              reliability=ReliabilityPolicy.RELIABLE,
                              history=HistoryPolicy.KEEP_ALL)
        self._com_reader: Optional[Node] = None
        self._com_subscription: Any = None
        if self.use_sim_time:  # lockstep drivers wait for received_counts: a callback
            self.create_subscription(Odometry, 'com_state', self.com_state_callback,
                                     qos_profile_sensor_data)
        else:
            # Polled by the control thread at each tick (newest sample only, depth 1) instead of
            # a callback per message: an estimator at several kHz would otherwise keep the
            # executor thread, and the GIL the ticks need, busy. A reader node of its own keeps
            # the subscription out of the executor's wait set; the topic is resolved by this
            # node, so remappings apply.
            self._com_reader = rclpy.create_node(
                f'{self.get_name()}_com_reader', context=self.context,
                use_global_arguments=False, enable_rosout=False,
                start_parameter_services=False)
            self._com_subscription = self._com_reader.create_subscription(
                Odometry, self.resolve_topic_name('com_state'), _ignore,
                QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                           reliability=ReliabilityPolicy.BEST_EFFORT))
        self._goal_subscriptions: list = []
        if self.use_sim_time:
            self.create_subscription(PoseStamped, 'hop_goal', self.hop_goal_callback, goal_qos)
            self.create_subscription(PoseArray, 'hop_goals', self.hop_goals_callback, goal_qos)
        else:
            # Polled by the control thread too, in the slack after each tick, within a time
            # budget: a flood of goals (each a Python callback in the executor thread, which
            # holds the GIL) would otherwise stall the ticks. Reliable KEEP_ALL: what is not
            # taken yet waits in DDS, and the sender is throttled by flow control.
            for msg_type, topic, handle in ((PoseStamped, 'hop_goal', self.hop_goal_callback),
                                            (PoseArray, 'hop_goals', self.hop_goals_callback)):
                subscription = self._com_reader.create_subscription(
                    msg_type, self.resolve_topic_name(topic), _ignore, goal_qos)
                self._goal_subscriptions.append((subscription, msg_type, handle))
        self.create_subscription(
            String, 'robot_description', self.robot_description_callback,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(Trigger, '~/cancel', self.cancel_callback)
        self._pending_config: Optional[ros_params.NodeConfig] = None
        self.add_on_set_parameters_callback(self.on_set_parameters_callback)
        self.add_post_set_parameters_callback(self.post_set_parameters_callback)
        if self.use_sim_time:
            self.create_subscription(
                Clock, '/clock', self.clock_callback,
                QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        else:
            if config.lookahead:
                from bcr_hop_planner.control.lookahead import LookaheadProcess
                try:
                    self._lookahead = LookaheadProcess(
                        config.ik_weights, robot, controller.robot_serial,
                        config.realtime_priority - 3 if config.realtime_priority > 3 else 0)
                except BcrError as exn:
                    self.get_logger().warning(f'lookahead off: {exn}')
            self._thread = threading.Thread(target=self._control_loop, name='bcr_control',
                                            daemon=True)
            self._thread.start()
        mode = 'sim time (lockstep with /clock)' if self.use_sim_time else 'wall clock'
        self.get_logger().info(f'planner_node: {len(robot.joint_names)} joints, {self._rate} Hz, '
                               f'frame {self._frame!r}, {mode}')

    def _run_plan(self, job: Any) -> Any:
        """The controller's plan_runner: the plan, then its display polylines, in the worker.

        Sim time: one job, so that the polylines are ready when the hop starts (the markers
        are then the same in every run). Wall clock: the polylines are a job of their own
        after the plan, so that the tick starting the hop waits at most for the plan.
        """
        def polylines(result: Any) -> None:
            plan = result[0]
            if plan is not None:
                try:
                    self._worker_polylines = (plan, plan_polylines(plan, TRAJECTORY_POINTS))
                except Exception:  # noqa: BLE001 - display only; the tick samples them
                    self._worker_polylines = None

        if self.use_sim_time:
            def work() -> Any:
                result = job()
                polylines(result)
                return result
            return _GatedFuture(self._worker.submit(work), self._worker)
        done: list = []

        def plan() -> Any:
            result = job()
            done.append(result)
            return result
        future = self._worker.submit(plan)
        # after the plan (one worker thread); not future.result(): see PlanWorker._park
        self._worker.submit(lambda: polylines(done[0]) if done else None)
        return _GatedFuture(future, self._worker)

    def _log_throttled(self, level: str, key: str, text: str, period_s: float = 1.0) -> None:
        """Log ``text`` at most once per ``period_s`` per ``key``, counting what is held back.

        rclpy's own ``throttle_duration_sec`` costs ~0.2 ms per call even when it prints
        nothing (it identifies the caller first; measured): a flood of bad input would stall
        the control thread.
        """
        now = time.monotonic()
        last, held = self._log_state.get(key, (-math.inf, 0))
        if now - last < period_s:
            self._log_state[key] = (last, held + 1)
            return
        self._log_state[key] = (now, 0)
        if held:
            text += f' ({held} more like it in the last {now - last:.1f} s)'
        if threading.current_thread() is self._thread and len(self._deferred) < MAX_DEFERRED:
            self._deferred.append((self._emit_log, (level, text)))  # in the tick's slack
        else:
            self._emit_log(level, text)

    def _emit_log(self, level: str, text: str) -> None:
        # One call site per severity: rclpy refuses a call site whose severity changes
        # ("Logger severity cannot be changed between calls.", a ValueError).
        logger = self.get_logger()
        if level == 'error':
            logger.error(text)
        elif level == 'warning':
            logger.warning(text)
        else:
            logger.info(text)

    # ------------------------------------------------------------------ time
    def tick_stamp_ns(self, k: int) -> int:
        """Stamp of tick ``k`` [ns] (requires ``t0``)."""
        return self._t0_ns + (k * NS_PER_S) // self._rate

    def _controller_time(self, stamp_ns: int) -> float:
        return (stamp_ns - self._t0_ns) / NS_PER_S

    def _input_time(self, stamp_ns: int) -> Optional[float]:
        """Controller time of an input stamp, or None (= the next tick).

        None for a zero stamp, before the first tick, or more than ``MAX_FUTURE_STAMP_S`` ahead
        of the last tick (a stamp from another clock, e.g. wall time sent to a sim-time node).
        """
        if stamp_ns == 0 or self._t0_ns is None:
            return None
        now_ns = self.last_tick_stamp_ns if self.last_tick_stamp_ns is not None else self._t0_ns
        if stamp_ns - now_ns > MAX_FUTURE_STAMP_S * NS_PER_S:
            self._log_throttled(
                'warning', 'future_stamp',
                f'input stamped {(stamp_ns - now_ns) / NS_PER_S:.1f} s ahead of the node clock '
                f'(another clock?): applied at the next tick', 5.0)
            return None
        return self._controller_time(stamp_ns)

    # ------------------------------------------------------------------ callbacks
    def clock_callback(self, msg: Clock) -> None:
        """Sim time: run every tick due up to this clock time (lockstep)."""
        self.received_counts['clock'] += 1
        now_ns = ros_messages.ns_from_time(msg.clock)
        if self._t0_ns is None:
            with self._lock:
                self._t0_ns = now_ns
        due = 0
        while self.tick_stamp_ns(self._next_k) <= now_ns:
            due += 1
            if due > MAX_BACKLOG_S * self._rate * 100:  # /clock jumped: resynchronise
                k_now = ((now_ns - self._t0_ns) * self._rate) // NS_PER_S
                self.ticks_skipped += k_now - self._next_k
                self._next_k = k_now
            self.run_tick(self._next_k, 0.0)
            self._next_k += 1

    def com_state_callback(self, msg: Odometry) -> None:
        """Take in a COM estimate (applied at the first tick at or after its stamp)."""
        with self._lock:
            self._take_com_state(msg)
        self.received_counts['com_state'] += 1

    def _take_com_state(self, msg: Odometry) -> None:
        try:
            com, stamp_ns = ros_messages.com_state_from_odometry(msg, self._frame)
        except BcrError as exn:
            self._log_throttled('warning', 'com_state', f'com_state ignored: {exn}')
            self._last_error = f'com_state ignored: {exn}'
        else:
            self.controller.push_com_estimate(com, self._input_time(stamp_ns))

    def _poll_com_state(self) -> None:
        """Wall clock: take the newest com_state sample, if any (call with the lock held)."""
        latest = None
        with self._com_subscription.handle:
            while True:
                taken = self._com_subscription.handle.take_message(Odometry, False)
                if taken is None:
                    break
                latest = taken[0]
                self.received_counts['com_state'] += 1
        if latest is not None:
            self._take_com_state(latest)

    def _poll_goals(self, deadline_ns: int, force: bool = False) -> int:
        """Wall clock: take in the goals waiting until ``deadline_ns``.

        With ``force``, one at least, whatever the time: goals never wait for ever, however
        busy the node is.

        Returns:
            The number of messages taken.
        """
        taken = 0
        for subscription, msg_type, handle in self._goal_subscriptions:
            while (force and taken == 0) or time.monotonic_ns() < deadline_ns:
                with subscription.handle:
                    message = subscription.handle.take_message(msg_type, False)
                if message is None:
                    break
                handle(message[0])
                taken += 1
        return taken

    def _reject_queue_full(self, topic: str, count: int) -> None:
        """Count goals refused because the queue is full without converting them (floods)."""
        with self._lock:
            t = 0.0 if self.last_tick_stamp_ns is None else self._controller_time(
                self.last_tick_stamp_ns)
            for _ in range(count):
                rejection = self.controller.reject(
                    t, 'queue_full', f'goal queue is full (goal_queue_size='
                    f'{self.controller.settings.goal_queue_size}); {topic} goal rejected '
                    f'(newest dropped)')
        self._last_rejection = f'{rejection.reason}: {rejection.message}'
        self._last_rejection_ns = self.last_tick_stamp_ns
        self._log_throttled('warning', 'rejection',
                            f'goal rejected (queue_full): {rejection.message}')

    def hop_goal_callback(self, msg: PoseStamped) -> None:
        """Queue one goal."""
        if self.controller.free_goal_slots <= 0:
            self._reject_queue_full('hop_goal', 1)
            self.received_counts['hop_goal'] += 1
            return
        try:
            goal, stamp_ns = ros_messages.goal_from_pose_stamped(msg, self._frame)
        except BcrError as exn:
            self._reject_input('hop_goal', exn)
        else:
            with self._lock:
                self.controller.push_goal(goal, self._input_time(stamp_ns))
        self.received_counts['hop_goal'] += 1

    def hop_goals_callback(self, msg: PoseArray) -> None:
        """Queue a sequence of goals (all or nothing if one pose is malformed)."""
        if self.controller.free_goal_slots <= 0 and msg.poses:
            self._reject_queue_full('hop_goals', len(msg.poses))
            self.received_counts['hop_goals'] += 1
            return
        try:
            goals, stamp_ns = ros_messages.goals_from_pose_array(msg, self._frame)
        except BcrError as exn:
            self._reject_input('hop_goals', exn)
        else:
            with self._lock:
                self.controller.push_goals(goals, self._input_time(stamp_ns))
        self.received_counts['hop_goals'] += 1

    def _reject_input(self, topic: str, exn: BcrError) -> None:
        with self._lock:
            t = 0.0 if self.last_tick_stamp_ns is None else self._controller_time(
                self.last_tick_stamp_ns)
            rejection = self.controller.reject(t, 'invalid', f'{topic}: {exn}')
        self._last_rejection = f'{rejection.reason}: {rejection.message}'
        self._last_rejection_ns = self.last_tick_stamp_ns
        self._log_throttled('warning', 'rejection',
                            f'goal rejected ({rejection.reason}): {rejection.message}')

    def robot_description_callback(self, msg: String) -> None:
        """Replace the robot model (from the next tick without a hop in flight)."""
        self.received_counts['robot_description'] += 1
        try:
            robot = ros_params.load_configured_robot(self.config, urdf_xml=msg.data)
        except BcrError as exn:
            self.get_logger().warning(f'robot_description rejected, keeping the current model: '
                                      f'{exn}')
            self._last_error = f'robot_description rejected: {exn}'
            return
        with self._lock:
            self.controller.set_robot(robot)
        self.get_logger().info(f'robot_description accepted: {len(robot.joint_names)} joints')

    def cancel_callback(self, request: Trigger.Request, response: Trigger.Response
                        ) -> Trigger.Response:
        """Drop the queued goals; the hop in flight finishes and the robot settles."""
        with self._lock:
            dropped = self.controller.cancel()
        response.success = True
        response.message = f'dropped {dropped} queued goal(s); the hop in flight finishes'
        self.get_logger().info(response.message)
        return response

    def on_set_parameters_callback(self, parameters: list) -> Any:
        """Validate a change as a whole; reject it with the reason."""
        result, config = ros_params.validate_changes(self.get_parameter, parameters)
        self._pending_config = config
        return result

    def post_set_parameters_callback(self, parameters: list) -> None:
        """Apply an accepted change from the next hop."""
        config = self._pending_config
        if config is None:
            return
        with self._lock:
            self.controller.set_params(config.params, config.feet)
            self.controller.settings = config.settings
        self.config = config

    # ------------------------------------------------------------------ ticks
    def _control_loop(self) -> None:
        """Wall clock: absolute-schedule control thread."""
        priority = self.config.realtime_priority
        if priority > 0:
            try:  # this thread only (Linux: pid 0 = the calling thread)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            except (AttributeError, OSError) as exn:
                self.get_logger().warning(
                    f'realtime_priority={priority} refused ({exn}); running the control '
                    f'thread with the default scheduler (needs CAP_SYS_NICE or rtprio limits)')
            else:
                self.get_logger().info(f'control thread: SCHED_FIFO priority {priority}')
        with self._lock:
            self._t0_ns = self.get_clock().now().nanoseconds
        t0_mono = time.monotonic_ns()
        k = 0
        worker = self._worker
        while not self._stop.is_set():
            target = t0_mono + (k * NS_PER_S) // self._rate
            # Wake early to park the plan worker (taking the GIL from it can take up to the
            # switch interval), then sleep to the tick: the tick runs without the worker.
            remaining = target - GATE_LEAD_NS - time.monotonic_ns()
            if remaining > 0:
                time.sleep(remaining / NS_PER_S)
            worker.hold()
            remaining = target - time.monotonic_ns()
            if remaining > 0:
                time.sleep(remaining / NS_PER_S)
            lateness_s = (time.monotonic_ns() - target) / NS_PER_S
            if lateness_s > MAX_BACKLOG_S:
                skip = int(lateness_s * self._rate)
                self.ticks_skipped += skip
                k += skip
                worker.release()
                continue
            if not self.context.ok():
                worker.release()
                break  # shutting down (e.g. SIGINT): rclpy invalidated the publishers
            try:
                self.run_tick(k, lateness_s)
                # Work not needed for the command runs after the tick's outputs are out, in
                # what is left of the period: first the short jobs, then, with the plan worker
                # running again (sharing the GIL), the goals.
                next_target = t0_mono + ((k + 1) * NS_PER_S) // self._rate
                if self._deferred:  # diagnostics, log lines
                    if next_target - time.monotonic_ns() > DEFERRED_SLACK_S * NS_PER_S:
                        function, args = self._deferred.pop(0)
                        function(*args)
                if self._lookahead is not None:
                    # In the slack; and at least every LOOKAHEAD_FORCE_TICKS ticks, else a node
                    # without slack (computing its IK because the lookahead is behind) would
                    # never catch up.
                    if (next_target - time.monotonic_ns() > LOOKAHEAD_SLACK_S * NS_PER_S
                            or k - self._lookahead_fed_k >= LOOKAHEAD_FORCE_TICKS):
                        self._feed_lookahead(k)
                        self._lookahead_fed_k = k
                if self._manage_gc:
                    self._collect_garbage(next_target - GATE_LEAD_NS)
                worker.release()
                force = k - self._goals_polled_k >= GOAL_FORCE_TICKS
                if self._poll_goals(next_target - int(GOAL_SLACK_S * NS_PER_S), force) or force:
                    self._goals_polled_k = k
            except Exception as exn:  # noqa: BLE001 - never stop publishing
                if not self.context.ok():
                    worker.release()
                    break
                self._log_throttled('error', 'tick_failed',
                                    f'tick {k} failed: {type(exn).__name__}: {exn}')
            worker.release()
            k += 1

    def take_over_garbage_collection(self) -> None:
        """Disable Python's automatic GC; the control thread collects in the tick slack.

        Process-wide: ``main()`` calls it; a program embedding the node may too. Without
        enough slack for a while, a collection is forced anyway (``GC_FORCE_FACTOR``).
        """
        if self._thread is None:
            return  # sim time: no control thread (the automatic GC stays on)
        self._gc_threshold = gc.get_threshold()[0] or 700
        gc.disable()
        self._manage_gc = True

    def _collect_garbage(self, deadline_ns: int) -> None:
        """Run the oldest GC generation that is due and fits before ``deadline_ns``.

        A generation is due like in CPython's own scheme (gen 0 past the threshold, gen 1 after
        10 gen-0 runs, gen 2 after 10 gen-1 runs); one that never fits runs anyway once
        ``GC_FORCE_FACTOR`` times overdue.
        """
        young, middle, old = gc.get_count()
        if young < self._gc_threshold:
            return
        remaining_ns = deadline_ns - time.monotonic_ns()
        due = ((2, old >= 10 and middle >= 10, old >= 20),  # rare: ~every 10 min at 1 kHz
               (1, middle >= 10, middle >= 10 * GC_FORCE_FACTOR),
               (0, True, young >= self._gc_threshold * GC_FORCE_FACTOR))
        for generation, is_due, overdue in due:
            if is_due and (GC_SLACK_NS[generation] < remaining_ns or overdue):
                gc.collect(generation)
                self.gc_collections[generation] += 1
                return

    def _feed_lookahead(self, k: int) -> None:
        """Wall clock: take the lookahead's answer if it is back, else send the next request.

        A child process (:class:`bcr_hop_planner.control.lookahead.LookaheadProcess`) computes the
        IK and the limiter of the coming ticks, so that a tick mostly only publishes; the
        controller uses an entry only when it is bit-identical to what the tick would compute.
        One of the two per call (each takes 0.1-0.3 ms), in the slack after a tick.
        """
        process = self._lookahead
        if self._lookahead_stopped:
            return
        if not self._lookahead_announced and process.state == 'running':
            self._lookahead_announced = True
            self._log_throttled('info', 'lookahead_running',
                                f'lookahead process {process.pid} running')
        if process.busy:
            if not self._lookahead_stall_logged and k % LOOKAHEAD_FORCE_TICKS == 0:
                state = process.state
                if state.startswith('stalled'):  # logged once per stall
                    self._lookahead_stall_logged = True
                    self._log_throttled('warning', 'lookahead_stalled',
                                        f'lookahead process {state}: the ticks compute their '
                                        f'IK themselves meanwhile')
            entries = process.poll()
            if entries is not None:
                self._lookahead_stall_logged = False
                with self._lock:
                    self.controller.add_lookahead(entries)
                if process.last_error:
                    self._last_error = f'lookahead: {process.last_error}'
            return
        with self._lock:
            depth = self.controller.lookahead_depth
            if depth >= LOOKAHEAD_TICKS - LOOKAHEAD_CHUNK:
                return
            request = self.controller.lookahead_request(
                [self._controller_time(self.tick_stamp_ns(k + 1 + depth + i))
                 for i in range(LOOKAHEAD_CHUNK)], unplanned=True)
            robot = self.controller.robot
        if request is not None and not process.submit(request, robot):
            state = process.state
            if state.startswith('stopped'):  # the child died: the ticks compute their IK
                self._lookahead_stopped = True
                self.get_logger().error(f'lookahead process {state}: every tick computes its '
                                        f'IK itself from now on')

    def run_tick(self, k: int, lateness_s: float) -> TickOutput:
        """Step the controller for tick ``k`` and publish everything stamped ``t_k``.

        Args:
            k: Tick index (stamp ``t0 + k * 1e9 // control_rate_hz`` ns).
            lateness_s: How late the tick starts on its schedule [s] (wall mode; 0 in sim).
        """
        began = time.perf_counter()
        stamp_ns = self.tick_stamp_ns(k)
        with self._lock:
            if self._com_subscription is not None:
                self._poll_com_state()
            out = self.controller.step(self._controller_time(stamp_ns))
        self._publish(out, stamp_ns)
        self.ticks += 1
        self.last_tick_stamp_ns = stamp_ns
        compute_s = time.perf_counter() - began
        period_s = began - self._last_start if self._last_start is not None else None
        self._last_start = began
        self._timing.add(compute_s, lateness_s,
                         None if period_s is None else abs(period_s - 1.0 / self._rate))
        # On time: the tick's outputs are out before the next tick is due.
        if lateness_s + compute_s > 1.0 / self._rate:
            self._late_ticks += 1
        if self._timing_log_path:
            self._timing_log.append((k, time.monotonic() - compute_s, lateness_s, compute_s,
                                     int(out.ik_from_lookahead), int(out.new_plan)))
        if self.ticks % self.config.diagnostics_every_ticks == 0:
            if self.use_sim_time:  # lockstep: out with the tick (drivers may wait for it)
                self._publish_diagnostics(out, stamp_ns)
            elif len(self._deferred) < MAX_DEFERRED:  # the counters of this tick, built later
                self._deferred.append((self._publish_diagnostics,
                                       (out, stamp_ns, self._diagnostic_values(out))))
        return out

    def _publish_diagnostics(self, out: TickOutput, stamp_ns: int,
                             values: Optional[dict] = None) -> None:
        self.pub_diagnostics.publish(self._diagnostics(out, stamp_ns, values))

    def _publish(self, out: TickOutput, stamp_ns: int) -> None:
        # Pre-serialized (CDR) messages: rclpy's Python-to-C conversion of a message costs
        # 3-10x more than the DDS write (measured); see ros_messages.RawJointState.
        sample = out.sample
        if out.joint_names != self._raw_joint_state.names:  # a new robot model
            self._raw_joint_state = ros_messages.RawJointState(out.joint_names)
        self.pub_joint_states.publish(self._raw_joint_state.encode(
            stamp_ns, out.joint_positions, out.joint_velocities))
        self.pub_com.publish(self._raw_point.encode(stamp_ns, sample.com_position_in_world))
        if sample.zmp_in_world is not None:  # undefined in flight: nothing is published
            self.pub_zmp.publish(self._raw_point.encode(stamp_ns, sample.zmp_in_world))
        self.pub_base.publish(self._raw_pose.encode(
            stamp_ns, out.base_position_in_world, out.base_quaternion_in_world))
        if out.plan is not self._trajectory_plan:
            self._trajectory_plan = out.plan
            self._trajectories = None
            self._sampler = None
            prepared = self._worker_polylines
            if prepared is not None and prepared[0] is out.plan:  # sampled by the worker
                self._trajectories = prepared[1]
            elif out.plan is not None and self.use_sim_time:  # a few per tick
                self._sampler = PolylineSampler(out.plan, TRAJECTORY_POINTS)
        elif self._trajectories is None and out.plan is not None and not self.use_sim_time:
            prepared = self._worker_polylines  # wall clock: sampled by the worker, soon
            if prepared is not None and prepared[0] is out.plan:
                self._trajectories = prepared[1]
        if self._sampler is not None:
            try:
                if self._sampler.advance(TRAJECTORY_SAMPLES_PER_TICK):
                    self._trajectories = self._sampler.result()
                    self._sampler = None
            except Exception as exn:  # noqa: BLE001 - display only
                self._last_error = f'trajectory markers: {exn}'
                self._sampler = None
        ground_z = 0.5 * (sample.transform_left_sole_to_world[2, 3]
                          + sample.transform_right_sole_to_world[2, 3])
        self.pub_markers.publish(self._markers.build_raw(
            stamp_ns, sample.com_position_in_world, sample.zmp_in_world,
            sample.support_polygon_in_world, ground_z, self._trajectories,
            None if self._trajectories is None else id(out.plan)))
        if out.rejections:
            rejection = out.rejections[-1]
            self._last_rejection = f'{rejection.reason}: {rejection.message}'
            self._last_rejection_ns = stamp_ns
            more = f' (+{len(out.rejections) - 1} more this tick)' if len(out.rejections) > 1 \
                else ''
            # throttled: a flood of bad goals must not turn into a flood of log lines
            self._log_throttled('warning', 'rejection', f'goal rejected ({rejection.reason}): '
                                f'{rejection.message}{more}')
        if out.error:
            if out.error != self._last_error:
                self._log_throttled('warning', 'tick_error', f'tick: {out.error}')
            self._last_error = out.error

    def timing_summary(self) -> dict[str, float]:
        """Tick timing since the previous call (one diagnostics period) [us]; then reset."""
        return self._timing.summary_and_reset()

    def _diagnostics(self, out: TickOutput, stamp_ns: int,
                     values: Optional[dict] = None) -> DiagnosticArray:
        """The /diagnostics message of tick ``out``.

        ``values``: :meth:`_diagnostic_values` taken at that tick, so that its counters are
        consistent with it (taken now if None).
        """
        if values is None:
            values = self._diagnostic_values(out)
        if out.mode == 'fault':
            level, message = 'error', f'holding the last safe posture: {out.error}'
        elif out.com_estimate_state == 'stale' or (
                self._last_rejection_ns is not None
                and stamp_ns - self._last_rejection_ns < REJECTION_WARN_S * NS_PER_S):
            level = 'warn'
            message = (f'{out.mode} {out.phase}; COM estimate {out.com_estimate_state}; '
                       f'last rejection: {values["last_rejection"] or "none"}')
        else:
            level, message = 'ok', f'{out.mode} {out.phase}'
        return ros_messages.diagnostic_array(stamp_ns, level, message, values)

    def _diagnostic_values(self, out: TickOutput) -> dict:
        """The /diagnostics key-values of tick ``out``, counters as they are now."""
        controller = self.controller
        counts = controller.rejection_counts
        values: dict[str, object] = {
            'mode': out.mode, 'phase': out.phase, 'hop_index': out.hop_index,
            'hops_completed': controller.hops_completed, 'queue_length': out.queue_length,
            'com_estimate': out.com_estimate_state, 'planned_from': out.planned_from,
            'last_plan_time_s': out.last_plan_t, 'plan_compute_ms': 1e3 * out.plan_compute_s,
            'ik_residual': out.ik_residual, 'ik_iterations': out.ik_iterations,
            'ik_converged': out.ik_converged, 'ik_compute_ms': 1e3 * out.ik_compute_s,
            'zmp_margin_m': out.zmp_margin_m, 'rejected_total': sum(counts.values()),
            **{f'rejected_{reason}': count for reason, count in counts.items()},
            'last_rejection': self._last_rejection, 'cancelled_goals': controller.cancelled_goals,
            'pending_goals': controller.pending_goals,
            'com_estimates_rejected': controller.com_estimates_rejected,
            'last_error': self._last_error, 'output_limited': out.limit_message,
            'ticks': self.ticks, 'ticks_from_lookahead': controller.lookahead_hits,
            'lookahead': 'off' if self._lookahead is None else self._lookahead.state,
            'gc_collections': '/'.join(str(n) for n in self.gc_collections),
            'ticks_late': self._late_ticks, 'ticks_skipped': self.ticks_skipped,
            'control_rate_hz': self._rate, 'sim_time': self.use_sim_time,
            **{key: value for key, value in self.timing_summary().items()},
        }
        return values

    def write_timing_log(self) -> None:
        """Write the per-tick timing as CSV, if enabled.

        Columns: k, start (CLOCK_MONOTONIC) [s], lateness [s], compute [s], whether the IK
        came from the lookahead (0/1), whether a hop started at this tick (0/1).
        """
        if not self._timing_log_path:
            return
        with open(self._timing_log_path, 'w', encoding='utf-8') as stream:
            stream.write(f'# control_rate_hz={self._rate}\n'
                         'k,start_monotonic_s,lateness_s,compute_s,ik_from_lookahead,new_plan\n')
            for k, start_s, lateness_s, compute_s, ahead, new_plan in self._timing_log:
                stream.write(f'{k},{start_s!r},{lateness_s!r},{compute_s!r},{ahead},{new_plan}\n')

    def set_executor_priority(self) -> None:
        """Give the calling (executor) thread SCHED_FIFO ``realtime_priority - 1``, if set.

        The callbacks hold the GIL the control thread needs; if they ran at the default
        priority, a busy machine would preempt them while they hold it (priority inversion).
        """
        priority = self.config.realtime_priority - 1
        if self.config.realtime_priority <= 0 or priority < 1:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as exn:
            self.get_logger().warning(f'executor thread: SCHED_FIFO {priority} refused: {exn}')

    def destroy_node(self) -> None:
        """Stop the control thread, write the timing log (if enabled), destroy the node."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)
        self._worker.close()
        if self._lookahead is not None:
            self._lookahead.close()
        try:
            self.write_timing_log()
        except OSError as exn:
            self.get_logger().error(f'cannot write timing_log_path: {exn}')
        if self._com_reader is not None:
            self._com_reader.destroy_node()
        super().destroy_node()


class PlanWorker:
    """One worker thread for the hop plans; gated, it only runs between the ticks.

    Python threads share the GIL: a plan running while a tick runs would slow the tick down
    (the interpreter switches threads every switch interval). Gated, the worker parks itself
    (at its next Python or C call, via a thread-local profile hook; ~2000 calls per plan) while
    the control thread holds the gate, from shortly before each tick to the end of its work.
    The results do not depend on the gating (the controller waits for the plan at the tick
    that starts the hop).

    Args:
        gated: Honour :meth:`hold` (wall clock); False: run freely (sim time).
    """

    def __init__(self, gated: bool = True) -> None:
        self.gated = gated
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix='bcr_plan')
        self._open = threading.Event()
        self._open.set()

    def submit(self, job: Any) -> Any:
        """Run ``job()`` in the worker; return its ``concurrent.futures.Future``."""
        return self._pool.submit(self._run, job)

    def start(self, realtime_priority: int = 0) -> str:
        """Start the worker thread now (the pool starts it at the first job otherwise).

        Args:
            realtime_priority: SCHED_FIFO priority of the worker thread if >= 1.

        Returns:
            '' or why the priority was refused.
        """
        def begin() -> str:
            if realtime_priority < 1:
                return ''
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(realtime_priority))
            except (AttributeError, OSError) as exn:
                return f'plan worker: SCHED_FIFO {realtime_priority} refused: {exn}'
            return ''
        return self._pool.submit(begin).result()

    def hold(self) -> None:
        """Park the worker at its next call (until :meth:`release`)."""
        if self.gated:
            self._open.clear()

    def release(self) -> None:
        """Let the worker run again."""
        self._open.set()

    def close(self) -> None:
        """Stop the worker (a plan in progress finishes; queued ones are dropped)."""
        self._open.set()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _run(self, job: Any) -> Any:
        if not self.gated:
            return job()
        sys.setprofile(self._park)  # this thread only
        try:
            return job()
        finally:
            sys.setprofile(None)

    def _park(self, frame: Any, event: str, arg: Any) -> None:
        # Never inside the code of locks, futures and imports: parked there, the worker would
        # hold a lock the control thread may need (a tick calling Future.done() on a plan
        # future whose result() the worker was parked in deadlocked the node: soak, 92 s).
        if not self._open.is_set() and frame.f_code.co_filename not in _NO_PARK_FILES:
            self._open.wait()


def _no_park_files() -> frozenset:
    import concurrent.futures._base
    import concurrent.futures.thread
    import logging
    import queue
    files = {module.__file__ for module in (threading, concurrent.futures._base,
                                            concurrent.futures.thread, logging, queue)}
    return frozenset(files | {'<frozen importlib._bootstrap>',
                              '<frozen importlib._bootstrap_external>'})


_NO_PARK_FILES = _no_park_files()


class _GatedFuture:
    """A worker's future; waiting for it opens the gate (else the worker could not finish)."""

    def __init__(self, future: Any, worker: PlanWorker) -> None:
        self._future = future
        self._worker = worker

    def done(self) -> bool:
        return self._future.done()

    def result(self) -> Any:
        if not self._future.done():
            self._worker.release()
        return self._future.result()


def _warm_up_planner(config: ros_params.NodeConfig) -> None:
    """Plan (and sample) one in-place hop at start-up.

    So that the first hop does not pay for lazy imports (OSQP: 0.13 s) and first calls: the
    tick that starts a hop waits for its plan, and a cold first plan stalled the ticks for
    10-80 ms (measured).
    """
    import numpy as np
    import osqp
    from scipy import sparse

    from bcr_hop_planner.planning.config import HopGoal
    from bcr_hop_planner.planning.planner import plan_hop
    solver = osqp.OSQP()
    identity = sparse.csc_matrix(np.eye(2))
    solver.setup(P=identity, q=np.ones(2), A=identity, l=np.zeros(2), u=np.ones(2),
                 verbose=False)
    solver.solve(raise_error=False)
    start = config.start
    midpoint = 0.5 * (start.left_foot.position_in_world + start.right_foot.position_in_world)
    try:
        plan = plan_hop(start, HopGoal(midpoint[:2], yaw=start.left_foot.yaw), config.params,
                        config.feet)
        plan_polylines(plan, TRAJECTORY_POINTS)
    except BcrError:  # e.g. parameters no hop fits: the goals will be rejected with the reason
        pass


def _ignore(msg: Any) -> None:
    """Callback of the polled com_state subscription (never called: not in an executor)."""


class _TimingWindow:
    """O(1)-per-tick timing statistics over one diagnostics period (wall clock only)."""

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self.count = 0
        self.compute_sum_s = 0.0
        self.compute_max_s = 0.0
        self.lateness_max_s = 0.0
        self.jitter_max_s = 0.0

    def add(self, compute_s: float, lateness_s: float, jitter_s: Optional[float]) -> None:
        self.count += 1
        self.compute_sum_s += compute_s
        self.compute_max_s = max(self.compute_max_s, compute_s)
        self.lateness_max_s = max(self.lateness_max_s, lateness_s)
        if jitter_s is not None:
            self.jitter_max_s = max(self.jitter_max_s, jitter_s)

    def summary_and_reset(self) -> dict[str, float]:
        if not self.count:
            return {}
        summary = {'tick_compute_us_mean': 1e6 * self.compute_sum_s / self.count,
                   'tick_compute_us_max': 1e6 * self.compute_max_s,
                   'tick_lateness_us_max': 1e6 * self.lateness_max_s,
                   'tick_period_jitter_us_max': 1e6 * self.jitter_max_s}
        self._reset()
        return summary


def main(args: Optional[list[str]] = None) -> int:
    """Run ``planner_node`` (``ros2 run bcr_hop_planner planner_node --ros-args ...``)."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = HopPlannerNode()
        # Everything built so far lives as long as the node: keep it out of the cyclic GC,
        # whose full collections otherwise take tens of ms (measured) and stall the ticks.
        gc.freeze()
        # And collect in the slack after the ticks instead of wherever an allocation happens
        # to trigger it (gen 0: ~0.13 ms, gen 1: ~0.8 ms, measured at 500 Hz while hopping).
        node.take_over_garbage_collection()
        # A thread waiting for the GIL gets it at the latest after the switch interval (5 ms by
        # default): shorter, the control thread waits less for the executor thread. Measured at
        # 1 kHz (bench_node, SCHED_FIFO, busy machine): period jitter p99 1030/1077 -> 459/657
        # us and on-time ticks 83/74 -> 91/79 % in two A/B pairs.
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        node.set_executor_priority()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BcrError, InvalidParameterTypeException, InvalidParameterValueException) as exn:
        print(f'planner_node: error: {exn}', flush=True)  # a bad parameter or robot model
        code = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
