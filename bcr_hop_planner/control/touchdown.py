"""Contact-driven hop phases: lift-off and touchdown from the measured sole forces.

With fresh sole forces (:class:`~bcr_hop_planner.control.contact.ContactMonitor`), the hop in
flight follows the robot's contacts instead of the plan's clock
(:class:`TouchdownSwitch`, called once per tick before the hop's end is checked):

- **Lift-off.** After ``T1`` the soles must leave the ground. If both are still loaded
  ``liftoff_grace_s`` after ``T1``, the lift-off failed: the hop is ended there, the robot
  stays in support on its take-off feet (the standing hold from the measured COM), and the goal
  is rejected with reason ``'liftoff_failed'``.
- **Touchdown.** After a measured lift-off, the first tick that measures a loaded sole is the
  touchdown, before or after ``T2``: the landing support is replanned from the measured COM
  state (the fresh COM estimate, else the plan's) at that instant
  (:func:`~bcr_hop_planner.planning.landing.replan_landing`) and replaces the hop in flight
  (a new plan serial, so entries computed ahead for the old plan are not used).
- **Late touchdown.** At ``T2`` without a touchdown, the flight goes on
  (:func:`~bcr_hop_planner.planning.landing.flight_sample`: feet held at their landing poses,
  legs at their touchdown length) for at most ``max_late_s``; then the landing is replanned
  there as if touched down, and the event says so.

Without sensors, or with stale forces, nothing changes: the plan's timing rules, as before.
Each event is a short text the controller reports (``TickOutput.contact_event``).

With fresh sole forces and a fresh COM estimate, :class:`FlightCorrection` puts the flight's
COM reference on the measured parabola (:class:`~bcr_hop_planner.planning.landing.MeasuredFlight`):

- **In flight.** The first fresh estimate stamped at least ``settle_s`` after ``T1`` (so that
  the robot is off the ground and ballistic) gives the COM offset from the plan, position and
  velocity; it is blended into the flight reference over ``blend_s`` (shorter if ``T2`` is
  near), so the soles reach the ground at ``T2`` where the plan puts them.
- **Touchdown.** The soles' descent joins the body's before ``T2`` (``approach``), so they
  meet the ground at a speed and the touchdown instant no longer hinges on a fraction of a
  millimetre of sole height; the :class:`TouchdownSwitch` then lands on the measured touchdown.

The controller runs it only with fresh sole forces: on timing alone, the landing at ``T2`` would
start from the predicted parabola while the body has already hit the ground, and the reference
then lifts the soles off again (2 bounces on every demo hop in MuJoCo).
"""

from __future__ import annotations

from itertools import count
import math
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.control.contact import ContactMonitor
from bcr_hop_planner.control.interface import TIME_EPSILON_S
from bcr_hop_planner.exceptions import BcrError, ConfigError
from bcr_hop_planner.planning.config import ComState, StartState
from bcr_hop_planner.planning.landing import (
    ballistic_velocity, flight_sample, LandingReplan, MeasuredFlight, replan_landing)
from bcr_hop_planner.planning.sample import PlanSample


class LateFlight:
    """A hop whose touchdown has not come at ``T2``: the flight continued, waiting for it.

    Has the plan interface the controller uses (``sample``, ``duration``, ``end_state``, ...):
    ballistic flight from ``T2`` to ``T2 + max_late_s``, then the original landing.
    """

    def __init__(self, original: Any, max_late_s: float) -> None:
        """Wrap ``original`` (a ``HopPlan``)."""
        self.original = original
        self.params, self.start, self.goal, self.feet = (original.params, original.start,
                                                         original.goal, original.feet)
        self.end_feet = original.end_feet
        self.max_late_s = float(max_late_s)
        self.duration = original.duration + self.max_late_s
        self.end_state = original.end_state
        self.end_start_state = original.end_start_state

    def sample(self, t: float) -> PlanSample:
        """Flight until ``T2 + max_late_s``, then the original landing shifted by it."""
        p = self.params
        if t < p.T2:
            return self.original.sample(t)
        if t < p.T2 + self.max_late_s:
            return flight_sample(self.original, t)
        return self.original.sample(t - self.max_late_s)


