"""Vertical COM trajectory z(t) of one hop (Sec. II-B of the paper).

Flight (T1, T2) is ballistic (eq. 9-12). Two profiles for the support phases:

* ``paper``: the literal quartics of the paper. Phase 1 meets z(0), z'(0), z(T1), z'(T1) and
  z''(T1) = -g; phase 3 meets z(T2), z'(T2), z''(T2) = -g, z(T) and z'(T). They reproduce the
  paper and may need the feet to pull (z'' + g < 0); that is reported, not raised.
* ``default``: never pulls. Each support phase is a degree-9 polynomial: the quintic Hermite
  polynomial that meets z, z', z'' at both ends (z''(0) = the measured start acceleration,
  z''(T1) = z''(T2) = -g, z(T) = zT, z'(T) = vzT, z''(T) = 0; so z is C2 everywhere) plus
  four bumps ``s^3 (h - s)^3 (s/h)^j``, j = 0..3, which leave those six values untouched. The
  bumps make u = z'' + g as flat as possible (least squares on the grid: a flat u keeps
  w^2(t) near the constant omega of the BCR closed form). The force bound below is verified
  on ``_N_VERIFY`` points per phase; if it fails, the same objective is minimised with the
  bound as constraints, sampled, with a growing safety, and verified again: a least squares
  in 4 unknowns with about 200 inequalities, solved exactly by a dual active-set method
  (:func:`least_squares_above`, tens of microseconds; OSQP took milliseconds).

Force bound of the default profile (``u = z'' + g``, proportional to the vertical ground force):
``u(t) >= fz_margin * min(1, d(t) / (fz_window * h))`` where ``d(t)`` is the time to the nearest
lift-off or landing instant (T1 or T2) and ``h`` the duration of that support phase. So u >= 0
everywhere, u = 0 exactly at T1 and T2 (continuity with the flight's -g), and u >= fz_margin
outside a window of ``fz_window * h`` seconds before lift-off and after landing. Near t = 0 the
bound is additionally capped by ``u(0) + fz_margin * t / (fz_window * h)`` so that a measured
start acceleration a little below the margin is accepted (a negative ``u(0)`` is not).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math

import numpy as np

from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning.horizontal import new_osqp, polish_qp

_N_CHECK = 200  # grid intervals per support phase for the bound (and the QP's samples)
_N_VERIFY = 1000  # grid intervals per support phase for the final verification
_BUMP_DEGREE = 4


def quintic_hermite(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float,
                    h: float) -> tuple[float, ...]:
    """Return the 6 coefficients (ascending powers of s in [0, h]) of a quintic.

    The polynomial has value/velocity/acceleration ``(p0, v0, a0)`` at s = 0 and
    ``(p1, v1, a1)`` at s = h [m, m/s, m/s^2, s].
    """
    d = p1 - p0
    c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h * h) / (2.0 * h ** 3)
    c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h * h) / (
        2.0 * h ** 4)
    c5 = (12.0 * d - 6.0 * (v1 + v0) * h - (a0 - a1) * h * h) / (2.0 * h ** 5)
    return (p0, v0, 0.5 * a0, c3, c4, c5)


def _quartic_end_acc(p0, v0, p1, v1, a1, h) -> tuple[float, ...]:
    """Quartic meeting p, v at s=0 and p, v, a at s=h (phase 1 of the paper)."""
    # unknowns c2, c3, c4 of p0 + v0 s + c2 s^2 + c3 s^3 + c4 s^4
    m = np.array([[h ** 2, h ** 3, h ** 4],
                  [2 * h, 3 * h ** 2, 4 * h ** 3],
                  [2.0, 6 * h, 12 * h ** 2]])
    rhs = np.array([p1 - p0 - v0 * h, v1 - v0, a1])
    c = np.linalg.solve(m, rhs)
    return (p0, v0, float(c[0]), float(c[1]), float(c[2]))


def _quartic_start_acc(p0, v0, a0, p1, v1, h) -> tuple[float, ...]:
    """Quartic meeting p, v, a at s=0 and p, v at s=h (phase 3 of the paper)."""
    m = np.array([[h ** 3, h ** 4], [3 * h ** 2, 4 * h ** 3]])
    rhs = np.array([p1 - p0 - v0 * h - 0.5 * a0 * h * h, v1 - v0 - a0 * h])
    c = np.linalg.solve(m, rhs)
    return (p0, v0, 0.5 * a0, float(c[0]), float(c[1]))


def poly_eval(coeffs: tuple[float, ...], s: float) -> tuple[float, float, float]:
    """Return value, first and second derivative of an ascending-power polynomial at s."""
    p = v = a = 0.0
    for c in reversed(coeffs):
        a = a * s + 2.0 * v
        v = v * s + p
        p = p * s + c
    return p, v, a


def poly_grid(coeffs: np.ndarray, s: np.ndarray, deriv: int) -> np.ndarray:
    """Evaluate the deriv-th derivative of an ascending-power polynomial on an array (Horner)."""
    c = [float(v) for v in coeffs]
    for _ in range(deriv):
        c = [k * c[k] for k in range(1, len(c))]
    out = np.full(np.shape(s), c[-1] if c else 0.0)
    for v in reversed(c[:-1]):
        out *= s
        out += v
    return out


_MAX_COEFFS = 16


@functools.lru_cache(maxsize=128)
def _vandermonde(h: float, n: int, deriv: int) -> np.ndarray:
    """(n + 1, _MAX_COEFFS) matrix: V @ c = deriv-th derivative of sum c_k s^k at s = k h / n."""
    s = np.arange(n + 1) * (h / n)
    v = np.zeros((n + 1, _MAX_COEFFS))
    for k in range(deriv, _MAX_COEFFS):
        factor = math.prod(range(k - deriv + 1, k + 1))
        v[:, k] = factor * s ** (k - deriv)
    v.setflags(write=False)
    return v


def poly_on_grid(coeffs, h: float, n: int, deriv: int) -> np.ndarray:
    """Evaluate a polynomial's deriv-th derivative at s = k h / n, k = 0..n (cached basis)."""
    c = np.asarray(coeffs, dtype=float)
    return _vandermonde(h, n, deriv)[:, :c.size] @ c


