"""``planner_node``'s outputs: a :class:`TickOutput` turned into messages, markers, diagnostics.

The command topics go out pre-serialized (:mod:`bcr_hop_planner.ros.messages`); the plan's
COM/ZMP trajectory markers come from the plan worker (wall clock) or are sampled a few points
per tick (sim time); ``/diagnostics`` is built from the tick and the node's counters.
"""

from __future__ import annotations

import json

from typing import Any, Callable, Optional

from diagnostic_msgs.msg import DiagnosticArray

from bcr_hop_planner.control.controller import TickOutput
from bcr_hop_planner.planning.polylines import plan_polylines, PolylineSampler
from bcr_hop_planner.ros import messages as ros_messages
from bcr_hop_planner.ros import raw_messages
from bcr_hop_planner.ros.scheduling import NS_PER_S

TRAJECTORY_RESEND_S = 1.0  # trajectory markers are re-sent at least this often [s]
TRAJECTORY_POINTS = 60
REJECTION_WARN_S = 5.0  # /diagnostics is WARN for this long after a rejected goal [s]
TRAJECTORY_SAMPLES_PER_TICK = 3  # the markers are complete 20 ticks after a plan starts


def goal_event(event: str, goal: Any, stamp_ns: Optional[int], hop: int = 0,
               reason: str = '', message: str = '') -> str:
    """One ``goal_status`` line (JSON): what happened to a goal.

    ``event``: ``'rejected'``, ``'started'`` (its hop began: the goal was accepted and planned)
    or ``'landed'`` (its hop ended). ``goal``: the ``HopGoal`` (None when the message could not be
    read as one). ``message`` is the full text of a rejection.
    """
    where = {} if goal is None else {
        'x': float(goal.landing_midpoint_in_world[0]),
        'y': float(goal.landing_midpoint_in_world[1]), 'yaw': float(goal.yaw)}
    return json.dumps({'event': event, **where, 'hop': int(hop), 'stamp_ns': stamp_ns,
                       'reason': reason, 'message': message})


class NodeStatus:
    """What /diagnostics reports besides the tick: the last error and the last rejection.

    Args:
        publish_event: Called with each ``goal_status`` line (see :func:`goal_event`).

    Attributes:
        last_error: The last error text ('' if none).
        last_rejection: ``reason: message`` of the last rejected goal ('' if none).
        last_rejection_ns: Node stamp of the last rejection [ns], or None.
    """

    def __init__(self, publish_event: Optional[Callable[[str], None]] = None) -> None:
        self.last_error = ''
        self.last_rejection = ''
        self.last_rejection_ns: Optional[int] = None
        self.publish_event = publish_event

    def rejected(self, rejection: Any, stamp_ns: Optional[int]) -> None:
        """Remember ``rejection`` (a controller ``Rejection``) at node stamp ``stamp_ns``."""
        self.last_rejection = f'{rejection.reason}: {rejection.message}'
        self.last_rejection_ns = stamp_ns
        if self.publish_event is not None:
            self.publish_event(goal_event('rejected', rejection.goal, stamp_ns,
                                          reason=rejection.reason, message=rejection.message))


