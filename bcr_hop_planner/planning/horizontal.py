"""Horizontal COM and ZMP of one hop by Boundary Condition Relaxation (Sec. II-C).

One axis (x; y is identical) with omega constant in each support phase (w0 on [0, T1], wT on
[T2, T]):

* ZMP (eq. 13): ``xZ(t) = xZ1 - (xZ1 - xZ0) exp(-beta w0 t)`` on [0, T1] and
  ``xZ(t) = xZT - (xZT - xZ2) exp(-beta wT (t - T2))`` on [T2, T].
* COM (eq. 14): ``x = C11 e^{w0 t} + C12 e^{-w0 t} + gamma (xZ1 - xZ0) e^{-beta w0 t} + xZ1``,
  ballistic ``x1 + v1 (t - T1)`` in flight, and the same form with ``C21, C22, xZT, xZ2`` and
  ``s = t - T2`` in the landing phase; ``gamma = 1 / (beta^2 - 1)``.

:func:`bcr_system` builds the 8x8 system of the boundary conditions (eq. 16-17) in code, with
unknowns ``eta = [C11, C12, xZ0, x1, v1, C21, C22, xZT]`` (v1 in m/s) and parameters
``p = [x0, v0/w0, xZ1, xZ2, xT, vT/wT]``, and solves it once for all six parameters
(``eta = M p``). Its rows for xZ0 and xZT give ``[xZ0; xZT] = D1 chi + D2 [xT; vT/wT]`` (eq. 18).

Relaxation (eq. 19-20): minimise ``1/2 (xi - dxi)^T Q^-1 (xi - dxi)`` subject to
``D xi = D1 chi`` with ``xi = [xZ0, xZT, xT, vT/wT]`` and ``D = [I, -D2]``;
:func:`relax_closed_form` is eq. 20 as printed. :func:`relax_constrained` is the same QP for x
and y together (8 variables) plus the support-polygon constraint: x and y share w0 and beta, so
on [0, T1] the planned 2-D ZMP moves on the straight segment from (xZ0, yZ0) towards
(xZ1, yZ1), and on [T2, T] from (xZ2, yZ2) towards (xZT, yZT). The fixed ends (xZ1, yZ1) and
(xZ2, yZ2) are the support centres, inside the polygons, so "ZMP inside the shrunk support
polygon throughout both support phases" is exactly "(xZ0, yZ0) inside the shrunk take-off
polygon and (xZT, yZT) inside the shrunk landing polygon": linear inequalities. (The landing
ZMP only gets ``1 - exp(-beta wT (T - T2))`` of the way to xZT by T; the planner passes that
exact, less conservative, version through ``halfplanes``.) If the
closed-form optimum already satisfies them it is the constrained optimum and OSQP is skipped;
otherwise OSQP solves it (cached sparsity pattern; a fresh solver per solve, so that a plan
depends only on its inputs).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import threading

import numpy as np

from bcr_hop_planner.exceptions import InfeasibleGoal

MAX_POLYGON_EDGES = 8  # convex hull of two rectangles


@dataclass(frozen=True)
class BcrSystem:
    """The BCR boundary-condition system of one hop, shared by the x and y axes.

    Attributes:
        w0: Omega of the take-off phase [1/s].
        wT: Omega of the landing phase [1/s].
        beta: ZMP convergence rate relative to omega [-].
        T1: Lift-off [s].
        T2: Landing [s].
        T: End [s].
        C: The 8x8 matrix of the boundary conditions (``C eta = B p``).
        B: The 8x6 right-hand side map.
        M: ``C^-1 B`` (8x6): eta as a linear function of p.
        D1: Rows xZ0/xZT of M on (x0, v0/w0, xZ1, xZ2) (2x4).
        D2: Rows xZ0/xZT of M on (xT, vT/wT) (2x2).
    """

    w0: float
    wT: float
    beta: float
    T1: float
    T2: float
    T: float
    C: np.ndarray
    B: np.ndarray
    M: np.ndarray
    D1: np.ndarray
    D2: np.ndarray

    @property
    def gamma(self) -> float:
        """Gamma = 1 / (beta^2 - 1) [-]."""
        return 1.0 / (self.beta * self.beta - 1.0)

    def chi(self, x0: float, v0: float, xZ1: float, xZ2: float) -> np.ndarray:
        """Return the fixed part (x0, v0/w0, xZ1, xZ2) of p."""
        return np.array([x0, v0 / self.w0, xZ1, xZ2])

    def solve(self, x0: float, v0: float, xZ1: float, xZ2: float, xT: float,
              vT: float) -> np.ndarray:
        """Return eta = [C11, C12, xZ0, x1, v1, C21, C22, xZT] meeting every condition."""
        p = np.array([x0, v0 / self.w0, xZ1, xZ2, xT, vT / self.wT])
        return self.M @ p


def bcr_system(w0: float, wT: float, beta: float, T1: float, T2: float,
               T: float) -> BcrSystem:
    """Build the boundary-condition system of eq. 16-17 from its conditions.

    Rows: x(0) = x0, x'(0)/w0 = v0/w0, x(T1^-) = x1, x'(T1^-)/w0 = v1/w0,
    x(T2^+) = x1 + v1 (T2 - T1), x'(T2^+)/wT = v1/wT, x(T) = xT, x'(T)/wT = vT/wT.

    Args:
        w0: Take-off omega [1/s], > 0.
        wT: Landing omega [1/s], > 0.
        beta: ZMP rate [-], > 0, != 1.
        T1: Lift-off [s].
        T2: Landing [s].
        T: End [s].

    Returns:
        The system, solved for all parameters.
    """
    g = 1.0 / (beta * beta - 1.0)
    bg = beta * g
    l1 = math.exp(w0 * T1)
    e1 = math.exp(-beta * w0 * T1)
    ts = T - T2
    l2 = math.exp(wT * ts)
    e2 = math.exp(-beta * wT * ts)
    tf = T2 - T1
    # eta = [C11, C12, xZ0, x1, v1, C21, C22, xZT]; p = [x0, v0/w0, xZ1, xZ2, xT, vT/wT]
    C = np.array([
        [1.0, 1.0, -g, 0.0, 0.0, 0.0, 0.0, 0.0],  # x(0) = x0
        [1.0, -1.0, bg, 0.0, 0.0, 0.0, 0.0, 0.0],  # x'(0)/w0 = v0/w0
        [l1, 1.0 / l1, -g * e1, -1.0, 0.0, 0.0, 0.0, 0.0],  # x(T1-) = x1
        [l1, -1.0 / l1, bg * e1, 0.0, -1.0 / w0, 0.0, 0.0, 0.0],  # x'(T1-)/w0 = v1/w0
        [0.0, 0.0, 0.0, -1.0, -tf, 1.0, 1.0, 1.0 + g],  # x(T2+) = x1 + v1 (T2 - T1)
        [0.0, 0.0, 0.0, 0.0, -1.0 / wT, 1.0, -1.0, -bg],  # x'(T2+)/wT = v1/wT
        [0.0, 0.0, 0.0, 0.0, 0.0, l2, 1.0 / l2, g * e2 + 1.0],  # x(T) = xT
        [0.0, 0.0, 0.0, 0.0, 0.0, l2, -1.0 / l2, -bg * e2],  # x'(T)/wT = vT/wT
    ])
    B = np.array([
        [1.0, 0.0, -(1.0 + g), 0.0, 0.0, 0.0],
        [0.0, 1.0, bg, 0.0, 0.0, 0.0],
        [0.0, 0.0, -(g * e1 + 1.0), 0.0, 0.0, 0.0],
        [0.0, 0.0, bg * e1, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, g, 0.0, 0.0],
        [0.0, 0.0, 0.0, -bg, 0.0, 0.0],
        [0.0, 0.0, 0.0, g * e2, 1.0, 0.0],
        [0.0, 0.0, 0.0, -bg * e2, 0.0, 1.0],
    ])
    M = np.linalg.solve(C, B)
    rows = M[[2, 7]]
    return BcrSystem(w0, wT, beta, T1, T2, T, C, B, M, rows[:, :4].copy(), rows[:, 4:].copy())


def axis_evaluate(system: BcrSystem, eta: np.ndarray, xZ1: float, xZ2: float,
                  t: float) -> tuple[float, float, float, float | None]:
    """Return x, x', x'' and the ZMP (None in flight) of the BCR solution at time t."""
    c11, c12, xz0, x1, v1, c21, c22, xzt = (float(v) for v in eta)
    g, b = system.gamma, system.beta
    if t <= system.T1:
        w = system.w0
        ep, em, eb = math.exp(w * t), math.exp(-w * t), math.exp(-b * w * t)
        k = g * (xZ1 - xz0)
        x = c11 * ep + c12 * em + k * eb + xZ1
        v = w * (c11 * ep - c12 * em - b * k * eb)
        zmp = xZ1 - (xZ1 - xz0) * eb
        return x, v, w * w * (x - zmp), zmp
    if t < system.T2:
        return x1 + v1 * (t - system.T1), v1, 0.0, None
    w = system.wT
    s = t - system.T2
    ep, em, eb = math.exp(w * s), math.exp(-w * s), math.exp(-b * w * s)
    k = g * (xzt - xZ2)
    x = c21 * ep + c22 * em + k * eb + xzt
    v = w * (c21 * ep - c22 * em - b * k * eb)
    zmp = xzt - (xzt - xZ2) * eb
    return x, v, w * w * (x - zmp), zmp