@dataclass(frozen=True)
class VerticalProfile:
    """Piecewise-polynomial z(t) of one hop, absolute heights in the world [m].

    Attributes:
        T1: Lift-off [s].
        T2: Landing [s].
        T: End of the hop [s].
        gravity: g [m/s^2].
        coeffs_takeoff: Ascending coefficients in s = t on [0, T1].
        coeffs_landing: Ascending coefficients in s = t - T2 on [T2, T].
        z1: Absolute COM height at lift-off [m].
        z2: Absolute COM height at landing [m].
        vz1: Vertical velocity at lift-off [m/s].
        ground_takeoff: Take-off ground height [m].
        ground_landing: Landing ground height [m].
        min_fz_margin: min of z'' + g over both support phases on a fine grid [m/s^2]
            (negative means the feet would have to pull).
        mode: ``'default'`` or ``'paper'``.
        min_fz_away: min of z'' + g outside the windows of ``fz_window`` times the phase
            duration next to lift-off and landing [m/s^2] (default mode: >= fz_margin,
            except where capped by the measured start force).
    """

    T1: float
    T2: float
    T: float
    gravity: float
    coeffs_takeoff: tuple[float, ...]
    coeffs_landing: tuple[float, ...]
    z1: float
    z2: float
    vz1: float
    ground_takeoff: float
    ground_landing: float
    min_fz_margin: float
    mode: str
    min_fz_away: float = math.nan

    def evaluate(self, t: float) -> tuple[float, float, float]:
        """Return z [m], z' [m/s], z'' [m/s^2] at time t (clamped to [0, T])."""
        if t <= self.T1:
            return poly_eval(self.coeffs_takeoff, max(t, 0.0))
        if t < self.T2:
            s = t - self.T1
            g = self.gravity
            return self.z1 + self.vz1 * s - 0.5 * g * s * s, self.vz1 - g * s, -g
        return poly_eval(self.coeffs_landing, min(t, self.T) - self.T2)


