"""The timing-dependent part of one hop plan, computed once and shared by its ZMP variants.

:func:`prepare_hop` is steps 2-5 of :func:`~bcr_hop_planner.planning.planner.plan_hop` up to
the relaxation: the vertical profile, the omegas and the BCR system, the support polygons and
their half-planes, the closed-form relaxation as an affine map, and the RKG maps of the
executed end state. None of it depends on how the ZMP parameters are then chosen, so with
auto timing the plan with the given ZMP targets and the plan with free ZMP targets
(:mod:`bcr_hop_planner.planning.targets`) of one timing share one :class:`HopSetup`
(:class:`SetupCache`), and the reach test
(:func:`~bcr_hop_planner.planning.targets.reach_gap`) reads its end-state maps before any QP
is solved.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from bcr_hop_planner.planning.config import FootGeometry, FootPose, HopGoal, HopParams
from bcr_hop_planner.planning.config import StartState
from bcr_hop_planner.planning.feet import support_polygon
from bcr_hop_planner.planning.horizontal import BcrSystem, bcr_system, polygon_halfplanes
from bcr_hop_planner.planning.rkg import gill_prefix_maps
from bcr_hop_planner.planning.vertical import plan_vertical, poly_on_grid, VerticalProfile


@dataclass(frozen=True)
class HopSetup:
    """Everything of one hop plan that precedes the choice of the ZMP parameters.

    Arrays with a last axis of 2 hold the x and y axes as columns.

    Attributes:
        vertical: The vertical profile.
        w0: Take-off omega [1/s].
        wT: Landing omega [1/s].
        system: The BCR system.
        landing: (left, right) landing sole placements.
        poly_take: Take-off support polygon (k, 2) [m].
        poly_land: Landing support polygon (k, 2) [m].
        zmp1: Take-off support centre, the ZMP target xZ1 (2,) [m].
        zmp2: Landing support centre, the ZMP target xZ2 (2,) [m].
        desired: Desired end COM position (2,) [m].
        desired_v: Desired end COM velocity (2,) [m/s].
        chi: (x0, v0/w0, xZ1, xZ2) (4, 2).
        dxi: Desired (xZ0, xZT, xT, vT/wT) (4, 2).
        k_mat: Closed-form relaxation ``xi = k_mat dxi + l_chi`` (4, 4).
        l_chi: Its constant part (4, 2).
        takeoff_halfplanes: (A1, b1) of the shrunk take-off polygon.
        landing_halfplanes: (A3, b3) of the shrunk landing polygon.
        e2: ``exp(-beta wT (T - T2))`` [-].
        halfplanes: The constraints on (xZ0, xZT) with xZ1, xZ2 fixed.
        e_take: ZMP decay factors on the take-off half-step grid (2n + 1,).
        e_land: The same on the landing grid.
        p_take: RKG prefix maps of the take-off phase.
        p_land: RKG prefix maps of the landing phase.
        flight: Ballistic map of (pos, vel) over the flight (2, 2).
        end_base: End state (pos, vel) at xZ0 = xZT = 0 (2, 2).
        jac_end: d(end pos, end vel)/d(xZ0, xZT) (2, 2).
        target: Desired end state (pos, vel) (2, 2).
    """

    vertical: VerticalProfile
    w0: float
    wT: float
    system: BcrSystem
    landing: tuple[FootPose, FootPose]
    poly_take: np.ndarray
    poly_land: np.ndarray
    zmp1: np.ndarray
    zmp2: np.ndarray
    desired: np.ndarray
    desired_v: np.ndarray
    chi: np.ndarray
    dxi: np.ndarray
    k_mat: np.ndarray
    l_chi: np.ndarray
    takeoff_halfplanes: tuple[np.ndarray, np.ndarray]
    landing_halfplanes: tuple[np.ndarray, np.ndarray]
    e2: float
    halfplanes: tuple
    e_take: np.ndarray
    e_land: np.ndarray
    p_take: np.ndarray
    p_land: np.ndarray
    flight: np.ndarray
    end_base: np.ndarray
    jac_end: np.ndarray
    target: np.ndarray


def omegas(params: HopParams, z0: float, ground0: float) -> tuple[float, float]:
    """Omega of each support phase for the constant-omega BCR (planner module docstring)."""
    g = params.gravity
    return math.sqrt(g / (z0 - ground0)), math.sqrt(g / params.zT)


def w2_half(coeffs: tuple, h: float, n: int, ground: float, g: float) -> np.ndarray:
    """w^2 = max(0, (z'' + g) / (z - ground)) at the 2n + 1 half-step times of one phase.

    The ground cannot pull: where a (paper-mode) profile asks for z'' + g < 0 the contact
    force, and with it the horizontal force m w^2 (x - xZ), is zero. (The default profile
    never gets there.)
    """
    w2 = (poly_on_grid(coeffs, h * n, 2 * n, 2) + g) / (poly_on_grid(coeffs, h * n, 2 * n, 0)
                                                       - ground)
    return np.maximum(w2, 0.0)


def hop_support(start: StartState, goal: HopGoal, feet: FootGeometry, margin: float) -> tuple:
    """The supports of a hop, the same for every timing.

    Returns:
        (landing soles, take-off polygon, landing polygon, xZ1, xZ2, (A1, b1), (A3, b3)) with
        the half-planes of the polygons shrunk by ``margin`` [m].
    """
    landing = goal.foot_poses(feet)
    poly_take = support_polygon(start.left_foot, start.right_foot, feet)
    poly_land = support_polygon(landing[0], landing[1], feet)
    zmp1 = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    zmp2 = 0.5 * (landing[0].position_in_world[:2] + landing[1].position_in_world[:2])
    return (landing, poly_take, poly_land, zmp1, zmp2, polygon_halfplanes(poly_take, margin),
            polygon_halfplanes(poly_land, margin))


def prepare_hop(start: StartState, goal: HopGoal, params: HopParams, feet: FootGeometry,
                support: Optional[tuple] = None) -> HopSetup:
    """Compute the :class:`HopSetup` of one hop (inputs already checked).

    Args:
        start: Start state.
        goal: Hop goal.
        params: Hop parameters.
        feet: Foot geometry.
        support: :func:`hop_support` of these inputs, if already known.

    Raises:
        InfeasibleGoal: No vertical profile avoids pulling (from ``plan_vertical``).
    """
    g = params.gravity
    com = start.com
    x0 = com.position_in_world
    v0 = com.velocity_in_world
    ground0 = start.ground_height
    ground1 = goal.ground_height
    vertical = plan_vertical(float(x0[2]), float(v0[2]), float(com.acceleration_in_world[2]),
                             params, ground0, ground1)
    n = params.rkg_steps_per_phase
    h1 = params.T1 / n
    h3 = (params.T - params.T2) / n
    w2_take = w2_half(vertical.coeffs_takeoff, h1, n, ground0, g)
    w2_land = w2_half(vertical.coeffs_landing, h3, n, ground1, g)
    w0, wT = omegas(params, float(x0[2]), ground0)
    system = bcr_system(w0, wT, params.beta, params.T1, params.T2, params.T)

    if support is None:
        support = hop_support(start, goal, feet, params.zmp_margin)
    landing, poly_take, poly_land, zmp1, zmp2, (a1, b1), (a3, b3) = support
    desired = goal.landing_midpoint_in_world + goal.com_end_offset
    desired_v = goal.com_end_velocity
    # columns are the x and y axes from here on
    chi = np.array([x0[:2], v0[:2] / w0, zmp1, zmp2])  # (4, 2)
    dxi = np.array([zmp1, zmp2, desired, desired_v / wT])  # (4, 2)

    # closed form (eq. 20) as an affine map: xi = K dxi + L chi (shared by x and y)
    d_mat = np.hstack([np.eye(2), -system.D2])
    qd = np.asarray(params.q)[:, None] * d_mat.T
    gain = qd @ np.linalg.inv(d_mat @ qd)
    k_mat = np.eye(4) - gain @ d_mat
    l_chi = gain @ (system.D1 @ chi)
    # ZMP inside the shrunk polygons throughout both support phases, as linear inequalities:
    # on [0, T1] the ZMP runs from xZ0 (at t = 0) towards the centre xZ1, so "xZ0 inside"; on
    # [T2, T] it runs from the centre xZ2 to zmp(T) = (1 - E2) xZT + E2 xZ2 (E2 =
    # exp(-beta wT (T - T2))), so "zmp(T) inside": A ((1 - E2) xZT + E2 xZ2) <= b.
    e2 = math.exp(-params.beta * wT * (params.T - params.T2))
    halfplanes = ((a1, b1), ((1.0 - e2) * a3, b3 - e2 * (a3 @ zmp2)))

    # RKG maps (shared by x and y)
    e_take = np.exp((-params.beta * w0 * 0.5 * h1) * np.arange(2 * n + 1))
    e_land = np.exp((-params.beta * wT * 0.5 * h3) * np.arange(2 * n + 1))
    p_take, p_land = gill_prefix_maps(np.array([h1, h3]), np.stack([w2_take, w2_land]),
                                      np.stack([e_take, e_land]))
    tf = params.T2 - params.T1
    flight = np.array([[1.0, tf], [0.0, 1.0]])
    pe1 = p_take[-1, :2]
    pe3 = p_land[-1, :2]
    # end state (pos, vel) x (x, y) is affine in (xZ0, xZT): end = base + J [xZ0; xZT]
    y1_base = pe1[:, :3] @ np.array([x0[:2], v0[:2], zmp1])
    end_base = pe3[:, :2] @ (flight @ y1_base) + np.outer(pe3[:, 3], zmp2)
    jac_end = np.column_stack([pe3[:, :2] @ flight @ pe1[:, 3], pe3[:, 2]])
    return HopSetup(
        vertical=vertical, w0=w0, wT=wT, system=system, landing=landing, poly_take=poly_take,
        poly_land=poly_land, zmp1=zmp1, zmp2=zmp2, desired=desired, desired_v=desired_v,
        chi=chi, dxi=dxi, k_mat=k_mat, l_chi=l_chi, takeoff_halfplanes=(a1, b1),
        landing_halfplanes=(a3, b3), e2=e2, halfplanes=halfplanes, e_take=e_take,
        e_land=e_land, p_take=p_take, p_land=p_land, flight=flight, end_base=end_base,
        jac_end=jac_end, target=np.array([desired, desired_v]))


class SetupCache:
    """The setups of the last few (goal, params) of one start and foot geometry.

    :func:`~bcr_hop_planner.planning.planner.plan_hop` keeps one per call: its auto timing
    plans the given timing first with the given ZMP targets, then with free targets, and tests
    a timing (:func:`~bcr_hop_planner.planning.targets.reach_gap`) before it plans it. A hit
    needs the very same goal and params objects (``is``), so that a setup is only reused for
    exactly its inputs.
    """

    SIZE = 16  # more than the plans and tests of one auto-timing search

    def __init__(self, start: StartState, feet: FootGeometry) -> None:
        """Cache the setups of hops from ``start`` with ``feet``."""
        self._start = start
        self._feet = feet
        self._entries: list[tuple[HopGoal, HopParams, HopSetup]] = []
        self._support: Optional[tuple] = None  # (goal, zmp_margin, hop_support(...))

    def get(self, goal: HopGoal, params: HopParams) -> HopSetup:
        """Return the setup of ``goal`` with ``params``, computed unless it is cached."""
        for goal_, params_, setup in self._entries:
            if goal_ is goal and params_ is params:
                return setup
        support = self._support
        if support is None or support[0] is not goal or support[1] != params.zmp_margin:
            support = self._support = (goal, params.zmp_margin, hop_support(
                self._start, goal, self._feet, params.zmp_margin))
        setup = prepare_hop(self._start, goal, params, self._feet, support[2])
        self._entries = self._entries[1 - self.SIZE:] + [(goal, params, setup)]
        return setup
