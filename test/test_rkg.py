"""Runge-Kutta-Gill: fourth-order convergence, and the step-matrix form equals the plain method."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcr_hop_planner.planning.rkg import gill_prefix_maps, rkg_integrate, support_phase_maps


def _w2(t):
    return 40.0 + 30.0 * np.sin(7.0 * t)


def _e(t):
    return np.exp(-9.0 * t)


def _rhs(p, r):
    def f(t, y):
        zmp = p * (1.0 - _e(t)) + r * _e(t)
        return np.array([y[1], _w2(t) * (y[0] - zmp)])
    return f


def test_gill_coefficients_give_fourth_order_on_an_exact_solution():
    # y' = lambda y; error ratio per halving ~ 2^4
    errors = []
    for n in (10, 20, 40, 80):
        t = np.linspace(0.0, 1.0, n + 1)
        y = rkg_integrate(lambda _t, y: -2.0 * y, t, np.array([1.0]))
        errors.append(abs(y[-1, 0] - math.exp(-2.0)))
    ratios = [errors[k] / errors[k + 1] for k in range(3)]
    assert all(14.0 < r < 18.0 for r in ratios), ratios


def test_fourth_order_convergence_on_eq4_with_time_varying_w2():
    reference = rkg_integrate(_rhs(0.05, -0.03), np.linspace(0.0, 0.2, 3201),
                              np.array([0.0, 0.1]))[-1]
    errors = []
    for n in (10, 20, 40, 80):
        y = rkg_integrate(_rhs(0.05, -0.03), np.linspace(0.0, 0.2, n + 1),
                          np.array([0.0, 0.1]))[-1]
        errors.append(np.max(np.abs(y - reference)))
    ratios = [errors[k] / errors[k + 1] for k in range(3)]
    assert all(13.0 < r < 19.0 for r in ratios), ratios


def test_step_matrices_reproduce_the_plain_method_for_any_initial_state():
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 0.2, 51)
    maps = support_phase_maps(t, _w2, _e)
    assert maps.shape == (51, 4, 4)
    assert np.allclose(maps[0], np.eye(4))
    for _ in range(5):
        x0, v0, p, r = rng.normal(size=4)
        plain = rkg_integrate(_rhs(p, r), t, np.array([x0, v0]))
        via_maps = maps[:, :2] @ np.array([x0, v0, p, r])
        assert np.allclose(via_maps, plain, atol=1e-12)


def test_batched_phases_equal_separate_calls():
    n = 32
    half1 = np.linspace(30.0, 60.0, 2 * n + 1)
    half3 = np.linspace(10.0, 50.0, 2 * n + 1)
    e1 = np.exp(-np.linspace(0.0, 2.0, 2 * n + 1))
    e3 = np.exp(-np.linspace(0.0, 1.0, 2 * n + 1))
    both = gill_prefix_maps(np.array([0.01, 0.02]), np.stack([half1, half3]),
                            np.stack([e1, e3]))
    assert np.allclose(both[0], gill_prefix_maps(0.01, half1, e1), atol=1e-14)
    assert np.allclose(both[1], gill_prefix_maps(0.02, half3, e3), atol=1e-14)


def test_constant_zmp_is_an_equilibrium():
    maps = support_phase_maps(np.linspace(0.0, 0.2, 41), _w2, _e)
    # x = p = r: the COM stays on the ZMP
    assert maps[-1, :2] @ np.array([0.03, 0.0, 0.03, 0.03]) == pytest.approx([0.03, 0.0],
                                                                              abs=1e-14)


def test_prefix_products_match_a_sequential_loop_for_any_step_count():
    rng = np.random.default_rng(1)
    for n in (1, 2, 3, 7, 10, 37, 100, 101):
        w2 = rng.uniform(10.0, 80.0, size=2 * n + 1)
        e = rng.uniform(0.0, 1.0, size=2 * n + 1)
        maps = gill_prefix_maps(0.01, w2, e)
        single = [gill_prefix_maps(0.01, w2[2 * k:2 * k + 3], e[2 * k:2 * k + 3])[1]
                  for k in range(n)]
        product = np.eye(4)
        for k in range(n):
            product = single[k] @ product
            assert np.allclose(maps[k + 1], product, atol=1e-12), (n, k)
