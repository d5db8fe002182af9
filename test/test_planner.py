"""plan_hop / HopPlan.sample / plan_sequence / standing_sample: the planner's properties."""

from __future__ import annotations

import math
import warnings

from fixtures import moving_start, paper_example, unreachable_scenarios, varied_scenarios
import numpy as np
import pytest

from bcr_hop_planner.planning import hop_setup
from bcr_hop_planner.planning.config import ComState, FootGeometry, HopGoal, HopParams, StartState
from bcr_hop_planner.planning.config import standing_start
from bcr_hop_planner.exceptions import BcrError, ConfigError, InfeasibleGoal
from bcr_hop_planner.planning.horizontal import polygon_margin
from bcr_hop_planner.planning.planner import plan_hop, plan_sequence, standing_sample
from bcr_hop_planner.planning.rkg import rkg_integrate
from bcr_hop_planner.planning.sample import PHASES
from bcr_hop_planner.planning.vertical import force_lower_bound

PARAMS = HopParams()
VARIED = varied_scenarios()


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


@pytest.fixture(scope='module')
def varied_plans():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        return [(s, plan_hop(s.start, s.goal)) for s in VARIED]


def test_there_are_at_least_20_varied_scenarios_of_every_kind():
    names = ' '.join(s.name for s in VARIED)
    assert len(VARIED) >= 20
    for kind in ('forward', 'backward', 'left', 'right', 'diagonal', 'in_place', 'moving',
                 'step_up', 'step_down', 'turn'):
        assert kind in names


def test_paper_example_ends_within_2mm_in_default_mode():
    example = paper_example()
    report = plan_hop(example.start, example.goal).report
    assert abs(report.end_error_corrected[0]) < 0.002
    assert abs(report.end_error_rkg[0]) > abs(report.end_error_corrected[0])
    assert report.min_fz_margin >= 0.0
    assert report.min_zmp_margin >= PARAMS.zmp_margin - 1e-9


def test_every_varied_goal_ends_within_2mm_with_the_zmp_inside(varied_plans):
    used_qp = 0
    for scenario, plan in varied_plans:
        report = plan.report
        assert math.hypot(*report.end_error_corrected) < 0.002, scenario.name
        assert math.hypot(*report.end_velocity_error_corrected) < 0.05, scenario.name
        assert report.min_zmp_margin >= PARAMS.zmp_margin - 1e-9, scenario.name
        assert report.min_fz_margin >= 0.0, scenario.name
        used_qp += report.used_qp
        desired = scenario.goal.landing_midpoint_in_world + scenario.goal.com_end_offset
        assert plan.end_state.position_in_world[:2] == pytest.approx(desired, abs=0.002)
    assert used_qp >= 1  # at least one goal needs the constrained correction


def test_zmp_is_inside_the_sampled_support_polygon_on_a_dense_grid(varied_plans):
    for scenario, plan in varied_plans[::3]:
        for t in np.linspace(0.0, plan.duration, 401):
            sample = plan.sample(t)
            if sample.zmp_in_world is None:
                assert sample.phase == 'flight'
                assert sample.support_polygon_in_world.shape == (0, 2)
                continue
            margin = polygon_margin(sample.support_polygon_in_world, sample.zmp_in_world[:2])
            assert margin >= PARAMS.zmp_margin - 1e-9, (scenario.name, t)


def test_position_and_velocity_are_continuous_at_liftoff_and_landing(varied_plans):
    for _scenario, plan in varied_plans:
        p = plan.params
        for edge in (p.T1, p.T2):
            a = plan.sample(edge - 1e-10)
            b = plan.sample(edge + 1e-10)
            assert np.max(np.abs(a.com_position_in_world - b.com_position_in_world)) < 1e-9
            assert np.max(np.abs(a.com_velocity_in_world - b.com_velocity_in_world)) < 1e-8
            assert a.phase != b.phase


def test_start_state_is_met_including_a_moving_start(varied_plans):
    for scenario, plan in varied_plans:
        sample = plan.sample(0.0)
        assert sample.com_position_in_world == pytest.approx(
            scenario.start.com.position_in_world, abs=1e-12)
        assert sample.com_velocity_in_world == pytest.approx(
            scenario.start.com.velocity_in_world, abs=1e-12)


