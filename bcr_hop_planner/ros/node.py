"""ROS 2 node ``planner_node``: a thin rclpy adapter over :class:`HopController`.

Callbacks only convert messages (:mod:`bcr_hop_planner.ros.intake`) and hand them to the
controller; the tick (:meth:`HopPlannerNode.run_tick`) steps the controller and publishes
(:mod:`bcr_hop_planner.ros.publishing`). Topics, QoS, rates, frames and markers are documented
in ``msg_docs/``; the real-time machinery and the measurements behind it in
``docs/realtime.md``.

Timing:

- **Wall clock** (``use_sim_time`` false): a dedicated control thread
  (:class:`bcr_hop_planner.ros.scheduling.ControlThread`) runs tick ``k`` at
  ``t0 + k * 1e9 // control_rate_hz`` ns on the monotonic clock (``t0`` = node clock at start)
  with the plan worker parked; in the slack after each tick: deferred diagnostics and log
  lines, the lookahead feed (:mod:`bcr_hop_planner.ros.lookahead_feed`), the GC (automatic GC
  off in :func:`main`), and the goals. ``hop_goal``/``hop_goals`` and ``com_state`` are polled
  by the control thread, not callbacks. Services, parameters and ``robot_description`` are
  served by the executor thread.
- **Sim time** (``use_sim_time`` true): lockstep with ``/clock``; on each message every tick
  with ``t_k = t0 + k * dt <= clock`` runs (``t0`` = first clock seen), stamped ``t_k``.

Inputs are applied at the first tick with ``t_k >= header.stamp`` (zero stamp: the next tick).
``received_counts`` counts the messages taken in per subscription.
"""

from __future__ import annotations

import gc
import math
import signal
import sys
import textwrap
import threading
import time
from typing import Any, Optional

import rclpy
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, PoseStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import MarkerArray

from bcr_hop_planner.control.controller import HopController, TickOutput
from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.planning.polylines import plan_polylines
from bcr_hop_planner.ros import messages as ros_messages
from bcr_hop_planner.ros import params as ros_params
from bcr_hop_planner.ros.intake import Intake
from bcr_hop_planner.ros.lookahead_feed import LookaheadFeed
from bcr_hop_planner.ros.publishing import (diagnostic_values, NodeStatus, TickPublisher,
                                            TRAJECTORY_POINTS)
from bcr_hop_planner.ros.scheduling import (ControlThread, GarbageCollector, GatedFuture,
                                            MAX_BACKLOG_S, MAX_DEFERRED, NS_PER_S, PlanWorker,
                                            set_fifo_priority, SWITCH_INTERVAL_S, TickClock,
                                            TickTiming)

