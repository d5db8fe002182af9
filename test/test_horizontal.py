"""BCR for one axis: the boundary-condition system, the relaxation QP and its constrained form."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bcr_hop_planner.planning.config import FootGeometry, HopGoal, standing_start
from bcr_hop_planner.planning.feet import support_polygon
from bcr_hop_planner.planning.horizontal import axis_evaluate, bcr_system, polygon_halfplanes
from bcr_hop_planner.planning.horizontal import polish_qp, polygon_margin, relax_closed_form
from bcr_hop_planner.planning.horizontal import relax_constrained

T1, T2, T = 0.2, 0.3, 0.5
Q = (1.0, 2.0, 0.2, 0.1)


@pytest.fixture(autouse=True)
def _warnings_are_errors():
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        yield


def _random_case(rng):
    system = bcr_system(rng.uniform(5.0, 8.0), rng.uniform(5.0, 8.0), rng.uniform(0.5, 3.0),
                        T1, T2, T)
    x0, v0, xz1, xz2, xt, vt = rng.normal(scale=[0.02, 0.1, 0.02, 0.05, 0.05, 0.05])
    return system, (x0, v0, xz1, xz2, xt, vt)


def test_solution_meets_every_boundary_condition_and_is_continuous():
    rng = np.random.default_rng(0)
    for _ in range(30):
        system, (x0, v0, xz1, xz2, xt, vt) = _random_case(rng)
        eta = system.solve(x0, v0, xz1, xz2, xt, vt)
        x, v, _, zmp = axis_evaluate(system, eta, xz1, xz2, 0.0)
        assert (x, v) == pytest.approx((x0, v0), abs=1e-12)
        assert zmp == pytest.approx(eta[2], abs=1e-15)  # xZ0 is the ZMP at t = 0
        x, v, _, _ = axis_evaluate(system, eta, xz1, xz2, T)
        assert (x, v) == pytest.approx((xt, vt), abs=1e-11)
        for edge in (T1, T2):
            left = axis_evaluate(system, eta, xz1, xz2, edge - 1e-12)
            right = axis_evaluate(system, eta, xz1, xz2, edge + 1e-12)
            assert abs(left[0] - right[0]) < 1e-9
            assert abs(left[1] - right[1]) < 1e-9
        assert axis_evaluate(system, eta, xz1, xz2, T1)[:2] == pytest.approx(
            (eta[3], eta[4]), abs=1e-12)
        assert axis_evaluate(system, eta, xz1, xz2, T2)[0] == pytest.approx(
            eta[3] + eta[4] * (T2 - T1), abs=1e-12)
        # the ZMP reaches xZ2 just after landing (eq. 13)
        assert axis_evaluate(system, eta, xz1, xz2, T2)[3] == pytest.approx(xz2, abs=1e-15)


def test_analytic_solution_satisfies_eq4_by_finite_differences():
    rng = np.random.default_rng(1)
    eps = 1e-4
    for _ in range(10):
        system, (x0, v0, xz1, xz2, xt, vt) = _random_case(rng)
        eta = system.solve(x0, v0, xz1, xz2, xt, vt)
        for t, w in ((0.05, system.w0), (0.13, system.w0), (0.35, system.wT),
                     (0.46, system.wT)):
            xp = axis_evaluate(system, eta, xz1, xz2, t + eps)[0]
            xm = axis_evaluate(system, eta, xz1, xz2, t - eps)[0]
            x, _, acc, zmp = axis_evaluate(system, eta, xz1, xz2, t)
            fd = (xp - 2 * x + xm) / eps ** 2
            assert fd == pytest.approx(w * w * (x - zmp), rel=1e-5, abs=1e-5)
            assert acc == pytest.approx(w * w * (x - zmp), abs=1e-12)
        for t in (0.22, 0.28):  # ballistic in flight
            xp = axis_evaluate(system, eta, xz1, xz2, t + eps)[0]
            xm = axis_evaluate(system, eta, xz1, xz2, t - eps)[0]
            x = axis_evaluate(system, eta, xz1, xz2, t)[0]
            assert abs((xp - 2 * x + xm) / eps ** 2) < 1e-5


def test_system_matrix_matches_its_rows():
    system = bcr_system(6.0, 6.5, 1.5, T1, T2, T)
    assert np.allclose(system.C @ system.M, system.B, atol=1e-12)
    assert system.D1.shape == (2, 4) and system.D2.shape == (2, 2)


def _kkt(system, chi, dxi, q):
    d = np.hstack([np.eye(2), -system.D2])
    qinv = np.diag(1.0 / np.asarray(q))
    kkt = np.block([[qinv, d.T], [d, np.zeros((2, 2))]])
    rhs = np.concatenate([qinv @ dxi, system.D1 @ chi])
    return np.linalg.solve(kkt, rhs)[:4]


def test_closed_form_relaxation_equals_a_kkt_solve():
    rng = np.random.default_rng(2)
    for _ in range(30):
        system, (x0, v0, xz1, xz2, _, _) = _random_case(rng)
        chi = system.chi(x0, v0, xz1, xz2)
        dxi = rng.normal(scale=0.05, size=4)
        q = tuple(rng.uniform(0.05, 3.0, size=4))
        xi = relax_closed_form(system, chi, dxi, q)
        assert np.allclose(xi, _kkt(system, chi, dxi, q), atol=1e-12)
        # and it is consistent with the system: the relaxed (xT, vT) reproduce xZ0, xZT
        eta = system.M @ np.concatenate([chi, xi[2:]])
        assert eta[[2, 7]] == pytest.approx(xi[:2], abs=1e-12)


def _polygons(goal_xy=(0.05, 0.0), yaw=0.0):
    feet = FootGeometry()
    start = standing_start(feet)
    landing = HopGoal(np.array(goal_xy), yaw=yaw).foot_poses(feet)
    return (support_polygon(start.left_foot, start.right_foot, feet),
            support_polygon(*landing, feet))


def test_constrained_qp_equals_closed_form_when_no_constraint_is_active():
    system = bcr_system(6.1, 6.0, 1.5, T1, T2, T)
    poly1, poly3 = _polygons()
    chi_x = system.chi(0.0, 0.0, 0.0, 0.05)
    chi_y = system.chi(0.0, 0.0, 0.0, 0.0)
    dxi_x = np.array([0.0, 0.05, 0.05, 0.0])
    dxi_y = np.zeros(4)
    xi_x, xi_y, used = relax_constrained(system, chi_x, chi_y, dxi_x, dxi_y, Q, poly1, poly3,
                                         0.005, force_qp=True)
    assert used
    assert np.allclose(xi_x, relax_closed_form(system, chi_x, dxi_x, Q), atol=1e-7)
    assert np.allclose(xi_y, 0.0, atol=1e-7)
    xi_x2, _, used2 = relax_constrained(system, chi_x, chi_y, dxi_x, dxi_y, Q, poly1, poly3,
                                        0.005)
    assert not used2
    assert np.allclose(xi_x2, relax_closed_form(system, chi_x, dxi_x, Q), atol=1e-15)


def test_constrained_qp_keeps_the_zmp_inside_on_a_dense_grid():
    rng = np.random.default_rng(3)
    margin = 0.005
    active = 0
    for _ in range(20):
        goal = rng.uniform(-0.1, 0.1, size=2)
        poly1, poly3 = _polygons(goal, rng.uniform(-0.4, 0.4))
        system = bcr_system(6.1, 6.0, 1.5, T1, T2, T)
        v0 = rng.normal(scale=0.15, size=2)
        chis = [system.chi(0.0, v0[k], 0.0, goal[k]) for k in range(2)]
        dxis = [np.array([0.0, goal[k], goal[k], 0.0]) for k in range(2)]
        closed = [relax_closed_form(system, chis[k], dxis[k], Q) for k in range(2)]
        xi_x, xi_y, used = relax_constrained(system, chis[0], chis[1], dxis[0], dxis[1], Q,
                                             poly1, poly3, margin)
        active += used
        # equality constraints of eq. 19 hold
        for xi, chi in ((xi_x, chis[0]), (xi_y, chis[1])):
            d = np.hstack([np.eye(2), -system.D2])
            assert np.allclose(d @ xi, system.D1 @ chi, atol=1e-7)
        # ZMP on a dense grid of both support phases
        for t in np.linspace(0.0, T1, 200):
            e = np.exp(-system.beta * system.w0 * t)
            zmp = np.array([0.0, 0.0]) - (np.array([0.0, 0.0]) - [xi_x[0], xi_y[0]]) * e
            assert polygon_margin(poly1, zmp) >= margin - 1e-7
        for t in np.linspace(T2, T, 200):
            e = np.exp(-system.beta * system.wT * (t - T2))
            zmp = np.array([xi_x[1], xi_y[1]]) - (np.array([xi_x[1], xi_y[1]]) - goal) * e
            assert polygon_margin(poly3, zmp) >= margin - 1e-7
        # the QP costs at least as much as the (infeasible) closed form
        if used:
            cost = sum(np.sum((xi - dxi) ** 2 / np.asarray(Q))
                       for xi, dxi in ((xi_x, dxis[0]), (xi_y, dxis[1])))
            cost_cf = sum(np.sum((xi - dxi) ** 2 / np.asarray(Q))
                          for xi, dxi in ((closed[0], dxis[0]), (closed[1], dxis[1])))
            assert cost >= cost_cf - 1e-9
    assert active >= 3  # the test exercises the active-constraint case


def test_x_and_y_are_symmetric():
    system = bcr_system(6.1, 6.0, 1.5, T1, T2, T)
    square = np.array([[0.1, 0.1], [-0.1, 0.1], [-0.1, -0.1], [0.1, -0.1]])
    chi = system.chi(0.01, 0.05, 0.0, 0.04)
    dxi = np.array([0.0, 0.04, 0.04, 0.0])
    xi_x, xi_y, _ = relax_constrained(system, chi, chi, dxi, dxi, Q, square, square, 0.0,
                                      force_qp=True)
    assert np.allclose(xi_x, xi_y, atol=1e-8)
    xi_a, xi_b, _ = relax_constrained(system, chi, 0 * chi, dxi, 0 * dxi, Q, square, square,
                                      0.0)
    xi_c, xi_d, _ = relax_constrained(system, 0 * chi, chi, 0 * dxi, dxi, Q, square, square,
                                      0.0)
    assert np.allclose(xi_a, xi_d) and np.allclose(xi_b, xi_c)


def test_halfplanes_of_a_ccw_square():
    square = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    a, b = polygon_halfplanes(square, 0.25)
    assert np.all(a @ np.zeros(2) <= b)
    assert polygon_margin(square, np.zeros(2)) == pytest.approx(1.0)
    assert polygon_margin(square, np.array([1.5, 0.0])) == pytest.approx(-0.5)
    assert np.all(a @ np.array([0.75, 0.75]) <= b + 1e-12)
    assert not np.all(a @ np.array([0.8, 0.0]) <= b)


def test_polish_recovers_the_exact_active_set_solution():
    # min 1/2 |x - (2, 2)|^2  s.t.  x0 + x1 <= 1, x0 >= -5: optimum (0.5, 0.5)
    p = np.eye(2)
    q = -np.array([2.0, 2.0])
    a = np.array([[1.0, 1.0], [1.0, 0.0]])
    lower = np.array([-np.inf, -5.0])
    upper = np.array([1.0, np.inf])
    rough = np.array([0.5 + 3e-8, 0.5 - 1e-8])
    x = polish_qp(p, q, a, lower, upper, rough, np.array([1.5, 0.0]))
    assert x == pytest.approx([0.5, 0.5], abs=1e-14)
    # a wrong active set that would be infeasible is rejected
    assert np.array_equal(polish_qp(p, q, a, lower, upper, rough, np.array([0.0, -1.0])),
                          rough)


def test_the_qps_print_nothing(capfd):
    system = bcr_system(6.1, 6.0, 1.5, T1, T2, T)
    poly1, poly3 = _polygons()
    chi = system.chi(0.0, 0.0, 0.0, 0.0)
    relax_constrained(system, chi, chi, np.zeros(4), np.zeros(4), Q, poly1, poly3, 0.005,
                      force_qp=True)
    relax_constrained(system, system.chi(0.0, 0.3, 0.0, 0.05), chi,
                      np.array([0.0, 0.05, 0.05, 0.0]), np.zeros(4), Q, poly1, poly3, 0.005)
    out = capfd.readouterr()
    assert out.out == '' and out.err == ''
