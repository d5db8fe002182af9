"""Pure hop controller: one tick = ``step(t)``, composed of the intake, the hops and the tracking.

:class:`HopController` is what the ROS node drives, but it imports no ROS and reads no clock
(time is the argument of :meth:`HopController.step`; the only clock read is
``time.perf_counter`` for the timing diagnostics ``plan_compute_s`` / ``ik_compute_s``, which
never enter the posture, the references or the markers). It owns four parts and runs them in
the order of a tick:

1. :class:`~bcr_hop_planner.control.intake.GoalIntake` takes in the goals and COM estimates
   due at ``t`` (timed inputs, the bounded goal queue, the rejections);
2. :class:`~bcr_hop_planner.control.sequencer.HopSequencer` ends the hop in flight, starts the
   launched one, launches the next plan (planning ahead, replanning from the COM estimate);
3. :class:`~bcr_hop_planner.control.lookahead_chain.LookaheadBuffer` gives the tracking of
   ``t`` if it was computed ahead from the very same inputs;
4. :class:`~bcr_hop_planner.control.tracking.Tracker` runs the IK and the output limiter
   otherwise, and holds the last safe posture.

Their module docstrings state the behaviour of each (queue policy, estimates, plan-ahead
timing, the lookahead's exactness). Across them:

- **Inputs are timed**: same inputs at the same stamps give bit-identical outputs.
- **Parameters** (:meth:`~HopController.set_params`) apply from the next hop launched (never
  to the hop in flight, nor to one already launched); a new robot
  (:meth:`~HopController.set_robot`) from the next tick without a hop in flight; new
  ``settings`` (assigned between ticks) from the next tick, except ``limit_output`` (from the
  next robot model adopted) and ``recent_rejections_kept`` (fixed at construction).
- **Cancel** drops the queue (and the goals not yet taken in, and a launched hop that has not
  started); the hop in flight finishes and the robot settles into the standing hold.
- **Idle** holds a standing posture over the current feet; the IK runs at every tick.
- :meth:`~HopController.step` **never raises**: a :class:`~bcr_hop_planner.exceptions.BcrError`
  (or any other exception) is reported in :attr:`TickOutput.error` and the last safe posture is
  held (zero velocity).

``ControllerSettings``, ``TickOutput``, ``Rejection`` (from :mod:`.interface`), ``zmp_margin``
and ``compute_lookahead`` are re-exported here.
"""

from __future__ import annotations

from collections import deque
from itertools import count
import math
import time
from typing import Any, Callable, Optional, Sequence

import numpy as np

from bcr_hop_planner.control.contact import ContactMonitor, ContactSettings
from bcr_hop_planner.control.intake import GoalIntake, PendingInput
from bcr_hop_planner.control.interface import ControllerSettings, Rejection, TickOutput
from bcr_hop_planner.control.lookahead_chain import (compute_lookahead, LookaheadBuffer,
                                                     LookaheadRequest)
from bcr_hop_planner.control.sequencer import HopSequencer
from bcr_hop_planner.control.touchdown import FlightCorrection, TouchdownSwitch
from bcr_hop_planner.control.tracking import Tracker, zmp_margin
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal,
                                             HopParams, StartState, standing_start)
from bcr_hop_planner.planning.sample import PlanSample
from bcr_hop_planner.robot.ik import IkWeights

__all__ = ['compute_lookahead', 'ControllerSettings', 'HopController', 'Rejection',
           'TickOutput', 'zmp_margin']


