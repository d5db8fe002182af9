"""The landing support replanned from a measured touchdown: continuity, eq. 4, soles, no pull."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.horizontal import polygon_margin
from bcr_hop_planner.planning.landing import (
    flight_sample, LandingReplan, replan_landing, SUPPORT_STRETCHES)
from bcr_hop_planner.planning.planner import plan_hop

PARAMS = HopParams()
GOALS = {
    'forward': HopGoal(np.array([0.05, 0.0])),
    'backward': HopGoal(np.array([-0.05, 0.0])),
    'lateral': HopGoal(np.array([0.0, 0.04])),
    'diagonal_turn': HopGoal(np.array([0.04, 0.03]), yaw=0.3),
    'in_place': HopGoal(np.array([0.0, 0.0])),
}


@pytest.fixture(scope='module', params=sorted(GOALS))
def plan(request):
    return plan_hop(standing_start(), GOALS[request.param], PARAMS)


def measured(plan, t, dx=(0.0, 0.0, 0.0), dv=(0.0, 0.0, 0.0)) -> ComState:
    """The COM state of the flight at t (ballistic past T2), perturbed."""
    p = plan.params
    before = plan.sample(p.T2 - 1e-9)
    s = max(t - before.t, 0.0)
    if t >= p.T2:
        position = (before.com_position_in_world + before.com_velocity_in_world * s
                    - np.array([0.0, 0.0, 0.5 * p.gravity * s * s]))
        velocity = before.com_velocity_in_world - np.array([0.0, 0.0, p.gravity * s])
    else:
        sample = plan.sample(t)
        position, velocity = sample.com_position_in_world, sample.com_velocity_in_world
    return ComState(position + np.array(dx), velocity + np.array(dv))


def test_the_planned_touchdown_reproduces_the_planned_landing(plan):
    p = plan.params
    replan = replan_landing(plan, p.T2, measured(plan, p.T2 - 1e-12))
    assert not replan.zmp_limited and replan.stretch == 1.0
    for t in np.linspace(p.T2, p.T, 21):
        a, b = plan.sample(t), replan.sample(t)
        np.testing.assert_allclose(b.com_position_in_world, a.com_position_in_world, atol=2e-5)
        np.testing.assert_allclose(b.zmp_in_world, a.zmp_in_world, atol=2e-5)
    np.testing.assert_allclose(replan.end_state.position_in_world[:2],
                               plan.end_state.position_in_world[:2], atol=1e-9)


TOUCHDOWNS = [(-0.02, (0.002, -0.002, 0.0), (0.03, -0.02, 0.0)),
              (0.0, (-0.003, 0.0, 0.001), (-0.03, 0.02, 0.0)),
              (0.02, (0.0, 0.003, -0.001), (0.0, 0.0, 0.0))]


@pytest.mark.parametrize('dt, dx, dv', TOUCHDOWNS)
def test_an_early_or_late_touchdown_starts_from_the_measured_state_and_keeps_the_promises(
        plan, dt, dx, dv):
    p = plan.params
    t_td = p.T2 + dt
    com = measured(plan, t_td, dx, dv)
    replan = replan_landing(plan, t_td, com)
    start = replan.sample(t_td)
    # continuity with the measured state at the touchdown, z'' with the flight's -g
    np.testing.assert_allclose(start.com_position_in_world, com.position_in_world, atol=1e-12)
    np.testing.assert_allclose(start.com_velocity_in_world, com.velocity_in_world, atol=1e-12)
    assert start.com_acceleration_in_world[2] == pytest.approx(-p.gravity, abs=1e-9)
    assert replan.duration == pytest.approx(t_td + replan.stretch * (p.T - p.T2))
    times = np.linspace(t_td, replan.duration, 400)
    samples = [replan.sample(t) for t in times]
    for s in samples:
        assert s.phase == 'landing_support' and s.left_in_contact and s.right_in_contact
        # the ZMP inside the landing soles, with the planner's margin
        assert polygon_margin(s.support_polygon_in_world, s.zmp_in_world[:2]) >= (
            p.zmp_margin - 1e-9)
        # no pulling: z'' + g >= 0
        assert s.com_acceleration_in_world[2] + p.gravity >= -1e-9
        # eq. 4 with the true w^2(t): the sampled acceleration is the model's
        w2 = (s.com_acceleration_in_world[2] + p.gravity) / (
            s.com_position_in_world[2] - replan.ground_height)
        np.testing.assert_allclose(s.com_acceleration_in_world[:2],
                                   w2 * (s.com_position_in_world[:2] - s.zmp_in_world[:2]),
                                   atol=1e-12)
    # the sampled velocity is the derivative of the sampled position, and the acceleration
    # that of the velocity (the integration and the interpolation agree with eq. 4)
    pos = np.array([s.com_position_in_world for s in samples])
    vel = np.array([s.com_velocity_in_world for s in samples])
    acc = np.array([s.com_acceleration_in_world for s in samples])
    dt_grid = times[1] - times[0]
    np.testing.assert_allclose(np.gradient(pos, dt_grid, axis=0)[2:-2], vel[2:-2], atol=2e-4)
    np.testing.assert_allclose(np.gradient(vel, dt_grid, axis=0)[2:-2, :2], acc[2:-2, :2],
                               atol=0.05)
    # it ends at rest on the planned end (within the planner's tolerance) unless the soles
    # limit the ZMP, which it says
    end = replan.end_state
    error = np.linalg.norm(end.position_in_world[:2] - plan.end_state.position_in_world[:2])
    assert error == pytest.approx(replan.end_error_m)
    if not replan.zmp_limited:
        assert error <= 1e-6
    assert end.position_in_world[2] == pytest.approx(replan.ground_height + p.zT, abs=1e-12)
    assert abs(end.velocity_in_world[2]) <= 1e-9


def test_a_touchdown_the_soles_cannot_absorb_stretches_the_support_then_says_so():
    plan = plan_hop(standing_start(), GOALS['forward'], PARAMS)
    p = plan.params
    t_td = p.T2 + 0.025
    mild = replan_landing(plan, t_td, measured(plan, t_td, dv=(0.02, 0.0, 0.0)))
    assert mild.stretch == 1.0 and not mild.zmp_limited and mild.end_error_m <= 1e-6
    medium = replan_landing(plan, t_td, measured(plan, t_td, dv=(0.05, 0.0, 0.0)))
    assert medium.stretch > 1.0 and not medium.zmp_limited and medium.end_error_m <= 1e-6
    com = measured(plan, t_td, dv=(0.12, 0.0, 0.0))
    hard = replan_landing(plan, t_td, com)
    assert hard.zmp_limited and 0.002 < hard.end_error_m < 0.05
    errors = [LandingReplan(plan, t_td, com, 0.0, s).end_error_m for s in SUPPORT_STRETCHES]
    assert hard.end_error_m == min(errors)


def test_a_late_touchdown_holds_the_legs_at_their_touchdown_length():
    plan = plan_hop(standing_start(), GOALS['forward'], PARAMS)
    p = plan.params
    before = plan.sample(p.T2 - 1e-9)
    at_t2 = flight_sample(plan, p.T2)
    after = flight_sample(plan, p.T2 + 0.03)
    np.testing.assert_allclose(at_t2.com_position_in_world, before.com_position_in_world,
                               atol=1e-8)
    # horizontally on at the flight velocity, vertically held at the planned landing height
    np.testing.assert_allclose(
        after.com_position_in_world[:2],
        before.com_position_in_world[:2] + before.com_velocity_in_world[:2] * 0.03, atol=1e-8)
    assert after.com_position_in_world[2] == pytest.approx(before.com_position_in_world[2],
                                                           abs=1e-8)
    assert after.phase == 'flight' and after.zmp_in_world is None
    assert not after.left_in_contact and not after.right_in_contact
    np.testing.assert_allclose(after.transform_left_sole_to_world,
                               plan.sample(p.T).transform_left_sole_to_world)


def test_a_higher_ground_at_touchdown_lifts_the_feet_and_the_end_height():
    plan = plan_hop(standing_start(), GOALS['forward'], PARAMS)
    p = plan.params
    replan = replan_landing(plan, p.T2 - 0.015, measured(plan, p.T2 - 0.015),
                            ground_height=0.01)
    sample = replan.sample(replan.duration)
    assert sample.transform_left_sole_to_world[2, 3] == pytest.approx(0.01)
    assert replan.end_state.position_in_world[2] == pytest.approx(0.01 + p.zT)


@pytest.mark.parametrize('t_td, com, ground, match', [
    (0.1, None, None, 'after lift-off'),
    (0.6, None, None, 'before the end'),
    (0.3, None, float('nan'), 'finite'),
    (0.3, ComState(np.array([0.5, 0.0, 0.28])), None, 'not this hop'),
    (0.3, None, 0.4, 'not above the ground'),
])
def test_a_touchdown_outside_the_flight_or_far_from_the_plan_is_refused(t_td, com, ground,
                                                                         match):
    plan = plan_hop(standing_start(), GOALS['forward'], PARAMS)
    com = com if com is not None else measured(plan, 0.29)
    with pytest.raises(ConfigError, match=match):
        replan_landing(plan, t_td, com, ground_height=ground)


def test_sampling_before_the_touchdown_is_the_original_plan():
    plan = plan_hop(standing_start(), GOALS['lateral'], replace(PARAMS))
    replan = replan_landing(plan, 0.29, measured(plan, 0.29))
    for t in (0.0, 0.1, 0.25, 0.289):
        a, b = plan.sample(t), replan.sample(t)
        np.testing.assert_array_equal(a.com_position_in_world, b.com_position_in_world)