class TouchdownSwitch:
    """Switches the hop in flight on measured lift-off and touchdown (see module docstring).

    Args:
        monitor: The sole contacts.
        serials: The controller's serial counter (a replanned hop gets a new serial).
        max_late_s: Longest wait for a touchdown after ``T2`` [s], > 0.
    """

    def __init__(self, monitor: ContactMonitor, serials: count,
                 max_late_s: float = 0.05) -> None:
        self.monitor = monitor
        self.max_late_s = float(max_late_s)
        self._serials = serials
        self._serial: Optional[int] = None  # the hop whose contacts are followed
        self._lifted = False
        self.touchdowns = 0  # hops landed on a measured touchdown
        self.late_timeouts = 0  # touchdowns assumed after max_late_s
        self.liftoff_failures = 0

    def update(self, t: float, hops: Any, estimate: Optional[ComState]) -> tuple[str, str]:
        """Follow the contacts of the hop in flight at tick ``t`` [s].

        Args:
            t: Tick time [s].
            hops: The controller's ``HopSequencer`` (its ``plan`` may be replaced).
            estimate: The fresh COM estimate of the tick, or None.

        Returns:
            ``(event, rejection)``: a text for each event of this tick ('' if none), and a
            rejection reason (``'liftoff_failed'``) when the hop was aborted.
        """
        plan = hops.plan
        if plan is None or isinstance(plan, LandingReplan):
            return '', ''
        if hops.plan_serial != self._serial:
            self._serial, self._lifted = hops.plan_serial, False
        original = plan.original if isinstance(plan, LateFlight) else plan
        p = original.params
        s = t - hops.plan_t0
        if s <= p.T1 + TIME_EPSILON_S:
            return '', ''
        fresh = self.monitor.fresh(t)
        if fresh and not self._lifted:
            if self.monitor.both_off(t):
                self._lifted = True
            elif s >= p.T1 + self.monitor.settings.liftoff_grace_s:
                return self._abort(t, hops, original, estimate)
            else:
                return '', ''
        if not fresh:
            return '', ''  # stale forces: the plan's timing rules
        if self.monitor.any_contact(t):
            return self._land(t, s, hops, original, estimate, 'measured touchdown')
        if s >= p.T2 - TIME_EPSILON_S and not isinstance(plan, LateFlight):
            self._serial = adopt_plan(hops, LateFlight(original, self.max_late_s), self._serials)
            return f'no touchdown at T2={p.T2:.3f} s: the flight goes on', ''
        if isinstance(plan, LateFlight) and s >= p.T2 + self.max_late_s - TIME_EPSILON_S:
            self.late_timeouts += 1
            return self._land(t, s, hops, original, estimate,
                              f'no touchdown {self.max_late_s:.3f} s after T2: landing assumed')
        return '', ''

    def _land(self, t: float, s: float, hops: Any, original: Any,
              estimate: Optional[ComState], why: str) -> tuple[str, str]:
        p = original.params
        if s >= p.T - TIME_EPSILON_S:
            return '', ''
        if estimate is not None:
            com = estimate
        elif s < p.T2:
            sample = original.sample(s)
            com = ComState(sample.com_position_in_world, sample.com_velocity_in_world)
        else:  # no estimate: where the reference holds the COM, falling as in the flight
            com = ComState(flight_sample(original, s).com_position_in_world,
                           ballistic_velocity(original, s))
        try:
            replan = replan_landing(original, max(s, p.T1 + 2 * TIME_EPSILON_S), com)
        except BcrError as exn:
            return f'{why} at t={s:.4f} s, landing not replanned (kept the plan): {exn}', ''
        self._serial = adopt_plan(hops, replan, self._serials)
        self.touchdowns += why == 'measured touchdown'
        limited = (f'; the soles limit the ZMP: ends {1e3 * replan.end_error_m:.1f} mm off'
                   if replan.zmp_limited else '')
        return (f'{why} at t={s:.4f} s ({1e3 * (s - p.T2):+.1f} ms from T2), landing replanned '
                f'from the {"measured" if estimate is not None else "planned"} COM, support '
                f'x{replan.stretch:g}{limited}'), ''

    def _abort(self, t: float, hops: Any, original: Any,
               estimate: Optional[ComState]) -> tuple[str, str]:
        self.liftoff_failures += 1
        start = original.start
        position = (estimate.position_in_world if estimate is not None
                    else original.sample(t - hops.plan_t0).com_position_in_world)
        hops.reference = StartState(ComState(position), start.left_foot, start.right_foot)
        hops.reference_serial = next(self._serials)
        hops.plan = None
        hops.idle_t0 = t
        self._serial = None
        return (f'no lift-off measured {self.monitor.settings.liftoff_grace_s:.3f} s after '
                f'T1={original.params.T1:.3f} s: the hop is aborted, standing on the take-off '
                f'feet'), 'liftoff_failed'


