"""Auto timing (``HopParams.timing='auto'``): the planner chooses T1, T2, T for a far goal.

:func:`~bcr_hop_planner.planning.planner.plan_hop` first plans with the given timing, exactly as
with ``timing='fixed'``; a goal that plan reaches gets that plan, bit for bit. Otherwise
:func:`plan_auto` searches a one-parameter family of timings, from the given one
(``lam = 0``) to the robot's bounds (``lam = 1``), all three durations growing together::

    T1(lam)      = T1 + lam (max_takeoff_duration - T1)
    T2 - T1(lam) = tf + lam (tf_max - tf)          tf_max: flight of apex max_flight_apex
    T - T2(lam)  = h3 + lam (max_landing_duration - h3)

(a duration already beyond its bound stays as given). Every candidate is planned with free ZMP
targets (:mod:`bcr_hop_planner.planning.targets`) and must keep the COM between
``min_com_height`` and ``max_com_height`` in support, and within ``max_com_offset`` of the feet
midpoint at lift-off and at landing. The search plans ``lam = 0`` (the given timing with free
targets, on the given timing's setup), then bisects ``BISECTION_STEPS`` times over the family
``lam = k / 2**BISECTION_STEPS`` with the QP-free reach test only
(:func:`~bcr_hop_planner.planning.targets.reach_gap`, :func:`proved_out_of_reach`), and plans
the first timing the test does not rule out, then the next ones until one lands. The test is
a necessary condition, so under the bisection's assumption (a longer timing reaches at least
as far) this is the timing a bisection with full plans finds: the shortest feasible T of the
family to within ``1 / 2**BISECTION_STEPS`` of its span, about 0.12 s for the defaults. Every
returned plan is a full plan, with the planner's guarantees (ZMP inside the feet, no pulling,
landing within ``end_tolerance``). A far goal costs one setup per tested timing (~0.6 ms) and
usually one free-target plan.

A goal that no candidate reaches is rejected with the nearest reachable landing point on the
ray from the take-off midpoint to the goal (:func:`nearest_reachable`, a bisection with the
``lam = 1`` timing as the test: :func:`reachable`, the reach test, then the full plan).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Optional

import numpy as np

from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning.config import HopGoal, HopParams, StartState
from bcr_hop_planner.planning.vertical import poly_on_grid

BISECTION_STEPS = 3
RAY_STEPS = 7  # bisection steps of the nearest reachable point (~2 mm on a 0.28 m ray)
# conditions a longer timing or free ZMP targets may cure; any other rejection stands
RETRY_CONDITIONS = frozenset({'end_tolerance', 'end_velocity_tolerance', 'diverged',
                              'zmp_margin', 'fz_margin', 'com_height'})
# conditions of a goal out of reach, whose rejection names the nearest reachable point
REACH_CONDITIONS = RETRY_CONDITIONS | {'max_hop_distance', 'squat_depth', 'leg_extension',
                                       'com_offset'}
_HEIGHT_POINTS = 200

# plan_fn(goal, params, free_targets, test=False) -> HopPlan (None with test), raising
# InfeasibleGoal
PlanFn = Callable[..., object]


def max_flight_time(params: HopParams) -> float:
    """Longest flight T2 - T1 whose COM rises at most ``max_flight_apex`` above lift-off [s].

    With ``vz1 = g tf / 2 + (z2 - z1) / tf`` (eq. 11) and a rise ``vz1^2 / (2 g)``.
    """
    g = params.gravity
    v_max = math.sqrt(2.0 * g * params.max_flight_apex)
    dz = params.z2 - params.z1
    disc = v_max * v_max - 2.0 * g * dz
    if disc <= 0.0:
        return params.T2 - params.T1
    return (v_max + math.sqrt(disc)) / g


def timing_at(params: HopParams, lam: float) -> HopParams:
    """The parameters of the family at ``lam`` in [0, 1] (see the module docstring).

    ``lam = 0`` returns ``params`` itself (its plans then share the given timing's setup).
    """
    if lam == 0.0:
        return params
    t1, tf, h3 = params.T1, params.T2 - params.T1, params.T - params.T2
    t1 += lam * max(0.0, params.max_takeoff_duration - t1)
    tf += lam * max(0.0, max_flight_time(params) - tf)
    h3 += lam * max(0.0, params.max_landing_duration - h3)
    return dataclasses.replace(params, T1=t1, T2=t1 + tf, T=t1 + tf + h3)


def check_bounds(plan, params: HopParams) -> None:
    """Raise InfeasibleGoal if the plan leaves the squat, extension or leg-reach bounds."""
    vertical = plan.vertical
    p = plan.params
    heights = np.concatenate([
        poly_on_grid(vertical.coeffs_takeoff, p.T1, _HEIGHT_POINTS, 0) - vertical.ground_takeoff,
        poly_on_grid(vertical.coeffs_landing, p.T - p.T2, _HEIGHT_POINTS, 0)
        - vertical.ground_landing])
    low, high = float(np.min(heights)), float(np.max(heights))
    if low < params.min_com_height - 1e-9:
        raise InfeasibleGoal(
            f'the COM would squat to {low:.4f} m, below min_com_height={params.min_com_height} '
            f'm', condition='squat_depth', amount=params.min_com_height - low)
    if high > params.max_com_height + 1e-9:
        raise InfeasibleGoal(
            f'the COM would rise to {high:.4f} m in support, above max_com_height='
            f'{params.max_com_height} m', condition='leg_extension',
            amount=high - params.max_com_height)
    start, end = plan.start, plan.end_feet
    mid0 = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    mid1 = 0.5 * (end[0].position_in_world[:2] + end[1].position_in_world[:2])
    offset = max(float(np.hypot(*(plan.sample(p.T1).com_position_in_world[:2] - mid0))),
                 float(np.hypot(*(plan.sample(p.T2).com_position_in_world[:2] - mid1))))
    if offset > params.max_com_offset + 1e-9:
        raise InfeasibleGoal(
            f'the COM would be {offset:.4f} m from the feet midpoint at lift-off or landing, '
            f"beyond max_com_offset={params.max_com_offset} m (the legs' reach)",
            condition='com_offset', amount=offset - params.max_com_offset)


def _candidate(plan_fn: PlanFn, goal: HopGoal, candidate: HopParams, params: HopParams):
    """The checked plan of the family member ``candidate``, or the InfeasibleGoal rejecting it."""
    try:
        plan = plan_fn(goal, candidate, True)
        check_bounds(plan, params)
    except InfeasibleGoal as exn:
        return exn
    return plan


def proved_out_of_reach(plan_fn: PlanFn, goal: HopGoal, candidate: HopParams) -> bool:
    """Whether the reach test of ``candidate`` (no QP) proves that no plan of it lands."""
    try:
        plan_fn(goal, candidate, True, test=True)
    except InfeasibleGoal:
        return True
    return False


def plan_auto(goal: HopGoal, params: HopParams, plan_fn: PlanFn, first: InfeasibleGoal):
    """The fastest plan of the timing family that reaches ``goal`` (module docstring).

    Args:
        goal: The hop goal.
        params: The given parameters (``timing='auto'``).
        plan_fn: ``plan_fn(goal, params, free_targets, test=False)`` plans one candidate
            (``test``: only its reach test, which raises when it proves the candidate out of
            reach).
        first: Why the given timing failed.

    Returns:
        The plan (its ``params`` carry the chosen T1, T2, T).

    Raises:
        InfeasibleGoal: No timing of the family reaches the goal (or ``first`` does not
            depend on the timing); the condition of the ``lam = 1`` candidate.
    """
    if first.condition not in RETRY_CONDITIONS:
        raise first
    best = _candidate(plan_fn, goal, params, params)  # lam = 0: the given timing's setup
    if not isinstance(best, InfeasibleGoal):
        return best
    steps = 2 ** BISECTION_STEPS
    family = {0: params}

    def member(k: int) -> HopParams:  # one object per k, so that its setup is reused
        if k not in family:
            family[k] = timing_at(params, k / steps)
        return family[k]

    low, high = 0, steps  # low: out of reach; high: not proved out of reach (or untested)
    while high - low > 1:
        mid = (low + high) // 2
        if proved_out_of_reach(plan_fn, goal, member(mid)):
            low = mid
        else:
            high = mid
    for k in range(high, steps + 1):  # plan from there up (the test is only necessary)
        best = _candidate(plan_fn, goal, member(k), params)
        if not isinstance(best, InfeasibleGoal):
            return best
    raise best


def takeoff_midpoint(start: StartState) -> np.ndarray:
    """Midpoint (x, y) of the take-off soles [m]."""
    return 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])


def nearest_reachable(start: StartState, goal: HopGoal, params: HopParams,
                      reachable: Callable[[HopGoal], bool]) -> Optional[np.ndarray]:
    """The farthest reachable landing midpoint on the ray from the take-off midpoint to goal.

    A bisection of ``RAY_STEPS`` steps between the take-off midpoint (or, if that is not
    reachable, the ray's quarter points) and the goal, clipped to ``max_hop_distance``.

    Args:
        start: Start state.
        goal: The rejected goal.
        params: Hop parameters.
        reachable: Whether a goal is reachable (``lam = 1`` plan).

    Returns:
        The landing midpoint (x, y) [m], or None when no tested point of the ray is
        reachable.
    """
    origin = takeoff_midpoint(start)
    ray = goal.landing_midpoint_in_world - origin
    length = float(np.hypot(*ray))
    limit = min(length, params.max_hop_distance)

    def at(fraction: float) -> HopGoal:
        direction = ray / length if length > 0.0 else np.zeros(2)
        return dataclasses.replace(goal,
                                   landing_midpoint_in_world=origin + direction * fraction * limit)

    low = next((f for f in (0.0, 0.25, 0.5, 0.75) if reachable(at(f))), None)
    if low is None:
        return None
    high = 1.0
    for _ in range(RAY_STEPS):
        mid = 0.5 * (low + high)
        if reachable(at(mid)):
            low = mid
        else:
            high = mid
    return at(low).landing_midpoint_in_world.copy()


def plan_timed(start: StartState, goal: HopGoal, params: HopParams, plan_fn: PlanFn,
               explain: bool = True):
    """Plan with the given timing, else with the fastest of the family (auto timing).

    Args:
        start: Start state.
        goal: Hop goal.
        params: Hop parameters (``timing='auto'``).
        plan_fn: ``plan_fn(goal, params, free_targets)``: one checked plan.
        explain: Name the nearest reachable landing point in a rejection.

    Raises:
        InfeasibleGoal: Out of reach with every timing of the family; for a reach condition
            (:data:`REACH_CONDITIONS`) with ``explain`` the message names the nearest
            reachable landing point, also in ``nearest_landing``.
    """
    try:
        try:
            return plan_fn(goal, params, False)
        except InfeasibleGoal as first:
            return plan_auto(goal, params, plan_fn, first)
    except InfeasibleGoal as exn:
        if not explain or exn.condition not in REACH_CONDITIONS:
            raise
        nearest = nearest_reachable(start, goal, params,
                                    lambda g: reachable(plan_fn, g, params))
        where = ('no landing point on the ray from the take-off midpoint to the goal is '
                 'reachable' if nearest is None else
                 f'nearest reachable landing point: {np.round(nearest, 4).tolist()}')
        raise InfeasibleGoal(
            f'{exn} (also with the planner choosing T1 <= {params.max_takeoff_duration} s, '
            f'T - T2 <= {params.max_landing_duration} s and a flight apex <= '
            f'{params.max_flight_apex} m; {where})', condition=exn.condition,
            amount=exn.amount, nearest_landing=None if nearest is None else
            (float(nearest[0]), float(nearest[1]))) from exn


def reachable(plan_fn: PlanFn, goal: HopGoal, params: HopParams) -> bool:
    """Whether the longest timing of the family (``lam = 1``) reaches ``goal``."""
    longest = timing_at(params, 1.0)
    if proved_out_of_reach(plan_fn, goal, longest):
        return False
    return not isinstance(_candidate(plan_fn, goal, longest, params), InfeasibleGoal)
