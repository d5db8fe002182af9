"""Plan one hop (or a sequence) with the enhanced BCR method: the public planner API.

Pipeline of :func:`plan_hop`:

1. Reach checks (hop distance, yaw change, ground height change: :class:`HopParams` limits).
2. Vertical z(t) (:mod:`bcr_hop_planner.planning.vertical`), take-off heights above the
   take-off ground, landing heights above the landing ground.
3. Omega of each support phase for the constant-omega BCR closed form, in both modes: the LIPM
   frequency at the start and end heights, ``w0 = sqrt(g / (z0 - zZ0))`` and
   ``wT = sqrt(g / zT)`` (zT above the landing ground). This is eq. 7 at rest (the paper's
   w(0), w(T) for a robot that starts and ends standing) and is kept when the start is not at
   rest: the measured velocity and acceleration enter through the boundary conditions and the
   re-integration, not through omega. (Alternatives measured on the 25 test scenarios: the
   root of the time-average of the true w^2(t) over each phase gives 20-50 mm of
   vertical-horizontal interference at the end of a standing hop instead of 0.3-0.8 mm.)
4. BCR for x and y (:mod:`bcr_hop_planner.planning.horizontal`), ZMP targets from the feet:
   centre of the take-off soles before lift-off, centre of the landing soles after landing.
5. Interference absorption: eq. 4 re-integrated with w^2(t) by Runge-Kutta-Gill
   (:mod:`bcr_hop_planner.planning.rkg`), ``rkg_steps_per_phase`` steps in each support phase
   (aligned with T1 and T2), ballistic flight; zZ is the ground under the current support. Where a
   paper-mode profile would pull (z'' + g < 0) w^2 is taken as 0: the ground cannot pull, so
   there is no horizontal force either (with it the paper's example ends 8.6 mm from the goal
   after RKG, the paper reports "within 8 mm"; without it, 25 mm).
6. Landing correction (beyond the paper): the desired end position and velocity fed to the
   relaxation are shifted so that the re-integrated COM ends on the goal position and velocity.
   With z(t) fixed everything is affine, so the closed form needs one 2x2 solve per axis and
   no extra integration (the RKG end state is an affine map of the ZMP parameters). In the
   constrained mode, if that exact correction would take the ZMP out of the shrunk polygons,
   a position-first QP over (xZ0, yZ0, xZT, yZT) (:func:`horizontal.correct_constrained`)
   is solved instead, and if the executed end still misses the goal by more than
   ``end_tolerance`` / ``end_velocity_tolerance`` the goal is out of reach: ``InfeasibleGoal``.
7. Sanity: an executed end more than ``max_hop_distance`` from the goal raises
   ``InfeasibleGoal(condition='diverged')`` in every mode; all numerics run under
   ``np.errstate(over/divide/invalid='raise')`` and arithmetic failures become
   ``InfeasibleGoal(condition='numerics')``.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from bcr_hop_planner.planning.config import ComState, FootGeometry, FootPose, HopGoal, HopParams
from bcr_hop_planner.planning.config import StartState
from bcr_hop_planner.planning.blend import blend_com, fit_reference_blend, ReferenceBlend
from bcr_hop_planner.exceptions import ConfigError, InfeasibleGoal
from bcr_hop_planner.planning.feet import swing_pose, wrap_angle, blend
from bcr_hop_planner.planning.hop_setup import HopSetup, prepare_hop, SetupCache
from bcr_hop_planner.planning.horizontal import BcrSystem
from bcr_hop_planner.planning.horizontal import correct_constrained, relax_constrained
from bcr_hop_planner.planning.report import PlanReport
from bcr_hop_planner.planning.sample import PlanSample, sample_time, sole_transform
from bcr_hop_planner.planning.sample import standing_sample  # noqa: F401 (planner API)
from bcr_hop_planner.planning.targets import correct_free_targets, free_target_maps
from bcr_hop_planner.planning.targets import out_of_reach
from bcr_hop_planner.planning.timing import plan_timed
from bcr_hop_planner.planning.vertical import VerticalProfile

_EMPTY_POLYGON = np.zeros((0, 2))


def _zmp_inside(xi: np.ndarray, halfplanes: tuple, tol: float = 1e-12) -> bool:
    """Whether (xZ0, yZ0) and (xZT, yZT) of xi (4, 2) satisfy the shrunk polygons."""
    (a1, b1), (a3, b3) = halfplanes
    return bool(np.all(a1 @ xi[0] <= b1 + tol) and np.all(a3 @ xi[1] <= b3 + tol))


def _pair(v) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def _mean_yaw(a: float, b: float) -> float:
    return a + 0.5 * wrap_angle(b - a)


def _check_reach(start: StartState, goal: HopGoal, params: HopParams) -> None:
    mid0 = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    distance = math.hypot(*(goal.landing_midpoint_in_world - mid0).tolist())  # no overflow
    if distance > params.max_hop_distance:
        raise InfeasibleGoal(
            f'hop distance {distance:.4f} m (landing midpoint '
            f'{goal.landing_midpoint_in_world.tolist()} from take-off midpoint {mid0.tolist()})'
            f' exceeds max_hop_distance={params.max_hop_distance} m',
            condition='max_hop_distance', amount=distance - params.max_hop_distance)
    for name, foot in (('left', start.left_foot), ('right', start.right_foot)):
        change = abs(wrap_angle(goal.yaw - foot.yaw))
        if change > params.max_yaw_change:
            raise InfeasibleGoal(
                f'yaw change of the {name} foot {change:.4f} rad (goal yaw={goal.yaw}, '
                f'foot yaw={foot.yaw}) exceeds max_yaw_change={params.max_yaw_change} rad',
                condition='max_yaw_change', amount=change - params.max_yaw_change)
    change = abs(goal.ground_height - start.ground_height)
    if change > params.max_ground_change:
        raise InfeasibleGoal(
            f'ground height change {change:.4f} m (goal ground_height={goal.ground_height}, '
            f'take-off ground {start.ground_height}) exceeds max_ground_change='
            f'{params.max_ground_change} m', condition='max_ground_change',
            amount=change - params.max_ground_change)
    foot_gap = abs(float(start.left_foot.position_in_world[2]
                         - start.right_foot.position_in_world[2]))
    if foot_gap > TAKEOFF_GROUND_TOLERANCE:
        raise InfeasibleGoal(
            f'the two take-off soles must be on one ground level (within '
            f'{TAKEOFF_GROUND_TOLERANCE} m), got z={start.left_foot.position_in_world[2]} and '
            f'{start.right_foot.position_in_world[2]}',
            condition='takeoff_ground', amount=foot_gap - TAKEOFF_GROUND_TOLERANCE)


# Measured soles (an estimator, a simulator) never sit at exactly one height; within this the
# take-off ground is their mean (StartState.ground_height) [m].
TAKEOFF_GROUND_TOLERANCE = 0.005


class HopPlan:
    """One planned hop: the executed (re-integrated, corrected) trajectory, sampled at any t.

    Attributes:
        params: Hop parameters.
        start: Start state.
        goal: Hop goal.
        feet: Foot geometry.
        duration: ``params.T`` [s].
        vertical: The vertical profile.
        system: The BCR system (shared by x and y).
        end_state: COM state at T of the executed trajectory.
        end_feet: (left, right) landing placements.
        end_start_state: ``StartState(end_state, *end_feet)``, the start of the next hop.
        report: The plan's numbers.
        reference: The COM state the published reference was in at the hop start when it
            differs from ``start.com`` (None: the plan starts on it).
        reference_blend: The offset from the plan to ``reference`` that the samples fade out
            (:mod:`bcr_hop_planner.planning.blend`), or None.
    """

    params: HopParams
    start: StartState
    goal: HopGoal
    feet: FootGeometry
    duration: float
    vertical: VerticalProfile
    system: BcrSystem
    end_state: ComState
    end_feet: tuple[FootPose, FootPose]
    end_start_state: StartState
    report: PlanReport
    reference: Optional[ComState] = None
    reference_blend: Optional[ReferenceBlend] = None

    def __init__(self, params: HopParams, start: StartState, goal: HopGoal, feet: FootGeometry,
                 vertical: VerticalProfile, system: BcrSystem, zmp: dict, grids: dict,
                 report: PlanReport, polygons: tuple[np.ndarray, np.ndarray],
                 landing: tuple[FootPose, FootPose]) -> None:
        """Store a finished plan (built by :func:`plan_hop`; not meant to be called directly)."""
        self.params = params
        self.start = start
        self.goal = goal
        self.feet = feet
        self.duration = params.T
        self.vertical = vertical
        self.system = system
        self._zmp = zmp
        self._grids = grids
        self.report = report
        self._polygon_takeoff, self._polygon_landing = polygons
        self.end_feet = landing
        self._start_yaw = _mean_yaw(start.left_foot.yaw, start.right_foot.yaw)
        self._yaw_change = wrap_angle(goal.yaw - self._start_yaw)
        self._transforms_start = (
            sole_transform(start.left_foot.position_in_world, start.left_foot.yaw),
            sole_transform(start.right_foot.position_in_world, start.right_foot.yaw))
        self._transforms_end = tuple(sole_transform(f.position_in_world, f.yaw)
                                     for f in self.end_feet)
        pos, vel, acc = self._com(params.T)
        self.end_state = ComState(np.array(pos), np.array(vel), np.array(acc))
        self.end_start_state = StartState(self.end_state, *self.end_feet)
        self._settled = self._settled_sample_parts()

    # ---- trajectory evaluation -------------------------------------------------------------
    def zmp_xy(self, t: float) -> Optional[tuple[float, float]]:
        """Return the planned (= executed) ZMP (x, y) at t [m], None in flight."""
        p = self.params
        z = self._zmp
        if t <= p.T1:
            e = math.exp(-p.beta * self.system.w0 * max(t, 0.0))
            return (z['x1'][0] - (z['x1'][0] - z['x0'][0]) * e,
                    z['x1'][1] - (z['x1'][1] - z['x0'][1]) * e)
        if t < p.T2:
            return None
        e = math.exp(-p.beta * self.system.wT * (min(t, p.T) - p.T2))
        return (z['xT'][0] - (z['xT'][0] - z['x2'][0]) * e,
                z['xT'][1] - (z['xT'][1] - z['x2'][1]) * e)

    def _com(self, t: float) -> tuple[list, list, list]:
        p = self.params
        z, vz, az = self.vertical.evaluate(t)
        if p.T1 < t < p.T2:
            lo = self._grids['liftoff']
            s = t - p.T1
            return ([lo[0] + lo[2] * s, lo[1] + lo[3] * s, z], [lo[2], lo[3], vz], [0.0, 0.0, az])
        if t <= p.T1:
            grid = self._grids['takeoff']
            s = max(t, 0.0)
            ground = self.vertical.ground_takeoff
        else:
            grid = self._grids['landing']
            s = min(t, p.T) - p.T2
            ground = self.vertical.ground_landing
        h, n_steps, rows = grid
        n = min(int(s / h), n_steps - 1)
        tau = s / h - n
        a, b = rows[n], rows[n + 1]  # (x, y, vx, vy)
        t2 = tau * tau
        t3 = t2 * tau
        h00 = 2 * t3 - 3 * t2 + 1
        h10 = t3 - 2 * t2 + tau
        h01 = -2 * t3 + 3 * t2
        h11 = t3 - t2
        d00 = (6 * t2 - 6 * tau) / h
        d10 = 3 * t2 - 4 * tau + 1
        d01 = (-6 * t2 + 6 * tau) / h
        d11 = 3 * t2 - 2 * tau
        x = h00 * a[0] + h10 * h * a[2] + h01 * b[0] + h11 * h * b[2]
        y = h00 * a[1] + h10 * h * a[3] + h01 * b[1] + h11 * h * b[3]
        vx = d00 * a[0] + d10 * a[2] + d01 * b[0] + d11 * b[2]
        vy = d00 * a[1] + d10 * a[3] + d01 * b[1] + d11 * b[3]
        w2 = max((az + p.gravity) / (z - ground), 0.0)  # the ground cannot pull
        zx, zy = self.zmp_xy(t)
        return [x, y, z], [vx, vy, vz], [w2 * (x - zx), w2 * (y - zy), az]

    def _weights(self, t: float) -> tuple[float, float]:
        p = self.params
        if t <= p.T1:
            return (p.T1 - t) / p.T1, t / p.T1
        if t < p.T2:
            return 0.0, 1.0
        return (t - p.T2) / (p.T - p.T2), (p.T - t) / (p.T - p.T2)

    def _settled_sample_parts(self) -> dict:
        pos = self.end_state.position_in_world
        return {
            'com': pos,
            'zmp': np.array([pos[0], pos[1], self.vertical.ground_landing]),
        }

    def sample(self, t: float) -> PlanSample:
        """Return the plan at time t [s].

        Args:
            t: Time since the start of the hop [s]; t > T gives phase ``'settled'`` (the end
                position held at rest, ZMP under the COM).

        Raises:
            ConfigError: t is negative, NaN or not a number.
        """
        t = sample_time(t)
        p = self.params
        if t > p.T:
            parts = self._settled
            left, right = self._transforms_end
            return PlanSample(
                t, 'settled', parts['com'], np.zeros(3), np.zeros(3), parts['zmp'], left,
                right, True, True, self._start_yaw + self._yaw_change, 1.0, 0.0,
                self._polygon_landing)
        pos, vel, acc = self._com(t)
        blend_now = self.reference_blend is not None and t < self.reference_blend.duration_s
        w_w0, w_a = self._weights(t)
        yaw = self._start_yaw + self._yaw_change * blend(t / p.T)[0]
        if t <= p.T1:
            phase = 'takeoff_support'
            left, right = self._transforms_start
            zx, zy = self.zmp_xy(t)
            zmp = np.array([zx, zy, self.vertical.ground_takeoff])
            polygon = self._polygon_takeoff
            contact = True
            if blend_now:  # the offset to the old reference, and the ZMP of the blended COM
                pos, vel, acc, zmp_xy = blend_com((pos, vel, acc), self.reference_blend, t,
                                                  self.vertical.ground_takeoff, p.gravity)
                if zmp_xy is not None:
                    zmp = np.array([zmp_xy[0], zmp_xy[1], self.vertical.ground_takeoff])
        elif t < p.T2:
            phase = 'flight'
            lp, ly = swing_pose(self.start.left_foot, self.end_feet[0], t, p.T1, p.T2,
                                p.lift_height)
            rp, ry = swing_pose(self.start.right_foot, self.end_feet[1], t, p.T1, p.T2,
                                p.lift_height)
            left, right = sole_transform(lp, ly), sole_transform(rp, ry)
            zmp = None
            polygon = _EMPTY_POLYGON
            contact = False
        else:
            phase = 'landing_support'
            left, right = self._transforms_end
            zx, zy = self.zmp_xy(t)
            zmp = np.array([zx, zy, self.vertical.ground_landing])
            polygon = self._polygon_landing
            contact = True
        return PlanSample(t, phase, np.array(pos), np.array(vel), np.array(acc), zmp, left,
                          right, contact, contact, yaw, w_w0, w_a, polygon)


def plan_hop(start: StartState, goal: HopGoal, params: HopParams = HopParams(),
             feet: FootGeometry = FootGeometry(), *, force_qp: bool = False,
             explain: bool = True, reference: Optional[ComState] = None) -> HopPlan:
    """Plan one hop from ``start`` to ``goal``.

    With ``params.timing == 'auto'`` (constrained mode with landing correction) a goal that
    the given T1, T2, T cannot reach gets the fastest timing within the robot's bounds
    (:mod:`bcr_hop_planner.planning.timing`); the returned plan's ``params`` carry it.

    Args:
        start: Measured start state (COM may move; current sole placements).
        goal: Landing placement, yaw, ground height and desired COM end state.
        params: Hop parameters.
        feet: Foot geometry.
        force_qp: Constrained mode only: always solve the QP with OSQP (benchmarks, tests).
        explain: Auto timing: a rejection names the nearest reachable landing point (a
            bisection along the ray to the goal, ~10-30 ms); False skips it.
        reference: Where the published COM reference is at the hop start (the previous
            hop's end state) when ``start.com`` is an estimate that differs from it; the
            samples then start on it and join the plan within ``params.reference_blend``
            (:mod:`bcr_hop_planner.planning.blend`). None: they start on the plan.

    Returns:
        The plan.

    Raises:
        ConfigError: Inputs of the wrong type.
        InfeasibleGoal: A reach limit is exceeded, no vertical profile avoids pulling, or no
            relaxation keeps the ZMP inside the support polygon.
    """
    for name, value, kind in (('start', start, StartState), ('goal', goal, HopGoal),
                              ('params', params, HopParams), ('feet', feet, FootGeometry)):
        if not isinstance(value, kind):
            raise ConfigError(f'{name} must be a {kind.__name__}, got {type(value).__name__}')
    if reference is not None and not isinstance(reference, ComState):
        raise ConfigError(f'reference must be a ComState or None, got {type(reference).__name__}')
    if not (params.timing == 'auto' and params.zmp_mode == 'constrained'
            and params.landing_correction):
        _check_reach(start, goal, params)
        plan = _plan_checked(start, goal, params, feet, force_qp)
    else:
        setups = SetupCache(start, feet)  # a timing's setup, shared by its plans and test

        def plan_fn(goal_: HopGoal, params_: HopParams, free_targets: bool,
                    test: bool = False) -> Optional[HopPlan]:
            _check_reach(start, goal_, params_)
            return _plan_checked(start, goal_, params_, feet, force_qp, free_targets, setups,
                                 test)
        plan = plan_timed(start, goal, params, plan_fn, explain)
    if reference is not None:
        _attach_blend(plan, reference)
    return plan


def _attach_blend(plan: HopPlan, reference: ComState) -> None:
    """Give ``plan`` its samples' offset to ``reference`` (:mod:`planning.blend`)."""
    plan.reference = reference
    params = plan.params  # the plan's own timing (auto timing may have chosen it)
    with np.errstate(over='raise', divide='raise', invalid='raise', under='ignore'):
        pos, vel, _ = plan._com(0.0)
        def zmp_of(blend: ReferenceBlend, t: float) -> np.ndarray:
            c, _, _, zmp_xy = blend_com(plan._com(t), blend, t, plan.vertical.ground_takeoff,
                                        params.gravity)
            return c[:2] if zmp_xy is None else zmp_xy

        plan.reference_blend = fit_reference_blend(
            reference, np.array(pos), np.array(vel), params, plan._polygon_takeoff, zmp_of)


def _plan_checked(start: StartState, goal: HopGoal, params: HopParams, feet: FootGeometry,
                  force_qp: bool, free_targets: bool = False,
                  setups: Optional[SetupCache] = None, test: bool = False) -> Optional[HopPlan]:
    """:func:`_plan_hop` with arithmetic failures turned into InfeasibleGoal.

    ``test``: only the reach test of free targets (:func:`_prove_reach`); returns None.
    """
    try:
        with np.errstate(over='raise', divide='raise', invalid='raise', under='ignore'):
            setup = None if setups is None else setups.get(goal, params)
            if test:
                _prove_reach(setup or prepare_hop(start, goal, params, feet), start, params, True)
                return None
            return _plan_hop(start, goal, params, feet, force_qp, free_targets, setup)
    except (ArithmeticError, np.linalg.LinAlgError) as exn:
        raise InfeasibleGoal(
            f'numerical failure while planning ({type(exn).__name__}: {exn}); the hop '
            f'parameters are probably extreme (T1={params.T1}, T2={params.T2}, T={params.T}, '
            f'beta={params.beta})', condition='numerics', amount=float('nan')) from exn


def _prove_reach(s: HopSetup, start: StartState, params: HopParams, free_targets: bool) -> None:
    """Raise the rejection of a timing that :func:`targets.out_of_reach` proves out of reach."""
    rejection = out_of_reach(
        *free_target_maps(s.p_take[-1, :2], s.p_land[-1, :2], s.flight,
                          start.com.position_in_world[:2], start.com.velocity_in_world[:2]),
        s.poly_take, s.poly_land, s.e2, s.target, params,
        None if free_targets else (s.zmp1, s.zmp2))
    if rejection is not None:
        raise rejection


def _plan_hop(start: StartState, goal: HopGoal, params: HopParams, feet: FootGeometry,
              force_qp: bool, free_targets: bool = False,
              setup: Optional[HopSetup] = None) -> HopPlan:
    """The body of :func:`plan_hop` (inputs already checked), from ``setup`` if given."""
    s = prepare_hop(start, goal, params, feet) if setup is None else setup
    com = start.com
    x0 = com.position_in_world
    v0 = com.velocity_in_world
    n = params.rkg_steps_per_phase
    h1 = params.T1 / n
    h3 = (params.T - params.T2) / n
    vertical, w0, wT, system, landing = s.vertical, s.w0, s.wT, s.system, s.landing
    poly_take, poly_land, zmp1, zmp2 = s.poly_take, s.poly_land, s.zmp1, s.zmp2
    desired, desired_v, chi, dxi, k_mat, l_chi = (s.desired, s.desired_v, s.chi, s.dxi,
                                                  s.k_mat, s.l_chi)
    (a1, b1), (a3, b3), e2, halfplanes = (s.takeoff_halfplanes, s.landing_halfplanes, s.e2,
                                          s.halfplanes)
    e_take, e_land, p_take, p_land, flight = s.e_take, s.e_land, s.p_take, s.p_land, s.flight
    pe1, pe3, end_base, jac_end, target = (s.p_take[-1, :2], s.p_land[-1, :2], s.end_base,
                                           s.jac_end, s.target)
    # auto timing: a timing proved out of reach (targets.reach_gap) skips its QPs; with the
    # given targets only where OSQP would run, so that a near goal's plan does the same work
    auto = params.timing == 'auto' and params.zmp_mode == 'constrained' \
        and params.landing_correction
    if auto and free_targets:
        _prove_reach(s, start, params, True)

    def relax(shift: np.ndarray) -> tuple[np.ndarray, bool]:
        """Relaxed xi (4, 2) for the desired values shifted by ``shift`` (2, 2) in xT, vT/wT."""
        d = dxi.copy()
        d[2:] += shift
        closed = k_mat @ d + l_chi
        if params.zmp_mode == 'closed_form' or free_targets:  # free: the correction's QP
            return closed, False
        if auto and not _zmp_inside(closed, halfplanes):
            _prove_reach(s, start, params, False)
        xi_x, xi_y, used = relax_constrained(
            system, chi[:, 0], chi[:, 1], d[:, 0], d[:, 1], params.q, poly_take, poly_land,
            params.zmp_margin, force_qp=force_qp, closed_form=(closed[:, 0], closed[:, 1]),
            halfplanes=halfplanes)
        return np.column_stack([xi_x, xi_y]), used

    xi, used_qp = relax(np.zeros((2, 2)))
    eta = system.M @ np.vstack([chi, xi[2:]])  # (8, 2) uncorrected BCR plan

    def end_state(xi_: np.ndarray) -> np.ndarray:
        return end_base + jac_end @ xi_[:2]

    ends_rkg = end_state(xi)
    xi_exec = xi
    ends = ends_rkg
    iterations = 0
    if params.landing_correction:
        # closed form: shift the desired (xT, vT/wT) fed to eq. 20 so that the re-integrated
        # end state hits the target; exact in one linear solve (everything is affine)
        jac = jac_end @ k_mat[:2, 2:4]
        try:
            shift = np.linalg.solve(jac, target - ends)
        except np.linalg.LinAlgError:
            shift = np.linalg.lstsq(jac, target - ends, rcond=None)[0]
        d = dxi.copy()
        d[2:] += shift
        xi_exec = k_mat @ d + l_chi
        iterations = 1
        if params.zmp_mode == 'constrained' and not _zmp_inside(xi_exec, halfplanes) \
                and not free_targets:
            # the exact correction leaves the polygon: position-first QP on the ZMP parameters
            if auto:
                _prove_reach(s, start, params, False)
            zmp_params = correct_constrained(jac_end, end_base, target, xi[:2], halfplanes)
            xi_exec = np.vstack([zmp_params, xi_exec[2:]])
            used_qp = True
            iterations = 2
        ends = end_state(xi_exec)
        if free_targets and params.zmp_mode == 'constrained' and not _zmp_inside(
                xi_exec, halfplanes):
            # auto timing: the ZMP targets xZ1, xZ2 move inside the feet too (planning/targets),
            # started from the (feasible) support centres
            base, jac = free_target_maps(pe1, pe3, flight, x0[:2], v0[:2])
            u = correct_free_targets(base, jac, target, np.vstack([zmp1, zmp2, zmp1, zmp2]),
                                     (a1, b1), (a3, b3), e2)
            xi_exec = np.vstack([u[:2], xi_exec[2:]])
            zmp1, zmp2 = u[2], u[3]
            used_qp = True
            iterations = 3

    # executed trajectory on the grids
    y0 = np.array([x0[:2], v0[:2], zmp1, xi_exec[0]])
    traj1 = p_take[:, :2] @ y0  # (n+1, 2 [pos, vel], 2 [x, y])
    lift = traj1[-1]
    land0 = flight @ lift
    y3 = np.array([land0[0], land0[1], xi_exec[1], zmp2])
    traj3 = p_land[:, :2] @ y3
    grids = {
        'takeoff': (h1, n, traj1.reshape(n + 1, 4).tolist()),
        'landing': (h3, n, traj3.reshape(n + 1, 4).tolist()),
        'liftoff': (float(lift[0, 0]), float(lift[0, 1]), float(lift[1, 0]), float(lift[1, 1])),
    }
    zmp = {'x0': _pair(xi_exec[0]), 'x1': _pair(zmp1), 'x2': _pair(zmp2),
           'xT': _pair(xi_exec[1])}

    # ZMP margin on the half-step grids (the ZMP moves monotonically on a segment)
    margins = []
    for (a, b), e_half, zs, ze in (((a1, b1), e_take, xi_exec[0], zmp1),
                                   ((a3, b3), e_land, zmp2, xi_exec[1])):
        pts = ze - (ze - zs) * e_half[:, None]
        margins.append(float(np.min(b[None, :] - pts @ a.T)) + params.zmp_margin)
    end_pos = traj3[-1, 0]
    end_vel = traj3[-1, 1]
    report = PlanReport(
        xZ0=_pair(xi[0]), xZT=_pair(xi[1]), xT=_pair(xi[2]), vT=_pair(xi[3] * wT),
        x1=_pair(eta[3]), v1=_pair(eta[4]),
        xZ0_executed=zmp['x0'], xZT_executed=zmp['xT'], desired_end=_pair(desired),
        end_error_plan=_pair(xi[2] - desired),
        end_error_rkg=_pair(ends_rkg[0] - desired),
        end_error_corrected=_pair(end_pos - desired),
        end_velocity_error_rkg=_pair(ends_rkg[1] - desired_v),
        end_velocity_error_corrected=_pair(end_vel - desired_v),
        min_fz_margin=vertical.min_fz_margin, min_fz_away=vertical.min_fz_away,
        min_zmp_margin=min(margins), w0=w0, wT=wT,
        used_qp=bool(used_qp), correction_iterations=int(iterations))
    miss = float(np.hypot(*report.end_error_corrected))
    if miss > params.max_hop_distance:
        raise InfeasibleGoal(
            f'the executed COM ends {miss:.4f} m from the goal, more than max_hop_distance='
            f'{params.max_hop_distance} m: the start state cannot be brought to this goal '
            f'(start velocity {com.velocity_in_world.tolist()} m/s)', condition='diverged',
            amount=miss - params.max_hop_distance)
    if params.zmp_mode == 'constrained' and params.landing_correction:
        miss_v = float(np.hypot(*report.end_velocity_error_corrected))
        if miss > params.end_tolerance or miss_v > params.end_velocity_tolerance:
            raise InfeasibleGoal(
                f'goal out of reach: with the ZMP {params.zmp_margin} m inside the feet the COM '
                f'ends {miss:.4f} m from the goal (end_tolerance={params.end_tolerance} m) '
                f'with a velocity error of {miss_v:.3f} m/s (end_velocity_tolerance='
                f'{params.end_velocity_tolerance} m/s); hop less far'
                + (", or lengthen T - T2 (or let the planner choose: timing='auto')"
                   if params.timing == 'fixed' else ''),
                condition='end_tolerance' if miss > params.end_tolerance
                else 'end_velocity_tolerance',
                amount=miss - params.end_tolerance if miss > params.end_tolerance
                else miss_v - params.end_velocity_tolerance)
    if not (np.all(np.isfinite(traj1)) and np.all(np.isfinite(traj3))
            and np.all(np.isfinite(xi)) and math.isfinite(report.min_zmp_margin)):
        raise InfeasibleGoal(f'the plan is not finite: {report}', condition='finite',
                             amount=float('nan'))
    return HopPlan(params, start, goal, feet, vertical, system, zmp, grids, report,
                   (poly_take, poly_land), landing)


def plan_sequence(start: StartState, goals: Sequence[HopGoal],
                  params: HopParams = HopParams(),
                  feet: FootGeometry = FootGeometry()) -> list[HopPlan]:
    """Plan hops one after the other, each from the state in which the previous one ended.

    Args:
        start: Start of the first hop.
        goals: One goal per hop.
        params: Hop parameters (shared).
        feet: Foot geometry.

    Returns:
        One plan per goal; ``plans[i + 1].start == plans[i].end_start_state``.
    """
    plans: list[HopPlan] = []
    state = start
    for goal in goals:
        plan = plan_hop(state, goal, params, feet)
        plans.append(plan)
        state = plan.end_start_state
    return plans
