"""The lookahead chain: the tracking of coming ticks, computed ahead and used only if exact.

The IK and the output limiter of a tick depend only on the tick time, the plan (or the
standing hold) in effect, and the previous tick's IK and published configurations; inside a
hop in flight none of them can change. This module owns that chain:

- :func:`coming_segments` says what the coming ticks track (:class:`LookaheadSegment` s: the
  hop in flight, the launched next hop once its plan is ready, the standing hold after them),
  from the state of a :class:`~bcr_hop_planner.control.sequencer.HopSequencer`;
- :class:`LookaheadRequest` names the ticks to compute (times [s], segments, the robot's
  serial, ``dt`` [s], whether the limiter runs, the configurations the chain starts from [m,
  quaternion xyzw, rad]); it holds no reference to the controller's mutable state, so it can
  be computed anywhere (another thread, or the child process of
  :mod:`bcr_hop_planner.control.lookahead`);
- :func:`compute_lookahead` computes it into ``TrackedTick`` entries with the very function the
  tick uses (:func:`~bcr_hop_planner.control.tracking.compute_tracking`);
- :class:`LookaheadBuffer` keeps the entries that continue the chain and gives the tick its
  entry only when all its inputs are the ones the tick would use (same segment, robot, rate
  and limiter; configurations equal bit for bit), so the outputs are bit-identical with or
  without the lookahead; entries left over by a cancel, a robot switch or a failed plan are
  dropped.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence

import numpy as np

from bcr_hop_planner.control.interface import TIME_EPSILON_S
from bcr_hop_planner.control.sequencer import HopSequencer, NextHop, standing_hold_sample
from bcr_hop_planner.control.tracking import (compute_tracking, same_configuration, Tracker,
                                              TrackedTick)
from bcr_hop_planner.planning.config import FootGeometry, StartState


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
        inputs: A hop's ``plan_from_inputs`` arguments (start, goal, params, feet,
            reference, foothold shift), or None.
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
        ik_velocity: The IK's joint velocity at that tick [rad/s].
    """

    times: tuple[float, ...]
    segments: tuple[LookaheadSegment, ...]
    robot_serial: int
    dt: float
    limited: bool
    q_ik: np.ndarray
    q: np.ndarray
    ik_velocity: np.ndarray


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
    entries: list[TrackedTick] = []
    chain_ik, chain_q, chain_v = request.q_ik, request.q, request.ik_velocity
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
                      else standing_hold_sample(segment.reference, segment.feet))
            entry = compute_tracking(t, key, sample, solver, limiter, robot, chain_ik,
                                     chain_q, request.dt, request.robot_serial, chain_v)
        except Exception:  # noqa: BLE001 - the tick itself will compute and report it
            break
        entries.append(entry)
        chain_ik, chain_q, chain_v = entry.q_ik, entry.q, entry.ik_velocity
        if should_stop is not None and should_stop():
            break
    return entries


def coming_segments(hops: HopSequencer, key: tuple, inputs_waiting: bool,
                    unplanned: bool = False) -> tuple:
    """The segments of the coming ticks, from the segment ``key`` of the chain's last tick.

    Args:
        hops: The controller's hops.
        key: ``TrackedTick.key`` of the chain's last tick (or the tick's own segment key).
        inputs_waiting: Goals are queued or inputs wait for their stamp (then the standing
            hold after the hop in flight may not come).
        unplanned: Also name the launched next hop before its plan is ready.

    Returns:
        ``LookaheadSegment`` s: each after the first starts at the tick where the one
        before ends. Empty when the coming ticks are not known.
    """
    if key[0] == 'idle':  # the standing hold: until a launched hop starts
        if (hops.plan is not None or key[1] != hops.reference_serial
                or key[2] != hops.feet or hops.pending_feet is not None):
            return ()
        upcoming = hops.next
        if upcoming is None:
            return (LookaheadSegment(key[1], None, None, hops.reference, hops.feet),)
        if upcoming.start_t is None:
            return ()
        hold = LookaheadSegment(key[1], None, None, hops.reference, hops.feet,
                                until=upcoming.start_t)
        segment = _next_segment(upcoming, None, unplanned)
        return (hold,) if segment is None else (hold, segment)
    serial = key[1]
    if hops.plan is not None and serial == hops.plan_serial:
        segments = [LookaheadSegment(serial, hops.plan_t0, hops.plan)]
    elif hops.next is not None and serial == hops.next.serial:
        segment = _next_segment(hops.next, key[2], unplanned)
        return () if segment is None else (segment,)
    else:
        return ()
    plan = hops.plan
    upcoming = hops.next
    if upcoming is not None:
        segment = (_next_segment(upcoming, None, unplanned)
                   if upcoming.start_t is None else None)
        if segment is not None:
            segments.append(segment)
    elif not inputs_waiting and hops.pending_feet is None:
        segments.append(LookaheadSegment(serial, None, None, plan.end_start_state, hops.feet))
    return tuple(segments)


