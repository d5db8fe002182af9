"""Hop sequencing: the hop in flight, the launched next hop, and where each hop starts from.

Owns the hops from their launch to their end (:class:`HopSequencer`): the plan of the next hop
(run by ``plan_runner``), the hop in flight and its start time, the reference state (where the
controller itself thinks the robot stands at the end of the last hop), the parameters and feet
that apply from the next hop, and the tick's plan sample (the hop's, or the standing hold's).
Inputs: tick times [s], the goal popped from the queue of
:class:`~bcr_hop_planner.control.intake.GoalIntake`, the fresh COM estimate (world frame [m,
m/s]) or None, and ``plan_ahead_s`` [s] from its ``settings``. Outputs: ``HopPlan`` s and
``PlanSample`` s; a plan that fails becomes a rejection ``(reason, message, goal)``.

Behaviour:

- **Hop sequencing and planning ahead.** With ``plan_ahead_s = 0`` the next queued goal is
  planned at the tick where the hop in flight ends (``t - t_start >= plan.duration``) and
  starts at once. With ``plan_ahead_s > 0`` the plan of the next hop is *launched* earlier, at
  the first tick with ``t - t_start >= plan.duration - plan_ahead_s`` (the *launch tick*),
  through ``plan_runner`` (the node: a worker thread), and it still starts exactly at the tick
  where the hop in flight ends; from idle, a goal taken in at tick ``t`` is launched at once
  and its hop starts at the first tick with ``t' >= t + plan_ahead_s``. The tick where the hop
  starts waits for the plan if it is not ready yet, so the outputs never depend on how fast
  the worker was: same inputs, same outputs, whatever ``plan_runner``. A goal whose plan fails
  is rejected at the tick its hop would have started.
- **Replanning.** Each hop is planned from the latest COM estimate available at its launch
  tick, position and velocity whatever they are, with the feet where the previous hop puts
  them. Launched while a hop is in flight, the estimate is carried forward to the hop
  boundary along the plan in flight: start = estimate + (reference at the boundary -
  reference at the launch tick), for the position and the velocity (the estimate's deviation
  from the reference is assumed to persist over ``plan_ahead_s``). If there is no fresh
  estimate at the launch tick, the hop is planned from the reference state (the previous
  plan's end state) and says so (``planned_from='reference'``).
- **Measured footholds.** With fresh measured poses of both soles at the launch tick, and both
  soles on the ground then (the hop in flight in its landing support, or standing), they are
  the hop's take-off soles (x, y, yaw; the height is the reference's), and the hop says so
  (``footholds_from='measured'``, else ``'reference'``). Its samples are published through
  the :class:`~bcr_hop_planner.control.footholds.FootholdShift` from those soles to the
  reference ones, faded out over its take-off support, and the reference COM the planner's
  blend starts on is carried with the soles (:mod:`bcr_hop_planner.control.footholds`), so
  the published motion does not step; without an estimate the hop starts from that carried
  reference.
- **Parameters** (:meth:`HopSequencer.set_params`) apply from the next hop launched (never to
  the hop in flight, nor to one already launched); new feet from the next hop that starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from itertools import count
import time
from typing import Any, Optional

from bcr_hop_planner.control.footholds import (fit_foothold_shift, FootholdShift,
                                               plan_from_inputs)
from bcr_hop_planner.control.interface import ControllerSettings, TIME_EPSILON_S
from bcr_hop_planner.exceptions import BcrError, ConfigError, InfeasibleGoal
from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal,
                                             HopParams, StartState)
from bcr_hop_planner.planning.sample import PlanSample


@dataclass
class NextHop:
    """A hop launched (planning) but not started yet."""

    goal: HopGoal
    source: str  # 'estimate' or 'reference': what its start state is
    start_t: Optional[float]  # None: at the end of the hop in flight [s]
    result: Any  # has .result() -> (plan or None, exception or None, compute time [s])
    serial: int = 0  # names the plan in the lookahead's entries
    inputs: Optional[tuple] = None  # (start, goal, params, feet, reference, shift): its plan
    footholds: str = 'reference'  # 'measured' or 'reference': where its take-off soles are


class Done:
    """The synchronous default of ``plan_runner``: runs the job at once."""

    def __init__(self, job: Callable[[], Any]) -> None:
        self._value = job()

    def result(self) -> Any:
        return self._value


def standing_hold_sample(reference: StartState, feet: FootGeometry) -> PlanSample:
    """The sample of the standing hold at ``reference`` on the soles ``feet``."""
    from bcr_hop_planner.planning.planner import standing_sample
    return standing_sample(reference, 0.0, feet)


class HopSequencer:
    """The hops of a controller, from their launch to their end (see the module docstring).

    Args:
        params: Hop parameters of the first hop.
        feet: Sole geometry.
        settings: The controller's settings (``plan_ahead_s`` is read at each launch).
        start: The initial reference state.
        plan_runner: ``runner(job) -> future`` (see ``HopController``); None runs the plan at
            once.
        serials: Gives the serial of each plan launched (shared with the robot models).
    """

    def __init__(self, params: HopParams, feet: FootGeometry, settings: ControllerSettings,
                 start: StartState, plan_runner: Optional[Callable[[Callable[[], Any]], Any]],
                 serials: count) -> None:
        # Instance attributes
        self.settings = settings
        self.params = params
        self.feet = feet
        self.pending_params: Optional[HopParams] = None
        self.pending_feet: Optional[FootGeometry] = None
        self.reference = start
        self.reference_serial = 0  # the plan whose end is the reference (0: start)
        self.plan: Any = None  # the hop in flight
        self.plan_t0 = 0.0  # its start time [s]
        self.plan_serial = 0
        self.planned_from = ''
        self.footholds_from = ''  # the hop in flight's take-off soles: measured or reference
        self.hop_index = 0
        self.hops_completed = 0
        self.idle_t0: Optional[float] = None  # start of the standing hold [s]
        self.last_plan_t = float('nan')  # time of the last successful plan [s]
        self.plan_compute_s = float('nan')  # wall time of the last plan [s]
        self.next: Optional[NextHop] = None
        self._plan_runner = Done if plan_runner is None else plan_runner
        self._serials = serials

    def set_params(self, params: HopParams, feet: Optional[FootGeometry] = None) -> None:
        """Use these parameters (and feet) from the next hop on; the hop in flight keeps its own.

        Raises:
            ConfigError: Not a HopParams / FootGeometry.
        """
        if not isinstance(params, HopParams):
            raise ConfigError(f'params must be a HopParams, got {type(params).__name__}')
        if feet is not None and not isinstance(feet, FootGeometry):
            raise ConfigError(f'feet must be a FootGeometry, got {type(feet).__name__}')
        self.pending_params = params
        if feet is not None:
            self.pending_feet = feet

    @property
    def launched(self) -> int:
        """1 if a hop is launched and not started, else 0 (it counts as queued)."""
        return int(self.next is not None)

    def segment_key(self) -> tuple:
        """What the tick tracks: ``('plan', serial, t0)`` or ``('idle', serial, feet)``."""
        if self.plan is not None:
            return ('plan', self.plan_serial, self.plan_t0)
        return ('idle', self.reference_serial, self.feet)

    def hop_ends(self, t: float) -> bool:
        """Whether the hop in flight ends at the tick ``t`` [s]."""
        return self.plan is not None and t - self.plan_t0 >= self.plan.duration - TIME_EPSILON_S

    def finish_hop(self) -> None:
        """End the hop in flight: its end state becomes the reference."""
        plan = self.plan
        self.reference = plan.end_start_state
        self.plan = None
        self.idle_t0 = self.plan_t0 + plan.duration
        self.reference_serial = self.plan_serial
        self.hops_completed += 1

    def adopt_pending_params(self) -> None:
        """Use the parameters and feet set since (no hop in flight)."""
        if self.pending_params is not None:
            self.params = self.pending_params
            self.pending_params = None
        if self.pending_feet is not None:
            self.feet = self.pending_feet
            self.pending_feet = None

    def next_due(self, t: float) -> bool:
        """Whether the launched hop starts at the tick ``t`` [s] (no hop in flight)."""
        upcoming = self.next
        return upcoming is not None and (upcoming.start_t is None
                                         or t >= upcoming.start_t - TIME_EPSILON_S)

    def starts_now(self, t: float) -> bool:
        """Whether a hop launched from idle starts at once (``plan_ahead_s = 0``)."""
        return (self.plan is None and self.next is not None
                and self.next.start_t <= t + TIME_EPSILON_S)

    def launch_due(self, t: float) -> bool:
        """Whether the next goal's plan is launched at the tick ``t`` [s] (none launched)."""
        plan = self.plan
        return plan is None or not (
            t - self.plan_t0 < plan.duration - self.settings.plan_ahead_s - TIME_EPSILON_S)

    def launch(self, t: float, goal: HopGoal, estimate: Optional[ComState],
               errors: list[str],
               soles: Optional[tuple[FootPose, FootPose]] = None) -> None:
        """Launch the plan of ``goal`` at ``t`` [s] from ``estimate`` (fresh, or None).

        Args:
            t: The launch tick [s].
            goal: The goal popped from the queue.
            estimate: The fresh COM estimate, or None (plan from the reference state).
            errors: The tick's errors (an unusable estimate is reported there).
            soles: The fresh measured (left, right) sole poses, or None (plan from the
                reference soles).
        """
        plan = self.plan
        ahead = self.settings.plan_ahead_s
        if self.pending_params is not None:
            self.params = self.pending_params
            self.pending_params = None
        if self.pending_feet is not None and plan is None:
            self.feet = self.pending_feet  # in flight: the feet of the hop in flight stay
            self.pending_feet = None
        try:
            start, source = self.planning_start(t, estimate)
        except ConfigError as exn:  # e.g. the estimate is below the ground
            start = self.boundary_state
            source = 'reference'
            errors.append(f'COM estimate unusable, planned from the reference state: {exn}')
        params = self.params
        feet = self.pending_feet if self.pending_feet is not None else self.feet
        # Where the published reference will be at the hop start: the plan's samples start
        # there and join the plan from the estimate (HopParams.reference_blend); with
        # measured soles, the reference carried with them into the plan's frame.
        boundary = self.boundary_state.com
        shift, start, footholds = self.measured_footholds(t, start, soles, errors)
        if shift is not None:
            boundary = shift.to_plan_frame(boundary)
        reference = None
        if source == 'estimate':
            reference = boundary
        elif shift is not None:  # the reference state, standing on the measured soles
            start = StartState(boundary, start.left_foot, start.right_foot)
        inputs = (start, goal, params, feet, reference, shift)

        def job() -> tuple[Any, Optional[BaseException], float]:
            began = time.perf_counter()
            try:
                return plan_from_inputs(*inputs), None, time.perf_counter() - began
            except Exception as exn:  # noqa: BLE001 - reported at the start tick
                return None, exn, time.perf_counter() - began

        try:
            future = self._plan_runner(job)
        except Exception as exn:  # noqa: BLE001 - e.g. the worker pool is shut down
            failure = (None, exn, 0.0)
            future = Done(lambda: failure)
        self.next = NextHop(goal, source, None if plan is not None else t + ahead, future,
                            next(self._serials), inputs, footholds)

    def measured_footholds(self, t: float, start: StartState,
                           soles: Optional[tuple[FootPose, FootPose]], errors: list[str]
                           ) -> tuple[Optional[FootholdShift], StartState, str]:
        """The take-off soles of a hop launched at ``t`` [s]: measured if usable.

        The measured soles are used when both are given and both soles are on the ground at
        ``t`` (the hop in flight is in its landing support, or the robot stands); their x, y
        and yaw count, their height is the reference's (the ground's).

        Returns:
            ``(shift, start, footholds)``: the shift from the measured soles to the reference
            ones (None: none, or the soles are not used), ``start`` with its soles replaced,
            and ``'measured'`` or ``'reference'``.
        """
        if soles is None:
            return None, start, 'reference'
        plan = self.plan
        if plan is not None:
            now = plan.sample(t - self.plan_t0)
            if not (now.left_in_contact and now.right_in_contact) or now.phase not in (
                    'landing_support', 'settled'):
                errors.append(f'measured soles not used: the hop in flight is in its '
                              f'{now.phase} phase at the launch (plan_ahead_s='
                              f'{self.settings.plan_ahead_s} s); planned from the reference '
                              f'soles')
                return None, start, 'reference'
        boundary = self.boundary_state
        reference = (boundary.left_foot, boundary.right_foot)
        measured = tuple(FootPose([*sole.position_in_world[:2], ref.position_in_world[2]],
                                  sole.yaw) for sole, ref in zip(soles, reference))
        shift = fit_foothold_shift(reference, measured)
        return shift, StartState(start.com, *measured), 'measured'

    @property
    def boundary_state(self) -> StartState:
        """Where the reference is at the next hop's start: the hop in flight's end, or idle."""
        return self.reference if self.plan is None else self.plan.end_start_state

    def planning_start(self, t: float, estimate: Optional[ComState]) -> tuple[StartState, str]:
        """Start state of a hop launched at ``t`` [s] and its source (see the module docstring).

        Raises:
            ConfigError: The estimate gives no valid start state (e.g. below the ground).
        """
        plan = self.plan
        reference = self.boundary_state
        if estimate is None:
            return reference, 'reference'
        position = estimate.position_in_world
        velocity = estimate.velocity_in_world
        if plan is not None:  # carried forward to the boundary along the plan in flight
            now = plan.sample(t - self.plan_t0)
            end = reference.com
            position = position + (end.position_in_world - now.com_position_in_world)
            velocity = velocity + (end.velocity_in_world - now.com_velocity_in_world)
        com = ComState(position, velocity)
        return StartState(com, reference.left_foot, reference.right_foot), 'estimate'

    def start_next(self, t: float) -> Optional[tuple[str, str, HopGoal]]:
        """Start the launched hop at ``t`` [s] (waits for its plan).

        Returns:
            None if it started, else the rejection ``(reason, message, goal)`` of its goal.
        """
        upcoming = self.next
        self.next = None
        try:
            plan, exn, compute_s = upcoming.result.result()
        except Exception as error:  # noqa: BLE001 - the runner itself failed
            plan, exn, compute_s = None, error, float('nan')
        self.plan_compute_s = compute_s
        goal = upcoming.goal
        if exn is not None or plan is None:
            if isinstance(exn, InfeasibleGoal):
                return 'infeasible', str(exn), goal
            if isinstance(exn, ConfigError):
                return 'invalid', str(exn), goal
            if isinstance(exn, BcrError):
                return 'model', str(exn), goal
            # a planner bug must not stop the robot
            return 'internal', f'{type(exn).__name__}: {exn}', goal
        if self.pending_feet is not None:
            self.feet = self.pending_feet
            self.pending_feet = None
        self.plan = plan
        self.plan_t0 = t
        self.plan_serial = upcoming.serial
        self.planned_from = upcoming.source
        self.footholds_from = upcoming.footholds
        self.hop_index += 1
        self.idle_t0 = None
        self.last_plan_t = t
        return None

    def cancel(self) -> int:
        """Drop the launched hop (its plan is ignored); return 1 if there was one, else 0."""
        dropped = self.launched
        self.next = None
        return dropped

    def mark_idle(self, t: float) -> None:
        """Start the standing hold at ``t`` [s] if no hop is in flight and none has started."""
        if self.plan is None and self.idle_t0 is None:
            self.idle_t0 = t

    def sample(self, t: float) -> PlanSample:
        """The plan sample of the tick ``t`` [s]: the hop in flight's, or the standing hold's."""
        if self.plan is not None:
            return self.plan.sample(t - self.plan_t0)
        return standing_hold_sample(self.reference, self.feet)

    def hop_time(self, t: float) -> float:
        """Time since the start of the hop in flight, or of the standing hold [s]."""
        if self.plan is not None:
            return t - self.plan_t0
        return t - (self.idle_t0 if self.idle_t0 is not None else t)