def test_flight_is_ballistic():
    example = paper_example()
    plan = plan_hop(example.start, example.goal)
    p = plan.params
    lift = plan.sample(p.T1)
    for t in np.linspace(p.T1 + 1e-3, p.T2 - 1e-3, 9):
        sample = plan.sample(t)
        dt = t - p.T1
        expected = (lift.com_position_in_world + lift.com_velocity_in_world * dt
                    + 0.5 * np.array([0.0, 0.0, -p.gravity]) * dt * dt)
        assert sample.com_position_in_world == pytest.approx(expected, abs=1e-12)
        assert sample.com_acceleration_in_world == pytest.approx([0.0, 0.0, -p.gravity])
        assert not sample.left_in_contact and not sample.right_in_contact


def reintegrated_landing_com(plan) -> np.ndarray:
    """COM (x, y) at T from the plan's start state, integrated independently of the planner.

    x'' = w^2(t) (x - x_zmp(t)) in support, w^2 = max(0, (z'' + g) / (z - z_ground)) from the
    plan's sampled z(t), z''(t) and ZMP (the ground cannot pull), x'' = 0 in flight; scipy's
    DOP853 (order 8, adaptive) with tight tolerances instead of the planner's fixed-step RKG,
    one solve per phase so that no step straddles lift-off or landing.
    """
    from scipy.integrate import solve_ivp

    p = plan.params
    vertical = plan.vertical

    def support(ground):
        def rhs(t, y):
            z, _, az = vertical.evaluate(t)
            w2 = max(0.0, (az + p.gravity) / (z - ground))
            zmp = plan.zmp_xy(t)
            return [y[2], y[3], w2 * (y[0] - zmp[0]), w2 * (y[1] - zmp[1])]
        return rhs

    def flight(t, y):
        return [y[2], y[3], 0.0, 0.0]

    com = plan.start.com
    y = np.r_[com.position_in_world[:2], com.velocity_in_world[:2]]
    for rhs, t0, t1 in ((support(vertical.ground_takeoff), 0.0, p.T1), (flight, p.T1, p.T2),
                        (support(vertical.ground_landing), p.T2, p.T)):
        solution = solve_ivp(rhs, (t0, t1), y, method='DOP853', rtol=1e-11, atol=1e-13)
        assert solution.success, solution.message
        y = solution.y[:, -1]
    return y[:2]


def test_every_varied_goal_lands_within_2mm_by_an_independent_reintegration(varied_plans):
    errors = {}
    for scenario, plan in varied_plans:
        desired = scenario.goal.landing_midpoint_in_world + scenario.goal.com_end_offset
        errors[scenario.name] = float(np.linalg.norm(reintegrated_landing_com(plan) - desired))
    assert len(errors) == len(VARIED) >= 20
    worst = max(errors, key=errors.get)
    # README: "25 varied goals ... all within 2 mm (worst 0.16 mm)"
    assert errors[worst] < 0.002, (worst, errors)


def test_executed_trajectory_solves_eq4_with_the_time_varying_w2():
    example = paper_example()
    plan = plan_hop(example.start, example.goal)
    p = plan.params
    vertical = plan.vertical
    for t0, t1, ground in ((0.0, p.T1, vertical.ground_takeoff),
                           (p.T2, p.T, vertical.ground_landing)):
        def rhs(t, y, ground=ground):
            z, _, az = vertical.evaluate(t)
            w2 = (az + p.gravity) / (z - ground)
            zmp = plan.zmp_xy(t)[0]
            return np.array([y[1], w2 * (y[0] - zmp)])
        start = plan.sample(t0)
        y0 = np.array([start.com_position_in_world[0], start.com_velocity_in_world[0]])
        n = p.rkg_steps_per_phase
        same_steps = rkg_integrate(rhs, np.linspace(t0, t1, n + 1), y0)[-1]
        fine = rkg_integrate(rhs, np.linspace(t0, t1, 8 * n + 1), y0)[-1]
        end = plan.sample(t1)
        end_xv = (end.com_position_in_world[0], end.com_velocity_in_world[0])
        assert end_xv == pytest.approx(tuple(same_steps), abs=1e-12)  # the same Gill steps
        assert end_xv == pytest.approx(tuple(fine), abs=1e-7)  # and accurate
    # and the sampled acceleration is eq. 4, consistent with finite differences
    eps = 1e-5
    for t in (0.05, 0.15, 0.35, 0.45):
        a = plan.sample(t)
        vp = plan.sample(t + eps).com_velocity_in_world
        vm = plan.sample(t - eps).com_velocity_in_world
        fd = (vp - vm) / (2 * eps)
        assert fd == pytest.approx(a.com_acceleration_in_world, abs=2e-3)