def force_lower_bound(t: np.ndarray, params: HopParams, u0: float) -> np.ndarray:
    """Lower bound on z'' + g of the default profile at support times t [m/s^2].

    See the module docstring: ``fz_margin * min(1, d / (fz_window * h))`` with d the time to
    the nearest lift-off/landing instant, capped near t = 0 by ``u0 + fz_margin t / window``.
    Flight times get -inf (no bound).
    """
    t = np.asarray(t, dtype=float)
    w1 = params.fz_window * params.T1
    w3 = params.fz_window * (params.T - params.T2)
    m = params.fz_margin
    bound = np.full(t.shape, -np.inf)
    in1 = t <= params.T1
    in3 = t >= params.T2
    bound[in1] = m * np.minimum(1.0, (params.T1 - t[in1]) / w1)
    bound[in1] = np.minimum(bound[in1], max(u0, 0.0) + m * t[in1] / w1)
    bound[in3] = m * np.minimum(1.0, (t[in3] - params.T2) / w3)
    return bound


def flight_velocities(z1: float, z2: float, params: HopParams) -> tuple[float, float]:
    """Return (vz1, vz2) of the ballistic flight from z1 at T1 to z2 at T2 (eq. 10-12)."""
    tf = params.T2 - params.T1
    g = params.gravity
    return 0.5 * g * tf + (z2 - z1) / tf, -0.5 * g * tf + (z2 - z1) / tf


def plan_vertical(z0: float, vz0: float, az0: float, params: HopParams,
                  ground_takeoff: float, ground_landing: float,
                  vzT: float = 0.0) -> VerticalProfile:
    """Plan z(t) for one hop.

    Args:
        z0: Absolute start COM height [m].
        vz0: Start vertical velocity [m/s].
        az0: Start vertical acceleration [m/s^2] (used by the default profile only).
        params: Hop parameters (``z1`` above the take-off ground, ``z2``/``zT`` above the
            landing ground; ``vertical_mode`` selects the profile).
        ground_takeoff: Take-off ground height [m].
        ground_landing: Landing ground height [m].
        vzT: Vertical velocity at T [m/s].

    Returns:
        The profile.

    Raises:
        InfeasibleGoal: Default mode only, when no profile meets the force bound; the
            ``condition`` is ``'start_acceleration'`` or ``'fz_margin'`` and ``amount`` the
            violation [m/s^2].
    """
    g = params.gravity
    T1, T2, T = params.T1, params.T2, params.T
    z1 = ground_takeoff + params.z1
    z2 = ground_landing + params.z2
    zT = ground_landing + params.zT
    vz1, vz2 = flight_velocities(z1, z2, params)
    h1, h3 = T1, T - T2
    if params.vertical_mode == 'paper':
        c1 = _quartic_end_acc(z0, vz0, z1, vz1, -g, h1)
        c3 = _quartic_start_acc(z2, vz2, -g, zT, vzT, h3)
    else:
        u0 = az0 + g
        if u0 < 0.0:
            raise InfeasibleGoal(
                f'the measured start acceleration az0={az0} m/s^2 is below -g={-g}: the feet '
                f"would already pull (z'' + g = {u0})", condition='start_acceleration',
                amount=-u0)
        c1 = quintic_hermite(z0, vz0, az0, z1, vz1, params.liftoff_force - g, h1)
        c3 = quintic_hermite(z2, vz2, params.touchdown_force - g, zT, vzT, 0.0, h3)
        c1, u1 = _enforce_bound(c1, 0.0, h1, params, u0)
        c3, u3 = _enforce_bound(c3, T2, h3, params, u0)
    if params.vertical_mode == 'paper':
        u1 = poly_on_grid(c1, h1, _N_VERIFY, 2) + g
        u3 = poly_on_grid(c3, h3, _N_VERIFY, 2) + g
    min_height = min(float(np.min(poly_on_grid(c1, h1, _N_CHECK, 0))) - ground_takeoff,
                     float(np.min(poly_on_grid(c3, h3, _N_CHECK, 0))) - ground_landing)
    if min_height <= 0.0:
        raise InfeasibleGoal(
            f'the vertical profile takes the COM to or below the ground (min height '
            f'{min_height} m above the ground under the support)', condition='com_height',
            amount=-min_height)
    min_fz = min(float(np.min(u1)), float(np.min(u3)))
    if abs(min_fz) < 1e-9:  # exactly 0 at lift-off/landing, up to round-off
        min_fz = 0.0
    keep = int(round((1.0 - params.fz_window) * _N_VERIFY))
    min_away = min(float(np.min(u1[:keep + 1])), float(np.min(u3[_N_VERIFY - keep:])))
    return VerticalProfile(T1, T2, T, g, tuple(float(c) for c in c1),
                           tuple(float(c) for c in c3), z1, z2, vz1, ground_takeoff,
                           ground_landing, min_fz, params.vertical_mode, min_away)