def adopt_plan(hops: Any, plan: Any, serials: count) -> int:
    """Make ``plan`` the hop in flight of ``hops`` under a new serial; return the serial."""
    hops.plan = plan
    hops.plan_serial = next(serials)
    return hops.plan_serial


class FlightCorrection:
    """The flight reference on the measured COM parabola (see the module docstring).

    Args:
        serials: The controller's serial counter (a corrected hop gets a new serial).
        settle_s: An estimate counts when stamped at least this long after ``T1`` [s], > 0.
        blend_s: Duration of the blend of the offset into the reference [s], > 0.
        max_offset_m: A measured COM farther than this from the plan is not used [m], > 0.
        approach: ``MeasuredFlight.approach``: how much of the body's descent the soles share
            at the end of the flight [-], in [0, 1].
    """

    def __init__(self, serials: count, settle_s: float = 0.01, blend_s: float = 0.02,
                 max_offset_m: float = 0.02, approach: float = 1.0) -> None:
        for name, value in (('settle_s', settle_s), ('blend_s', blend_s),
                            ('max_offset_m', max_offset_m)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0.0):
                raise ConfigError(f'FlightCorrection {name} must be a finite number > 0, got '
                                  f'{value!r}')
        if not (isinstance(approach, (int, float)) and 0.0 <= approach <= 1.0):
            raise ConfigError(f'FlightCorrection approach must be in [0, 1], got {approach!r}')
        self.settle_s = float(settle_s)
        self.blend_s = float(blend_s)
        self.max_offset_m = float(max_offset_m)
        self.approach = float(approach)
        self._serials = serials
        self.corrections = 0  # flights put on the measured parabola

    def update(self, t: float, hops: Any, estimate: Optional[ComState],
               estimate_t: float) -> str:
        """Correct the hop in flight at tick ``t`` [s]; return the event text ('' if none).

        Args:
            t: Tick time [s].
            hops: The controller's ``HopSequencer`` (its ``plan`` may be replaced).
            estimate: The fresh COM estimate of the tick, or None.
            estimate_t: Stamp of that estimate [s].
        """
        plan = hops.plan
        if plan is None or isinstance(plan, (LandingReplan, LateFlight, MeasuredFlight)):
            return ''
        p = plan.params
        s = t - hops.plan_t0
        if estimate is None or not s < p.T2:
            return ''
        s_measured = estimate_t - hops.plan_t0
        room = p.T2 - s - TIME_EPSILON_S
        if not (p.T1 + self.settle_s <= s_measured <= s + TIME_EPSILON_S) or room <= 0.0:
            return ''
        reference = plan.sample(s_measured)
        dp = np.asarray(estimate.position_in_world) - reference.com_position_in_world
        dv = np.asarray(estimate.velocity_in_world) - reference.com_velocity_in_world
        error = float(np.linalg.norm(dp))
        if not error <= self.max_offset_m:
            return ''
        corrected = MeasuredFlight(plan, s_measured, dp, dv, s, min(self.blend_s, room),
                                   self.approach)
        adopt_plan(hops, corrected, self._serials)
        self.corrections += 1
        return (f'flight measured at t={s_measured:.4f} s: COM {1e3 * dp[2]:+.2f} mm, '
                f'{dv[2]:+.3f} m/s (z) off the plan; the flight reference follows it')
