"""Landing correction with free ZMP targets: where the auto timing finds its reach.

The paper pins the ZMP targets of eq. 13, ``xZ1`` (just before lift-off) and ``xZ2`` (just
after landing), to the centres of the take-off and landing soles. Then the ZMP of the take-off
support always drifts back to the centre, and a start moving at 0.2 m/s cannot be turned
around at all: its divergent component ``x + v / w`` keeps its sign whatever ``xZ0`` is. With
``timing='auto'`` the planner may move both targets anywhere inside the shrunk support
polygons (the ZMP then runs on the segment from ``xZ0`` to ``xZ1`` on [0, T1], and from
``xZ2`` towards ``xZT`` on [T2, T]: both ends inside means the whole segment inside).

Once z(t) is fixed, the re-integrated end state of each axis is affine in
``u = [xZ0, xZT, xZ1, xZ2]``; :func:`correct_free_targets` solves the same position-first
least squares as :func:`~bcr_hop_planner.planning.horizontal.correct_constrained`, over the
eight numbers of x and y, with the four points inside their polygons: a strictly convex QP of
8 variables and up to 32 inequalities, solved exactly by a primal active-set method started
at the (feasible) reference (:func:`active_set_qp`; OSQP needed up to 0.2 s on it at 1e-10).

Before any QP, :func:`reach_gap` tests whether any choice of the ZMP parameters inside the
bounding boxes of the shrunk polygons brings the end within ``end_tolerance`` and
``end_velocity_tolerance`` of the goal (a separating-axis test on the same affine map, tens of
microseconds): a timing it proves out of reach cannot reach the goal, with the given targets
or with free ones, so the auto timing skips its QPs (:func:`out_of_reach`).
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning.config import HopParams

_WEIGHTS = (1.0, 4e-4, 1e-6)  # position, velocity, regulariser (as correct_constrained)
# How far outside the shrunk polygons the bound still lets a ZMP parameter be [m]: more than
# the feasibility error of any solution the planner accepts (1e-12 for the exact correction,
# 1e-9 after polishing, OSQP's 1e-10).
BOUND_SLACK = 1e-6


def free_target_maps(pe1: np.ndarray, pe3: np.ndarray, flight: np.ndarray,
                     x0: np.ndarray, v0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (base (2 [pos, vel], 2 [x, y]), jac (2, 4)) with end = base + jac u per axis.

    Args:
        pe1: Take-off RKG end map, rows (pos, vel), columns (x, v, xZ1, xZ0) (2, 4).
        pe3: Landing RKG end map, columns (x, v, xZT, xZ2) (2, 4).
        flight: The ballistic flight map of (pos, vel) (2, 2).
        x0: Start COM (x, y) [m].
        v0: Start COM velocity (x, y) [m/s].
    """
    to_end = pe3[:, :2] @ flight
    base = to_end @ (pe1[:, :2] @ np.array([x0, v0]))
    jac = np.column_stack([to_end @ pe1[:, 3], pe3[:, 2], to_end @ pe1[:, 2], pe3[:, 3]])
    return base, jac


def correct_free_targets(base: np.ndarray, jac: np.ndarray, target: np.ndarray,
                         reference: np.ndarray, takeoff: tuple[np.ndarray, np.ndarray],
                         landing: tuple[np.ndarray, np.ndarray],
                         e2: float) -> np.ndarray:
    """Position-first landing correction over xZ0, xZT, xZ1, xZ2 of both axes.

    Args:
        base: End state at u = 0, (2 [pos, vel], 2 [x, y]).
        jac: d(end pos, end vel)/du, shared by both axes (2, 4).
        target: Desired end state, same layout as ``base``.
        reference: Regulariser's reference u (4, 2 [x, y]).
        takeoff: (A1, b1): ``A1 p <= b1`` is p inside the shrunk take-off polygon.
        landing: (A3, b3): the same for the landing polygon.
        e2: ``exp(-beta wT (T - T2))``: zmp(T) = (1 - e2) xZT + e2 xZ2.

    Returns:
        u (4, 2 [x, y]): rows xZ0, xZT, xZ1, xZ2.

    Raises:
        InfeasibleGoal: The reference is not feasible (an empty shrunk polygon) or the
            active-set method does not converge.
    """
    wp, wv, wr = _WEIGHTS
    w = np.diag([wp, wv])
    block = jac.T @ w @ jac + wr * np.eye(4)
    p_dense = np.zeros((8, 8))
    p_dense[:4, :4] = block
    p_dense[4:, 4:] = block
    q_lin = np.concatenate([jac.T @ w @ (base[:, k] - target[:, k]) - wr * reference[:, k]
                            for k in range(2)])
    (a1, b1), (a3, b3) = takeoff, landing
    rows = []
    uppers = []
    for a, b, weights in ((a1, b1, {0: 1.0}), (a1, b1, {2: 1.0}), (a3, b3, {3: 1.0}),
                          (a3, b3, {1: 1.0 - e2, 3: e2})):
        block_rows = np.zeros((a.shape[0], 8))
        for index, weight in weights.items():
            block_rows[:, index] += weight * a[:, 0]
            block_rows[:, 4 + index] += weight * a[:, 1]
        rows.append(block_rows)
        uppers.append(b)
    a_dense = np.vstack(rows)
    upper = np.concatenate(uppers)
    start = np.concatenate([reference[:, 0], reference[:, 1]])
    x = active_set_qp(p_dense, q_lin, a_dense, upper, start)
    if x is None:
        raise InfeasibleGoal('no landing correction with free ZMP targets keeps the ZMP inside '
                             'the shrunk support polygons', condition='zmp_margin',
                             amount=float('nan'))
    return np.column_stack([x[:4], x[4:]])