@functools.lru_cache(maxsize=64)
def _bump_basis(h: float, n: int, degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bumps b_j(s) = s^3 (h - s)^3 (s/h)^j / h^6 on [0, h] and their z'' on an n-grid.

    Returns:
        (coefficients (degree, 6 + degree), z'' on the grid (n + 1, degree), its pinv).
    """
    s = np.arange(n + 1) * (h / n)
    base = np.polynomial.polynomial.polypow([h, -1.0], 3)
    base = np.polynomial.polynomial.polymul([0.0, 0.0, 0.0, 1.0], base)
    coeffs = np.zeros((degree, 6 + degree))
    for j in range(degree):
        b = np.polynomial.polynomial.polymul(base, [0.0] * j + [1.0 / h ** (6 + j)])
        coeffs[j, :b.size] = b
    phi = np.stack([poly_grid(coeffs[j], s, 2) for j in range(degree)], axis=1)
    pinv = np.linalg.pinv(phi)
    for array in (coeffs, phi, pinv):
        array.setflags(write=False)
    return coeffs, phi, pinv


def _phase_bound(s: np.ndarray, h: float, params: HopParams, takeoff: bool,
                 u0: float) -> np.ndarray:
    """:func:`force_lower_bound` on local times s in [0, h] of one support phase."""
    m = params.fz_margin
    window = params.fz_window * h
    if takeoff:
        bound = np.minimum(m, (m / window) * (h - s))
        return np.minimum(bound, max(u0, 0.0) + (m / window) * s)
    return np.minimum(m, (m / window) * s)


def _enforce_bound(coeffs: tuple[float, ...], t_start: float, h: float, params: HopParams,
                   u0: float) -> tuple[tuple[float, ...], np.ndarray]:
    """Return (coeffs, u on the verification grid) of the flattest profile meeting the bound.

    ``coeffs`` is the quintic meeting the six boundary values; the bumps (which leave them
    untouched) are chosen to make u = z'' + g as constant as possible (least squares on the
    grid), which keeps w^2(t) close to the constant omega of the BCR closed form. The bound is
    verified on a grid of ``_N_VERIFY`` intervals; if it fails, the QP with the same
    objective and the bound sampled on every 5th point (plus a growing safety) is solved
    (:func:`_bump_solve`, the dual active set).

    Raises:
        InfeasibleGoal: No profile of this family meets the force bound.
    """
    g = params.gravity
    takeoff = t_start == 0.0
    s = np.arange(_N_VERIFY + 1) * (h / _N_VERIFY)
    bound = _phase_bound(s, h, params, takeoff, u0)
    c = np.zeros(6 + _BUMP_DEGREE)
    c[:len(coeffs)] = coeffs
    u_q = poly_on_grid(coeffs, h, _N_VERIFY, 2) + g
    basis, phi, pinv = _bump_basis(h, _N_VERIFY, _BUMP_DEGREE)
    dev = u_q - float(np.mean(u_q))
    d = -(pinv @ dev)
    u = u_q + phi @ d
    tol = 1e-9
    if np.all(u >= bound - tol):
        return tuple((c + d @ basis).tolist()), u
    # QP with the bound sampled on every few points plus a safety that vanishes where the bound
    # does (at T1/T2) and grows while the fine-grid verification still finds a dip
    sub = slice(None, None, _N_VERIFY // _N_CHECK)
    relative = np.clip(bound[sub] / max(params.fz_margin, 1e-9), 0.0, 1.0)
    phi_sub = phi[sub]
    free = np.max(np.abs(phi_sub), axis=1) > 1e-9  # the bump cannot change u at the ends
    for safety in (0.01, 0.05, 0.2):
        rhs = bound[sub] - u_q[sub] + safety * max(params.fz_margin, 0.1) * relative
        d = _bump_solve(h, free, rhs, dev[sub])
        if d is None:
            break
        u = u_q + phi @ d
        if np.all(u >= bound - tol):
            return tuple((c + d @ basis).tolist()), u
    if d is None:
        u = u_q
    violation = float(np.max(bound - u))
    phase = 'take-off' if takeoff else 'landing'
    raise InfeasibleGoal(
        f"no vertical profile keeps z'' + g >= the force bound in the {phase} support phase "
        f'(fz_margin={params.fz_margin} m/s^2, fz_window={params.fz_window}): violated by '
        f'{violation:.4g} m/s^2; lower the hop height/flight time or fz_margin',
        condition='fz_margin', amount=violation)


def bump_qp_osqp(phi: np.ndarray, rhs: np.ndarray, p_mat: np.ndarray,
                 q_vec: np.ndarray) -> np.ndarray | None:
    """Minimise 1/2 d^T P d + q^T d subject to phi d >= rhs (OSQP), or None if infeasible.

    The solver the bounded bump problem used before :func:`least_squares_above`; kept as the
    reference that the tests and ``benchmarks/bench_plan.py`` compare it with.
    """
    from scipy import sparse

    col = np.linalg.norm(phi, axis=0)
    scale = np.outer(col, col)
    p_n = p_mat / scale
    p_n = p_n / np.max(np.abs(p_n))
    q_n = (q_vec / col) / np.max(np.abs(p_mat / scale))
    phi_n = phi / col
    for rho in (0.1, 1.0, 0.01):
        solver = new_osqp()
        solver.setup(P=sparse.triu(sparse.csc_matrix(p_n), format='csc'), q=q_n,
                     A=sparse.csc_matrix(phi_n), l=rhs, u=np.full(rhs.shape, np.inf),
                     verbose=False, eps_abs=1e-10, eps_rel=1e-10, polishing=False,
                     max_iter=50000, rho=rho)
        result = solver.solve(raise_error=False)
        if result.x is None or not str(result.info.status).startswith('solved'):
            continue
        upper = np.full(rhs.shape, np.inf)
        d_n = polish_qp(p_n, q_n, phi_n, rhs, upper, np.asarray(result.x),
                        np.asarray(result.y))
        d = d_n / col
        if np.all(np.isfinite(d)) and np.all(phi @ d >= rhs - 1e-7):
            return d
    return None


def least_squares_above(target: np.ndarray, a_mat: np.ndarray, b: np.ndarray,
                        tol: float = 1e-10,
                        max_iterations: int = 100) -> np.ndarray | None:
    """Minimise ``1/2 |y - target|^2`` subject to ``A y >= b``: a dual active-set method.

    Goldfarb and Idnani (1983) with the identity Hessian, for a few unknowns and many
    constraints: start at the unconstrained minimum ``target``, take the most violated
    constraint, step in the primal variables (along its normal projected on the null space of
    the active normals) and in the multipliers, drop an active constraint whose multiplier
    would turn negative, and repeat until every constraint holds within ``tol``. Each iterate
    is the optimum over the constraints taken so far, so the method needs no feasible start
    and proves infeasibility exactly; the working set stays linearly independent (at most
    ``target.size`` rows), so each iteration is a least squares of that size.

    Args:
        target: Unconstrained minimum (n,).
        a_mat: Constraint normals (m, n).
        b: Lower bounds (m,).
        tol: Feasibility tolerance, in the units of ``b``.
        max_iterations: Bound on the primal and dual steps together.

    Returns:
        The minimiser, or None if the constraints are infeasible (or if round-off made the
        method exceed ``max_iterations``).
    """
    y = np.array(target, dtype=float)
    active: list[int] = []
    multipliers = np.zeros(0)
    steps = 0
    while steps < max_iterations:
        slack = a_mat @ y - b
        added = int(np.argmin(slack))
        if slack[added] >= -tol:
            return y
        normal = a_mat[added]
        dual = np.append(multipliers, 0.0)  # the active rows' multipliers, then the new one
        while steps < max_iterations:
            steps += 1
            if active:
                normals = a_mat[active].T  # (n, k)
                r = np.linalg.lstsq(normals, normal, rcond=None)[0]
                z = normal - normals @ r
            else:
                r = np.zeros(0)
                z = normal
            t_dual, drop = math.inf, -1
            for j in np.flatnonzero(r > 0.0):
                if dual[j] / r[j] < t_dual:
                    t_dual, drop = dual[j] / r[j], int(j)
            curvature = float(z @ normal)
            t_primal = math.inf
            if curvature > 1e-14 * float(normal @ normal):
                t_primal = max(0.0, float(b[added] - normal @ y)) / curvature
            step = min(t_dual, t_primal)
            if math.isinf(step):
                return None  # the new constraint contradicts the active ones
            if not math.isinf(t_primal):
                y = y + step * z
            dual[:-1] -= step * r
            dual[-1] += step
            if t_primal <= t_dual:
                active.append(added)
                multipliers = dual
                break
            del active[drop]
            dual = np.delete(dual, drop)
    return None


@functools.lru_cache(maxsize=64)
def _bump_samples(h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The bumps' z'' on the QP's samples (every ``_N_VERIFY // _N_CHECK``), and its thin QR."""
    phi = _bump_basis(h, _N_VERIFY, _BUMP_DEGREE)[1][::_N_VERIFY // _N_CHECK]
    q_mat, r_mat = np.linalg.qr(phi)
    for array in (q_mat, r_mat):
        array.setflags(write=False)
    return phi, q_mat, r_mat


def _bump_solve(h: float, free: np.ndarray, rhs: np.ndarray,
                dev: np.ndarray) -> np.ndarray | None:
    """Bumps d minimising ``|phi d + dev|^2`` with ``phi d >= rhs`` on the rows ``free``.

    ``phi`` holds the bumps' z'' on the QP's samples of a phase of ``h`` seconds. With
    ``phi = Q R`` and ``y = R d`` the objective is ``|y + Q^T dev|^2`` (plus a constant) and
    the constraints ``Q y >= rhs``: :func:`least_squares_above` in y.

    Returns:
        d (4,), or None if no bumps meet the constraints.
    """
    phi, q_mat, r_mat = _bump_samples(h)
    y = least_squares_above(-(q_mat.T @ dev), q_mat[free], rhs[free])
    if y is None:
        return None
    d = np.linalg.solve(r_mat, y)
    if not np.all(np.isfinite(d)) or not np.all(phi[free] @ d >= rhs[free] - 1e-7):
        return None
    return d


def bump_solve_osqp(h: float, free: np.ndarray, rhs: np.ndarray,
                    dev: np.ndarray) -> np.ndarray | None:
    """:func:`_bump_solve` by OSQP (the solver before the active set): the reference."""
    phi = _bump_samples(h)[0]
    return bump_qp_osqp(phi[free], rhs[free], phi.T @ phi, phi.T @ dev)


def plan_landing_vertical(z_touchdown: float, vz_touchdown: float, z_end: float, h: float,
                          params: HopParams) -> tuple[tuple[float, ...], np.ndarray]:
    """The landing support z(s) of the default profile, from a measured touchdown.

    The same family as :func:`plan_vertical`'s landing phase: the quintic Hermite polynomial
    from (z, z', z'' = -g) at touchdown to (z_end, 0, 0) after ``h`` seconds, plus the bumps
    that keep ``u = z'' + g`` as flat as possible within the force bound (``u >= 0``, and
    ``>= fz_margin`` after the ``fz_window`` part of the phase). z'' is continuous with the
    ballistic flight at touchdown.

    Args:
        z_touchdown: Absolute COM height at touchdown [m].
        vz_touchdown: Vertical COM velocity at touchdown [m/s].
        z_end: Absolute COM height at the end of the support [m].
        h: Duration of the landing support [s], > 0.
        params: Hop parameters (gravity, fz_margin, fz_window).

    Returns:
        (ascending coefficients in s = t - t_touchdown, u on the verification grid).

    Raises:
        InfeasibleGoal: No profile of the family meets the force bound.
    """
    coeffs = quintic_hermite(z_touchdown, vz_touchdown, params.touchdown_force - params.gravity,
                             z_end, 0.0, 0.0, h)
    return _enforce_bound(coeffs, h, h, params, 0.0)
