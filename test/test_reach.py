"""Auto timing and reach: far goals planned with the paper's guarantees, near goals unchanged."""

from __future__ import annotations

import dataclasses
import io
import json
import math
from contextlib import redirect_stdout
import warnings

from fixtures import varied_scenarios
import numpy as np
import pytest

from bcr_hop_planner.cli.main import main
from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning import timing
from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams, StartState
from bcr_hop_planner.planning.config import FootGeometry, standing_start
from bcr_hop_planner.planning.horizontal import polygon_margin
from bcr_hop_planner.planning.planner import plan_hop

#: The planner's reach: up to the leg (robot.hop_bounds); the node's default max_hop_distance
#: (0.06 m) is what the shipped robot executes in MuJoCo.
PARAMS = HopParams(max_hop_distance=0.28)


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


def moving(velocity_xy) -> StartState:
    rest = standing_start()
    com = ComState(rest.com.position_in_world, np.array([*velocity_xy, 0.0]))
    return StartState(com, rest.left_foot, rest.right_foot)


def on_ray(angle_deg: float, distance: float) -> HopGoal:
    a = math.radians(angle_deg)
    return HopGoal(distance * np.array([math.cos(a), math.sin(a)]))


def assert_guarantees(plan, params: HopParams = PARAMS) -> None:
    """ZMP inside the support, no pulling, landing within tolerance, timing within bounds."""
    p = plan.params
    for t in np.linspace(0.0, p.T, 1201):
        sample = plan.sample(float(t))
        if sample.zmp_in_world is not None:
            margin = polygon_margin(sample.support_polygon_in_world, sample.zmp_in_world[:2])
            assert margin >= params.zmp_margin - 1e-9, (t, margin)
            assert sample.com_acceleration_in_world[2] + p.gravity >= -1e-9, t
    assert plan.report.min_fz_margin >= 0.0
    assert math.hypot(*plan.report.end_error_corrected) <= params.end_tolerance
    assert math.hypot(*plan.report.end_velocity_error_corrected) \
        <= params.end_velocity_tolerance
    assert params.T1 - 1e-12 <= p.T1 <= max(params.T1, params.max_takeoff_duration) + 1e-12
    assert params.T2 - params.T1 - 1e-12 <= p.T2 - p.T1 \
        <= max(params.T2 - params.T1, timing.max_flight_time(params)) + 1e-12
    assert params.T - params.T2 - 1e-12 <= p.T - p.T2 \
        <= max(params.T - params.T2, params.max_landing_duration) + 1e-12


@pytest.mark.parametrize('angle', [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0])
def test_from_rest_the_planner_reaches_15_cm_in_every_direction(angle):
    plan = plan_hop(standing_start(), on_ray(angle, 0.15), PARAMS)
    assert_guarantees(plan)
    timing.check_bounds(plan, PARAMS)


@pytest.mark.parametrize('x', [0.20, 0.25, -0.25])
def test_farther_goals_get_a_longer_timing_within_the_bounds(x):
    plan = plan_hop(standing_start(), HopGoal(np.array([x, 0.0])), PARAMS)
    assert plan.params.T > PARAMS.T
    assert_guarantees(plan)
    timing.check_bounds(plan, PARAMS)


@pytest.mark.parametrize('velocity_angle', [0.0, 90.0, 180.0, 270.0])
def test_from_a_start_moving_at_0_2_m_s_the_planner_reaches_5_cm_in_any_direction(
        velocity_angle):
    a = math.radians(velocity_angle)
    start = moving(0.2 * np.array([math.cos(a), math.sin(a)]))
    for goal_angle in range(0, 360, 45):
        for distance in (0.0, 0.05):
            plan = plan_hop(start, on_ray(goal_angle, distance), PARAMS)
            assert_guarantees(plan)


def test_the_issue_goals_from_0_2_m_s_backward_are_planned():
    start = moving((-0.2, 0.0))
    for x in (0.0, 0.05, 0.10):
        with pytest.raises(InfeasibleGoal):
            plan_hop(start, HopGoal(np.array([x, 0.0])),
                     dataclasses.replace(PARAMS, timing='fixed'))
        assert_guarantees(plan_hop(start, HopGoal(np.array([x, 0.0])), PARAMS))


def test_a_goal_the_given_timing_reaches_gets_the_fixed_plan_bit_for_bit():
    fixed = dataclasses.replace(PARAMS, timing='fixed')
    for scenario in varied_scenarios():
        a = plan_hop(scenario.start, scenario.goal, PARAMS)
        b = plan_hop(scenario.start, scenario.goal, fixed)
        assert a.params == dataclasses.replace(b.params, timing='auto'), scenario.name
        for t in np.linspace(0.0, a.duration + 0.05, 97):
            sa, sb = a.sample(float(t)), b.sample(float(t))
            assert np.array_equal(sa.com_position_in_world, sb.com_position_in_world)
            assert np.array_equal(sa.com_acceleration_in_world, sb.com_acceleration_in_world)
            assert (sa.zmp_in_world is None) == (sb.zmp_in_world is None)
            if sa.zmp_in_world is not None:
                assert np.array_equal(sa.zmp_in_world, sb.zmp_in_world)
        assert a.report == b.report, scenario.name


