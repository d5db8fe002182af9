"""Force steps at lift-off and touchdown of the default vertical profile (HopParams options)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.planning.vertical import force_lower_bound, plan_landing_vertical
from bcr_hop_planner.planning.vertical import plan_vertical, poly_eval


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


def _random_hops(seed, count):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        params = HopParams(z1=rng.uniform(0.26, 0.28), z2=rng.uniform(0.27, 0.29),
                           zT=rng.uniform(0.25, 0.28), fz_margin=rng.uniform(0.0, 5.0),
                           liftoff_force=rng.uniform(0.0, 10.0),
                           touchdown_force=rng.uniform(0.0, 30.0))
        az0 = rng.uniform(-1.0, 1.0)
        yield params, (rng.uniform(0.24, 0.27), rng.uniform(-0.05, 0.05), az0, params, 0.0,
                       rng.uniform(-0.02, 0.02))


def test_the_force_steps_keep_z_and_its_velocity_continuous_and_step_the_force():
    for params, args in _random_hops(3, 25):
        profile = plan_vertical(*args)
        g = params.gravity
        for t_edge, support_side, step in ((params.T1, -1e-10, params.liftoff_force),
                                           (params.T2, +1e-10, params.touchdown_force)):
            left = profile.evaluate(t_edge - 1e-10)
            right = profile.evaluate(t_edge + 1e-10)
            assert abs(left[0] - right[0]) < 1e-9  # z is C1 through the step
            assert abs(left[1] - right[1]) < 1e-7
            support = profile.evaluate(t_edge + support_side)
            flight = profile.evaluate(t_edge - support_side)
            assert support[2] + g == pytest.approx(step, abs=1e-6)  # z'' + g on the support
            assert flight[2] == -g  # ballistic on the flight side
        # the support polynomials themselves end exactly on the step
        h3 = params.T - params.T2
        assert poly_eval(profile.coeffs_takeoff, params.T1)[2] + g == pytest.approx(
            params.liftoff_force, abs=1e-6)
        assert poly_eval(profile.coeffs_landing, 0.0)[2] + g == pytest.approx(
            params.touchdown_force, abs=1e-9)
        assert poly_eval(profile.coeffs_landing, h3)[1] == pytest.approx(0.0, abs=1e-9)


def test_the_force_steps_keep_the_force_bound_on_a_fine_grid():
    for params, args in _random_hops(4, 25):
        profile = plan_vertical(*args)
        t = np.concatenate([np.linspace(0.0, params.T1, 3001),
                            np.linspace(params.T2, params.T, 3001)])
        u = np.array([profile.evaluate(v)[2] for v in t]) + params.gravity
        assert np.all(u >= force_lower_bound(t, params, args[2] + params.gravity) - 1e-9)
        assert profile.min_fz_margin >= 0.0


def test_the_reference_legs_retract_as_the_step_after_touchdown():
    # with a step a the height error closes as a s^2 / 2 right after T2 (not c s^3 / 6)
    params = HopParams(touchdown_force=20.0)
    profile = plan_vertical(0.26, 0.0, 0.0, params, 0.0, 0.0)
    z2, vz2, _ = profile.evaluate(params.T2)
    for s in (1e-4, 2e-4, 5e-4):
        z = profile.evaluate(params.T2 + s)[0]
        ballistic = z2 + vz2 * s - 0.5 * params.gravity * s * s
        assert z - ballistic == pytest.approx(0.5 * 20.0 * s * s, rel=0.05)
    smooth = plan_vertical(0.26, 0.0, 0.0, HopParams(), 0.0, 0.0)
    s = 5e-4
    z2, vz2, _ = smooth.evaluate(params.T2)
    assert smooth.evaluate(params.T2 + s)[0] - (z2 + vz2 * s - 0.5 * 9.8 * s * s) < \
        0.05 * 0.5 * 20.0 * s * s


def test_zero_steps_are_the_c2_profile_bit_for_bit():
    args = (0.26, 0.01, 0.3, 0.0, 0.01)
    a = plan_vertical(args[0], args[1], args[2], HopParams(), args[3], args[4])
    b = plan_vertical(args[0], args[1], args[2], HopParams(liftoff_force=0.0,
                                                           touchdown_force=0.0),
                      args[3], args[4])
    assert a.coeffs_takeoff == b.coeffs_takeoff and a.coeffs_landing == b.coeffs_landing


def test_the_landing_replan_from_a_touchdown_starts_with_the_step():
    params = HopParams(touchdown_force=15.0)
    coeffs, u = plan_landing_vertical(0.283, -0.35, 0.27, 0.2, params)
    assert poly_eval(coeffs, 0.0)[2] + params.gravity == pytest.approx(15.0, abs=1e-9)
    assert u[0] == pytest.approx(15.0, abs=1e-9)
    assert np.min(u) >= 0.0


def test_a_hop_with_force_steps_plans_and_lands_on_its_goal():
    params = HopParams(liftoff_force=5.0, touchdown_force=20.0)
    plan = plan_hop(standing_start(), HopGoal(np.array([0.04, 0.0])), params)
    assert np.linalg.norm(plan.report.end_error_corrected) < params.end_tolerance
    before = plan.sample(params.T2 - 1e-9).com_acceleration_in_world[2]
    after = plan.sample(params.T2 + 1e-9).com_acceleration_in_world[2]
    assert before == pytest.approx(-params.gravity, abs=1e-9)
    assert after + params.gravity == pytest.approx(20.0, abs=1e-3)


@pytest.mark.parametrize('name', ['liftoff_force', 'touchdown_force'])
@pytest.mark.parametrize('value', [-0.1, float('nan'), 51.0])
def test_bad_force_steps_raise_config_error_naming_the_field(name, value):
    with pytest.raises(ConfigError, match=name):
        HopParams(**{name: value})