def relax_closed_form(system: BcrSystem, chi: np.ndarray, dxi: np.ndarray,
                      q: tuple[float, float, float, float]) -> np.ndarray:
    """Return xi = dxi - Q D^T (D Q D^T)^-1 (D dxi - D1 chi) (eq. 20).

    Args:
        system: The BCR system.
        chi: (x0, v0/w0, xZ1, xZ2).
        dxi: Desired (xZ0, xZT, xT, vT/wT).
        q: Diagonal of Q.

    Returns:
        xi = (xZ0, xZT, xT, vT/wT) meeting ``D xi = D1 chi``.
    """
    d = np.hstack([np.eye(2), -system.D2])
    qd = np.asarray(q)[:, None] * d.T
    s = system.D1 @ chi
    return dxi - qd @ np.linalg.solve(d @ qd, d @ dxi - s)


def polygon_halfplanes(polygon: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Return (A, b) with ``A p <= b`` meaning p inside the CCW polygon shrunk by margin."""
    pts = np.asarray(polygon, dtype=float).tolist()
    normals = []
    offsets = []
    for k, (x, y) in enumerate(pts):
        nx, ny = pts[(k + 1) % len(pts)]
        ex, ey = nx - x, ny - y
        length = math.hypot(ex, ey)
        normals.append((ey / length, -ex / length))
        offsets.append((ey * x - ex * y) / length - margin)
    return np.array(normals), np.array(offsets)


def polygon_margin(polygon: np.ndarray, point: np.ndarray) -> float:
    """Signed distance of point inside a CCW convex polygon (negative outside) [m]."""
    a, b = polygon_halfplanes(polygon, 0.0)
    return float(np.min(b - a @ np.asarray(point, dtype=float)))


def polish_qp(p_dense: np.ndarray, q_lin: np.ndarray, a_dense: np.ndarray, lower: np.ndarray,
              upper: np.ndarray, x: np.ndarray, y: np.ndarray,
              tol: float = 1e-9) -> np.ndarray:
    """Refine an OSQP solution by solving the KKT system of its active set exactly.

    Our own version of OSQP's polishing (which prints to stdout from C when no constraint is
    active, so it is switched off). Active rows: equalities, and inequalities at their bound
    (within 1e-6) whose dual ``y`` is nonzero (< 0: lower, > 0: upper). The minimum-norm KKT
    solution is kept only if it is feasible within ``tol``; otherwise ``x`` is returned.

    Args:
        p_dense: Full (symmetric) P.
        q_lin: Linear cost.
        a_dense: Constraint matrix.
        lower: Lower bounds (may be -inf).
        upper: Upper bounds (may be +inf).
        x: OSQP primal solution.
        y: OSQP dual solution.
        tol: Feasibility tolerance of the polished point.
    """
    equal = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 1e-12)
    ax = a_dense @ x
    scale = 1.0 + np.abs(ax)
    at_lower = ((y < -1e-10) & (np.abs(ax - lower) <= 1e-6 * scale)) | equal
    at_upper = (y > 1e-10) & (np.abs(ax - upper) <= 1e-6 * scale) & ~equal
    rows = at_lower | at_upper
    bound = np.where(at_lower, lower, upper)[rows]
    a_act = a_dense[rows]
    n = x.size
    m = a_act.shape[0]
    kkt = np.zeros((n + m, n + m))
    kkt[:n, :n] = p_dense
    kkt[:n, n:] = a_act.T
    kkt[n:, :n] = a_act
    rhs = np.concatenate([-q_lin, bound])
    try:
        sol = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:n]
    except np.linalg.LinAlgError:
        return x
    ax = a_dense @ sol
    if np.all(np.isfinite(sol)) and np.all(ax >= lower - tol) and np.all(ax <= upper + tol):
        return sol
    return x


class _ConstrainedQp:
    """The relaxation QP's fixed sparsity pattern (8 variables, 4 + 16 rows).

    The pattern and its index maps are cached; the OSQP solver itself is set up afresh for
    every solve, because OSQP keeps its data scaling and adaptive rho from earlier problems
    across ``update()``, which would make a plan depend on the plans before it (and break
    bag replays). That costs about 0.5 ms, on the constrained path only.
    """

    def __init__(self) -> None:
        from scipy import sparse

        self._sparse = sparse
        n_rows = 4 + 2 * MAX_POLYGON_EDGES
        pattern = np.zeros((n_rows, 8))
        pattern[0:2, 0:4] = 1.0
        pattern[2:4, 4:8] = 1.0
        pattern[4:4 + MAX_POLYGON_EDGES, [0, 4]] = 1.0
        pattern[4 + MAX_POLYGON_EDGES:, [1, 5]] = 1.0
        self._a_pattern = sparse.csc_matrix(pattern)
        self._a_rows = self._a_pattern.indices.copy()
        self._a_cols = np.repeat(np.arange(8), np.diff(self._a_pattern.indptr))
        self._p_pattern = sparse.triu(sparse.csc_matrix(np.eye(8)), format='csc')

    def solve(self, p_diag: np.ndarray, q_lin: np.ndarray, a_dense: np.ndarray,
              lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:

        a = self._a_pattern.copy()
        a.data = a_dense[self._a_rows, self._a_cols]
        p = self._p_pattern.copy()
        p.data = p_diag.copy()
        solver = new_osqp()
        solver.setup(P=p, q=q_lin, A=a, l=lower, u=upper, verbose=False, eps_abs=1e-9,
                     eps_rel=1e-9, polishing=False, max_iter=20000, warm_starting=False)
        result = solver.solve(raise_error=False)
        status = str(result.info.status)
        if result.x is None or not status.startswith('solved'):
            return None
        if not np.all(np.isfinite(result.x)):
            return None
        return polish_qp(np.diag(p_diag), q_lin, a_dense, lower, upper, np.array(result.x),
                         np.array(result.y))


# the cached sparsity patterns, one set per thread
_QP_CACHE = threading.local()


@functools.lru_cache(maxsize=1)
def _osqp_algebra() -> str:
    """OSQP's default algebra, looked up once (OSQP tries to import every backend per solver)."""
    import osqp

    return osqp.default_algebra()


