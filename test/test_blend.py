"""A hop planned from a COM estimate starts its samples on the old reference (planning.blend)."""

from __future__ import annotations

import dataclasses

from fixtures import varied_scenarios
import numpy as np
import pytest

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.blend import ReferenceBlend
from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.horizontal import polygon_margin
from bcr_hop_planner.planning.planner import plan_hop

DT = 0.002
GOAL = HopGoal(np.array([0.05, 0.0]))


def offset_reference(start, dp, dv):
    """The reference the robot was commanded to: ``start.com`` + (dp, dv)."""
    return ComState(start.com.position_in_world + np.asarray(dp),
                    start.com.velocity_in_world + np.asarray(dv))


def com_series(plan, t_end, dt=DT):
    ts = np.arange(0.0, t_end, dt)
    samples = [plan.sample(t) for t in ts]
    return ts, samples


def test_the_samples_start_on_the_reference_and_end_on_the_plan():
    start = standing_start()
    reference = offset_reference(start, [0.0005, -0.0003, 0.0002], [0.03, -0.02, 0.03])
    blended = plan_hop(start, GOAL, reference=reference)
    plain = plan_hop(start, GOAL)
    s0 = blended.sample(0.0)
    np.testing.assert_allclose(s0.com_position_in_world, reference.position_in_world,
                               atol=1e-15)
    np.testing.assert_allclose(s0.com_velocity_in_world, reference.velocity_in_world,
                               atol=1e-15)
    tau = blended.reference_blend.duration_s
    assert 0.0 < tau <= blended.params.T1
    for t in (tau, tau + DT, 0.25, 0.45, 0.6):  # from tau on: the BCR plan from the estimate
        a, b = blended.sample(t), plain.sample(t)
        assert np.array_equal(a.com_position_in_world, b.com_position_in_world)
        assert np.array_equal(a.com_velocity_in_world, b.com_velocity_in_world)
    assert np.array_equal(blended.end_state.position_in_world,
                          plain.end_state.position_in_world)


