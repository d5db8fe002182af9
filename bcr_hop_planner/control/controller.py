"""Pure hop controller: goal queue, hop sequencing, replanning and the per-tick IK.

:class:`HopController` is what the ROS node drives, but it imports no ROS and reads no clock
(time is the argument of :meth:`HopController.step`; the only clock it reads is
``time.perf_counter`` for the timing diagnostics ``plan_compute_s`` / ``ik_compute_s``, which
never enter the posture, the references or the markers).

Behaviour:

- **Inputs are timed.** :meth:`~HopController.push_goal`, :meth:`~HopController.push_goals` and
  :meth:`~HopController.push_com_estimate` take a ``stamp_s``; the input takes effect at the
  first tick with ``t >= stamp_s`` (``None``: at the next tick). Same inputs at the same stamps
  give bit-identical outputs.
- **Goal queue.** Bounded by ``goal_queue_size``, counting the goals received but not yet
  taken in (future stamps). Overflow policy: *reject the newest* (the incoming goal is refused
  with reason ``'queue_full'`` when it is pushed; the queued ones keep their order).
  Every rejection is counted per reason in :attr:`HopController.rejection_counts` and the most
  recent ones are kept in :attr:`HopController.recent_rejections`.
- **COM estimates.** An estimate not yet taken in is replaced by a newer one with the same
  stamp; at most ``MAX_PENDING_ESTIMATES`` wait. An estimate farther than
  ``com_state_max_deviation_m`` from the COM reference is implausible: it is ignored and
  counted (``com_estimates_rejected``).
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
  from the reference is assumed to persist over ``plan_ahead_s``). If there is no estimate,
  or it is older than ``com_state_timeout_s`` at the launch tick, the hop is planned from the
  controller's own reference state (the previous plan's end state) and the tick output says
  so (``com_estimate_state`` = ``'none'``/``'stale'``, ``planned_from='reference'``).
- **Parameters** (:meth:`~HopController.set_params`) apply from the next hop launched (never
  to the hop in flight, nor to one already launched); a new robot
  (:meth:`~HopController.set_robot`) from the next tick without a hop in flight.
- **Cancel** drops the queue (and the goals not yet taken in, and a launched hop that has not
  started); the hop in flight finishes and the robot settles into the standing hold.
- **Idle** holds a standing posture over the current feet; the IK runs at every tick.
- :meth:`~HopController.step` **never raises**: a :class:`~bcr_hop_planner.exceptions.BcrError`
  (or any other exception) is reported in :attr:`TickOutput.error` and the last safe posture is
  held (zero velocity).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
import time
from typing import Any, Callable, Optional, Sequence

import numpy as np

from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal, HopParams,
                                    StartState, standing_start)
from bcr_hop_planner.exceptions import BcrError, ConfigError, InfeasibleGoal
from bcr_hop_planner.planning.sample import PlanSample
from bcr_hop_planner.robot.ik import IkWeights, standing_configuration, WeightedIk

# Reasons a goal can be rejected (keys of HopController.rejection_counts).
REJECTION_REASONS = ('queue_full', 'infeasible', 'invalid', 'model', 'internal')
# COM estimates stamped ahead that may wait to be taken in (more are ignored and counted).
MAX_PENDING_ESTIMATES = 64
# Tolerance of the hop-end test, so that tick times like k * 0.002 end a hop on its tick [s].
TIME_EPSILON_S = 1e-9
# What the controller is doing at a tick.
MODES = ('idle', 'hopping', 'fault')


@dataclass(frozen=True)
class ControllerSettings:
    """Node-level settings of the controller (the hop itself is in ``HopParams``).

    Attributes:
        control_rate_hz: Tick rate [Hz]; the IK is given ``dt = 1 / control_rate_hz``.
        com_state_timeout_s: Age after which a COM estimate is stale [s], > 0.
        goal_queue_size: Maximum number of queued goals [-], >= 1.
        recent_rejections_kept: How many recent rejections are remembered [-], >= 1.
        limit_output: Pass every IK output through :class:`bcr_hop_planner.robot.safety.
            OutputLimiter` (URDF velocity and position limits, NaN hold) before it is used;
            on by default (switch it off only to study the raw IK output).
        com_state_max_deviation_m: A COM estimate farther than this from the COM reference of
            the tick that takes it in is implausible and ignored (counted in
            :attr:`HopController.com_estimates_rejected`) [m], > 0.
        plan_ahead_s: How long before a hop boundary the next hop is planned (see the module
            docstring; 0 = at the boundary, in the tick) [s], >= 0.
    """

    control_rate_hz: float = 500.0
    com_state_timeout_s: float = 0.1
    goal_queue_size: int = 16
    recent_rejections_kept: int = 10
    limit_output: bool = True
    com_state_max_deviation_m: float = 0.15
    plan_ahead_s: float = 0.0

    def __post_init__(self) -> None:
        """Validate; raise ConfigError naming the bad value."""
        rate = self.control_rate_hz
        if not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0.0:
            raise ConfigError(f'control_rate_hz must be > 0 Hz, got {rate=}')
        timeout = self.com_state_timeout_s
        if not isinstance(timeout, (int, float)) or not math.isfinite(timeout) or timeout <= 0:
            raise ConfigError(f'com_state_timeout_s must be > 0 s, got {timeout=}')
        for name in ('goal_queue_size', 'recent_rejections_kept'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {name}={value!r}')
        deviation = self.com_state_max_deviation_m
        if (not isinstance(deviation, (int, float)) or not math.isfinite(deviation)
                or deviation <= 0.0):
            raise ConfigError(f'com_state_max_deviation_m must be > 0 m, got {deviation=}')
        ahead = self.plan_ahead_s
        if (isinstance(ahead, bool) or not isinstance(ahead, (int, float))
                or not math.isfinite(ahead) or ahead < 0.0):
            raise ConfigError(f'plan_ahead_s must be >= 0 s, got {ahead=}')
        object.__setattr__(self, 'com_state_max_deviation_m', float(deviation))
        object.__setattr__(self, 'plan_ahead_s', float(ahead))
        if not isinstance(self.limit_output, (bool, np.bool_)):
            raise ConfigError(f'limit_output must be a bool, got {self.limit_output!r}')
        object.__setattr__(self, 'control_rate_hz', float(rate))
        object.__setattr__(self, 'com_state_timeout_s', float(timeout))
        object.__setattr__(self, 'limit_output', bool(self.limit_output))

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return 1.0 / self.control_rate_hz


@dataclass(frozen=True)
class Rejection:
    """A goal the controller refused.

    Attributes:
        t: Controller time of the rejection [s].
        reason: One of :data:`REJECTION_REASONS`.
        message: Human-readable explanation naming the bad value.
        goal: The refused goal (None if it could not even be built).
    """

    t: float
    reason: str
    message: str
    goal: Optional[HopGoal] = None


@dataclass(frozen=True)
class TickOutput:
    """Everything one tick produces (what the node publishes).

    Attributes:
        t: Controller time of this tick [s].
        mode: One of :data:`MODES` (``'fault'``: the last safe posture is held).
        phase: Phase of the sample (``PlanSample.phase``), ``'settled'`` when idle.
        q: Configuration (pinocchio order, free-flyer first) [m, quaternion xyzw, rad].
        v: Generalised velocity [m/s, rad/s].
        joint_names: Actuated joint names in published (URDF) order.
        joint_positions: Actuated joint positions in that order [rad].
        joint_velocities: Actuated joint velocities in that order [rad/s].
        base_position_in_world: Floating-base position from the IK [m].
        base_quaternion_in_world: Floating-base orientation (x, y, z, w).
        sample: The plan sample the IK tracked.
        hop_index: Number of hops started so far (0 before the first).
        hop_time: Time since the start of the current hop (or of the idle hold) [s].
        new_plan: True at the tick a new hop plan starts (trajectory markers change).
        plan: The plan in flight, None when idle.
        queue_length: Goals queued (not counting the hop in flight).
        com_estimate_state: ``'none'``, ``'fresh'`` or ``'stale'``.
        planned_from: What the current hop was planned from: ``'estimate'``, ``'reference'``
            or ``''`` (idle before any hop).
        zmp_margin_m: Signed distance of the planned ZMP inside the support polygon [m]
            (negative: outside); NaN in flight.
        ik_residual: Largest of the IK's COM [m] and sole (6D log) errors at ``q`` (NaN when
            the IK did not run).
        ik_residuals: The IK's residuals by task (``IkResult.residuals``).
        ik_converged: Whether the IK reported convergence.
        ik_iterations: IK iterations this tick.
        ik_compute_s: Wall time of the IK this tick [s] (diagnostics only).
        plan_compute_s: Wall time of the last hop plan [s] (diagnostics only).
        last_plan_t: Controller time of the last successful plan [s] (NaN before).
        error: '' or the message of the error handled at this tick.
        rejections: Rejections that happened at this tick.
        limit_message: What the output limiter changed ('' if nothing, or limiter off).
        ik_from_lookahead: The IK and limiter of this tick were computed ahead (see
            :meth:`HopController.lookahead_request`; bit-identical either way).
    """

    t: float
    mode: str
    phase: str
    q: np.ndarray
    v: np.ndarray
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    base_position_in_world: np.ndarray
    base_quaternion_in_world: np.ndarray
    sample: PlanSample
    hop_index: int
    hop_time: float
    new_plan: bool
    plan: Any
    queue_length: int
    com_estimate_state: str
    planned_from: str
    zmp_margin_m: float
    ik_residual: float
    ik_residuals: dict
    ik_converged: bool
    ik_iterations: int
    ik_compute_s: float
    plan_compute_s: float
    last_plan_t: float
    error: str
    rejections: tuple[Rejection, ...] = field(default_factory=tuple)
    limit_message: str = ''
    ik_from_lookahead: bool = False


def zmp_margin(zmp_xy: Optional[np.ndarray], polygon_ccw: np.ndarray) -> float:
    """Signed distance of a point inside a convex CCW polygon [m] (negative outside).

    Args:
        zmp_xy: Point (x, y) [m], or None (flight).
        polygon_ccw: (N, 2) vertices, counter-clockwise, N >= 3.

    Returns:
        min over edges of the signed distance to the edge line; NaN if undefined.
    """
    if zmp_xy is None or len(polygon_ccw) < 3:
        return float('nan')
    # Plain floats: faster than numpy for the 4-8 vertices of a support polygon.
    px, py = float(zmp_xy[0]), float(zmp_xy[1])
    vertices = [(float(x), float(y)) for x, y in polygon_ccw]
    best = math.inf
    for (ax, ay), (bx, by) in zip(vertices, vertices[1:] + vertices[:1]):
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        if length > 1e-12:
            best = min(best, (ex * (py - ay) - ey * (px - ax)) / length)
    return best if best < math.inf else float('nan')


@dataclass
class _NextHop:
    """A hop launched (planning) but not started yet."""

    goal: HopGoal
    source: str
    start_t: Optional[float]  # None: at the end of the hop in flight
    result: Any  # has .result() -> (plan or None, exception or None, compute time [s])
    serial: int = 0  # names the plan in the lookahead's entries
    inputs: Optional[tuple] = None  # (start, goal, params, feet) of plan_hop


class _Done:
    """The synchronous default of ``plan_runner``: runs the job at once."""

    def __init__(self, job: Callable[[], Any]) -> None:
        self._value = job()

    def result(self) -> Any:
        return self._value


@dataclass
class _Pending:
    stamp_s: Optional[float]
    seq: int
    kind: str  # 'goal', 'goals', 'com'
    payload: Any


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

    Raises:
        ConfigError: A bad argument (named in the message).
        BcrError: The robot cannot stand at ``start`` (from the robot model).
    """

    def __init__(self, robot: Any, params: HopParams = HopParams(),
                 feet: FootGeometry = FootGeometry(),
                 settings: ControllerSettings = ControllerSettings(),
                 start: Optional[StartState] = None, ik_weights: Any = None,
                 plan_runner: Optional[Callable[[Callable[[], Any]], Any]] = None) -> None:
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
        solver = WeightedIk(robot, weights)
        q0 = np.array(standing_configuration(robot, start), dtype=float)
        limiter = _limiter(robot) if settings.limit_output else None
        # Instance attributes
        self.settings = settings
        self.robot = robot
        self.feet = feet
        self.params = params
        self.rejection_counts: dict[str, int] = {reason: 0 for reason in REJECTION_REASONS}
        self.recent_rejections: deque[Rejection] = deque(maxlen=settings.recent_rejections_kept)
        self.cancelled_goals = 0
        self.hops_completed = 0
        self.com_estimates_rejected = 0
        self._ik_weights = weights
        self._ik = solver
        self._limiter = limiter
        self._pending_params: Optional[HopParams] = None
        self._pending_feet: Optional[FootGeometry] = None
        self._pending_robot: Any = None
        self._queue: deque[HopGoal] = deque()
        self._inputs: list[_Pending] = []
        self._pending_goals = 0
        self._push_rejections: list[Rejection] = []
        self._seq = 0
        self._reference = start
        self._estimate: Optional[ComState] = None
        self._estimate_error = ''
        self._estimate_t = -math.inf
        self._plan: Any = None
        self._plan_t0 = 0.0
        self._planned_from = ''
        self._hop_index = 0
        self._idle_t0: Optional[float] = None
        self._q = q0
        self._q.setflags(write=False)
        self._ik_q = q0  # the IK's own state (differs from _q only when the limiter acted)
        self._nv = int(robot.nv)
        self._last_t = -math.inf
        self._last_plan_t = float('nan')
        self._plan_compute_s = float('nan')
        self._last_safe_sample: Optional[PlanSample] = None
        self._plan_runner = _Done if plan_runner is None else plan_runner
        self._next: Optional[_NextHop] = None
        self._lookahead: deque[_Tracked] = deque()
        self.lookahead_hits = 0
        self._serial = 0  # last serial given to a plan or a robot model
        self._plan_serial = 0
        self._reference_serial = 0  # the plan whose end is the reference (0: start)
        self._robot_serial = 0

    # ------------------------------------------------------------------ inputs
    def push_goal(self, goal: HopGoal, stamp_s: Optional[float] = None) -> None:
        """Queue one goal, taken in at the first tick with ``t >= stamp_s`` (None: next tick).

        A goal that does not fit (queue plus goals not yet taken in) is rejected at once.
        """
        self.push_goals((goal,), stamp_s)

    def push_goals(self, goals: Sequence[HopGoal], stamp_s: Optional[float] = None) -> None:
        """Queue a sequence of goals at once (each one counts against the queue size)."""
        accepted = []
        t = self._last_t if math.isfinite(self._last_t) else 0.0
        for goal in goals:
            if not isinstance(goal, HopGoal):
                self._push_rejections.append(self.reject(
                    t, 'invalid', f'goal must be a HopGoal, got {type(goal).__name__}'))
            elif len(accepted) >= self.free_goal_slots:
                self._push_rejections.append(self._queue_full(t, goal))
            else:
                accepted.append(goal)
        if accepted:
            self._pending_goals += len(accepted)
            self._push('goals', tuple(accepted), stamp_s)

    def push_com_estimate(self, com: ComState, stamp_s: Optional[float] = None) -> None:
        """Give the latest COM estimate, valid from ``stamp_s`` (None: from the next tick).

        It replaces an estimate received earlier, not yet taken in, with the same stamp (it would
        never be seen); at most ``MAX_PENDING_ESTIMATES`` wait (then the new one is ignored).
        """
        if stamp_s is not None:
            stamp_s = float(stamp_s)
            if not math.isfinite(stamp_s):
                stamp_s = None
        self._inputs = [item for item in self._inputs
                        if not (item.kind == 'com' and item.stamp_s == stamp_s)]
        if sum(item.kind == 'com' for item in self._inputs) >= MAX_PENDING_ESTIMATES:
            self.com_estimates_rejected += 1  # like goals: the newest is refused
            self._estimate_error = (f'COM estimate ignored: {MAX_PENDING_ESTIMATES} estimates '
                                    f'stamped ahead are already waiting')
            return
        self._push('com', com, stamp_s)

    def reject(self, t: float, reason: str, message: str,
               goal: Optional[HopGoal] = None) -> Rejection:
        """Record a rejection (also used by the node for goals it cannot even convert)."""
        if reason not in self.rejection_counts:
            reason = 'invalid'
        rejection = Rejection(float(t), reason, message, goal)
        self.rejection_counts[reason] += 1
        self.recent_rejections.append(rejection)
        return rejection

    def set_params(self, params: HopParams, feet: Optional[FootGeometry] = None) -> None:
        """Use these parameters (and feet) from the next hop on; the hop in flight keeps its own.

        Raises:
            ConfigError: Not a HopParams / FootGeometry.
        """
        if not isinstance(params, HopParams):
            raise ConfigError(f'params must be a HopParams, got {type(params).__name__}')
        if feet is not None and not isinstance(feet, FootGeometry):
            raise ConfigError(f'feet must be a FootGeometry, got {type(feet).__name__}')
        self._pending_params = params
        if feet is not None:
            self._pending_feet = feet

    def set_robot(self, robot: Any) -> None:
        """Switch to another robot model at the next tick with no hop in flight."""
        self._pending_robot = robot

    def cancel(self) -> int:
        """Drop the queued goals (and those not yet taken in); return how many were dropped.

        The hop in flight finishes, then the controller settles into the standing hold.
        """
        dropped = self.queue_length + self._pending_goals
        self._queue.clear()
        self._next = None  # launched, not started: dropped (its plan is ignored)
        self._inputs = [item for item in self._inputs if item.kind == 'com']
        self._pending_goals = 0
        self.cancelled_goals += dropped
        return dropped

    # ------------------------------------------------------------------ state
    @property
    def queue_length(self) -> int:
        """Goals waiting, a launched hop included (not the hop in flight nor inputs not in)."""
        return len(self._queue) + (self._next is not None)

    @property
    def busy(self) -> bool:
        """True while a hop is in flight or goals are queued."""
        return (self._plan is not None or bool(self._queue) or self._next is not None
                or self._pending_goals > 0)

    @property
    def free_goal_slots(self) -> int:
        """Goals that can still be pushed before the queue is full.

        Queued, launched and not yet taken in goals count against ``goal_queue_size``; <= 0:
        the next one is rejected (``queue_full``).
        """
        return self.settings.goal_queue_size - self.queue_length - self._pending_goals

    @property
    def pending_goals(self) -> int:
        """Goals received but not yet taken in (stamped in the future)."""
        return self._pending_goals

    @property
    def reference_state(self) -> StartState:
        """Where the controller itself thinks the robot is at the end of the last hop."""
        return self._reference

    @property
    def q(self) -> np.ndarray:
        """Last commanded configuration (read-only)."""
        return self._q

    def com_estimate_state(self, t: float) -> str:
        """'none', 'fresh' or 'stale' at time ``t``."""
        if self._estimate is None:
            return 'none'
        if t - self._estimate_t > self.settings.com_state_timeout_s:
            return 'stale'
        return 'fresh'

    # ------------------------------------------------------------------ tick
    def step(self, t: float) -> TickOutput:
        """Run one control tick at controller time ``t`` [s]; never raises.

        Args:
            t: Controller time [s], finite and non-decreasing from tick to tick.

        Returns:
            The tick's output; ``error`` is non-empty when something was handled.
        """
        rejections: list[Rejection] = self._push_rejections
        self._push_rejections = []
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
        try:
            self._take_inputs(t, rejections)
            if self._estimate_error:
                errors.append(self._estimate_error)
                self._estimate_error = ''
            if (self._plan is not None
                    and t - self._plan_t0 >= self._plan.duration - TIME_EPSILON_S):
                self._finish_hop(t)
            if self._plan is None:
                self._adopt_pending_model(errors)
                if self._next is not None and (self._next.start_t is None or
                                               t >= self._next.start_t - TIME_EPSILON_S):
                    new_plan = self._start_next_hop(t, rejections, errors)
            if self._next is None:
                self._launch_next_hop(t, errors)
                if (self._plan is None and self._next is not None
                        and self._next.start_t <= t + TIME_EPSILON_S):  # plan_ahead_s = 0
                    new_plan = self._start_next_hop(t, rejections, errors)
            if self._plan is None and self._idle_t0 is None:
                self._idle_t0 = t
            entry = self._take_lookahead(t)
            sample = entry.sample if entry is not None else None
            if sample is None:
                sample = self._sample(t)
        except Exception as exn:  # noqa: BLE001 - the controller must never raise
            errors.append(f'{type(exn).__name__}: {exn}')
            return self._fault_output(t, '; '.join(errors), rejections)
        return self._track(t, sample, new_plan, errors, rejections, entry)

    # ------------------------------------------------------------------ lookahead
    @property
    def lookahead_depth(self) -> int:
        """Ticks ahead whose tracking is already computed (see :meth:`lookahead_request`)."""
        return len(self._lookahead)

    @property
    def robot_serial(self) -> int:
        """Changes whenever another robot model is adopted (names it in lookahead requests)."""
        return self._robot_serial

    def lookahead_request(self, times: Sequence[float], unplanned: bool = False
                          ) -> Optional['LookaheadRequest']:
        """What to compute to have the tracking of the coming ticks at ``times`` ahead of time.

        The IK and the output limiter of a tick depend only on the tick time, the plan (or the
        standing hold) in effect, and the previous tick's IK and published configurations;
        inside a hop in flight none of them can change. The request names that chain for the
        ticks at ``times`` after the last one already computed: within the hop in flight, the
        launched next hop once its plan is ready, and the standing hold after them. Compute it
        with :func:`compute_lookahead` anywhere (another thread or process: the request holds
        no reference to the controller's mutable state) and give the entries to
        :meth:`add_lookahead`. :meth:`step` uses an entry only when all its inputs are the
        ones the tick would use (same plan, robot and rate; configurations equal bit for bit),
        so the outputs are bit-identical with or without it; entries left over by a cancel, a
        robot switch or a failed plan are dropped.

        Args:
            times: Controller times of the coming ticks, increasing [s].
            unplanned: Also name the launched next hop before its plan is ready, by the
                inputs of its plan (for a computer that plans it itself, like the lookahead
                process; :func:`compute_lookahead` stops there).

        Returns:
            The request, or None when there is nothing to compute.
        """
        if self._lookahead:
            tail = self._lookahead[-1]
            t_last, q_ik, q_pub, key = tail.t, tail.q_ik, tail.q, tail.key
        else:
            t_last, q_ik, q_pub = self._last_t, self._ik_q, self._q
            key = self._segment_key()
        times = tuple(float(t) for t in times if t > t_last)
        if not times or self._pending_robot is not None:
            return None
        segments = self._lookahead_segments(key, unplanned)
        if not segments:
            return None
        return LookaheadRequest(times=times, segments=segments, robot_serial=self._robot_serial,
                                dt=self.settings.dt, limited=self._limiter is not None,
                                q_ik=q_ik, q=q_pub)

    def add_lookahead(self, entries: Sequence[Any]) -> int:
        """Keep the entries (of :func:`compute_lookahead`) that continue the chain; how many.

        Entries for ticks already run are skipped; the rest are kept if the first of them
        starts from the state the controller (or the last entry kept) is in.
        """
        entries = [entry for entry in entries if entry.t > self._last_t]
        if self._lookahead:
            entries = [entry for entry in entries if entry.t > self._lookahead[-1].t]
        if not entries:
            return 0
        first = entries[0]
        if self._lookahead:
            tail = self._lookahead[-1]
            chained = _same(first.q_ik_in, tail.q_ik) and _same(first.q_in, tail.q)
        else:
            chained = _same(first.q_ik_in, self._ik_q) and _same(first.q_in, self._q)
        if not chained or first.robot_serial != self._robot_serial:
            return 0
        self._lookahead.extend(entries)
        return len(entries)

    def _segment_key(self) -> tuple:
        if self._plan is not None:
            return ('plan', self._plan_serial, self._plan_t0)
        return ('idle', self._reference_serial, self.feet)

    def _lookahead_segments(self, key: tuple, unplanned: bool = False) -> tuple:
        """The segments of the coming ticks, from the segment ``key`` of the chain's last tick.

        Returns:
            ``LookaheadSegment`` s: each after the first starts at the tick where the one
            before ends. Empty when the coming ticks are not known.
        """
        if key[0] == 'idle':  # the standing hold: until a launched hop starts
            if (self._plan is not None or key[1] != self._reference_serial
                    or key[2] != self.feet or self._pending_feet is not None):
                return ()
            upcoming = self._next
            if upcoming is None:
                return (LookaheadSegment(key[1], None, None, self._reference, self.feet),)
            if upcoming.start_t is None:
                return ()
            hold = LookaheadSegment(key[1], None, None, self._reference, self.feet,
                                    until=upcoming.start_t)
            segment = self._next_segment(upcoming, None, unplanned)
            return (hold,) if segment is None else (hold, segment)
        serial = key[1]
        if self._plan is not None and serial == self._plan_serial:
            segments = [LookaheadSegment(serial, self._plan_t0, self._plan)]
        elif self._next is not None and serial == self._next.serial:
            segment = self._next_segment(self._next, key[2], unplanned)
            return () if segment is None else (segment,)
        else:
            return ()
        plan = self._plan
        upcoming = self._next
        if upcoming is not None:
            segment = (self._next_segment(upcoming, None, unplanned)
                       if upcoming.start_t is None else None)
            if segment is not None:
                segments.append(segment)
        elif not self._queue and not self._inputs and self._pending_feet is None:
            segments.append(LookaheadSegment(serial, None, None, plan.end_start_state,
                                             self.feet))
        return tuple(segments)

    @staticmethod
    def _next_segment(upcoming: _NextHop, t0: Optional[float],
                      unplanned: bool) -> Optional[LookaheadSegment]:
        if _ready(upcoming.result):
            plan, exn, _ = upcoming.result.result()
            if exn is None and plan is not None:
                return LookaheadSegment(upcoming.serial, t0, plan)
            return None
        if unplanned and upcoming.inputs is not None:
            return LookaheadSegment(upcoming.serial, t0, inputs=upcoming.inputs)
        return None

    def _take_lookahead(self, t: float) -> Optional['_Tracked']:
        """The precomputed entry of the tick at ``t`` if it is valid (else drop them all)."""
        ahead = self._lookahead
        while ahead and ahead[0].t < t:
            ahead.popleft()
        if not ahead or ahead[0].t != t:
            return None
        entry = ahead[0]
        if (entry.key == self._segment_key() and _same(entry.q_ik_in, self._ik_q)
                and _same(entry.q_in, self._q) and entry.robot_serial == self._robot_serial
                and entry.dt == self.settings.dt
                and entry.limited == (self._limiter is not None)):
            self.lookahead_hits += 1
            return ahead.popleft()
        ahead.clear()
        return None

    # ------------------------------------------------------------------ internals
    def _push(self, kind: str, payload: Any, stamp_s: Optional[float]) -> None:
        if stamp_s is not None:
            stamp_s = float(stamp_s)
            if not math.isfinite(stamp_s):
                stamp_s = None
        self._seq += 1
        self._inputs.append(_Pending(stamp_s, self._seq, kind, payload))

    def _take_inputs(self, t: float, rejections: list[Rejection]) -> None:
        if not self._inputs:
            return
        due = [item for item in self._inputs if item.stamp_s is None or item.stamp_s <= t]
        if not due:
            return
        self._inputs = [item for item in self._inputs
                        if not (item.stamp_s is None or item.stamp_s <= t)]
        # Order: by stamp (None = now), then arrival; deterministic for equal inputs.
        due.sort(key=lambda item: (t if item.stamp_s is None else item.stamp_s, item.seq))
        for item in due:
            if item.kind == 'com':
                self._take_estimate(t, item)
                continue
            self._pending_goals -= len(item.payload)
            for goal in item.payload:
                if self.queue_length >= self.settings.goal_queue_size:  # filled meanwhile
                    rejections.append(self._queue_full(t, goal))
                else:
                    self._queue.append(goal)

    def _queue_full(self, t: float, goal: HopGoal) -> Rejection:
        return self.reject(
            t, 'queue_full', f'goal queue is full (goal_queue_size='
            f'{self.settings.goal_queue_size}); goal at '
            f'{goal.landing_midpoint_in_world.tolist()} rejected (newest dropped)', goal)

    def _take_estimate(self, t: float, item: _Pending) -> None:
        estimate: ComState = item.payload
        reference = (self._last_safe_sample.com_position_in_world
                     if self._last_safe_sample is not None
                     else self._reference.com.position_in_world)
        # hypot: no overflow warning for absurd estimates (1e300 m), which are then rejected
        deviation = math.hypot(*(estimate.position_in_world - reference).tolist())
        if deviation > self.settings.com_state_max_deviation_m:
            self.com_estimates_rejected += 1
            self._estimate_error = (
                f'COM estimate ignored: {deviation:.3f} m from the COM reference '
                f'(> com_state_max_deviation_m={self.settings.com_state_max_deviation_m})')
            return
        self._estimate = estimate
        self._estimate_t = t if item.stamp_s is None else item.stamp_s

    def _finish_hop(self, t: float) -> None:
        plan = self._plan
        self._reference = plan.end_start_state
        self._plan = None
        self._idle_t0 = self._plan_t0 + plan.duration
        self._reference_serial = self._plan_serial
        self.hops_completed += 1

    def _adopt_pending_model(self, errors: list[str]) -> None:
        if self._pending_params is not None:
            self.params = self._pending_params
            self._pending_params = None
        if self._pending_feet is not None:
            self.feet = self._pending_feet
            self._pending_feet = None
        if self._pending_robot is not None:
            robot = self._pending_robot
            self._pending_robot = None
            try:  # build everything the new model needs before adopting any of it
                solver = WeightedIk(robot, self._ik_weights)
                q0 = np.array(standing_configuration(robot, self._reference), dtype=float)
                limiter = _limiter(robot) if self.settings.limit_output else None
                if tuple(robot.joint_names) == tuple(self.robot.joint_names):
                    # The same joints (e.g. an updated URDF): go on from the published posture,
                    # so that the IK and the limiter move from it to the new model's standing
                    # (a jump to it would break the velocity limits). Other joints: the new
                    # robot starts at its own standing posture.
                    q0 = _carried_configuration(robot, self.robot, self._q)
            except BcrError as exn:
                errors.append(f'new robot model not adopted: {exn}')
                return
            q0.setflags(write=False)
            self.robot, self._ik, self._q, self._nv = robot, solver, q0, int(robot.nv)
            self._serial += 1
            self._robot_serial = self._serial
            self._ik_q = q0
            self._limiter = limiter
            self._last_safe_sample = None

    def _planning_start(self, t: float) -> tuple[StartState, str]:
        """Start state of a hop launched at ``t`` (see the module docstring) and its source."""
        plan = self._plan
        reference = self._reference if plan is None else plan.end_start_state
        if self.com_estimate_state(t) != 'fresh':
            return reference, 'reference'
        position = self._estimate.position_in_world
        velocity = self._estimate.velocity_in_world
        if plan is not None:  # carried forward to the boundary along the plan in flight
            now = plan.sample(t - self._plan_t0)
            end = reference.com
            position = position + (end.position_in_world - now.com_position_in_world)
            velocity = velocity + (end.velocity_in_world - now.com_velocity_in_world)
        com = ComState(position, velocity)
        return StartState(com, reference.left_foot, reference.right_foot), 'estimate'

    def _launch_next_hop(self, t: float, errors: list[str]) -> None:
        """Pop the next goal and launch its plan if it is due (at most one per tick)."""
        if not self._queue:
            return
        plan = self._plan
        ahead = self.settings.plan_ahead_s
        if plan is not None and t - self._plan_t0 < plan.duration - ahead - TIME_EPSILON_S:
            return
        if self._pending_params is not None:
            self.params = self._pending_params
            self._pending_params = None
        if self._pending_feet is not None and plan is None:
            self.feet = self._pending_feet  # in flight: the feet of the hop in flight stay
            self._pending_feet = None
        goal = self._queue.popleft()
        try:
            start, source = self._planning_start(t)
        except ConfigError as exn:  # e.g. the estimate is below the ground
            start = self._reference if plan is None else plan.end_start_state
            source = 'reference'
            errors.append(f'COM estimate unusable, planned from the reference state: {exn}')
        params = self.params
        feet = self._pending_feet if self._pending_feet is not None else self.feet
        from bcr_hop_planner.planning.planner import plan_hop

        def job() -> tuple[Any, Optional[BaseException], float]:
            began = time.perf_counter()
            try:
                return plan_hop(start, goal, params, feet), None, time.perf_counter() - began
            except Exception as exn:  # noqa: BLE001 - reported at the start tick
                return None, exn, time.perf_counter() - began

        try:
            future = self._plan_runner(job)
        except Exception as exn:  # noqa: BLE001 - e.g. the worker pool is shut down
            failure = (None, exn, 0.0)
            future = _Done(lambda: failure)
        self._serial += 1
        self._next = _NextHop(goal, source, None if plan is not None else t + ahead, future,
                              self._serial, (start, goal, params, feet))

    def _start_next_hop(self, t: float, rejections: list[Rejection],
                        errors: list[str]) -> bool:
        """Start the launched hop at ``t`` (waits for its plan); False if it failed."""
        upcoming = self._next
        self._next = None
        try:
            plan, exn, compute_s = upcoming.result.result()
        except Exception as error:  # noqa: BLE001 - the runner itself failed
            plan, exn, compute_s = None, error, float('nan')
        self._plan_compute_s = compute_s
        goal = upcoming.goal
        if exn is not None or plan is None:
            if isinstance(exn, InfeasibleGoal):
                reason, message = 'infeasible', str(exn)
            elif isinstance(exn, ConfigError):
                reason, message = 'invalid', str(exn)
            elif isinstance(exn, BcrError):
                reason, message = 'model', str(exn)
            else:  # a planner bug must not stop the robot
                reason, message = 'internal', f'{type(exn).__name__}: {exn}'
            rejections.append(self.reject(t, reason, message, goal))
            return False
        if self._pending_feet is not None:
            self.feet = self._pending_feet
            self._pending_feet = None
        self._plan = plan
        self._plan_t0 = t
        self._plan_serial = upcoming.serial
        self._planned_from = upcoming.source
        self._hop_index += 1
        self._idle_t0 = None
        self._last_plan_t = t
        return True

    def _sample(self, t: float) -> PlanSample:
        if self._plan is not None:
            return self._plan.sample(t - self._plan_t0)
        from bcr_hop_planner.planning.planner import standing_sample
        return standing_sample(self._reference, 0.0, self.feet)

    def _hop_time(self, t: float) -> float:
        if self._plan is not None:
            return t - self._plan_t0
        return t - (self._idle_t0 if self._idle_t0 is not None else t)

    def _split(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        positions = np.asarray(self.robot.joint_positions(q), dtype=float)
        velocities = np.asarray(v, dtype=float)[np.asarray(self.robot.joint_v_indices)]
        return positions, velocities

    def _track(self, t: float, sample: PlanSample, new_plan: bool, errors: list[str],
               rejections: list[Rejection], entry: Optional['_Tracked'] = None) -> TickOutput:
        ahead = entry is not None
        if entry is None:
            began = time.perf_counter()
            try:
                entry = _compute_tracking(t, None, sample, self._ik, self._limiter, self.robot,
                                          self._ik_q, self._q, self.settings.dt,
                                          self._robot_serial)
            except Exception as exn:  # noqa: BLE001 - hold the last safe posture
                errors.append(f'IK failed, holding the last safe posture: '
                              f'{type(exn).__name__}: {exn}')
                return self._fault_output(t, '; '.join(errors), rejections,
                                          time.perf_counter() - began)
        q, v = entry.q, entry.v
        self._q = q
        self._ik_q = entry.q_ik
        self._last_safe_sample = sample
        return TickOutput(
            t=t, mode='hopping' if self._plan is not None else 'idle', phase=sample.phase,
            q=q, v=v, joint_names=tuple(self.robot.joint_names),
            joint_positions=entry.positions, joint_velocities=entry.velocities,
            base_position_in_world=q[0:3].copy(), base_quaternion_in_world=q[3:7].copy(),
            sample=sample, hop_index=self._hop_index, hop_time=self._hop_time(t),
            new_plan=new_plan, plan=self._plan, queue_length=self.queue_length,
            com_estimate_state=self.com_estimate_state(t), planned_from=self._planned_from,
            zmp_margin_m=entry.margin, ik_residual=entry.residual,
            ik_residuals=entry.residuals,
            ik_converged=entry.converged, ik_iterations=entry.iterations,
            ik_compute_s=entry.ik_s, plan_compute_s=self._plan_compute_s,
            last_plan_t=self._last_plan_t, error='; '.join(errors),
            rejections=tuple(rejections), limit_message=entry.limit_message,
            ik_from_lookahead=ahead)

    def _fault_output(self, t: float, error: str, rejections: list[Rejection],
                      ik_s: float = float('nan')) -> TickOutput:
        q = self._q
        v = np.zeros(self._nv)
        v.setflags(write=False)
        try:
            positions, velocities = self._split(q, v)
        except Exception:  # noqa: BLE001
            positions = np.asarray(q[7:], dtype=float)
            velocities = np.zeros(positions.shape)
        sample = self._last_safe_sample
        if sample is None:
            sample = _hold_sample(self._reference, q)
        return TickOutput(
            t=t, mode='fault', phase=sample.phase, q=q, v=v,
            joint_names=tuple(self.robot.joint_names), joint_positions=positions,
            joint_velocities=velocities, base_position_in_world=q[0:3].copy(),
            base_quaternion_in_world=q[3:7].copy(), sample=sample,
            hop_index=self._hop_index, hop_time=self._hop_time(t), new_plan=False,
            plan=self._plan, queue_length=self.queue_length,
            com_estimate_state=self.com_estimate_state(t), planned_from=self._planned_from,
            zmp_margin_m=float('nan'), ik_residual=float('nan'), ik_residuals={},
            ik_converged=False,
            ik_iterations=0, ik_compute_s=ik_s, plan_compute_s=self._plan_compute_s,
            last_plan_t=self._last_plan_t, error=error, rejections=tuple(rejections))


@dataclass(frozen=True)
class LookaheadSegment:
    """A stretch of the coming ticks: one hop, or the standing hold.

    Attributes:
        serial: The hop's plan serial (the standing hold: the serial of the plan it ends,
            0 for the start state).
        t0: Controller time of the hop's start [s]; None: at the tick where the segment
            before ends (the first segment of a standing hold: unused).
        plan: The ``HopPlan``; None for the standing hold, or for a hop whose plan is not
            ready yet (then ``inputs`` is set).
        reference: The standing hold's state (``StartState``).
        feet: The standing hold's sole geometry.
        inputs: A hop's ``plan_hop`` arguments (start, goal, params, feet), or None.
        until: The standing hold ends at the first tick at or after this time [s] (a launched
            hop starts there); None: it does not end.
    """

    serial: int
    t0: Optional[float]
    plan: Any = None
    reference: Optional[StartState] = None
    feet: Optional[FootGeometry] = None
    inputs: Optional[tuple] = None
    until: Optional[float] = None


@dataclass(frozen=True)
class LookaheadRequest:
    """Ticks to compute ahead (see :meth:`HopController.lookahead_request`).

    Attributes:
        times: Controller times of the ticks [s], increasing.
        segments: What they track, in order.
        robot_serial: :attr:`HopController.robot_serial` of the robot to use.
        dt: Control period [s].
        limited: Whether the output limiter runs after the IK.
        q_ik: The IK's configuration at the tick before ``times[0]``.
        q: The published configuration at that tick.
    """

    times: tuple[float, ...]
    segments: tuple[LookaheadSegment, ...]
    robot_serial: int
    dt: float
    limited: bool
    q_ik: np.ndarray
    q: np.ndarray


def compute_lookahead(request: LookaheadRequest, robot: Any, solver: Any, limiter: Any,
                      should_stop: Optional[Callable[[], bool]] = None) -> list:
    """Compute the tracking of a :class:`LookaheadRequest` (for ``add_lookahead``).

    Args:
        request: What to compute.
        robot: The robot model of ``request.robot_serial``.
        solver: A ``WeightedIk`` for it (with the controller's weights), not used elsewhere
            meanwhile.
        limiter: An ``OutputLimiter`` for it if ``request.limited``, else None.
        should_stop: Called after each tick; True ends the computation there.

    Returns:
        The entries, one per tick from ``times[0]`` on, until the segments end, a tick fails
        (the tick itself then computes and reports it) or ``should_stop()``.
    """
    entries: list[_Tracked] = []
    chain_ik, chain_q = request.q_ik, request.q
    segments = request.segments
    index = 0
    segment = segments[0]
    t0 = segment.t0
    for t in request.times:
        while (t - t0 >= segment.plan.duration - TIME_EPSILON_S if segment.plan is not None
               else segment.until is not None and t >= segment.until - TIME_EPSILON_S):
            index += 1  # the segment ends at this tick; the next one starts at it
            if index >= len(segments):
                return entries
            segment = segments[index]
            t0 = t
        if segment.plan is None and segment.inputs is not None:
            break  # not planned yet
        if segment.plan is not None:
            key: tuple = ('plan', segment.serial, t0)
        else:
            key = ('idle', segment.serial, segment.feet)
        try:
            sample = (segment.plan.sample(t - t0) if segment.plan is not None
                      else _standing(segment.reference, segment.feet))
            entry = _compute_tracking(t, key, sample, solver, limiter, robot, chain_ik,
                                      chain_q, request.dt, request.robot_serial)
        except Exception:  # noqa: BLE001 - the tick itself will compute and report it
            break
        entries.append(entry)
        chain_ik, chain_q = entry.q_ik, entry.q
        if should_stop is not None and should_stop():
            break
    return entries


class _Tracked:
    """One tick's tracking: the IK and the limiter at ``t`` (see ``lookahead_request``).

    A plain slotted class (built for every tick, also by ``lookahead.unpack``); never mutated.
    """

    __slots__ = ('t', 'key', 'robot_serial', 'dt', 'limited', 'q_ik_in', 'q_in', 'sample',
                 'iterations', 'converged', 'q_ik', 'q', 'v', 'positions', 'velocities',
                 'limit_message', 'residuals', 'residual', 'margin', 'ik_s')

    def __init__(self, t: float, key: Any, robot_serial: int, dt: float, limited: bool,
                 q_ik_in: np.ndarray, q_in: np.ndarray, sample: Optional[PlanSample],
                 iterations: int, converged: bool, q_ik: np.ndarray, q: np.ndarray,
                 v: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                 limit_message: str, residuals: dict, residual: float, margin: float,
                 ik_s: float) -> None:
        self.t = t  # tick time [s]
        self.key = key  # ('plan', serial, plan_t0) or ('idle', reference serial, feet)
        self.robot_serial = robot_serial
        self.dt = dt
        self.limited = limited
        self.q_ik_in = q_ik_in  # the IK's configuration at the tick before
        self.q_in = q_in  # the published configuration at the tick before
        self.sample = sample  # None: the tick samples the plan itself
        self.iterations = iterations
        self.converged = converged
        self.q_ik = q_ik
        self.q = q
        self.v = v
        self.positions = positions
        self.velocities = velocities
        self.limit_message = limit_message
        self.residuals = residuals
        self.residual = residual
        self.margin = margin
        self.ik_s = ik_s


class _TrackingError(BcrError):
    """The IK output is unusable."""


def _compute_tracking(t: float, key: Any, sample: PlanSample, solver: Any, limiter: Any,
                      robot: Any, q_ik_prev: np.ndarray, q_prev: np.ndarray,
                      dt: float, robot_serial: int) -> _Tracked:
    """The IK from the IK's previous solution, then the limiter from the published one.

    The IK tracks the plan from its own previous solution; the limiter then moves the
    published command towards it within the limits (a lagging command never becomes the IK's
    start, which would make it iterate to its maximum every tick). A pure function of its
    arguments: the tick and the lookahead call it alike.

    Raises:
        Exception: Whatever the IK or the limiter raised, or ``_TrackingError``.
    """
    began = time.perf_counter()
    result = solver.solve(q_ik_prev, sample, dt)
    q = np.array(result.q, dtype=float)
    v = np.array(result.v, dtype=float)
    nv = int(robot.nv)
    if q.shape != q_prev.shape or v.shape != (nv,):
        raise _TrackingError(f'IK returned q of shape {q.shape} and v of shape {v.shape}, '
                             f'expected {q_prev.shape} and {(nv,)}')
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise _TrackingError('IK returned a non-finite configuration')
    q_ik = q
    limit_message = ''
    if limiter is not None:
        # v: of the published step (from the published q, not from the IK's)
        q, report = limiter.limit(q_prev, q, dt)
        q, v = np.array(q, dtype=float), np.array(report.velocity, dtype=float)
        limit_message = report.message
    positions = np.asarray(robot.joint_positions(q), dtype=float)
    velocities = v[np.asarray(robot.joint_v_indices)]
    q.setflags(write=False)
    v.setflags(write=False)
    q_ik.setflags(write=False)
    residuals = dict(getattr(result, 'residuals', {}) or {})
    tracked = [float(residuals[name]) for name in ('com', 'left_sole', 'right_sole')
               if name in residuals]
    zmp_xy = None if sample.zmp_in_world is None else sample.zmp_in_world[:2]
    margin = zmp_margin(zmp_xy, np.asarray(sample.support_polygon_in_world))
    return _Tracked(t=t, key=key, robot_serial=robot_serial, dt=dt,
                    limited=limiter is not None, q_ik_in=q_ik_prev, q_in=q_prev, sample=sample,
                    iterations=int(getattr(result, 'iterations', 0)),
                    converged=bool(getattr(result, 'converged', True)), q_ik=q_ik,
                    q=q, v=v, positions=positions, velocities=velocities,
                    limit_message=limit_message, residuals=residuals,
                    residual=max(tracked) if tracked else float('nan'), margin=margin,
                    ik_s=time.perf_counter() - began)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two configurations are the same object or equal bit for bit."""
    return a is b or (a.shape == b.shape and a.tobytes() == b.tobytes())


def _ready(future: Any) -> bool:
    """Whether a plan future (``result()``; maybe ``done()``) can be read without waiting."""
    done = getattr(future, 'done', None)
    return True if done is None else bool(done())


def _standing(reference: StartState, feet: FootGeometry) -> PlanSample:
    from bcr_hop_planner.planning.planner import standing_sample
    return standing_sample(reference, 0.0, feet)


def _carried_configuration(robot: Any, previous: Any, q_previous: np.ndarray) -> np.ndarray:
    """``q_previous`` of ``previous`` as a configuration of ``robot`` (same joint names).

    The same base pose and the same joint positions, clamped into the new model's limits.
    """
    import pinocchio as pin
    base = pin.XYZQUATToSE3(np.asarray(q_previous[:7], dtype=float)).homogeneous
    joints = np.clip(np.asarray(previous.joint_positions(q_previous), dtype=float),
                     robot.joint_position_lower, robot.joint_position_upper)
    return np.array(robot.configuration_from_joints(base, joints), dtype=float)


def _limiter(robot: Any) -> Any:
    from bcr_hop_planner.robot.safety import OutputLimiter
    return OutputLimiter(robot)


def _hold_sample(reference: StartState, q: np.ndarray) -> PlanSample:
    """A 'settled' sample at the reference state (used only before any IK succeeded)."""
    from bcr_hop_planner.planning.sample import sole_transform
    left: FootPose = reference.left_foot
    right: FootPose = reference.right_foot
    com = reference.com.position_in_world
    mid = 0.5 * (left.position_in_world + right.position_in_world)
    return PlanSample(
        t=0.0, phase='settled', com_position_in_world=com, com_velocity_in_world=np.zeros(3),
        com_acceleration_in_world=np.zeros(3), zmp_in_world=mid,
        transform_left_sole_to_world=sole_transform(left.position_in_world, left.yaw),
        transform_right_sole_to_world=sole_transform(right.position_in_world, right.yaw),
        left_in_contact=True, right_in_contact=True, trunk_yaw=0.5 * (left.yaw + right.yaw),
        weight_trunk_attitude=1.0, weight_angular_momentum=0.0,
        support_polygon_in_world=np.zeros((0, 2)))