def new_osqp():
    """A fresh ``osqp.OSQP()`` on its default algebra (0.7 ms less than ``OSQP()`` each)."""
    import osqp

    return osqp.OSQP(algebra=_osqp_algebra())


def _pad(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = a.shape[0]
    if n > MAX_POLYGON_EDGES:
        raise InfeasibleGoal(f'support polygon has {n} edges > {MAX_POLYGON_EDGES}',
                             condition='polygon', amount=float(n))
    idx = np.concatenate([np.arange(n), np.full(MAX_POLYGON_EDGES - n, n - 1)])
    return a[idx], b[idx]


def relax_constrained(system: BcrSystem, chi_x: np.ndarray, chi_y: np.ndarray,
                      dxi_x: np.ndarray, dxi_y: np.ndarray,
                      q: tuple[float, float, float, float], polygon_takeoff: np.ndarray,
                      polygon_landing: np.ndarray, margin: float, force_qp: bool = False,
                      closed_form: tuple[np.ndarray, np.ndarray] | None = None,
                      halfplanes: tuple | None = None) -> tuple[np.ndarray, np.ndarray, bool]:
    """Solve the relaxation QP for x and y with the ZMP inside the shrunk support polygons.

    Args:
        system: The BCR system (shared by x and y).
        chi_x: (x0, v0/w0, xZ1, xZ2) of x.
        chi_y: The same for y.
        dxi_x: Desired (xZ0, xZT, xT, vT/wT) of x.
        dxi_y: The same for y.
        q: Diagonal of Q.
        polygon_takeoff: CCW (N, 2) support polygon on [0, T1] [m].
        polygon_landing: CCW (N, 2) support polygon on [T2, T] [m].
        margin: Distance to keep inside [m].
        force_qp: Always call OSQP, even when the closed form is feasible (for tests).
        closed_form: Precomputed closed-form (xi_x, xi_y), to save work.
        halfplanes: ``((A1, b1), (A3, b3))``: constraints ``A1 [xZ0, yZ0] <= b1`` and
            ``A3 [xZT, yZT] <= b3``; default: both points inside the shrunk polygons.

    Returns:
        (xi_x, xi_y, used_qp).

    Raises:
        InfeasibleGoal: The shrunk polygons are empty or OSQP finds no solution.
    """
    if closed_form is None:
        xi_x = relax_closed_form(system, chi_x, dxi_x, q)
        xi_y = relax_closed_form(system, chi_y, dxi_y, q)
    else:
        xi_x, xi_y = closed_form
    if halfplanes is None:
        halfplanes = (polygon_halfplanes(polygon_takeoff, margin),
                      polygon_halfplanes(polygon_landing, margin))
    (a1, b1), (a3, b3) = halfplanes
    tol = 1e-12
    inside = (np.all(a1 @ np.array([xi_x[0], xi_y[0]]) <= b1 + tol)
              and np.all(a3 @ np.array([xi_x[1], xi_y[1]]) <= b3 + tol))
    if inside and not force_qp:
        return xi_x, xi_y, False
    a1, b1 = _pad(a1, b1)
    a3, b3 = _pad(a3, b3)
    qinv = 1.0 / np.asarray(q)
    p_diag = np.concatenate([qinv, qinv])
    dxi = np.concatenate([dxi_x, dxi_y])
    d = np.hstack([np.eye(2), -system.D2])
    n_rows = 4 + 2 * MAX_POLYGON_EDGES
    a = np.zeros((n_rows, 8))
    a[0:2, 0:4] = d
    a[2:4, 4:8] = d
    a[4:4 + MAX_POLYGON_EDGES, 0] = a1[:, 0]
    a[4:4 + MAX_POLYGON_EDGES, 4] = a1[:, 1]
    a[4 + MAX_POLYGON_EDGES:, 1] = a3[:, 0]
    a[4 + MAX_POLYGON_EDGES:, 5] = a3[:, 1]
    s_x = system.D1 @ chi_x
    s_y = system.D1 @ chi_y
    lower = np.concatenate([s_x, s_y, np.full(2 * MAX_POLYGON_EDGES, -np.inf)])
    upper = np.concatenate([s_x, s_y, b1, b3])
    qp = getattr(_QP_CACHE, 'relaxation', None)
    if qp is None:
        qp = _QP_CACHE.relaxation = _ConstrainedQp()
    x = qp.solve(p_diag, -p_diag * dxi, a, lower, upper)
    if x is None:
        raise InfeasibleGoal(
            f'no relaxation keeps the ZMP {margin} m inside the support polygons '
            f'(zmp_margin={margin}); the shrunk polygon may be empty or the start state '
            f'too fast', condition='zmp_margin', amount=margin)
    return x[:4], x[4:], True


class _CorrectionQp:
    """The constrained landing correction's sparsity pattern (4 variables, 16 rows).

    As :class:`_ConstrainedQp`: cached pattern, fresh OSQP solver per solve (determinism).
    """

    def __init__(self) -> None:
        from scipy import sparse

        pattern = np.zeros((2 * MAX_POLYGON_EDGES, 4))
        pattern[:MAX_POLYGON_EDGES, [0, 2]] = 1.0
        pattern[MAX_POLYGON_EDGES:, [1, 3]] = 1.0
        self._a_pattern = sparse.csc_matrix(pattern)
        self._a_rows = self._a_pattern.indices.copy()
        self._a_cols = np.repeat(np.arange(4), np.diff(self._a_pattern.indptr))
        p_pattern = np.zeros((4, 4))
        p_pattern[0:2, 0:2] = 1.0
        p_pattern[2:4, 2:4] = 1.0
        self._p_pattern = sparse.triu(sparse.csc_matrix(p_pattern), format='csc')
        self._p_rows = self._p_pattern.indices.copy()
        self._p_cols = np.repeat(np.arange(4), np.diff(self._p_pattern.indptr))

    def solve(self, p_dense: np.ndarray, q_lin: np.ndarray, a_dense: np.ndarray,
              upper: np.ndarray) -> np.ndarray | None:

        lower = np.full(upper.shape, -np.inf)
        a = self._a_pattern.copy()
        a.data = a_dense[self._a_rows, self._a_cols]
        p = self._p_pattern.copy()
        p.data = p_dense[self._p_rows, self._p_cols]
        solver = new_osqp()
        solver.setup(P=p, q=q_lin, A=a, l=lower, u=upper, verbose=False, eps_abs=1e-10,
                     eps_rel=1e-10, polishing=False, max_iter=50000, warm_starting=False)
        result = solver.solve(raise_error=False)
        if result.x is None or not str(result.info.status).startswith('solved'):
            return None
        if not np.all(np.isfinite(result.x)):
            return None
        return polish_qp(p_dense, q_lin, a_dense, lower, upper, np.array(result.x),
                         np.array(result.y))


def correct_constrained(jac_end: np.ndarray, end_base: np.ndarray, target: np.ndarray,
                        zmp_ref: np.ndarray, halfplanes: tuple,
                        weights: tuple[float, float, float] = (1.0, 4e-4, 1e-6)) -> np.ndarray:
    """Landing correction with the ZMP kept inside the shrunk support polygons (OSQP).

    The re-integrated end state of each axis is affine in that axis' ZMP parameters:
    ``end = end_base + jac_end @ [xZ0; xZT]`` (rows: position, velocity). Minimise
    ``wp |pos error|^2 + wv |vel error|^2 + wr |zmp - zmp_ref|^2`` over both axes subject to
    (xZ0, yZ0) inside the shrunk take-off polygon and (xZT, yZT) inside the landing one. With
    the default weights (1, 4e-4, 1e-6) a 1 mm position error costs as much as a 50 mm/s
    velocity error: the position has priority.

    Args:
        jac_end: d(end pos, end vel)/d(xZ0, xZT), shared by both axes (2x2).
        end_base: End state at zero ZMP parameters, (2 [pos, vel], 2 [x, y]).
        target: Desired end state, same layout.
        zmp_ref: Reference [xZ0; xZT] (2, 2 [x, y]) for the regulariser.
        halfplanes: ((A1, b1), (A3, b3)) of the shrunk polygons.
        weights: (wp, wv, wr).

    Returns:
        [xZ0; xZT] (2, 2 [x, y]).

    Raises:
        InfeasibleGoal: OSQP finds no solution (empty shrunk polygon).
    """
    wp, wv, wr = weights
    w = np.diag([wp, wv])
    block = jac_end.T @ w @ jac_end + wr * np.eye(2)
    p_dense = np.zeros((4, 4))
    p_dense[0:2, 0:2] = block
    p_dense[2:4, 2:4] = block
    q_lin = np.concatenate([jac_end.T @ w @ (end_base[:, k] - target[:, k]) - wr * zmp_ref[:, k]
                            for k in range(2)])
    (a1, b1), (a3, b3) = halfplanes
    a1, b1 = _pad(a1, b1)
    a3, b3 = _pad(a3, b3)
    a = np.zeros((2 * MAX_POLYGON_EDGES, 4))
    a[:MAX_POLYGON_EDGES, 0] = a1[:, 0]
    a[:MAX_POLYGON_EDGES, 2] = a1[:, 1]
    a[MAX_POLYGON_EDGES:, 1] = a3[:, 0]
    a[MAX_POLYGON_EDGES:, 3] = a3[:, 1]
    qp = getattr(_QP_CACHE, 'correction', None)
    if qp is None:
        qp = _QP_CACHE.correction = _CorrectionQp()
    x = qp.solve(p_dense, q_lin, a, np.concatenate([b1, b3]))
    if x is None:
        raise InfeasibleGoal('no landing correction keeps the ZMP inside the shrunk support '
                             'polygons', condition='zmp_margin', amount=float('nan'))
    return np.array([[x[0], x[2]], [x[1], x[3]]])