def _next_segment(upcoming: NextHop, t0: Optional[float],
                  unplanned: bool) -> Optional[LookaheadSegment]:
    if _ready(upcoming.result):
        plan, exn, _ = upcoming.result.result()
        if exn is None and plan is not None:
            return LookaheadSegment(upcoming.serial, t0, plan)
        return None
    if unplanned and upcoming.inputs is not None:
        return LookaheadSegment(upcoming.serial, t0, inputs=upcoming.inputs)
    return None


def _ready(future: Any) -> bool:
    """Whether a plan future (``result()``; maybe ``done()``) can be read without waiting."""
    done = getattr(future, 'done', None)
    return True if done is None else bool(done())


class LookaheadBuffer:
    """The entries computed ahead that continue a controller's chain, and their use."""

    def __init__(self) -> None:
        # Instance attributes
        self._entries: deque[TrackedTick] = deque()
        self.hits = 0  # ticks whose tracking came from an entry

    @property
    def depth(self) -> int:
        """Ticks ahead whose tracking is already computed."""
        return len(self._entries)

    def request(self, times: Sequence[float], last_t: float, hops: HopSequencer,
                tracker: Tracker, inputs_waiting: bool, dt: float,
                unplanned: bool = False) -> Optional[LookaheadRequest]:
        """What to compute for the ticks at ``times`` [s] after the last one computed.

        Args:
            times: Controller times of the coming ticks, increasing [s].
            last_t: Time of the controller's last tick [s].
            hops: The controller's hops.
            tracker: The controller's tracking (the chain's start when nothing is ahead).
            inputs_waiting: See :func:`coming_segments`.
            dt: Control period [s].
            unplanned: See :func:`coming_segments`.

        Returns:
            The request, or None when there is nothing to compute.
        """
        if self._entries:
            tail = self._entries[-1]
            t_last, q_ik, q_pub, key = tail.t, tail.q_ik, tail.q, tail.key
            ik_velocity = tail.ik_velocity
        else:
            t_last, q_ik, q_pub = last_t, tracker.q_ik, tracker.q
            ik_velocity = tracker.ik_velocity
            key = hops.segment_key()
        times = tuple(float(t) for t in times if t > t_last)
        if not times or tracker.pending_robot is not None:
            return None
        segments = coming_segments(hops, key, inputs_waiting, unplanned)
        if not segments:
            return None
        return LookaheadRequest(times=times, segments=segments,
                                robot_serial=tracker.robot_serial, dt=dt,
                                limited=tracker.limiter is not None, q_ik=q_ik, q=q_pub,
                                ik_velocity=ik_velocity)

    def add(self, entries: Sequence[Any], last_t: float, tracker: Tracker) -> int:
        """Keep the entries that continue the chain; how many.

        Entries for ticks already run (at or before ``last_t`` [s]) are skipped; the rest are
        kept if the first of them starts from the state the tracker (or the last entry kept)
        is in.
        """
        entries = [entry for entry in entries if entry.t > last_t]
        if self._entries:
            entries = [entry for entry in entries if entry.t > self._entries[-1].t]
        if not entries:
            return 0
        first = entries[0]
        if self._entries:
            tail = self._entries[-1]
            chained = (same_configuration(first.q_ik_in, tail.q_ik)
                       and same_configuration(first.q_in, tail.q)
                       and same_configuration(first.ik_velocity_in, tail.ik_velocity))
        else:
            chained = (same_configuration(first.q_ik_in, tracker.q_ik)
                       and same_configuration(first.q_in, tracker.q)
                       and same_configuration(first.ik_velocity_in, tracker.ik_velocity))
        if not chained or first.robot_serial != tracker.robot_serial:
            return 0
        self._entries.extend(entries)
        return len(entries)

    def take(self, t: float, key: tuple, tracker: Tracker, dt: float) -> Optional[TrackedTick]:
        """The entry of the tick at ``t`` [s] if it is valid (else drop them all).

        Valid: it tracks the segment ``key`` from the tracker's chain with its robot and
        limiter, at the period ``dt`` [s].
        """
        ahead = self._entries
        while ahead and ahead[0].t < t:
            ahead.popleft()
        if not ahead or ahead[0].t != t:
            return None
        entry = ahead[0]
        if entry.key == key and tracker.continues(entry) and entry.dt == dt:
            self.hits += 1
            return ahead.popleft()
        ahead.clear()
        return None