def active_set_qp(p_mat: np.ndarray, q_lin: np.ndarray, a_mat: np.ndarray, b: np.ndarray,
                  x: np.ndarray, tol: float = 1e-8,
                  max_iterations: int = 200) -> np.ndarray | None:
    """Minimise ``1/2 x^T P x + q^T x`` subject to ``A x <= b`` (P positive definite).

    The primal active-set method (Nocedal and Wright, Algorithm 16.3) from the feasible point
    ``x``: each iteration solves the equality-constrained problem of the working set (its KKT
    system, least squares so that dependent rows do no harm), steps to the nearest blocking
    constraint, or drops the constraint of the most negative multiplier. Deterministic, and
    exact at convergence. A step below ``tol`` (the variables are ZMP positions [m]) or one
    that no longer lowers the cost counts as zero: P's condition number reaches 1e10 for long
    support phases, and its round-off would otherwise make the method cycle.

    Returns:
        The minimiser, or None if ``x`` is infeasible or the method does not converge.
    """
    x = np.array(x, dtype=float)
    if np.any(a_mat @ x > b + 1e-9):
        return None
    n = x.size
    working: list[int] = []
    for _ in range(max_iterations):
        gradient = p_mat @ x + q_lin
        a_w = a_mat[working]
        m = len(working)
        kkt = np.zeros((n + m, n + m))
        kkt[:n, :n] = p_mat
        kkt[:n, n:] = a_w.T
        kkt[n:, :n] = a_w
        solution = np.linalg.lstsq(kkt, np.concatenate([-gradient, np.zeros(m)]),
                                   rcond=None)[0]
        step, multipliers = solution[:n], solution[n:]
        decrease = -(gradient @ step + 0.5 * step @ p_mat @ step)
        if np.max(np.abs(step)) <= tol or decrease <= 1e-15 * (1.0 + abs(x @ gradient)):
            # a zero step (to the round-off of an ill-conditioned P: |step| <= tol [m])
            if m == 0 or np.min(multipliers) >= -1e-12:
                return x
            working.pop(int(np.argmin(multipliers)))
            continue
        slope = a_mat @ step
        alpha, blocking = 1.0, -1
        for i in np.flatnonzero(slope > 1e-15):
            if i in working:
                continue
            ratio = max(0.0, (b[i] - a_mat[i] @ x) / slope[i])
            if ratio < alpha:
                alpha, blocking = ratio, int(i)
        x = x + alpha * step
        if blocking >= 0:
            working.append(blocking)
    return None


