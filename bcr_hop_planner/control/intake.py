"""Goal intake: timed goals and COM estimates, the bounded goal queue, and the rejections.

Owns what the controller has received but not yet launched (:class:`GoalIntake`): the inputs
waiting for their stamp, the goal queue, the latest COM estimate, and the record of what was
refused (counts per reason, the most recent rejections, the estimates ignored, the goals
cancelled). It reads ``goal_queue_size`` [-], ``com_state_timeout_s`` [s] and
``com_state_max_deviation_m`` [m] from its ``settings`` (the controller's, which the node may
replace between ticks). The hops themselves belong to
:class:`~bcr_hop_planner.control.sequencer.HopSequencer`, which pops the queue.

Behaviour:

- **Inputs are timed.** A goal or an estimate pushed with ``stamp_s`` is taken in at the first
  tick with ``t >= stamp_s`` (``None``: at the next tick), in the order of their stamps, then
  of their arrival. Same inputs at the same stamps give the same queue and estimates.
- **Goal queue.** Bounded by ``goal_queue_size``, counting the goals queued, the launched hop
  (not yet started) and the goals received but not yet taken in (future stamps). Overflow
  policy: *reject the newest* (the incoming goal is refused with reason ``'queue_full'`` when
  it is pushed, or when it is taken in if the queue filled meanwhile; the queued ones keep
  their order). Every rejection is counted per reason in :attr:`GoalIntake.rejection_counts`
  and the most recent ones are kept in :attr:`GoalIntake.recent_rejections`.
- **COM estimates.** An estimate not yet taken in is replaced by a newer one with the same
  stamp; at most ``MAX_PENDING_ESTIMATES`` wait. An estimate farther than
  ``com_state_max_deviation_m`` from the COM reference is implausible: it is ignored and
  counted (``com_estimates_rejected``). An estimate older than ``com_state_timeout_s`` is
  stale (:meth:`GoalIntake.estimate_state`); only a fresh one is used to plan a hop.
- **Measured sole poses** (``'left'``, ``'right'``), timed like the estimates: one farther than
  ``foot_pose_max_deviation_m`` (horizontally) from that sole's reference is implausible,
  ignored and counted (``foot_poses_rejected``); they are fresh while both are at most
  ``foot_pose_timeout_s`` old (:meth:`GoalIntake.foot_pose_state`), and only fresh ones are
  used to plan a hop.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Any, Optional, Sequence

import numpy as np

from bcr_hop_planner.control.interface import ControllerSettings, Rejection, REJECTION_REASONS
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, FootPose, HopGoal

# COM estimates stamped ahead that may wait to be taken in (more are ignored and counted).
MAX_PENDING_ESTIMATES = 64


@dataclass
class PendingInput:
    """An input received but not yet taken in (its stamp is ahead)."""

    stamp_s: Optional[float]  # None: at the next tick [s]
    seq: int  # arrival order
    kind: str  # 'goals', 'com' or 'foot'
    payload: Any  # a tuple of HopGoal, a ComState, or (side, FootPose)


class GoalIntake:
    """Timed inputs, the goal queue and the rejection record of a controller.

    Args:
        settings: The controller's settings (``recent_rejections_kept`` is read once).
    """

    def __init__(self, settings: ControllerSettings) -> None:
        # Instance attributes
        self.settings = settings
        self.rejection_counts: dict[str, int] = {reason: 0 for reason in REJECTION_REASONS}
        self.recent_rejections: deque[Rejection] = deque(maxlen=settings.recent_rejections_kept)
        self.cancelled_goals = 0
        self.com_estimates_rejected = 0
        self.queue: deque[HopGoal] = deque()  # taken in, not launched yet
        self.inputs: list[PendingInput] = []  # not taken in yet
        self.pending_goals = 0  # goals among ``inputs``
        self.estimate: Optional[ComState] = None
        self.estimate_t = -math.inf  # stamp of ``estimate`` [s]
        self._estimate_error = ''
        self.foot_poses_rejected = 0
        self.foot_poses: dict[str, Optional[FootPose]] = {'left': None, 'right': None}
        self.foot_pose_t = {'left': -math.inf, 'right': -math.inf}  # their stamps [s]
        self._foot_error = ''
        self._push_rejections: list[Rejection] = []
        self._seq = 0

    @property
    def waiting(self) -> bool:
        """Whether goals are queued or inputs wait for their stamp (the future may change)."""
        return bool(self.queue) or bool(self.inputs)

    def free_slots(self, launched: int) -> int:
        """Goals that can still be pushed (``launched``: the hops launched, not started)."""
        return self.settings.goal_queue_size - len(self.queue) - launched - self.pending_goals

    def push_goals(self, goals: Sequence[HopGoal], stamp_s: Optional[float], t: float,
                   launched: int) -> None:
        """Accept the goals that fit, in order; reject the others at ``t`` [s] at once.

        The rejections are reported by the next tick (:meth:`take_push_rejections`).
        """
        accepted = []
        free = self.free_slots(launched)
        for goal in goals:
            if not isinstance(goal, HopGoal):
                self._push_rejections.append(self.reject(
                    t, 'invalid', f'goal must be a HopGoal, got {type(goal).__name__}'))
            elif len(accepted) >= free:
                self._push_rejections.append(self.queue_full(t, goal))
            else:
                accepted.append(goal)
        if accepted:
            self.pending_goals += len(accepted)
            self._push('goals', tuple(accepted), stamp_s)

    def push_com_estimate(self, com: ComState, stamp_s: Optional[float]) -> None:
        """Keep a COM estimate until the first tick at or after ``stamp_s`` [s].

        It replaces an estimate received earlier, not yet taken in, with the same stamp (it would
        never be seen); at most ``MAX_PENDING_ESTIMATES`` wait (then the new one is ignored).
        """
        stamp_s = _stamp(stamp_s)
        self.inputs = [item for item in self.inputs
                       if not (item.kind == 'com' and item.stamp_s == stamp_s)]
        if sum(item.kind == 'com' for item in self.inputs) >= MAX_PENDING_ESTIMATES:
            self.com_estimates_rejected += 1  # like goals: the newest is refused
            self._estimate_error = (f'COM estimate ignored: {MAX_PENDING_ESTIMATES} estimates '
                                    f'stamped ahead are already waiting')
            return
        self._push('com', com, stamp_s)

    def push_foot_pose(self, side: str, pose: FootPose, stamp_s: Optional[float]) -> None:
        """Keep a measured sole pose (``side``: 'left' or 'right') until the tick of ``stamp_s``.

        It replaces one of the same sole received earlier, not yet taken in, with the same
        stamp; at most ``MAX_PENDING_ESTIMATES`` per sole wait (then the new one is ignored).

        Raises:
            ConfigError: Unknown side, or not a FootPose.
        """
        if side not in self.foot_poses:
            raise ConfigError(f"foot pose side must be 'left' or 'right', got {side!r}")
        if not isinstance(pose, FootPose):
            raise ConfigError(f'foot pose must be a FootPose, got {type(pose).__name__}')
        stamp_s = _stamp(stamp_s)
        self.inputs = [item for item in self.inputs if not (
            item.kind == 'foot' and item.payload[0] == side and item.stamp_s == stamp_s)]
        if sum(item.kind == 'foot' and item.payload[0] == side
               for item in self.inputs) >= MAX_PENDING_ESTIMATES:
            self.foot_poses_rejected += 1
            self._foot_error = (f'{side} foot pose ignored: {MAX_PENDING_ESTIMATES} poses '
                                f'stamped ahead are already waiting')
            return
        self._push('foot', (side, pose), stamp_s)

    def reject(self, t: float, reason: str, message: str,
               goal: Optional[HopGoal] = None) -> Rejection:
        """Record a rejection at ``t`` [s] (a reason not in REJECTION_REASONS: 'invalid')."""
        if reason not in self.rejection_counts:
            reason = 'invalid'
        rejection = Rejection(float(t), reason, message, goal)
        self.rejection_counts[reason] += 1
        self.recent_rejections.append(rejection)
        return rejection

    def queue_full(self, t: float, goal: HopGoal) -> Rejection:
        """Record the rejection of ``goal`` at ``t`` [s] because the queue is full."""
        return self.reject(
            t, 'queue_full', f'goal queue is full (goal_queue_size='
            f'{self.settings.goal_queue_size}); goal at '
            f'{goal.landing_midpoint_in_world.tolist()} rejected (newest dropped)', goal)

    def take_push_rejections(self) -> list[Rejection]:
        """The rejections of the goals pushed since the last call (the tick reports them)."""
        rejections = self._push_rejections
        self._push_rejections = []
        return rejections

    def take_estimate_error(self) -> str:
        """Why the last estimate (or sole pose) was ignored since the last call ('' if none)."""
        error = '; '.join(text for text in (self._estimate_error, self._foot_error) if text)
        self._estimate_error = self._foot_error = ''
        return error

    def take_due(self, t: float, reference_com_in_world: np.ndarray, launched: int,
                 rejections: list[Rejection],
                 reference_soles_in_world: Optional[dict[str, np.ndarray]] = None) -> None:
        """Take in the inputs due at ``t`` [s]: queue the goals, keep the plausible estimate.

        Args:
            t: Tick time [s].
            reference_com_in_world: The COM reference the estimates are checked against [m].
            launched: The hops launched, not started (they count against the queue).
            rejections: The tick's rejections (goals that no longer fit are added).
            reference_soles_in_world: ``{'left': xyz, 'right': xyz}``, the sole references the
                measured sole poses are checked against [m] (None: not checked).
        """
        if not self.inputs:
            return
        due = [item for item in self.inputs if item.stamp_s is None or item.stamp_s <= t]
        if not due:
            return
        self.inputs = [item for item in self.inputs
                       if not (item.stamp_s is None or item.stamp_s <= t)]
        # Order: by stamp (None = now), then arrival; deterministic for equal inputs.
        due.sort(key=lambda item: (t if item.stamp_s is None else item.stamp_s, item.seq))
        for item in due:
            if item.kind == 'com':
                self._take_estimate(t, item, reference_com_in_world)
                continue
            if item.kind == 'foot':
                self._take_foot_pose(t, item, reference_soles_in_world)
                continue
            self.pending_goals -= len(item.payload)
            for goal in item.payload:
                if len(self.queue) + launched >= self.settings.goal_queue_size:  # filled meanwhile
                    rejections.append(self.queue_full(t, goal))
                else:
                    self.queue.append(goal)

    def drop_goals(self) -> int:
        """Drop the queued goals and those not yet taken in; return how many."""
        dropped = len(self.queue) + self.pending_goals
        self.queue.clear()
        self.inputs = [item for item in self.inputs if item.kind != 'goals']
        self.pending_goals = 0
        return dropped

    def estimate_state(self, t: float) -> str:
        """'none', 'fresh' or 'stale' at time ``t`` [s]."""
        if self.estimate is None:
            return 'none'
        if t - self.estimate_t > self.settings.com_state_timeout_s:
            return 'stale'
        return 'fresh'

    def fresh_estimate(self, t: float) -> Optional[ComState]:
        """The COM estimate if it is fresh at ``t`` [s], else None."""
        return self.estimate if self.estimate_state(t) == 'fresh' else None

    def foot_pose_state(self, t: float) -> str:
        """'none' (not both soles received), 'fresh' or 'stale' at time ``t`` [s]."""
        if any(pose is None for pose in self.foot_poses.values()):
            return 'none'
        if any(t - stamp > self.settings.foot_pose_timeout_s
               for stamp in self.foot_pose_t.values()):
            return 'stale'
        return 'fresh'

    def fresh_foot_poses(self, t: float) -> Optional[tuple[FootPose, FootPose]]:
        """The measured (left, right) sole poses if both are fresh at ``t`` [s], else None."""
        if self.foot_pose_state(t) != 'fresh':
            return None
        return self.foot_poses['left'], self.foot_poses['right']

    def _push(self, kind: str, payload: Any, stamp_s: Optional[float]) -> None:
        self._seq += 1
        self.inputs.append(PendingInput(_stamp(stamp_s), self._seq, kind, payload))

    def _take_estimate(self, t: float, item: PendingInput,
                       reference_com_in_world: np.ndarray) -> None:
        estimate: ComState = item.payload
        # hypot: no overflow warning for absurd estimates (1e300 m), which are then rejected
        deviation = math.hypot(*(estimate.position_in_world - reference_com_in_world).tolist())
        if deviation > self.settings.com_state_max_deviation_m:
            self.com_estimates_rejected += 1
            self._estimate_error = (
                f'COM estimate ignored: {deviation:.3f} m from the COM reference '
                f'(> com_state_max_deviation_m={self.settings.com_state_max_deviation_m})')
            return
        self.estimate = estimate
        self.estimate_t = t if item.stamp_s is None else item.stamp_s

    def _take_foot_pose(self, t: float, item: PendingInput,
                        reference_soles_in_world: Optional[dict[str, np.ndarray]]) -> None:
        side, pose = item.payload
        if reference_soles_in_world is not None:
            offset = (pose.position_in_world[:2]
                      - np.asarray(reference_soles_in_world[side], dtype=float)[:2])
            deviation = math.hypot(*offset.tolist())
            limit = self.settings.foot_pose_max_deviation_m
            if deviation > limit:
                self.foot_poses_rejected += 1
                self._foot_error = (f'{side} foot pose ignored: {deviation:.3f} m from the '
                                    f'sole reference (> foot_pose_max_deviation_m={limit})')
                return
        self.foot_poses[side] = pose
        self.foot_pose_t[side] = t if item.stamp_s is None else item.stamp_s


def _stamp(stamp_s: Optional[float]) -> Optional[float]:
    """A stamp as a float [s]; None (the next tick) if it is None or not finite."""
    if stamp_s is not None:
        stamp_s = float(stamp_s)
        if not math.isfinite(stamp_s):
            stamp_s = None
    return stamp_s