def test_rkg_with_constant_w_reproduces_the_closed_form_plan(monkeypatch):
    # replace w^2(t) by the BCR's own constant omega^2 (take-off first, then landing)
    omegas2 = [9.8 / 0.26, 9.8 / PARAMS.zT]

    def constant(coeffs, h, n, ground, g):
        return np.full(2 * n + 1, omegas2.pop(0))

    monkeypatch.setattr(hop_setup, 'w2_half', constant)
    example = paper_example()
    report = plan_hop(example.start, example.goal,
                      HopParams(landing_correction=False)).report
    assert report.w0 ** 2 == pytest.approx(9.8 / 0.26)
    assert report.end_error_rkg[0] == pytest.approx(report.end_error_plan[0], abs=1e-9)


def test_landing_correction_reports_before_and_after():
    example = paper_example()
    off = plan_hop(example.start, example.goal, HopParams(landing_correction=False)).report
    on = plan_hop(example.start, example.goal).report
    assert off.end_error_rkg == pytest.approx(on.end_error_rkg)
    assert off.end_error_corrected == pytest.approx(off.end_error_rkg)
    assert abs(on.end_error_corrected[0]) < 1e-9
    assert on.correction_iterations == 1


def test_default_profile_never_pulls_on_any_varied_goal(varied_plans):
    for scenario, plan in varied_plans:
        p = plan.params
        t = np.concatenate([np.linspace(0.0, p.T1, 801), np.linspace(p.T2, p.T, 801)])
        u = np.array([plan.sample(v).com_acceleration_in_world[2] for v in t]) + p.gravity
        az0 = scenario.start.com.acceleration_in_world[2]
        assert np.all(u >= force_lower_bound(t, p, az0 + p.gravity) - 1e-6), scenario.name


def test_paper_mode_reports_pulling_instead_of_raising():
    example = paper_example()
    report = plan_hop(example.start, example.goal,
                      HopParams(vertical_mode='paper', zmp_mode='closed_form')).report
    assert report.min_fz_margin < -10.0
    assert report.xZ0[0] < 0.0 < report.xZT[0]


def test_backward_hop_is_the_mirror_of_the_forward_hop():
    start = standing_start()
    forward = plan_hop(start, HopGoal(np.array([0.04, 0.0])))
    backward = plan_hop(start, HopGoal(np.array([-0.04, 0.0])))
    mirror = np.array([-1.0, 1.0, 1.0])
    for t in np.linspace(0.0, 0.5, 26):
        f, b = forward.sample(t), backward.sample(t)
        assert b.com_position_in_world == pytest.approx(mirror * f.com_position_in_world,
                                                        abs=1e-12)
        assert b.com_velocity_in_world == pytest.approx(mirror * f.com_velocity_in_world,
                                                        abs=1e-11)
    for name in ('xZ0', 'xZT', 'xT', 'end_error_rkg'):
        assert getattr(backward.report, name)[0] == pytest.approx(
            -getattr(forward.report, name)[0], abs=1e-12)


