"""The bounded bump problem of the default vertical profile: the dual active set against OSQP."""

from __future__ import annotations

from unittest import mock
import warnings

import numpy as np
import pytest

from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning import vertical
from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.planning.vertical import force_lower_bound, least_squares_above
from bcr_hop_planner.planning.vertical import plan_vertical, poly_on_grid


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


def _kkt_residuals(y, target, a_mat, b, active_tol=1e-9):
    """Largest violation of primal feasibility, stationarity and dual sign at y."""
    slack = a_mat @ y - b
    active = np.flatnonzero(slack <= active_tol)
    if active.size:
        multipliers = np.linalg.lstsq(a_mat[active].T, y - target, rcond=None)[0]
        stationarity = np.max(np.abs(a_mat[active].T @ multipliers - (y - target)))
        dual_sign = max(0.0, -float(np.min(multipliers)))
    else:
        stationarity = float(np.max(np.abs(y - target)))
        dual_sign = 0.0
    return max(0.0, -float(np.min(slack))), stationarity, dual_sign


def test_the_active_set_meets_the_kkt_conditions_on_random_problems():
    rng = np.random.default_rng(42)
    constrained = 0
    for _ in range(300):
        n = int(rng.integers(1, 6))
        m = int(rng.integers(1, 60))
        a_mat = rng.normal(size=(m, n))
        feasible_point = rng.normal(size=n)
        b = a_mat @ feasible_point - rng.uniform(0.0, 1.0, m)  # feasible by construction
        target = rng.normal(scale=3.0, size=n)
        y = least_squares_above(target, a_mat, b)
        assert y is not None
        primal, stationarity, dual_sign = _kkt_residuals(y, target, a_mat, b)
        assert primal <= 1e-10
        assert stationarity <= 1e-9
        assert dual_sign <= 1e-9
        constrained += bool(np.any(a_mat @ target < b))
    assert constrained > 200  # most problems have active constraints


def test_the_active_set_returns_the_target_when_it_is_feasible():
    a_mat = np.array([[1.0, 0.0], [0.0, 1.0]])
    y = least_squares_above(np.array([2.0, 3.0]), a_mat, np.array([1.0, 1.0]))
    assert y.tolist() == [2.0, 3.0]


def test_the_active_set_projects_onto_a_corner():
    # y >= 1 and y2 >= 2 from (0, 0): the corner (1, 2), both constraints active
    y = least_squares_above(np.zeros(2), np.eye(2), np.array([1.0, 2.0]))
    assert y == pytest.approx([1.0, 2.0], abs=1e-14)
    # a redundant, nearly parallel constraint does not break it
    a_mat = np.array([[1.0, 0.0], [1.0, 1e-9], [0.0, 1.0]])
    y = least_squares_above(np.zeros(2), a_mat, np.array([1.0, 1.0, 2.0]))
    assert y == pytest.approx([1.0, 2.0], abs=1e-9)


def test_the_active_set_proves_infeasibility():
    # y >= 1 and -y >= 0
    assert least_squares_above(np.zeros(1), np.array([[1.0], [-1.0]]),
                               np.array([1.0, 0.0])) is None
    # y1 + y2 >= 1, -y1 >= 0, -y2 >= 0
    a_mat = np.array([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    assert least_squares_above(np.array([-1.0, -1.0]), a_mat, np.array([1.0, 0.0, 0.0])) \
        is None


def _random_cases(seed, count):
    """Random hops whose force bound is mostly active (margins 2-9 m/s^2)."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        t1 = rng.uniform(0.12, 0.4)
        t2 = t1 + rng.uniform(0.06, 0.15)
        params = HopParams(T1=t1, T2=t2, T=t2 + rng.uniform(0.12, 0.4),
                           z1=rng.uniform(0.25, 0.29), z2=rng.uniform(0.26, 0.29),
                           zT=rng.uniform(0.25, 0.28), fz_margin=rng.uniform(2.0, 9.0),
                           fz_window=rng.uniform(0.1, 0.5))
        yield params, (rng.uniform(0.23, 0.27), rng.uniform(-0.1, 0.1), rng.uniform(-3.0, 3.0),
                       params, 0.0, rng.uniform(-0.02, 0.02))


def _plan_with(solver, args):
    with mock.patch.object(vertical, '_bump_solve', solver):
        try:
            return plan_vertical(*args)
        except InfeasibleGoal as exn:
            return exn


def test_the_active_set_finds_the_osqp_optimum_of_the_bump_problem():
    calls = []
    solve = vertical._bump_solve

    def counted(*args):
        calls.append(args)
        return solve(*args)
    compared = 0
    for params, args in _random_cases(7, 60):
        ours = _plan_with(counted, args)
        reference = _plan_with(vertical.bump_solve_osqp, args)
        if isinstance(reference, InfeasibleGoal):
            continue  # OSQP at 1e-10 fails on some hard cases the active set solves
        assert not isinstance(ours, InfeasibleGoal), ours
        for c_ours, c_ref, h in ((ours.coeffs_takeoff, reference.coeffs_takeoff, params.T1),
                                 (ours.coeffs_landing, reference.coeffs_landing,
                                  params.T - params.T2)):
            u_ours = poly_on_grid(c_ours, h, 1000, 2)
            u_ref = poly_on_grid(c_ref, h, 1000, 2)
            assert np.max(np.abs(u_ours - u_ref)) <= 1e-8  # [m/s^2]; measured 7e-11
        compared += 1
    assert compared >= 40
    assert len(calls) >= 40  # the bound was active, so the QP ran


def test_the_bounded_profiles_meet_the_bound_on_a_fine_grid():
    for params, args in _random_cases(8, 40):
        profile = _plan_with(vertical._bump_solve, args)
        if isinstance(profile, InfeasibleGoal):
            assert profile.condition in ('fz_margin', 'com_height')
            continue
        t = np.concatenate([np.linspace(0.0, params.T1, 4001),
                            np.linspace(params.T2, params.T, 4001)])
        u = np.array([profile.evaluate(v)[2] for v in t]) + params.gravity
        assert np.all(u >= force_lower_bound(t, params, args[2] + params.gravity) - 1e-9)


def test_a_margin_of_5_keeps_the_default_hop_continuous_and_bounded():
    params = HopParams(fz_margin=5.0)
    profile = plan_vertical(0.26, 0.0, 0.0, params, 0.0, 0.0)
    for t_edge in (params.T1, params.T2):
        left = profile.evaluate(t_edge - 1e-10)
        right = profile.evaluate(t_edge + 1e-10)
        assert abs(left[0] - right[0]) < 1e-9 and abs(left[1] - right[1]) < 1e-8
        assert profile.evaluate(t_edge)[2] == pytest.approx(-params.gravity, abs=1e-7)
    assert profile.min_fz_away >= 5.0 - 1e-9