class TickPublisher:
    """Publishes each tick's outputs (joint states, COM, ZMP, base pose, markers).

    Args:
        publishers: The node's publishers by name: ``joint_states``, ``markers``, ``com``,
            ``zmp``, ``base``, ``diagnostics``.
        frame: World frame id.
        joint_names: Joint names of the robot model.
        use_sim_time: Sim time: the trajectory markers are sampled a few points per tick.
        status: The node's status (errors and rejections are recorded there).
        log: ``log(level, key, text)``, throttled per key.
        diagnostic_name: Name of the /diagnostics status: the node's fully qualified name.

    Attributes:
        trajectories: The COM and ZMP polylines of the current plan, or None.
        worker_polylines: ``(plan, (COM, ZMP))`` prepared by the plan worker, or None.
    """

    def __init__(self, publishers: dict[str, Any], frame: str, joint_names: list[str],
                 use_sim_time: bool, status: NodeStatus, log: Callable[[str, str, str], None],
                 diagnostic_name: str) -> None:
        self.trajectories: Optional[tuple] = None
        self.worker_polylines: Optional[tuple] = None
        self._publishers = publishers
        self._use_sim_time = use_sim_time
        self._status = status
        self._log = log
        self._diagnostic_name = diagnostic_name
        self._trajectory_plan: Any = None
        self._hop: Optional[tuple] = None  # (goal, hop index) of the hop in flight
        self._sampler: Optional[PolylineSampler] = None
        self._markers = ros_messages.ZmpMarkers(frame, TRAJECTORY_RESEND_S)
        self._raw_joint_state = raw_messages.RawJointState(joint_names)
        self._raw_point = raw_messages.RawPointStamped(frame)
        self._raw_pose = raw_messages.RawPoseStamped(frame)

    def prepare_polylines(self, result: Any) -> None:
        """In the plan worker: sample the display polylines of a plan job's ``result``."""
        plan = result[0]
        if plan is not None:
            try:
                self.worker_polylines = (plan, plan_polylines(plan, TRAJECTORY_POINTS))
            except Exception:  # noqa: BLE001 - display only; the tick samples them
                self.worker_polylines = None

    def publish(self, out: TickOutput, stamp_ns: int) -> None:
        """Publish the outputs of tick ``out``, stamped ``stamp_ns``; log its rejections."""
        # Pre-serialized (CDR) messages: rclpy's Python-to-C conversion of a message costs
        # 3-10x more than the DDS write (measured); see raw_messages.RawJointState.
        publishers = self._publishers
        sample = out.sample
        if out.joint_names != self._raw_joint_state.names:  # a new robot model
            self._raw_joint_state = raw_messages.RawJointState(out.joint_names)
        publishers['joint_states'].publish(self._raw_joint_state.encode(
            stamp_ns, out.joint_positions, out.joint_velocities))
        publishers['com'].publish(self._raw_point.encode(stamp_ns, sample.com_position_in_world))
        if sample.zmp_in_world is not None:  # undefined in flight: nothing is published
            publishers['zmp'].publish(self._raw_point.encode(stamp_ns, sample.zmp_in_world))
        publishers['base'].publish(self._raw_pose.encode(
            stamp_ns, out.base_position_in_world, out.base_quaternion_in_world))
        self._update_trajectories(out)
        ground_z = 0.5 * (sample.transform_left_sole_to_world[2, 3]
                          + sample.transform_right_sole_to_world[2, 3])
        publishers['markers'].publish(self._markers.build_raw(
            stamp_ns, sample.com_position_in_world, sample.zmp_in_world,
            sample.support_polygon_in_world, ground_z, self.trajectories,
            None if self.trajectories is None else id(out.plan)))
        self._goal_events(out, stamp_ns)
        if out.rejections:
            for rejection in out.rejections[:-1]:  # each one on goal_status
                self._status.rejected(rejection, stamp_ns)
            rejection = out.rejections[-1]
            self._status.rejected(rejection, stamp_ns)
            more = f' (+{len(out.rejections) - 1} more this tick)' if len(out.rejections) > 1 \
                else ''
            # throttled: a flood of bad goals must not turn into a flood of log lines
            self._log('warning', 'rejection', f'goal rejected ({rejection.reason}): '
                      f'{rejection.message}{more}')
        if out.contact_event:
            self._log('info', 'contact', f'hop {out.hop_index}: {out.contact_event}', 0.0)
        if out.error:
            if out.error != self._status.last_error:
                self._log('warning', 'tick_error', f'tick: {out.error}')
            self._status.last_error = out.error

    def _goal_events(self, out: TickOutput, stamp_ns: int) -> None:
        """``goal_status`` and log lines when a hop starts or lands."""
        publish = self._status.publish_event
        aborted = any(r.reason == 'liftoff_failed' for r in out.rejections)
        if self._hop is not None and (out.new_plan or out.plan is None):
            goal, hop = self._hop
            self._hop = None
            if not aborted:
                self._log('info', 'goal', f'hop {hop} landed (goal {_where(goal)})', 0.0)
                if publish is not None:
                    publish(goal_event('landed', goal, stamp_ns, hop))
        if out.new_plan and out.plan is not None:
            self._hop = (out.plan.goal, out.hop_index)
            self._log('info', 'goal', f'hop {out.hop_index} started (goal '
                      f'{_where(out.plan.goal)}, planned from the {out.planned_from})', 0.0)
            if publish is not None:
                publish(goal_event('started', out.plan.goal, stamp_ns, out.hop_index))

    def _update_trajectories(self, out: TickOutput) -> None:
        if out.plan is not self._trajectory_plan:
            self._trajectory_plan = out.plan
            self.trajectories = None
            self._sampler = None
            prepared = self.worker_polylines
            if prepared is not None and prepared[0] is out.plan:  # sampled by the worker
                self.trajectories = prepared[1]
            elif out.plan is not None and self._use_sim_time:  # a few per tick
                self._sampler = PolylineSampler(out.plan, TRAJECTORY_POINTS)
        elif self.trajectories is None and out.plan is not None and not self._use_sim_time:
            prepared = self.worker_polylines  # wall clock: sampled by the worker, soon
            if prepared is not None and prepared[0] is out.plan:
                self.trajectories = prepared[1]
        if self._sampler is not None:
            try:
                if self._sampler.advance(TRAJECTORY_SAMPLES_PER_TICK):
                    self.trajectories = self._sampler.result()
                    self._sampler = None
            except Exception as exn:  # noqa: BLE001 - display only
                self._status.last_error = f'trajectory markers: {exn}'
                self._sampler = None

    def publish_diagnostics(self, out: TickOutput, stamp_ns: int, values: dict) -> None:
        """Publish the /diagnostics of tick ``out`` (``values``: :func:`diagnostic_values`)."""
        self._publishers['diagnostics'].publish(diagnostics(out, stamp_ns, values, self._status,
                                                            self._diagnostic_name))


