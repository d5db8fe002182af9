"""Vertical COM profiles: boundary values, C2 joins with the flight, the no-pull bound."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning.vertical import flight_velocities, force_lower_bound, plan_vertical
from bcr_hop_planner.planning.vertical import quintic_hermite, poly_eval


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


def _fd(profile, t, eps=1e-6):
    """Central finite differences of z and z' at t."""
    zp = profile.evaluate(t + eps)
    zm = profile.evaluate(t - eps)
    return (zp[0] - zm[0]) / (2 * eps), (zp[1] - zm[1]) / (2 * eps)


def test_quintic_hermite_meets_its_six_boundary_values():
    rng = np.random.default_rng(0)
    for _ in range(20):
        p0, v0, a0, p1, v1, a1 = rng.normal(size=6)
        h = rng.uniform(0.05, 1.0)
        c = quintic_hermite(p0, v0, a0, p1, v1, a1, h)
        assert np.allclose(poly_eval(c, 0.0), (p0, v0, a0), atol=1e-9)
        assert np.allclose(poly_eval(c, h), (p1, v1, a1), atol=1e-7)


def test_flight_is_ballistic_between_z1_and_z2():
    params = HopParams()
    profile = plan_vertical(0.26, 0.0, 0.0, params, 0.0, 0.0)
    vz1, vz2 = flight_velocities(0.27, 0.28, params)
    assert vz1 == pytest.approx(0.5 * 9.8 * 0.1 + 0.1)  # eq. 10-12
    for t in np.linspace(params.T1 + 1e-3, params.T2 - 1e-3, 7):
        z, vz, az = profile.evaluate(t)
        s = t - params.T1
        assert az == -params.gravity
        assert z == pytest.approx(0.27 + vz1 * s - 0.5 * 9.8 * s * s, abs=1e-12)
    assert profile.evaluate(params.T2 - 1e-12)[0] == pytest.approx(0.28, abs=1e-9)
    assert profile.evaluate(params.T2 - 1e-12)[1] == pytest.approx(vz2, abs=1e-9)


@pytest.mark.parametrize('mode', ['default', 'paper'])
def test_boundary_values_and_continuity_at_liftoff_and_landing(mode):
    rng = np.random.default_rng(1)
    for _ in range(10):
        params = HopParams(vertical_mode=mode, z1=rng.uniform(0.25, 0.29),
                           z2=rng.uniform(0.26, 0.29), zT=rng.uniform(0.25, 0.28))
        z0 = rng.uniform(0.24, 0.27)
        vz0 = rng.uniform(-0.05, 0.05)
        g0, g1 = 0.0, rng.uniform(-0.03, 0.03)
        profile = plan_vertical(z0, vz0, 0.0, params, g0, g1)
        z, vz, az = profile.evaluate(0.0)
        assert (z, vz) == pytest.approx((z0, vz0), abs=1e-12)
        if mode == 'default':
            assert az == pytest.approx(0.0, abs=1e-9)  # the measured start acceleration
        for t_edge in (params.T1, params.T2):
            left = profile.evaluate(t_edge - 1e-10)
            right = profile.evaluate(t_edge + 1e-10)
            assert abs(left[0] - right[0]) < 1e-9
            assert abs(left[1] - right[1]) < 1e-8
            # the support phases end with the flight's -g: C2 joins
            assert profile.evaluate(t_edge)[2] == pytest.approx(-params.gravity, abs=1e-7)
        assert profile.evaluate(params.T1)[0] == pytest.approx(g0 + params.z1, abs=1e-12)
        assert profile.evaluate(params.T2)[0] == pytest.approx(g1 + params.z2, abs=1e-12)
        z, vz, az = profile.evaluate(params.T)
        assert z == pytest.approx(g1 + params.zT, abs=1e-10)
        assert vz == pytest.approx(0.0, abs=1e-9)
        # finite differences agree with the analytic derivatives inside each phase
        for t in (0.05, 0.15, 0.25, 0.35, 0.45):
            dz, dvz = _fd(profile, t)
            z, vz, az = profile.evaluate(t)
            assert dz == pytest.approx(vz, abs=1e-6)
            assert dvz == pytest.approx(az, abs=1e-4)


def test_default_profile_never_pulls_and_keeps_the_margin_away_from_the_edges():
    rng = np.random.default_rng(2)
    for _ in range(25):
        params = HopParams(z1=rng.uniform(0.26, 0.28), z2=rng.uniform(0.27, 0.29),
                           zT=rng.uniform(0.25, 0.28), fz_margin=rng.uniform(0.0, 3.0))
        az0 = rng.uniform(-2.0, 2.0)
        profile = plan_vertical(rng.uniform(0.24, 0.27), rng.uniform(-0.05, 0.05), az0,
                                params, 0.0, rng.uniform(-0.03, 0.03))
        t = np.concatenate([np.linspace(0.0, params.T1, 3001),
                            np.linspace(params.T2, params.T, 3001)])
        u = np.array([profile.evaluate(v)[2] for v in t]) + params.gravity
        bound = force_lower_bound(t, params, az0 + params.gravity)
        assert np.all(u >= bound - 1e-6)
        assert np.all(u >= -1e-9)
        assert profile.min_fz_margin >= 0.0
        # "away" is outside a window of fz_window * phase duration next to T1 / T2
        away = ((t <= params.T1 * (1 - params.fz_window))
                | (t >= params.T2 + params.fz_window * (params.T - params.T2)))
        start_ramp = t < params.fz_window * params.T1  # capped by the measured start force
        assert np.all(u[away & ~start_ramp] >= params.fz_margin - 1e-6)


def test_a_large_margin_uses_the_boundary_preserving_bump():
    params = HopParams(fz_margin=6.0)
    profile = plan_vertical(0.26, 0.0, 0.0, params, 0.0, 0.0)
    assert len(profile.coeffs_takeoff) == 10
    t = np.linspace(0.0, 0.15, 500)
    u = np.array([profile.evaluate(v)[2] for v in t]) + 9.8
    assert np.all(u >= 6.0 - 1e-6)


def test_impossible_margin_raises_infeasible_goal_with_condition_and_amount():
    with pytest.raises(InfeasibleGoal) as info:
        plan_vertical(0.26, 0.0, 0.0, HopParams(fz_margin=30.0), 0.0, 0.0)
    assert info.value.condition == 'fz_margin'
    assert info.value.amount > 0.0
    assert 'fz_margin=30.0' in str(info.value)


def test_pulling_start_acceleration_raises():
    with pytest.raises(InfeasibleGoal) as info:
        plan_vertical(0.26, 0.0, -12.0, HopParams(), 0.0, 0.0)
    assert info.value.condition == 'start_acceleration'
    assert info.value.amount == pytest.approx(2.2)


def test_paper_quartic_reproduces_the_known_pulling_defect():
    params = HopParams(vertical_mode='paper')
    profile = plan_vertical(0.26, 0.0, 0.0, params, 0.0, 0.0)
    vz1 = flight_velocities(0.27, 0.28, params)[0]
    expected = 6.0 / 0.2 ** 2 * (2 * (0.27 - 0.26) - (0.0 + vz1) * 0.2)  # equations.md
    assert profile.evaluate(0.0)[2] + 9.8 == pytest.approx(expected, abs=1e-9)
    assert profile.min_fz_margin == pytest.approx(expected, abs=1e-9)
    assert profile.min_fz_margin < 0.0
    assert len(profile.coeffs_takeoff) == 5 and len(profile.coeffs_landing) == 5