class HopController:
    """Online hop sequencer around ``plan_hop`` and the weighted IK (see module docstring).

    Args:
        robot: A ``RobotModel`` (``bcr_hop_planner.robot.model``).
        params: Hop parameters of the first hop.
        feet: Sole geometry.
        settings: Rate, COM timeout, queue size.
        start: Initial standing state (feet and COM); ``standing_start(feet)`` by default.
        ik_weights: ``IkWeights`` for the IK (its defaults if None).
        plan_runner: ``runner(job) -> future`` runs a hop plan (a no-argument callable) and
            returns an object whose ``result()`` waits for and returns its value, e.g.
            ``concurrent.futures.ThreadPoolExecutor(1).submit``; None runs it at once in the
            tick. The outputs do not depend on it (see the module docstring).
        contact: Thresholds of the measured sole contacts (:meth:`push_contact`); without
            contact measurements the hops follow the plan's timing.

    Raises:
        ConfigError: A bad argument (named in the message).
        BcrError: The robot cannot stand at ``start`` (from the robot model).
    """

    def __init__(self, robot: Any, params: HopParams = HopParams(),
                 feet: FootGeometry = FootGeometry(),
                 settings: ControllerSettings = ControllerSettings(),
                 start: Optional[StartState] = None, ik_weights: Any = None,
                 plan_runner: Optional[Callable[[Callable[[], Any]], Any]] = None,
                 contact: ContactSettings = ContactSettings()) -> None:
        if not isinstance(params, HopParams):
            raise ConfigError(f'params must be a HopParams, got {type(params).__name__}')
        if not isinstance(feet, FootGeometry):
            raise ConfigError(f'feet must be a FootGeometry, got {type(feet).__name__}')
        if not isinstance(settings, ControllerSettings):
            raise ConfigError(
                f'settings must be a ControllerSettings, got {type(settings).__name__}')
        if plan_runner is not None and not callable(plan_runner):
            raise ConfigError(f'plan_runner must be callable, got {plan_runner!r}')
        if start is None:
            start = standing_start(feet)
        if not isinstance(start, StartState):
            raise ConfigError(f'start must be a StartState, got {type(start).__name__}')
        weights = IkWeights() if ik_weights is None else ik_weights
        serials = count(1)  # one serial per plan launched or robot model adopted
        tracker = Tracker(robot, weights, start, settings.limit_output, serials)
        monitor = ContactMonitor(float(robot.mass) * params.gravity, contact)
        # Instance attributes
        self._settings = settings
        self._intake = GoalIntake(settings)
        self._hops = HopSequencer(params, feet, settings, start, plan_runner, serials)
        self._tracker = tracker
        self._ahead = LookaheadBuffer()
        self._touchdown = TouchdownSwitch(monitor, serials)
        self._flight = FlightCorrection(serials)
        self._last_t = -math.inf

    # ------------------------------------------------------------------ inputs
    def push_goal(self, goal: HopGoal, stamp_s: Optional[float] = None) -> None:
        """Queue one goal, taken in at the first tick with ``t >= stamp_s`` (None: next tick).

        A goal that does not fit (queue plus goals not yet taken in) is rejected at once.
        """
        self.push_goals((goal,), stamp_s)

    def push_goals(self, goals: Sequence[HopGoal], stamp_s: Optional[float] = None) -> None:
        """Queue a sequence of goals at once (each one counts against the queue size)."""
        t = self._last_t if math.isfinite(self._last_t) else 0.0
        self._intake.push_goals(goals, stamp_s, t, self._hops.launched)

    def push_com_estimate(self, com: ComState, stamp_s: Optional[float] = None) -> None:
        """Give the latest COM estimate, valid from ``stamp_s`` (None: from the next tick).

        It replaces an estimate received earlier, not yet taken in, with the same stamp (it would
        never be seen); at most ``MAX_PENDING_ESTIMATES`` wait (then the new one is ignored).
        """
        self._intake.push_com_estimate(com, stamp_s)

    def push_foot_pose(self, side: str, pose: FootPose, stamp_s: Optional[float] = None
                       ) -> None:
        """Give a measured sole pose (``'left'``/``'right'``, world frame), valid from ``stamp_s``.

        With fresh poses of both soles, each hop is planned from them (its take-off soles);
        the published motion joins them from the reference soles over the take-off support
        (:mod:`bcr_hop_planner.control.footholds`).

        Raises:
            ConfigError: Unknown side, or not a FootPose.
        """
        self._intake.push_foot_pose(side, pose, stamp_s)

    def push_contact(self, side: str, stamp_s: float, force_z_n: float) -> None:
        """Give a measured normal force of a sole (``'left'``/``'right'``) [N] at ``stamp_s``.

        Fresh forces of both soles make the hops follow the measured lift-off and touchdown
        (:mod:`bcr_hop_planner.control.touchdown`).

        Raises:
            ConfigError: Unknown side, or a non-finite force or stamp.
        """
        self._touchdown.monitor.push(side, float(stamp_s), float(force_z_n))

    @property
    def contact_counts(self) -> dict[str, int]:
        """Measured touchdowns, touchdowns assumed after waiting, failed lift-offs."""
        switch = self._touchdown
        return {'touchdowns': switch.touchdowns, 'late_timeouts': switch.late_timeouts,
                'liftoff_failures': switch.liftoff_failures}

    def reject(self, t: float, reason: str, message: str,
               goal: Optional[HopGoal] = None) -> Rejection:
        """Record a rejection (also used by the node for goals it cannot even convert)."""
        return self._intake.reject(t, reason, message, goal)

    def set_params(self, params: HopParams, feet: Optional[FootGeometry] = None) -> None:
        """Use these parameters (and feet) from the next hop on; the hop in flight keeps its own.

        Raises:
            ConfigError: Not a HopParams / FootGeometry.
        """
        self._hops.set_params(params, feet)

    def set_robot(self, robot: Any) -> None:
        """Switch to another robot model at the next tick with no hop in flight."""
        self._tracker.pending_robot = robot

    def cancel(self) -> int:
        """Drop the queued goals (and those not yet taken in); return how many were dropped.

        The hop in flight finishes, then the controller settles into the standing hold.
        """
        dropped = self._hops.cancel() + self._intake.drop_goals()
        self._intake.cancelled_goals += dropped
        return dropped

    # ------------------------------------------------------------------ state
    @property
    def settings(self) -> ControllerSettings:
        """Node-level settings; a new value applies from the next tick (see module docstring)."""
        return self._settings

    @settings.setter
    def settings(self, settings: ControllerSettings) -> None:
        self._settings = self._intake.settings = self._hops.settings = settings

    @property
    def robot(self) -> Any:
        """The robot model in use."""
        return self._tracker.robot

    @property
    def params(self) -> HopParams:
        """Hop parameters of the last hop launched (or of the first hop)."""
        return self._hops.params

    @property
    def feet(self) -> FootGeometry:
        """Sole geometry in use."""
        return self._hops.feet

    @property
    def rejection_counts(self) -> dict[str, int]:
        """Rejections so far, per reason (``REJECTION_REASONS``)."""
        return self._intake.rejection_counts

    @property
    def recent_rejections(self) -> deque[Rejection]:
        """The most recent rejections (``recent_rejections_kept`` of them)."""
        return self._intake.recent_rejections

    @property
    def cancelled_goals(self) -> int:
        """Goals dropped by :meth:`cancel` so far."""
        return self._intake.cancelled_goals

    @property
    def com_estimates_rejected(self) -> int:
        """COM estimates ignored so far (implausible, or too many waiting)."""
        return self._intake.com_estimates_rejected

    @property
    def foot_poses_rejected(self) -> int:
        """Measured sole poses ignored so far (implausible, or too many waiting)."""
        return self._intake.foot_poses_rejected

    def foot_pose_state(self, t: float) -> str:
        """'none', 'fresh' or 'stale': the measured sole poses at time ``t`` [s]."""
        return self._intake.foot_pose_state(t)

    @property
    def hops_completed(self) -> int:
        """Hops that ran to their end."""
        return self._hops.hops_completed

    @property
    def queue_length(self) -> int:
        """Goals waiting, a launched hop included (not the hop in flight nor inputs not in)."""
        return len(self._intake.queue) + self._hops.launched

    @property
    def busy(self) -> bool:
        """True while a hop is in flight or goals are queued."""
        return (self._hops.plan is not None or bool(self._intake.queue)
                or self._hops.next is not None or self._intake.pending_goals > 0)

    @property
    def free_goal_slots(self) -> int:
        """Goals that can still be pushed before the queue is full.

        Queued, launched and not yet taken in goals count against ``goal_queue_size``; <= 0:
        the next one is rejected (``queue_full``).
        """
        return self._intake.free_slots(self._hops.launched)

    @property
    def pending_goals(self) -> int:
        """Goals received but not yet taken in (stamped in the future)."""
        return self._intake.pending_goals

    @property
    def reference_state(self) -> StartState:
        """Where the controller itself thinks the robot is at the end of the last hop."""
        return self._hops.reference

    @property
    def q(self) -> np.ndarray:
        """Last commanded configuration (read-only)."""
        return self._tracker.q

    def com_estimate_state(self, t: float) -> str:
        """'none', 'fresh' or 'stale' at time ``t``."""
        return self._intake.estimate_state(t)

    # -------------------------------------------- the parts' state, read by tests and tools
    @property
    def _plan(self) -> Any:
        return self._hops.plan

    @property
    def _planned_from(self) -> str:
        return self._hops.planned_from

    @property
    def _hop_index(self) -> int:
        return self._hops.hop_index

    @property
    def _inputs(self) -> list[PendingInput]:
        return self._intake.inputs

    @property
    def _ik_weights(self) -> Any:
        return self._tracker.weights

    @property
    def _limiter(self) -> Any:
        return self._tracker.limiter

    @property
    def _ik(self) -> Any:
        return self._tracker.ik

    @_ik.setter
    def _ik(self, solver: Any) -> None:  # a test double replaces the IK
        self._tracker.ik = solver

    # ------------------------------------------------------------------ tick
    def step(self, t: float) -> TickOutput:
        """Run one control tick at controller time ``t`` [s]; never raises.

        Args:
            t: Controller time [s], finite and non-decreasing from tick to tick.

        Returns:
            The tick's output; ``error`` is non-empty when something was handled.
        """
        intake, hops = self._intake, self._hops
        rejections = intake.take_push_rejections()
        errors: list[str] = []
        try:
            t = float(t)
            if not math.isfinite(t):
                raise ConfigError(f'tick time must be finite, got {t=}')
            if t < self._last_t:
                raise ConfigError(f'tick time went backwards: {t=} < last {self._last_t}')
        except (ConfigError, TypeError, ValueError) as exn:
            return self._fault_output(self._last_t if math.isfinite(self._last_t) else 0.0,
                                      str(exn), rejections)
        self._last_t = t
        new_plan = False
        contact_event = ''
        try:
            intake.take_due(t, self._com_reference(), hops.launched, rejections,
                            self._sole_references())
            estimate_error = intake.take_estimate_error()
            if estimate_error:
                errors.append(estimate_error)
            if self._touchdown.monitor.samples:  # sole forces measured: contacts may switch
                goal = hops.plan.goal if hops.plan is not None else None
                if self._touchdown.monitor.fresh(t):
                    contact_event = self._flight.update(t, hops, intake.fresh_estimate(t),
                                                        intake.estimate_t)
                event, reason = self._touchdown.update(t, hops, intake.fresh_estimate(t))
                contact_event = '; '.join(e for e in (contact_event, event) if e)
                if reason:
                    rejections.append(intake.reject(t, reason, contact_event, goal))
            if hops.hop_ends(t):
                hops.finish_hop()
            if hops.plan is None:
                hops.adopt_pending_params()
                robot_error = self._tracker.adopt_pending(hops.reference,
                                                          self.settings.limit_output)
                if robot_error:
                    errors.append(robot_error)
                if hops.next_due(t):
                    new_plan = self._start_next_hop(t, rejections)
            if hops.next is None:
                if intake.queue and hops.launch_due(t):  # at most one launch per tick
                    hops.launch(t, intake.queue.popleft(), intake.fresh_estimate(t), errors,
                                intake.fresh_foot_poses(t))
                if hops.starts_now(t):  # plan_ahead_s = 0
                    new_plan = self._start_next_hop(t, rejections)
            hops.mark_idle(t)
            entry = self._ahead.take(t, hops.segment_key(), self._tracker, self._settings.dt)
            sample = entry.sample if entry is not None else None
            if sample is None:
                sample = hops.sample(t)
        except Exception as exn:  # noqa: BLE001 - the controller must never raise
            errors.append(f'{type(exn).__name__}: {exn}')
            return self._fault_output(t, '; '.join(errors), rejections)
        return self._track(t, sample, new_plan, errors, rejections, entry, contact_event)

    # ------------------------------------------------------------------ lookahead
    @property
    def lookahead_depth(self) -> int:
        """Ticks ahead whose tracking is already computed (see :meth:`lookahead_request`)."""
        return self._ahead.depth

    @property
    def lookahead_hits(self) -> int:
        """Ticks whose tracking came from the lookahead so far."""
        return self._ahead.hits

    @property
    def robot_serial(self) -> int:
        """Changes whenever another robot model is adopted (names it in lookahead requests)."""
        return self._tracker.robot_serial

    def lookahead_request(self, times: Sequence[float], unplanned: bool = False
                          ) -> Optional[LookaheadRequest]:
        """What to compute to have the tracking of the coming ticks at ``times`` ahead of time.

        The request names the chain of the ticks at ``times`` after the last one already
        computed: within the hop in flight, the launched next hop once its plan is ready, and
        the standing hold after them (see :mod:`bcr_hop_planner.control.lookahead_chain`).
        Compute it with :func:`compute_lookahead` anywhere (another thread or process: the
        request holds no reference to the controller's mutable state) and give the entries to
        :meth:`add_lookahead`. :meth:`step` uses an entry only when all its inputs are the
        ones the tick would use, so the outputs are bit-identical with or without it.

        Args:
            times: Controller times of the coming ticks, increasing [s].
            unplanned: Also name the launched next hop before its plan is ready, by the
                inputs of its plan (for a computer that plans it itself, like the lookahead
                process; :func:`compute_lookahead` stops there).

        Returns:
            The request, or None when there is nothing to compute.
        """
        return self._ahead.request(times, self._last_t, self._hops, self._tracker,
                                   self._intake.waiting, self.settings.dt, unplanned)

    def add_lookahead(self, entries: Sequence[Any]) -> int:
        """Keep the entries (of :func:`compute_lookahead`) that continue the chain; how many.

        Entries for ticks already run are skipped; the rest are kept if the first of them
        starts from the state the controller (or the last entry kept) is in.
        """
        return self._ahead.add(entries, self._last_t, self._tracker)

    # ------------------------------------------------------------------ internals
    def _com_reference(self) -> np.ndarray:
        """The COM the estimates are checked against: the last tracked one, or the reference."""
        sample = self._tracker.last_safe_sample
        if sample is not None:
            return sample.com_position_in_world
        return self._hops.reference.com.position_in_world

    def _sole_references(self) -> dict[str, np.ndarray]:
        """The soles the measured poses are checked against: the last tracked, or the reference."""
        sample = self._tracker.last_safe_sample
        if sample is not None:
            return {'left': sample.transform_left_sole_to_world[:3, 3],
                    'right': sample.transform_right_sole_to_world[:3, 3]}
        reference = self._hops.reference
        return {'left': reference.left_foot.position_in_world,
                'right': reference.right_foot.position_in_world}

    def _start_next_hop(self, t: float, rejections: list[Rejection]) -> bool:
        """Start the launched hop at ``t`` (waits for its plan); False if it was rejected."""
        failure = self._hops.start_next(t)
        if failure is not None:
            rejections.append(self._intake.reject(t, *failure))
        return failure is None

    def _track(self, t: float, sample: PlanSample, new_plan: bool, errors: list[str],
               rejections: list[Rejection], entry: Any = None,
               contact_event: str = '') -> TickOutput:
        ahead = entry is not None
        if entry is None:
            began = time.perf_counter()
            try:
                entry = self._tracker.track(t, sample, self._settings.dt)
            except Exception as exn:  # noqa: BLE001 - hold the last safe posture
                errors.append(f'IK failed, holding the last safe posture: '
                              f'{type(exn).__name__}: {exn}')
                return self._fault_output(t, '; '.join(errors), rejections,
                                          time.perf_counter() - began)
        self._tracker.commit(entry, sample)
        return self._output(
            t, 'hopping' if self._hops.plan is not None else 'idle', sample, entry.q, entry.v,
            entry.positions, entry.velocities, '; '.join(errors), rejections,
            new_plan=new_plan, zmp_margin_m=entry.margin, ik_residual=entry.residual,
            ik_residuals=entry.residuals, ik_converged=entry.converged,
            ik_iterations=entry.iterations, ik_compute_s=entry.ik_s,
            limit_message=entry.limit_message, ik_from_lookahead=ahead,
            contact_event=contact_event)

    def _fault_output(self, t: float, error: str, rejections: list[Rejection],
                      ik_s: float = float('nan')) -> TickOutput:
        q, v, positions, velocities, sample = self._tracker.held(self._hops.reference)
        return self._output(
            t, 'fault', sample, q, v, positions, velocities, error, rejections, new_plan=False,
            zmp_margin_m=float('nan'), ik_residual=float('nan'), ik_residuals={},
            ik_converged=False, ik_iterations=0, ik_compute_s=ik_s)

    def _output(self, t: float, mode: str, sample: PlanSample, q: np.ndarray, v: np.ndarray,
                positions: np.ndarray, velocities: np.ndarray, error: str,
                rejections: list[Rejection], **tracking: Any) -> TickOutput:
        """The tick's output: the posture, the sample, the hop state and ``tracking``."""
        hops, intake = self._hops, self._intake
        return TickOutput(
            t=t, mode=mode, phase=sample.phase, q=q, v=v,
            joint_names=tuple(self._tracker.robot.joint_names), joint_positions=positions,
            joint_velocities=velocities, base_position_in_world=q[0:3].copy(),
            base_quaternion_in_world=q[3:7].copy(), sample=sample, hop_index=hops.hop_index,
            hop_time=hops.hop_time(t), plan=hops.plan,
            queue_length=len(intake.queue) + hops.launched,
            com_estimate_state=intake.estimate_state(t), planned_from=hops.planned_from,
            plan_compute_s=hops.plan_compute_s, last_plan_t=hops.last_plan_t, error=error,
            rejections=tuple(rejections), foot_pose_state=intake.foot_pose_state(t),
            footholds_from=hops.footholds_from, **tracking)