def test_fixed_timing_keeps_the_reach_of_the_paper_timing():
    fixed = dataclasses.replace(PARAMS, timing='fixed')
    rest = standing_start()
    plan_hop(rest, HopGoal(np.array([0.075, 0.0])), fixed)
    for goal in (np.array([0.09, 0.0]), np.array([-0.09, 0.0]), np.array([0.0, 0.13])):
        with pytest.raises(InfeasibleGoal) as info:
            plan_hop(rest, HopGoal(goal), fixed)
        assert info.value.condition in ('end_tolerance', 'end_velocity_tolerance')
        assert "timing='auto'" in str(info.value)
        assert info.value.nearest_landing is None


def test_the_chosen_timing_is_the_shortest_of_the_family_to_its_resolution():
    goal = HopGoal(np.array([0.25, 0.0]))
    start = standing_start()
    plan = plan_hop(start, goal, PARAMS)
    family = [timing.timing_at(PARAMS, k / 2 ** timing.BISECTION_STEPS)
              for k in range(2 ** timing.BISECTION_STEPS + 1)]
    index = next(k for k, p in enumerate(family) if math.isclose(p.T, plan.params.T))
    assert index > 0
    for shorter in family[:index]:
        with pytest.raises(InfeasibleGoal):
            plan_hop(start, goal, dataclasses.replace(shorter, timing='fixed'))


def test_a_rejected_goal_names_the_nearest_reachable_landing_point():
    """Its time (~35 ms median) is measured by benchmarks/bench_plan.py, not asserted here."""
    start = moving((-0.2, 0.0))
    goal = HopGoal(np.array([0.27, 0.0]))
    with pytest.raises(InfeasibleGoal) as info:
        plan_hop(start, goal, PARAMS)
    nearest = info.value.nearest_landing
    assert nearest is not None and 0.15 < nearest[0] < 0.27 and nearest[1] == 0.0
    assert 'nearest reachable landing point' in str(info.value)
    assert_guarantees(plan_hop(start, HopGoal(np.array(nearest)), PARAMS))
    with pytest.raises(InfeasibleGoal) as info:
        plan_hop(standing_start(), HopGoal(np.array([0.6, 0.0])), PARAMS)
    assert info.value.condition == 'max_hop_distance'
    assert info.value.nearest_landing[0] == pytest.approx(PARAMS.max_hop_distance, abs=3e-3)
    with pytest.raises(InfeasibleGoal) as info:
        plan_hop(standing_start(), HopGoal(np.zeros(2), yaw=1.2), PARAMS)
    assert info.value.condition == 'max_yaw_change' and info.value.nearest_landing is None


def test_the_bounds_are_derived_from_the_shipped_robot():
    from bcr_hop_planner.robot.hop_bounds import hop_bounds
    from bcr_hop_planner.robot.model import default_robot

    derived = hop_bounds(default_robot(), com_height=PARAMS.z1, gravity=PARAMS.gravity)
    for name, value in derived.items():
        assert getattr(PARAMS, name) == pytest.approx(value, abs=0.02), name
    assert HopParams(**derived).max_com_height > PARAMS.z2


def test_reach_command_prints_the_reach_as_json(tmp_path):
    figure = tmp_path / 'reach.png'
    out = io.StringIO()
    with redirect_stdout(out):
        code = main(['reach', '--json', '--start-velocity=-0.2,0', '--plot', str(figure)])
    assert code == 0
    report = json.loads(out.getvalue())
    rest, moving_start = report['from_rest'], report['from_moving_start']
    for name in ('forward', 'backward', 'left', 'right'):
        assert rest[name] >= 0.15, name
    for name in ('forward', 'backward', 'left', 'right', 'forward_left', 'backward_right'):
        assert moving_start[name] >= 0.05, name
    assert moving_start['start_velocity'] == [-0.2, 0.0]
    assert moving_start['forward'] < moving_start['backward']
    assert figure.stat().st_size > 10000


def test_reach_command_with_fixed_timing_shows_the_paper_timing_reach():
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(['reach', '--timing', 'fixed']) == 0
    text = out.getvalue()
    assert 'timing=fixed' in text
    forward = float(next(line for line in text.splitlines()
                         if line.startswith('forward ')).split()[1])
    assert 0.07 <= forward < 0.09


def test_auto_timing_needs_the_constrained_mode_and_leaves_the_others_alone():
    goal = HopGoal(np.array([0.12, 0.0]))
    plan = plan_hop(standing_start(), goal, dataclasses.replace(PARAMS, zmp_mode='closed_form'))
    assert plan.params.T == PARAMS.T
    assert FootGeometry() == plan.feet