def diagnostics(out: TickOutput, stamp_ns: int, values: dict, status: NodeStatus,
                name: str = ros_messages.DIAGNOSTIC_NAME) -> DiagnosticArray:
    """The /diagnostics message of tick ``out`` with its key-values ``values``.

    ``name``: the status name (the node passes its fully qualified name).

    ERROR in a fault, WARN with a stale COM estimate or for ``REJECTION_WARN_S`` after a
    rejected goal, else OK.
    """
    if out.mode == 'fault':
        level, message = 'error', f'holding the last safe posture: {out.error}'
    elif out.com_estimate_state == 'stale' or (
            status.last_rejection_ns is not None
            and stamp_ns - status.last_rejection_ns < REJECTION_WARN_S * NS_PER_S):
        level = 'warn'
        message = (f'{out.mode} {out.phase}; COM estimate {out.com_estimate_state}; '
                   f'last rejection: {values["last_rejection"] or "none"}')
    else:
        level, message = 'ok', f'{out.mode} {out.phase}'
    return ros_messages.diagnostic_array(stamp_ns, level, message, values, name=name)


def diagnostic_values(out: TickOutput, controller: Any, status: NodeStatus,
                      counters: dict[str, object]) -> dict[str, object]:
    """The /diagnostics key-values of tick ``out``: the tick, the controller, the node.

    Args:
        out: The tick's output.
        controller: The node's ``HopController`` (its counters as they are now).
        status: The node's status.
        counters: The node's own counters and timing, appended in their order.
    """
    counts = controller.rejection_counts
    return {
        'mode': out.mode, 'phase': out.phase, 'hop_index': out.hop_index,
        'hops_completed': controller.hops_completed, 'queue_length': out.queue_length,
        'com_estimate': out.com_estimate_state, 'planned_from': out.planned_from,
        'last_plan_time_s': out.last_plan_t, 'plan_compute_ms': 1e3 * out.plan_compute_s,
        'ik_residual': out.ik_residual, 'ik_iterations': out.ik_iterations,
        'ik_converged': out.ik_converged, 'ik_compute_ms': 1e3 * out.ik_compute_s,
        'zmp_margin_m': out.zmp_margin_m, 'rejected_total': sum(counts.values()),
        **{f'rejected_{reason}': count for reason, count in counts.items()},
        'last_rejection': status.last_rejection, 'cancelled_goals': controller.cancelled_goals,
        'pending_goals': controller.pending_goals,
        'com_estimates_rejected': controller.com_estimates_rejected,
        'foot_poses': out.foot_pose_state, 'footholds': out.footholds_from,
        'foot_poses_rejected': controller.foot_poses_rejected,
        'last_error': status.last_error, 'output_limited': out.limit_message,
        **controller.contact_counts,
        **counters,
    }


def _where(goal: Any) -> str:
    x, y = goal.landing_midpoint_in_world
    return f'x={x:+.3f} y={y:+.3f} yaw={goal.yaw:+.2f}'