def test_position_velocity_and_acceleration_are_consistent_and_bounded():
    start = standing_start()
    dv = np.array([0.03, 0.02, 0.03])
    reference = offset_reference(start, [0.0, 0.0, 0.0002], dv)
    plan = plan_hop(start, GOAL, reference=reference)
    plain = plan_hop(start, GOAL)
    tau = plan.reference_blend.duration_s
    h = 1e-6

    def offset(t):  # the blend's part of the sample: e, e', e''
        a, b = plan.sample(t), plain.sample(t)
        return (a.com_position_in_world - b.com_position_in_world,
                a.com_velocity_in_world - b.com_velocity_in_world,
                a.com_acceleration_in_world - b.com_acceleration_in_world)

    for t in np.linspace(h, tau + 0.01, 40):
        (e_minus, de_minus, _), (_, de, dde), (e_plus, de_plus, _) = (
            offset(t - h), offset(t), offset(t + h))
        np.testing.assert_allclose(de, (e_plus - e_minus) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(dde, (de_plus - de_minus) / (2 * h), atol=1e-5)
    # bounded: e'' = dv / tau * f(s), f(s) = 2 sigma'(s) + s sigma''(s) = -60 s^2 (1 - s) (2 - 3 s)
    # plus the dp term dp sigma''(s) / tau^2 (max |sigma''| = 10 / sqrt(3)); max |f| = 4.62
    s_grid = np.linspace(0.0, 1.0, 10001)
    f_max = np.abs(60.0 * s_grid ** 2 * (1.0 - s_grid) * (2.0 - 3.0 * s_grid)).max()
    extra = max(np.abs(plan.sample(t).com_acceleration_in_world
                       - plain.sample(t).com_acceleration_in_world).max()
                for t in np.arange(0.0, tau, DT))
    assert extra <= np.abs(dv).max() * f_max / tau + 0.0002 * (10.0 / np.sqrt(3.0)) / tau ** 2


def test_the_blended_zmp_is_the_lipm_zmp_of_the_blended_com_and_stays_in_the_soles():
    start = standing_start()
    reference = offset_reference(start, [0.0, 0.0, 0.0], [0.02, 0.01, 0.0])
    plan = plan_hop(start, GOAL, reference=reference)
    g = plan.params.gravity
    for t in np.arange(0.0, plan.reference_blend.duration_s, DT):
        s = plan.sample(t)
        c, a, z = s.com_position_in_world, s.com_acceleration_in_world, s.zmp_in_world
        w2 = (a[2] + g) / (c[2] - z[2])
        np.testing.assert_allclose(a[:2], w2 * (c[:2] - z[:2]), atol=1e-9)
        assert polygon_margin(s.support_polygon_in_world, z[:2]) >= 0.0


def test_a_larger_offset_lengthens_the_blend_up_to_t1():
    start = standing_start()
    small = plan_hop(start, GOAL, reference=offset_reference(start, [0, 0, 0], [0.005, 0, 0]))
    large = plan_hop(start, GOAL, reference=offset_reference(start, [0, 0, 0], [0.045, 0, 0]))
    assert small.reference_blend.duration_s == pytest.approx(HopParams().reference_blend)
    assert large.reference_blend.duration_s > small.reference_blend.duration_s
    assert large.reference_blend.duration_s <= HopParams().T1


@pytest.mark.parametrize('dp, dv', [([0.0011, 0.0, 0.0], [0.0, 0.0, 0.0]),
                                    ([0.0, 0.0, 0.0], [0.0, 0.051, 0.0])])
def test_a_real_deviation_is_not_blended_the_reference_steps_onto_the_estimate(dp, dv):
    """Beyond reference_blend_max_offset (1 mm) / _max_velocity (0.05 m/s): a push, the feet."""
    start = standing_start()
    plan = plan_hop(start, GOAL, reference=offset_reference(start, dp, dv))
    assert plan.reference_blend is None and plan.reference is not None
    plain = plan_hop(start, GOAL)
    assert np.array_equal(plan.sample(0.0).com_position_in_world,
                          plain.sample(0.0).com_position_in_world)


@pytest.mark.parametrize('name', ['reference_equal', 'blend_off'])
def test_no_offset_or_no_blend_time_gives_the_plain_plan(name):
    start = standing_start()
    if name == 'reference_equal':
        plan = plan_hop(start, GOAL, reference=start.com)
    else:
        params = dataclasses.replace(HopParams(), reference_blend=0.0)
        plan = plan_hop(start, GOAL, params,
                        reference=offset_reference(start, [0.001, 0, 0], [0.03, 0, 0]))
    plain = plan_hop(start, GOAL, plan.params)
    assert plan.reference_blend is None
    for t in np.arange(0.0, 0.5, 0.01):
        assert np.array_equal(plan.sample(t).com_position_in_world,
                              plain.sample(t).com_position_in_world)


def test_every_varied_scenario_starts_continuous_from_a_perturbed_reference():
    """Position and velocity continuous at t = 0, the acceleration bounded, ZMP in the soles."""
    for scenario in varied_scenarios()[:10]:
        start, goal = scenario.start, scenario.goal
        reference = offset_reference(start, [0.0005, -0.0005, 0.0003], [0.02, -0.02, 0.02])
        plan = plan_hop(start, goal, reference=reference)
        ts, samples = com_series(plan, plan.params.T1)
        np.testing.assert_allclose(samples[0].com_position_in_world,
                                   reference.position_in_world, atol=1e-12)
        positions = np.array([s.com_position_in_world for s in samples])
        acceleration = np.diff(positions, 2, axis=0) / DT ** 2
        assert np.abs(acceleration).max() < 60.0, scenario  # the plan's own z'' + blend
        for s in samples:
            assert polygon_margin(s.support_polygon_in_world, s.zmp_in_world[:2]) > -1e-9


def test_bad_blend_inputs_are_refused():
    with pytest.raises(ConfigError, match='reference_blend'):
        HopParams(reference_blend=-0.1)
    with pytest.raises(ConfigError, match='reference_blend_max_velocity'):
        HopParams(reference_blend_max_velocity=-1.0)
    with pytest.raises(ConfigError, match='duration_s'):
        ReferenceBlend(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ConfigError, match='reference must be a ComState'):
        plan_hop(standing_start(), GOAL, reference=np.zeros(3))