def _box(polygon: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) (2,) of a box holding the polygon shrunk by margin, and BOUND_SLACK more.

    The shrunk convex polygon is the set of points at least ``margin`` inside every edge, so
    it lies ``margin`` inside the bounding box of the polygon (empty shrunk set: the centre).
    """
    low = polygon.min(axis=0) + margin
    high = polygon.max(axis=0) - margin
    if np.any(low > high):
        centre = 0.5 * (low + high)
        low, high = np.minimum(low, centre), np.maximum(high, centre)
    return low - BOUND_SLACK, high + BOUND_SLACK


def reach_gap(base: np.ndarray, jac: np.ndarray, poly_take: np.ndarray, poly_land: np.ndarray,
              margin: float, e2: float, target: np.ndarray, tolerances: tuple[float, float],
              fixed: Optional[tuple[np.ndarray, np.ndarray]] = None,
              ) -> tuple[float, float, str]:
    """How far every admissible choice of the ZMP parameters stays from the goal's tolerances.

    With ``end = base + jac u`` per axis (:func:`free_target_maps`) and
    ``zmp(T) = (1 - e2) xZT + e2 xZ2``, the end (position, velocity) of one axis is affine in
    ``v = (xZ0, zmp(T), xZ1, xZ2)`` of that axis, each of which the planner keeps inside a
    shrunk polygon: xZ0 and xZ1 the take-off one, zmp(T) and xZ2 the landing one. Relaxed to
    the polygons' bounding boxes (:func:`_box`), the ends of one axis fill a zonotope in the
    (position, velocity) plane; a plan can land within tolerance only if it meets the box
    ``target +- (end_tolerance, end_velocity_tolerance)``. Two convex polygons are disjoint
    exactly when their projections on one of their edge normals are (the separating axis
    theorem): the two coordinate axes and the normals of the four generators.

    Args:
        base: End state (pos, vel) x (x, y) at u = 0 (2, 2).
        jac: d(end)/d(xZ0, xZT, xZ1, xZ2), shared by both axes (2, 4).
        poly_take: Take-off support polygon (k, 2) [m].
        poly_land: Landing support polygon (k, 2) [m].
        margin: The ZMP margin [m].
        e2: ``exp(-beta wT (T - T2))``, < 1.
        target: Desired end state (pos, vel) x (x, y) (2, 2).
        tolerances: (end_tolerance [m], end_velocity_tolerance [m/s]).
        fixed: (xZ1, xZ2) when the targets are the given support centres, else None (free).

    Returns:
        (gap, extra, condition): the largest separation (> 0: no admissible choice lands
        within the tolerances), the tolerance increase it would take along the separating
        direction (in the unit of ``condition``), and ``'end_tolerance'`` or
        ``'end_velocity_tolerance'``.
    """
    coeff = jac.copy()  # columns xZ0, zmp(T), xZ1, xZ2
    coeff[:, 1] = jac[:, 1] / (1.0 - e2)
    coeff[:, 3] = jac[:, 3] - jac[:, 1] * (e2 / (1.0 - e2))
    (take_low, take_high), (land_low, land_high) = _box(poly_take, margin), _box(poly_land,
                                                                                margin)
    if fixed is None:
        low = np.array([take_low, land_low, take_low, land_low])  # (4, 2 [x, y])
        high = np.array([take_high, land_high, take_high, land_high])
    else:
        low = np.array([take_low, land_low, fixed[0], fixed[1]])
        high = np.array([take_high, land_high, fixed[0], fixed[1]])
    offset = base + coeff @ (0.5 * (low + high)) - target  # zonotope centre - box centre (2, 2)
    tol = np.array(tolerances)
    # directions: the coordinate axes, then the normals of the generators (shared by x and y)
    normals = np.empty((6, 2))
    normals[:2] = np.eye(2)
    normals[2:, 0] = -coeff[1]
    normals[2:, 1] = coeff[0]
    n_abs = np.abs(normals)
    gaps = (np.abs(normals @ offset) - np.abs(normals @ coeff) @ (0.5 * (high - low))
            - (n_abs @ tol)[:, None])  # (6 directions, 2 axes)
    j = int(np.argmax(gaps)) // 2
    gap = float(np.max(gaps))
    if gap <= 0.0:  # (then the normal may be zero)
        return gap, 0.0, 'end_tolerance'
    position = n_abs[j, 0] * tol[1] >= n_abs[j, 1] * tol[0]
    if position:
        return gap, gap / n_abs[j, 0], 'end_tolerance'
    return gap, gap / n_abs[j, 1], 'end_velocity_tolerance'


def out_of_reach(base: np.ndarray, jac: np.ndarray, poly_take: np.ndarray,
                 poly_land: np.ndarray, e2: float, target: np.ndarray, params: HopParams,
                 fixed: Optional[tuple[np.ndarray, np.ndarray]] = None,
                 ) -> Optional[InfeasibleGoal]:
    """The rejection of a timing that :func:`reach_gap` proves out of reach, or None.

    Args:
        base: As :func:`reach_gap`.
        jac: As :func:`reach_gap`.
        poly_take: As :func:`reach_gap`.
        poly_land: As :func:`reach_gap`.
        e2: As :func:`reach_gap`.
        target: As :func:`reach_gap`.
        params: The hop parameters (``zmp_margin``, ``end_tolerance``,
            ``end_velocity_tolerance``).
        fixed: As :func:`reach_gap`.
    """
    gap, extra, condition = reach_gap(
        base, jac, poly_take, poly_land, params.zmp_margin, e2, target,
        (params.end_tolerance, params.end_velocity_tolerance), fixed)
    if gap <= 0.0:
        return None
    return InfeasibleGoal(
        f'goal out of reach: with the ZMP {params.zmp_margin} m inside the feet no COM ends '
        f'within end_tolerance={params.end_tolerance} m and end_velocity_tolerance='
        f'{params.end_velocity_tolerance} m/s of the goal with T1={params.T1:.4f} s, '
        f'T2={params.T2:.4f} s, T={params.T:.4f} s (it would take '
        + (f'{extra:.4f} m more end_tolerance' if condition == 'end_tolerance' else
           f'{extra:.3f} m/s more end_velocity_tolerance') + '); hop less far',
        condition=condition, amount=extra)