SUBSCRIPTIONS = ('com_state', 'hop_goal', 'hop_goals', 'robot_description', 'clock',
                 'left_foot_wrench', 'right_foot_wrench', 'left_foot_pose', 'right_foot_pose')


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
        # boundary, so that no tick pays for one (the tick that starts the hop waits for it);
        # real-time below the control thread (a starved worker makes the tick that starts the
        # hop wait for its plan), and gated, so it never runs during a tick.
        worker = PlanWorker(gated=not self.use_sim_time)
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
        self.clock = TickClock(config.control_rate_hz)
        # goal_status: what happened to each goal, for the senders (bcr-hop goal waits on it)
        self.pub_goal_status = self.create_publisher(
            String, 'goal_status', QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.status = NodeStatus(lambda line: self.pub_goal_status.publish(String(data=line)))
        self._lock = threading.Lock()
        self._rate = config.control_rate_hz
        self._next_k = 0
        self._sim_ticks_skipped = 0
        self._timing = TickTiming(self._rate, str(self.get_parameter('timing_log_path').value))
        self._worker = worker
        self._deferred: list = []  # (function, args) run after the tick's outputs are out
        self._log_state: dict[str, tuple[float, int]] = {}  # key: (last logged, held back)
        self._gc = GarbageCollector()
        self._lookahead: Any = None  # LookaheadProcess (wall clock, parameter lookahead)
        self._lookahead_feed: Optional[LookaheadFeed] = None
        self._control: Optional[ControlThread] = None
        self._pending_config: Optional[ros_params.NodeConfig] = None

        publishers = {name: self.create_publisher(msg_type, topic, 10)
                      for name, msg_type, topic in (
            ('joint_states', JointState, 'joint_states'), ('markers', MarkerArray, 'zmp_markers'),
            ('com', PointStamped, 'com_reference'), ('zmp', PointStamped, 'zmp_reference'),
            ('base', PoseStamped, 'base_pose'), ('diagnostics', DiagnosticArray, '/diagnostics'))}
        self.pub_joint_states = publishers['joint_states']  # (the sim driver waits for these)
        self.pub_base = publishers['base']
        self._publisher = TickPublisher(
            publishers,
            config.world_frame, robot.joint_names, self.use_sim_time, self.status,
            self._log_throttled, self.get_fully_qualified_name())
        self._intake = Intake(controller, self._lock, config.world_frame, self.clock,
                              self.status, self.received_counts, self._log_throttled,
                              (robot.config.left_sole_frame, robot.config.right_sole_frame))
        # KEEP_ALL: a burst of goals is never overwritten in the reader history (reliable flow
        # control throttles the sender instead), so every goal sent is queued or rejected.
        self._intake.subscribe(self, polled=not self.use_sim_time, goal_qos=QoSProfile(
            depth=max(10, config.settings.goal_queue_size),
            reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_ALL),
            wrenches=config.contact_sensing)
        self.create_subscription(
            String, 'robot_description', self.robot_description_callback,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                       reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(Trigger, '~/cancel', self.cancel_callback)
        self.add_on_set_parameters_callback(self.on_set_parameters_callback)
        self.add_post_set_parameters_callback(self.post_set_parameters_callback)
        if self.use_sim_time:
            self.create_subscription(
                Clock, '/clock', self.clock_callback,
                QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
        else:
            self._start_control_thread(robot)
        mode = 'sim time (lockstep with /clock)' if self.use_sim_time else 'wall clock'
        self.get_logger().info(f'planner_node: {len(robot.joint_names)} joints, {self._rate} Hz, '
                               f'frame {config.world_frame!r}, {mode}')

    def _start_control_thread(self, robot: Any) -> None:
        """Wall clock: start the lookahead process (parameter ``lookahead``), then the ticks."""
        config = self.config
        if config.lookahead:
            from bcr_hop_planner.control.lookahead import LookaheadProcess
            try:
                self._lookahead = LookaheadProcess(
                    config.ik_weights, robot, self.controller.robot_serial,
                    config.realtime_priority - 3 if config.realtime_priority > 3 else 0)
            except BcrError as exn:
                self.get_logger().warning(f'lookahead off: {exn}')
            else:
                self._lookahead_feed = LookaheadFeed(
                    self._lookahead, self.controller, self._lock,
                    lambda k: self.clock.controller_time(self.clock.tick_stamp_ns(k)),
                    self._log_throttled, self._report_error)
        self._control = ControlThread(
            self._rate, self.run_tick, self._worker, self._deferred,
            None if self._lookahead_feed is None else self._lookahead_feed.feed,
            self._intake.poll_goals, self._gc, self.context.ok, self._log_throttled)
        self._control.start(config.realtime_priority, self._start_clock)

    def _start_clock(self) -> None:
        with self._lock:
            self.clock.t0_ns = self.get_clock().now().nanoseconds

    def _report_error(self, text: str) -> None:
        self.status.last_error = text

    @property
    def last_tick_stamp_ns(self) -> Optional[int]:
        """Stamp of the last tick run [ns], or None."""
        return self.clock.last_tick_stamp_ns

    @property
    def ticks_skipped(self) -> int:
        """Ticks dropped (wall clock: a backlog; sim time: a /clock jump)."""
        skipped = self._sim_ticks_skipped
        return skipped + (self._control.ticks_skipped if self._control is not None else 0)

    @property
    def gc_collections(self) -> list[int]:
        """GC collections run by the control thread, by generation."""
        return self._gc.collections

    def _run_plan(self, job: Any) -> Any:
        """The controller's plan_runner: the plan, then its display polylines, in the worker.

        Sim time: one job, so that the polylines are ready when the hop starts (the markers
        are then the same in every run). Wall clock: the polylines are a job of their own
        after the plan, so that the tick starting the hop waits at most for the plan.
        """
        prepare = self._publisher.prepare_polylines
        if self.use_sim_time:
            def work() -> Any:
                result = job()
                prepare(result)
                return result
            return GatedFuture(self._worker.submit(work), self._worker)
        done: list = []

        def plan() -> Any:
            result = job()
            done.append(result)
            return result
        future = self._worker.submit(plan)
        # after the plan (one worker thread); not future.result(): see PlanWorker._park
        self._worker.submit(lambda: prepare(done[0]) if done else None)
        return GatedFuture(future, self._worker)

    def _log_throttled(self, level: str, key: str, text: str, period_s: float = 1.0) -> None:
        """Log ``text`` at most once per ``period_s`` per ``key``, counting what is held back.

        rclpy's own ``throttle_duration_sec`` costs ~0.2 ms per call even when it prints
        nothing (it identifies the caller first; measured): a flood of bad input would stall
        the control thread. From the control thread, the line is printed in the tick's slack.
        """
        now = time.monotonic()
        last, held = self._log_state.get(key, (-math.inf, 0))
        if now - last < period_s:
            self._log_state[key] = (last, held + 1)
            return
        self._log_state[key] = (now, 0)
        if held:
            text += f' ({held} more like it in the last {now - last:.1f} s)'
        if (self._control is not None and threading.current_thread() is self._control.thread
                and len(self._deferred) < MAX_DEFERRED):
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

    # ------------------------------------------------------------------ callbacks
    def clock_callback(self, msg: Clock) -> None:
        """Sim time: run every tick due up to this clock time (lockstep)."""
        self.received_counts['clock'] += 1
        now_ns = ros_messages.ns_from_time(msg.clock)
        clock = self.clock
        if clock.t0_ns is None:
            with self._lock:
                clock.t0_ns = now_ns
        due = 0
        while clock.tick_stamp_ns(self._next_k) <= now_ns:
            due += 1
            if due > MAX_BACKLOG_S * self._rate * 100:  # /clock jumped: resynchronise
                k_now = ((now_ns - clock.t0_ns) * self._rate) // NS_PER_S
                self._sim_ticks_skipped += k_now - self._next_k
                self._next_k = k_now
            self.run_tick(self._next_k, 0.0)
            self._next_k += 1

    def robot_description_callback(self, msg: String) -> None:
        """Replace the robot model (from the next tick without a hop in flight)."""
        self.received_counts['robot_description'] += 1
        try:
            robot = ros_params.load_configured_robot(self.config, urdf_xml=msg.data)
        except BcrError as exn:
            self.get_logger().warning(f'robot_description rejected, keeping the current model: '
                                      f'{exn}')
            self.status.last_error = f'robot_description rejected: {exn}'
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
    def run_tick(self, k: int, lateness_s: float) -> TickOutput:
        """Step the controller for tick ``k`` and publish everything stamped ``t_k``.

        Args:
            k: Tick index (stamp ``t0 + k * 1e9 // control_rate_hz`` ns).
            lateness_s: How late the tick starts on its schedule [s] (wall mode; 0 in sim).
        """
        began = time.perf_counter()
        stamp_ns = self.clock.tick_stamp_ns(k)
        with self._lock:
            self._intake.poll_com_state()  # wall clock (sim time: callbacks)
            self._intake.poll_wrenches()
            self._intake.poll_foot_poses()
            out = self.controller.step(self.clock.controller_time(stamp_ns))
        self._publisher.publish(out, stamp_ns)
        self.ticks += 1
        self.clock.last_tick_stamp_ns = stamp_ns
        self._timing.add(k, began, time.perf_counter() - began, lateness_s,
                         out.ik_from_lookahead, out.new_plan)
        if self.ticks % self.config.diagnostics_every_ticks == 0:
            publish = self._publisher.publish_diagnostics
            if self.use_sim_time:  # lockstep: out with the tick (drivers may wait for it)
                publish(out, stamp_ns, self.diagnostic_values(out))
            elif len(self._deferred) < MAX_DEFERRED:  # the counters of this tick, built later
                self._deferred.append((publish, (out, stamp_ns, self.diagnostic_values(out))))
        return out

    def diagnostic_values(self, out: TickOutput) -> dict:
        """The /diagnostics key-values of tick ``out``, counters as they are now."""
        return diagnostic_values(out, self.controller, self.status, {
            'ticks': self.ticks, 'ticks_from_lookahead': self.controller.lookahead_hits,
            'lookahead': 'off' if self._lookahead is None else self._lookahead.state,
            'gc_collections': '/'.join(str(n) for n in self.gc_collections),
            'foot_poses_refused': self._intake.foot_poses_refused,
            'ticks_late': self._timing.late_ticks, 'ticks_skipped': self.ticks_skipped,
            'control_rate_hz': self._rate, 'sim_time': self.use_sim_time,
            **self.timing_summary()})

    def timing_summary(self) -> dict[str, float]:
        """Tick timing since the previous call (one diagnostics period) [us]; then reset."""
        return self._timing.window.summary_and_reset()

    def take_over_garbage_collection(self) -> None:
        """Disable Python's automatic GC; the control thread collects in the tick slack.

        Process-wide: ``main()`` calls it; a program embedding the node may too. Without
        enough slack for a while, a collection is forced anyway (``GC_FORCE_FACTOR``).
        """
        if self._control is not None:  # sim time: no control thread (automatic GC stays on)
            self._gc.take_over()

    def set_executor_priority(self) -> None:
        """Give the calling (executor) thread SCHED_FIFO ``realtime_priority - 1``, if set.

        The callbacks hold the GIL the control thread needs; if they ran at the default
        priority, a busy machine would preempt them while they hold it (priority inversion).
        """
        if self.config.realtime_priority > 0:
            refused = set_fifo_priority(self.config.realtime_priority - 1, 'executor thread')
            if refused:
                self.get_logger().warning(refused)

    def destroy_node(self) -> None:
        """Stop the control thread, write the timing log (if enabled), destroy the node."""
        if self._control is not None:
            self._control.stop()
        self._worker.close()
        if self._lookahead is not None:
            self._lookahead.close()
        try:
            self._timing.write_log()
        except OSError as exn:
            self.get_logger().error(f'cannot write timing_log_path: {exn}')
        super().destroy_node()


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


def usage() -> str:
    """The ``planner_node --help`` text: how to start it, then every parameter.

    Names, defaults, units and descriptions come from the parameter specs
    (:data:`bcr_hop_planner.ros.params.PARAMETER_SPECS`), as in ``config/planner.yaml``.
    """
    lines = ['usage: planner_node [-h] [--ros-args [-p NAME:=VALUE] [--params-file FILE] ...]',
             '', 'The BCR hop planner node: hop goals and COM estimates in, joint commands out '
             '(topics: msg_docs/).', '',
             'parameters (NAME = DEFAULT [UNIT], "restart" if read-only):']
    for spec in ros_params.PARAMETER_SPECS:
        restart = ', restart' if spec.read_only else ''
        lines.append(f'  {spec.name} = {spec.default!r} [{spec.unit}{restart}]')
        lines.append(textwrap.fill(spec.description, 99, initial_indent=' ' * 6,
                                   subsequent_indent=' ' * 6, break_long_words=False,
                                   break_on_hyphens=False))
    return '\n'.join(lines)


def main(args: Optional[list[str]] = None) -> int:
    """Run ``planner_node`` (``ros2 run bcr_hop_planner planner_node --ros-args ...``).

    ``-h`` or ``--help`` before ``--ros-args``: print :func:`usage` and return 0 without
    starting a node.
    """
    argv = sys.argv[1:] if args is None else list(args)
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in own or '--help' in own:
        print(usage())
        return 0
    # SIGINT stops the node through rclpy's handler alone (it shuts the context down, spin
    # ends): no KeyboardInterrupt, which can land anywhere, e.g. inside an rclpy Task's
    # constructor ("Exception ignored in: Future.__del__" at exit).
    signal.signal(signal.SIGINT, lambda signum, frame: None)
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
        if not node.context.ok():  # SIGINT during the start-up: a stop
            return code
        executor = SingleThreadedExecutor(context=node.context)
        executor.add_node(node)
        # spin_once with a timeout rather than spin(): a SIGINT that shuts the context down
        # while the executor is not waiting (or whose wake-up it misses) still ends the loop
        while node.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # SIGINT with a message waiting (sim time: /clock, com_state): rclpy's signal handler
        # wakes the executor, then shuts the context down, and the executor's take_message
        # fails in between (a pybind11 RuntimeError). A stop, not a failure.
        if node is None or not _shut_down_within(node.context, 1.0):
            raise
    except (BcrError, InvalidParameterTypeException, InvalidParameterValueException) as exn:
        print(f'planner_node: error: {exn}', flush=True)  # a bad parameter or robot model
        code = 2
    finally:
        if node is not None:
            summary = (f'planner_node stopped: {node.ticks} ticks, '
                       f'{node.controller.hops_completed} hops completed, '
                       f'{sum(node.controller.rejection_counts.values())} goals rejected')
            if node.context.ok():
                node.get_logger().info(summary)
            else:  # the context is shut down: rosout is gone, the console is not
                print(f'[INFO] [{node.get_name()}]: {summary}', flush=True)
            node.destroy_node()
        rclpy.try_shutdown()
    return code



def _shut_down_within(context: Any, timeout_s: float) -> bool:
    """Whether ``context`` is shut down now or within ``timeout_s`` [s]."""
    deadline = time.monotonic() + timeout_s
    while context.ok():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


if __name__ == '__main__':
    sys.exit(main())
