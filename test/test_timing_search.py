"""The auto-timing search: its QP-free reach test only rejects what a full plan also rejects,
near goals never run it, far goals plan few QPs, and setups are shared only by identical
inputs."""

from __future__ import annotations

import dataclasses
import math
from unittest import mock

from fixtures import moving_start, varied_scenarios
import numpy as np
import pytest

from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning import hop_setup, horizontal, planner, targets, timing
from bcr_hop_planner.planning.config import FootGeometry, HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.config import shipped_hop_params
from bcr_hop_planner.planning.planner import plan_hop
from test_reach import assert_guarantees

PARAMS = HopParams(max_hop_distance=0.28)
FEET = FootGeometry()


def _gap(start, goal, params, free_targets):
    setup = hop_setup.prepare_hop(start, goal, params, FEET)
    base, jac = targets.free_target_maps(setup.p_take[-1, :2], setup.p_land[-1, :2],
                                         setup.flight, start.com.position_in_world[:2],
                                         start.com.velocity_in_world[:2])
    return targets.reach_gap(base, jac, setup.poly_take, setup.poly_land, params.zmp_margin,
                             setup.e2, setup.target,
                             (params.end_tolerance, params.end_velocity_tolerance),
                             None if free_targets else (setup.zmp1, setup.zmp2))


def _cases():
    """Starts and goals around the reach: at rest and moving at 0.2 m/s, 0-30 cm, 8 rays."""
    rng = np.random.default_rng(7)
    cases = []
    for velocity in ((0.0, 0.0), (-0.2, 0.0), (0.0, 0.2), (0.14, -0.14)):
        start = moving_start((*velocity, 0.0))
        for _ in range(10):
            angle = rng.uniform(0.0, 2.0 * math.pi)
            distance = rng.uniform(0.0, 0.3)
            cases.append((start, HopGoal(distance * np.array([math.cos(angle),
                                                               math.sin(angle)]))))
    return cases


@pytest.mark.parametrize('free_targets', [False, True])
def test_a_timing_the_reach_test_rules_out_is_rejected_by_the_full_plan(free_targets):
    ruled_out = planned = 0
    for start, goal in _cases():
        for lam in (0.0, 0.25, 0.5, 1.0):
            candidate = dataclasses.replace(timing.timing_at(PARAMS, lam), timing='fixed')
            gap, extra, condition = _gap(start, goal, candidate, free_targets)
            try:  # timing='fixed': the plan itself never runs the reach test
                plan = planner._plan_checked(start, goal, candidate, FEET, False, free_targets)
            except InfeasibleGoal as exn:
                if gap > 0.0:
                    ruled_out += 1
                    assert exn.condition in timing.RETRY_CONDITIONS, exn
                    assert extra > 0.0 and condition in ('end_tolerance',
                                                         'end_velocity_tolerance')
                continue
            planned += 1
            assert math.hypot(*plan.report.end_error_corrected) <= PARAMS.end_tolerance
            assert gap <= 0.0, (goal, lam, gap)  # a plan that lands was never ruled out
    assert ruled_out >= 10 and planned >= 10, (ruled_out, planned)


def test_the_reach_test_is_tight_along_the_axis_of_a_far_hop():
    # 25 cm from rest: the given timing is out of reach, the test says so before any QP
    start, goal = standing_start(), HopGoal(np.array([0.25, 0.0]))
    assert _gap(start, goal, PARAMS, True)[0] > 0.0
    assert _gap(start, goal, PARAMS, False)[0] > 0.0
    # the chosen timing passes it
    plan = plan_hop(start, goal, PARAMS)
    assert _gap(start, goal, plan.params, True)[0] <= 0.0


def test_near_goals_never_fail_the_reach_test_and_keep_their_plan():
    results = []
    real = targets.out_of_reach

    def recorded(*args, **kwargs):
        results.append(real(*args, **kwargs))
        return results[-1]
    with mock.patch.object(planner, 'out_of_reach', recorded):
        for scenario in varied_scenarios():
            for params in (PARAMS, shipped_hop_params()):
                try:
                    plan = plan_hop(scenario.start, scenario.goal, params)
                except InfeasibleGoal as exn:
                    assert exn.condition == 'max_hop_distance'  # beyond the shipped 0.06 m
                    continue
                assert plan.params is params, scenario.name  # the given timing
    assert all(result is None for result in results)