def test_x_and_y_axes_are_symmetric_and_left_mirrors_right():
    start = standing_start()
    left = plan_hop(start, HopGoal(np.array([0.0, 0.03])))
    right = plan_hop(start, HopGoal(np.array([0.0, -0.03])))
    forward = plan_hop(start, HopGoal(np.array([0.03, 0.0])))
    # same omega and beta on both axes: the relaxed values per metre of hop are identical
    assert left.report.xZT[1] == pytest.approx(forward.report.xZT[0], abs=1e-12)
    assert left.report.end_error_rkg[1] == pytest.approx(forward.report.end_error_rkg[0],
                                                         abs=1e-12)
    for t in np.linspace(0.0, 0.5, 11):
        a, b = left.sample(t), right.sample(t)
        assert b.com_position_in_world[1] == pytest.approx(-a.com_position_in_world[1],
                                                           abs=1e-12)
        assert a.transform_left_sole_to_world[1, 3] == pytest.approx(
            -b.transform_right_sole_to_world[1, 3], abs=1e-12)


def test_plan_sequence_chains_each_hop_from_where_the_previous_ended():
    goals = [HopGoal(np.array([0.04, 0.0])), HopGoal(np.array([0.06, 0.03]), yaw=0.2),
             HopGoal(np.array([0.06, 0.03]), yaw=0.2), HopGoal(np.array([0.02, 0.0]))]
    plans = plan_sequence(standing_start(), goals)
    assert len(plans) == 4
    for before, after in zip(plans, plans[1:]):
        assert after.start is before.end_start_state
        end = before.sample(before.duration)
        begin = after.sample(0.0)
        assert begin.com_position_in_world == pytest.approx(end.com_position_in_world,
                                                            abs=1e-12)
        assert begin.com_velocity_in_world == pytest.approx(end.com_velocity_in_world,
                                                            abs=1e-12)
        assert np.allclose(begin.transform_left_sole_to_world,
                           end.transform_left_sole_to_world)
    for plan, goal in zip(plans, goals):
        assert math.hypot(*plan.report.end_error_corrected) < 0.002
        assert plan.end_feet[0].yaw == goal.yaw


def test_hop_onto_a_3cm_step_and_back_down():
    up, down = plan_sequence(standing_start(), [
        HopGoal(np.array([0.05, 0.0]), ground_height=0.03),
        HopGoal(np.array([0.1, 0.0]), ground_height=0.0)])
    p = up.params
    assert up.end_state.position_in_world[2] == pytest.approx(0.03 + p.zT, abs=1e-10)
    assert down.end_state.position_in_world[2] == pytest.approx(p.zT, abs=1e-10)
    assert up.sample(p.T1).com_position_in_world[2] == pytest.approx(p.z1, abs=1e-12)
    assert up.sample(p.T2).com_position_in_world[2] == pytest.approx(0.03 + p.z2, abs=1e-10)
    for plan, high in ((up, 0.03), (down, 0.03)):
        mid = plan.sample(0.5 * (p.T1 + p.T2))
        assert mid.transform_left_sole_to_world[2, 3] == pytest.approx(high + p.lift_height)
        assert plan.report.min_fz_margin >= 0.0
        assert math.hypot(*plan.report.end_error_corrected) < 0.002
        assert plan.report.min_zmp_margin >= p.zmp_margin - 1e-9
    assert up.sample(0.45).zmp_in_world[2] == pytest.approx(0.03)
    assert down.sample(0.1).zmp_in_world[2] == pytest.approx(0.03)


