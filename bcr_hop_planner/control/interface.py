"""The controller's values: its settings (in), its tick output and rejections (out).

Owns the frozen dataclasses every part of the controller shares, and the constants of its
contract: :class:`ControllerSettings` (node-level settings: rate [Hz], timeouts [s], queue
bounds [-], plan-ahead time [s]), :class:`Rejection` (a refused goal, with its reason) and
:class:`TickOutput` (everything one tick of :class:`~bcr_hop_planner.control.controller.
HopController` produces: configuration [m, rad], velocities [m/s, rad/s], the plan sample, the
diagnostics). Plain data with validation only; no clock, no ROS. Import them from
``bcr_hop_planner.control.controller``, which re-exports them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import HopGoal
from bcr_hop_planner.planning.sample import PlanSample

# Reasons a goal can be rejected (keys of HopController.rejection_counts).
REJECTION_REASONS = ('queue_full', 'infeasible', 'invalid', 'model', 'internal',
                     'liftoff_failed')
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
        foot_pose_timeout_s: Age after which a measured sole pose is stale [s], > 0; a hop is
            planned from the measured soles only when both are fresh.
        foot_pose_max_deviation_m: A measured sole pose farther than this (horizontally) from
            the sole's reference of the tick that takes it in is implausible and ignored
            (counted in :attr:`HopController.foot_poses_rejected`) [m], > 0.
    """

    control_rate_hz: float = 500.0
    com_state_timeout_s: float = 0.1
    goal_queue_size: int = 16
    recent_rejections_kept: int = 10
    limit_output: bool = True
    com_state_max_deviation_m: float = 0.15
    plan_ahead_s: float = 0.0
    foot_pose_timeout_s: float = 0.1
    foot_pose_max_deviation_m: float = 0.05

    def __post_init__(self) -> None:
        """Validate; raise ConfigError naming the bad value."""
        for name in ('foot_pose_timeout_s', 'foot_pose_max_deviation_m'):
            value = getattr(self, name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value) or value <= 0.0):
                raise ConfigError(f'{name} must be > 0, got {name}={value!r}')
            object.__setattr__(self, name, float(value))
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
        contact_event: What the measured sole forces changed at this tick ('' if nothing):
            a touchdown and the landing replanned, a late touchdown, a failed lift-off.
        foot_pose_state: The measured sole poses: ``'none'`` (not both received),
            ``'fresh'`` or ``'stale'``.
        footholds_from: Where the current hop's take-off soles are: ``'measured'``,
            ``'reference'`` (the previous plan's landing) or ``''`` (idle before any hop).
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
    contact_event: str = ''
    foot_pose_state: str = 'none'
    footholds_from: str = ''