def test_the_shipped_defaults_plan_near_goals_without_the_search():
    calls = []
    with mock.patch.object(timing, 'plan_auto', lambda *args: calls.append(args)):
        for scenario in varied_scenarios():
            if math.hypot(*scenario.goal.landing_midpoint_in_world) <= 0.06:
                plan_hop(scenario.start, scenario.goal, shipped_hop_params())
    assert calls == []


@pytest.mark.parametrize('start, x, max_qps', [
    (standing_start(), 0.15, 1), (standing_start(), 0.25, 1),
    (moving_start((-0.2, 0.0, 0.0)), 0.05, 1), (moving_start((-0.2, 0.0, 0.0)), 0.10, 2)])
def test_a_far_goal_solves_few_qps(start, x, max_qps):
    """The timing search plans the chosen timing and, at most, the one the test lets through.

    Counted, not timed (benchmarks/bench_plan.py measures the time): free-target QPs, and no
    OSQP at all (the given targets are ruled out before their QPs).
    """
    free_qps = []
    real = planner.correct_free_targets

    def counted(*args):
        free_qps.append(1)
        return real(*args)
    with mock.patch.object(planner, 'correct_free_targets', counted), \
            mock.patch.object(horizontal, 'new_osqp', side_effect=AssertionError('OSQP')):
        plan = plan_hop(start, HopGoal(np.array([x, 0.0])), PARAMS)
    assert len(free_qps) <= max_qps
    assert plan.report.correction_iterations == 3  # free targets
    assert_guarantees(plan)


def test_the_search_picks_the_timing_of_a_full_plan_bisection():
    """Bisecting the family with full plans (the search before the reach test) gives the same
    timing (the test only skips plans it proves to fail)."""
    steps = 2 ** timing.BISECTION_STEPS
    fixed = dataclasses.replace(PARAMS, timing='fixed')

    def feasible(start, goal, k):  # timing='fixed': no reach test inside the plan
        candidate = dataclasses.replace(timing.timing_at(PARAMS, k / steps), timing='fixed')
        try:
            planner._check_reach(start, goal, candidate)
            timing.check_bounds(planner._plan_checked(start, goal, candidate, FEET, False, True),
                                PARAMS)
        except InfeasibleGoal:
            return False
        return True
    for start, goal in _cases():
        try:
            plan = plan_hop(start, goal, PARAMS, explain=False)
        except InfeasibleGoal:
            plan = None
        try:
            planner._check_reach(start, goal, fixed)
            given = planner._plan_checked(start, goal, fixed, FEET, False, False)
        except InfeasibleGoal:
            given = None
        if given is not None:
            assert plan.report == given.report
            continue
        expected = 0 if feasible(start, goal, 0) else None
        low, high = 0, steps
        while expected != 0 and high - low > 1:
            mid = (low + high) // 2
            if feasible(start, goal, mid):
                expected, high = mid, mid
            else:
                low = mid
        if expected is None and feasible(start, goal, steps):
            expected = steps
        if expected is None:
            assert plan is None, goal
        else:
            assert plan is not None, (goal, expected)
            assert plan.params.T == timing.timing_at(PARAMS, expected / steps).T, goal


def test_a_setup_is_reused_only_for_the_same_goal_and_params_objects():
    start, goal = standing_start(), HopGoal(np.array([0.1, 0.0]))
    cache = hop_setup.SetupCache(start, FEET)
    first = cache.get(goal, PARAMS)
    assert cache.get(goal, PARAMS) is first
    equal = dataclasses.replace(PARAMS)
    assert equal == PARAMS and cache.get(goal, equal) is not first
    other = timing.timing_at(PARAMS, 0.5)
    again = cache.get(goal, other)
    assert again.system.T == other.T and again is not first
    assert cache.get(goal, PARAMS) is first  # still cached
    # every field equals a fresh computation (the supports shared across timings included)
    fresh = hop_setup.prepare_hop(start, goal, other, FEET)
    for field in dataclasses.fields(hop_setup.HopSetup):
        a, b = getattr(again, field.name), getattr(fresh, field.name)
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b), field.name
    assert timing.timing_at(PARAMS, 0.0) is PARAMS