def test_sample_fills_every_field_per_phase():
    example = paper_example()
    plan = plan_hop(example.start, HopGoal(np.array([0.05, 0.02]), yaw=0.3))
    p = plan.params
    expected = {0.0: 'takeoff_support', 0.2: 'takeoff_support', 0.25: 'flight',
                0.3: 'landing_support', 0.5: 'landing_support', 0.7: 'settled'}
    for t, phase in expected.items():
        s = plan.sample(t)
        assert s.phase == phase and s.phase in PHASES
        assert s.t == t
        assert s.transform_left_sole_to_world.shape == (4, 4)
        assert 0.0 <= s.weight_trunk_attitude <= 1.0
        assert 0.0 <= s.weight_angular_momentum <= 1.0
        for array in (s.com_position_in_world, s.com_velocity_in_world,
                      s.com_acceleration_in_world, s.transform_right_sole_to_world):
            assert np.all(np.isfinite(array))
        if phase == 'flight':
            assert s.zmp_in_world is None and s.support_polygon_in_world.shape == (0, 2)
        else:
            assert s.zmp_in_world.shape == (3,) and s.left_in_contact and s.right_in_contact
            assert s.support_polygon_in_world.shape[1] == 2
    # eq. 24-25 (without 1/(m l^2))
    assert plan.sample(0.0).weight_trunk_attitude == 1.0
    assert plan.sample(0.1).weight_trunk_attitude == pytest.approx(0.5)
    assert plan.sample(0.1).weight_angular_momentum == pytest.approx(0.5)
    assert plan.sample(0.25).weight_trunk_attitude == 0.0
    assert plan.sample(0.25).weight_angular_momentum == 1.0
    assert plan.sample(0.4).weight_trunk_attitude == pytest.approx(0.5)
    assert plan.sample(0.4).weight_angular_momentum == pytest.approx(0.5)
    # trunk yaw runs smoothly from the start yaw to the goal yaw
    yaws = [plan.sample(t).trunk_yaw for t in np.linspace(0.0, p.T, 51)]
    assert yaws[0] == pytest.approx(0.0) and yaws[-1] == pytest.approx(0.3)
    assert np.all(np.diff(yaws) >= -1e-12)
    # the soles land on the goal footprints
    left, right = plan.end_feet
    end = plan.sample(p.T)
    assert np.allclose(end.transform_left_sole_to_world[:3, 3], left.position_in_world)
    assert math.atan2(end.transform_left_sole_to_world[1, 0],
                      end.transform_left_sole_to_world[0, 0]) == pytest.approx(0.3)
    # settled: the end position held at rest
    settled = plan.sample(10.0)
    assert settled.com_position_in_world == pytest.approx(plan.end_state.position_in_world)
    assert np.all(settled.com_velocity_in_world == 0.0)
    # samples are read-only
    with pytest.raises(ValueError):
        end.com_position_in_world[0] = 1.0


def test_end_state_and_next_start_match_the_last_sample():
    example = paper_example()
    plan = plan_hop(example.start, example.goal)
    end = plan.sample(plan.duration)
    assert plan.end_state.position_in_world == pytest.approx(end.com_position_in_world)
    assert plan.end_state.velocity_in_world == pytest.approx(end.com_velocity_in_world)
    assert isinstance(plan.end_start_state, StartState)
    assert plan.end_start_state.left_foot is plan.end_feet[0]


@pytest.mark.parametrize('t', [-0.01, math.nan, math.inf, 'soon'])
def test_bad_sample_times_raise_config_error(t):
    example = paper_example()
    plan = plan_hop(example.start, example.goal)
    with pytest.raises(ConfigError, match='t='):
        plan.sample(t)
    with pytest.raises(ConfigError, match='t='):
        standing_sample(example.start, t)


def test_standing_sample_holds_the_start_at_rest():
    start = moving_start((0.1, 0.0, 0.0), midpoint=(0.2, 0.1), yaw=0.3)
    s = standing_sample(start, 1.5)
    assert s.phase == 'settled' and s.t == 1.5
    assert s.com_position_in_world == pytest.approx(start.com.position_in_world)
    assert np.all(s.com_velocity_in_world == 0.0)
    assert s.zmp_in_world == pytest.approx([*start.com.position_in_world[:2], 0.0])
    assert s.trunk_yaw == pytest.approx(0.3)
    assert s.weight_trunk_attitude == 1.0 and s.weight_angular_momentum == 0.0
    assert s.left_in_contact and s.right_in_contact
    assert polygon_margin(s.support_polygon_in_world, s.zmp_in_world[:2]) > 0.0


@pytest.mark.parametrize('goal, condition', [
    (HopGoal(np.array([0.3, 0.0])), 'max_hop_distance'),
    (HopGoal(np.array([0.0, 0.0]), yaw=1.2), 'max_yaw_change'),
    (HopGoal(np.array([0.03, 0.0]), ground_height=0.08), 'max_ground_change'),
])
def test_goals_beyond_the_reach_limits_raise_naming_the_limit(goal, condition):
    with pytest.raises(InfeasibleGoal) as info:
        plan_hop(standing_start(), goal)
    assert info.value.condition == condition
    assert condition in str(info.value)
    assert info.value.amount > 0.0


def test_unreachable_goals_raise_instead_of_planning_outside_the_feet():
    for scenario in unreachable_scenarios():
        with pytest.raises(InfeasibleGoal) as info:
            plan_hop(scenario.start, scenario.goal, HopParams(timing='fixed'))
        assert info.value.condition in ('end_tolerance', 'end_velocity_tolerance',
                                        'max_hop_distance'), scenario.name
        assert info.value.amount > 0.0


def test_wrong_types_and_impossible_vertical_goals_raise_bcr_errors():
    start = standing_start()
    with pytest.raises(ConfigError, match='goal'):
        plan_hop(start, (0.05, 0.0))
    with pytest.raises(ConfigError, match='params'):
        plan_hop(start, HopGoal(np.zeros(2)), params={'T1': 0.2})
    with pytest.raises(BcrError):
        plan_hop(start, HopGoal(np.zeros(2)), HopParams(fz_margin=40.0))
    pulling = StartState(ComState(np.array([0.0, 0.0, 0.26]), np.zeros(3),
                                  np.array([0.0, 0.0, -20.0])), start.left_foot,
                         start.right_foot)
    with pytest.raises(InfeasibleGoal, match='az0=-20.0'):
        plan_hop(pulling, HopGoal(np.zeros(2)))


def test_random_goals_never_emit_nan_or_warnings():
    rng = np.random.default_rng(7)
    feet = FootGeometry()
    for _ in range(40):
        start = moving_start(rng.normal(scale=[0.1, 0.1, 0.05]),
                             position_offset=rng.normal(scale=[0.01, 0.01, 0.005]))
        goal = HopGoal(rng.uniform(-0.12, 0.12, size=2), yaw=rng.uniform(-0.6, 0.6),
                       ground_height=rng.uniform(-0.03, 0.03))
        params = HopParams(zmp_mode=rng.choice(['constrained', 'closed_form']),
                           vertical_mode=rng.choice(['default', 'paper']))
        try:
            plan = plan_hop(start, goal, params, feet)
        except BcrError as exn:
            assert str(exn)
            continue
        for t in np.linspace(0.0, 0.6, 13):
            s = plan.sample(t)
            assert np.all(np.isfinite(s.com_position_in_world))
            assert np.all(np.isfinite(s.com_acceleration_in_world))


def test_a_plan_depends_only_on_its_inputs_not_on_earlier_plans():
    start = standing_start()
    goal = HopGoal(np.array([0.075, 0.04]))  # the constrained correction QP is active
    first = plan_hop(start, goal)
    assert first.report.used_qp
    for x in (0.02, -0.075, 0.06):
        plan_hop(start, HopGoal(np.array([x, -0.04])), force_qp=True)
    again = plan_hop(start, goal)
    assert again.report == first.report
    assert np.array_equal(again.sample(0.37).com_position_in_world,
                          first.sample(0.37).com_position_in_world)


def test_measured_soles_a_fraction_of_a_mm_apart_in_height_plan_from_their_mean_ground():
    from bcr_hop_planner.planning.config import ComState, FootPose, StartState
    from bcr_hop_planner.planning.planner import TAKEOFF_GROUND_TOLERANCE

    base = standing_start()
    left = FootPose(base.left_foot.position_in_world + [0.0, 0.0, 2.7e-5], 0.0)
    start = StartState(ComState(base.com.position_in_world), left, base.right_foot)
    plan = plan_hop(start, HopGoal(np.array([0.03, 0.0]), ground_height=1.35e-5))
    assert abs(plan.report.end_error_corrected[0]) < 0.002
    high = FootPose(base.left_foot.position_in_world + [0.0, 0.0, 2 * TAKEOFF_GROUND_TOLERANCE],
                    0.0)
    with pytest.raises(InfeasibleGoal, match='one ground level'):
        plan_hop(StartState(ComState(base.com.position_in_world), high, base.right_foot),
                 HopGoal(np.array([0.03, 0.0])))
