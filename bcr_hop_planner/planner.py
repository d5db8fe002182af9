"""Plan one hop (or a sequence) with the enhanced BCR method: the public planner API.

Pipeline of :func:`plan_hop`:

1. Reach checks (hop distance, yaw change, ground height change: :class:`HopParams` limits).
2. Vertical z(t) (:mod:`bcr_hop_planner.vertical`), take-off heights above the take-off ground,
   landing heights above the landing ground.
3. Omega of each support phase for the constant-omega BCR closed form. ``paper`` mode: the
   natural reading of the paper for a robot at rest, ``w0 = sqrt(g / (z0 - zZ0))`` and
   ``wT = sqrt(g / (zT - zZT))``. ``default`` mode: the root of the time average of the true
   ``w^2(t) = (z'' + g) / (z - zZ)`` over the phase (trapezoid on the RKG grid); it is exact
   for a constant w^2, uses the measured start acceleration when the state is not at rest, and
   keeps the interference that the landing correction has to absorb small.
4. BCR for x and y (:mod:`bcr_hop_planner.horizontal`), ZMP targets from the feet: centre of the
   take-off soles before lift-off, centre of the landing soles after landing.
5. Interference absorption: eq. 4 re-integrated with w^2(t) by Runge-Kutta-Gill
   (:mod:`bcr_hop_planner.rkg`), ``rkg_steps_per_phase`` steps in each support phase (aligned
   with T1 and T2), ballistic flight; zZ is the ground under the current support.
6. Landing correction (beyond the paper): the desired end position and velocity fed to the
   relaxation are shifted so that the re-integrated COM ends on the goal position and velocity.
   With z(t) fixed everything is affine, so the closed form needs one 2x2 solve per axis and
   no extra integration (the RKG end state is an affine map of the ZMP parameters); the
   constrained mode iterates the same Newton step through the QP (at most 6 times).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from bcr_hop_planner.config import ComState, FootGeometry, FootPose, HopGoal, HopParams
from bcr_hop_planner.config import StartState
from bcr_hop_planner.exceptions import ConfigError, InfeasibleGoal
from bcr_hop_planner.feet import support_polygon, swing_pose, wrap_angle, blend
from bcr_hop_planner.horizontal import BcrSystem, bcr_system, polygon_halfplanes
from bcr_hop_planner.horizontal import relax_closed_form, relax_constrained
from bcr_hop_planner.rkg import support_phase_maps
from bcr_hop_planner.sample import PlanSample, sole_transform
from bcr_hop_planner.vertical import VerticalProfile, plan_vertical, poly_eval

_EMPTY_POLYGON = np.zeros((0, 2))
_MAX_CORRECTION_ITERATIONS = 6
_CORRECTION_TOL = 1e-9  # [m], [m/s]


@dataclass(frozen=True)
class PlanReport:
    """The numbers of one plan (``bcr-hop plan --json``); tuples are (x, y).

    Attributes:
        xZ0: Relaxed ZMP at t = 0 of the uncorrected plan [m].
        xZT: Relaxed ZMP at T of the uncorrected plan [m].
        xT: Relaxed COM end position of the uncorrected plan [m].
        vT: Relaxed COM end velocity of the uncorrected plan [m/s].
        x1: COM at lift-off of the uncorrected BCR plan [m].
        v1: COM velocity at lift-off of the uncorrected BCR plan [m/s].
        xZ0_executed: ZMP at t = 0 of the executed (corrected) plan [m].
        xZT_executed: ZMP parameter xZT of the executed plan [m].
        desired_end: Desired COM end position [m].
        end_error_plan: xT of the uncorrected plan minus desired [m].
        end_error_rkg: Re-integrated COM at T (uncorrected) minus desired [m].
        end_error_corrected: Executed COM at T minus desired [m].
        end_velocity_error_rkg: Re-integrated velocity at T (uncorrected) minus desired [m/s].
        end_velocity_error_corrected: Executed velocity at T minus desired [m/s].
        min_fz_margin: min of z'' + g over both support phases [m/s^2] (< 0: pulling).
        min_zmp_margin: min distance of the executed ZMP inside the support polygon over both
            support phases [m] (< 0: outside).
        w0: Omega used in the take-off phase [1/s].
        wT: Omega used in the landing phase [1/s].
        used_qp: Whether OSQP was needed (constrained mode, closed form infeasible).
        correction_iterations: Landing-correction iterations done.
    """

    xZ0: tuple[float, float]
    xZT: tuple[float, float]
    xT: tuple[float, float]
    vT: tuple[float, float]
    x1: tuple[float, float]
    v1: tuple[float, float]
    xZ0_executed: tuple[float, float]
    xZT_executed: tuple[float, float]
    desired_end: tuple[float, float]
    end_error_plan: tuple[float, float]
    end_error_rkg: tuple[float, float]
    end_error_corrected: tuple[float, float]
    end_velocity_error_rkg: tuple[float, float]
    end_velocity_error_corrected: tuple[float, float]
    min_fz_margin: float
    min_zmp_margin: float
    w0: float
    wT: float
    used_qp: bool
    correction_iterations: int


def _pair(v) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def _mean_yaw(a: float, b: float) -> float:
    return a + 0.5 * wrap_angle(b - a)


def _check_reach(start: StartState, goal: HopGoal, params: HopParams) -> None:
    mid0 = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    distance = float(np.linalg.norm(goal.landing_midpoint_in_world - mid0))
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
    if foot_gap > 1e-6:
        raise InfeasibleGoal(
            f'the two take-off soles must be on one ground level, got z='
            f'{start.left_foot.position_in_world[2]} and {start.right_foot.position_in_world[2]}',
            condition='takeoff_ground', amount=foot_gap)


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

    def __init__(self, params: HopParams, start: StartState, goal: HopGoal, feet: FootGeometry,
                 vertical: VerticalProfile, system: BcrSystem, zmp: dict, grids: dict,
                 report: PlanReport, polygons: tuple[np.ndarray, np.ndarray]) -> None:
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
        self.end_feet = goal.foot_poses(feet)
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
        w2 = (az + p.gravity) / (z - ground)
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
        try:
            t = float(t)
        except (TypeError, ValueError) as exn:
            raise ConfigError(f'sample time must be a number, got t={t!r}') from exn
        if not t >= 0.0 or t == math.inf:
            raise ConfigError(f'sample time must be finite and >= 0 s, got t={t}')
        p = self.params
        if t > p.T:
            parts = self._settled
            left, right = self._transforms_end
            return PlanSample(
                t, 'settled', parts['com'], np.zeros(3), np.zeros(3), parts['zmp'], left,
                right, True, True, self.goal.yaw, 1.0, 0.0, self._polygon_landing)
        pos, vel, acc = self._com(t)
        w_w0, w_a = self._weights(t)
        yaw = self._start_yaw + self._yaw_change * blend(t / p.T)[0]
        if t <= p.T1:
            phase = 'takeoff_support'
            left, right = self._transforms_start
            zx, zy = self.zmp_xy(t)
            zmp = np.array([zx, zy, self.vertical.ground_takeoff])
            polygon = self._polygon_takeoff
            contact = True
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

    def executed_grid(self) -> dict:
        """Return the RKG grid of both support phases: {'takeoff'|'landing': (t, x, y, vx, vy)}."""
        out = {}
        for name, t0 in (('takeoff', 0.0), ('landing', self.params.T2)):
            h, n, rows = self._grids[name]
            arr = np.array(rows)
            out[name] = (t0 + h * np.arange(n + 1), arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
        return out


def _omegas(vertical: VerticalProfile, params: HopParams, z0: float,
            grids: tuple) -> tuple[float, float]:
    g = params.gravity
    if params.vertical_mode == 'paper':
        w0 = math.sqrt(g / (z0 - vertical.ground_takeoff))
        wT = math.sqrt(g / (vertical.ground_landing + params.zT - vertical.ground_landing))
        return w0, wT
    out = []
    for t, w2 in grids:
        mean = float(np.trapezoid(w2, t) / (t[-1] - t[0]))
        if not mean > 0.0:
            raise InfeasibleGoal(f'mean w^2 over a support phase is {mean} <= 0',
                                 condition='omega', amount=-mean)
        out.append(math.sqrt(mean))
    return out[0], out[1]


def _w2_function(vertical: VerticalProfile, coeffs: tuple, t0: float, ground: float, g: float):
    c = np.array(coeffs)
    c2 = np.polynomial.polynomial.polyder(c, 2)

    def w2(t: np.ndarray) -> np.ndarray:
        s = t - t0
        return (np.polynomial.polynomial.polyval(s, c2) + g) / (
            np.polynomial.polynomial.polyval(s, c) - ground)
    return w2


def plan_hop(start: StartState, goal: HopGoal, params: HopParams = HopParams(),
             feet: FootGeometry = FootGeometry(), *, force_qp: bool = False) -> HopPlan:
    """Plan one hop from ``start`` to ``goal``.

    Args:
        start: Measured start state (COM may move; current sole placements).
        goal: Landing placement, yaw, ground height and desired COM end state.
        params: Hop parameters.
        feet: Foot geometry.
        force_qp: Constrained mode only: always solve the QP with OSQP (benchmarks, tests).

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
    _check_reach(start, goal, params)
    g = params.gravity
    com = start.com
    x0 = com.position_in_world
    v0 = com.velocity_in_world
    ground0 = start.ground_height
    ground1 = goal.ground_height
    vertical = plan_vertical(float(x0[2]), float(v0[2]), float(com.acceleration_in_world[2]),
                             params, ground0, ground1)
    n = params.rkg_steps_per_phase
    t_take = np.linspace(0.0, params.T1, n + 1)
    t_land = np.linspace(params.T2, params.T, n + 1)
    w2_take = _w2_function(vertical, vertical.coeffs_takeoff, 0.0, ground0, g)
    w2_land = _w2_function(vertical, vertical.coeffs_landing, params.T2, ground1, g)
    w0, wT = _omegas(vertical, params, float(x0[2]),
                     ((t_take, w2_take(t_take)), (t_land, w2_land(t_land))))
    system = bcr_system(w0, wT, params.beta, params.T1, params.T2, params.T)

    landing = goal.foot_poses(feet)
    poly_take = support_polygon(start.left_foot, start.right_foot, feet)
    poly_land = support_polygon(landing[0], landing[1], feet)
    zmp1 = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    zmp2 = 0.5 * (landing[0].position_in_world[:2] + landing[1].position_in_world[:2])
    desired = goal.landing_midpoint_in_world + goal.com_end_offset
    desired_v = goal.com_end_velocity
    chis = [system.chi(float(x0[k]), float(v0[k]), float(zmp1[k]), float(zmp2[k]))
            for k in range(2)]
    dxis = [np.array([zmp1[k], zmp2[k], desired[k], desired_v[k] / wT]) for k in range(2)]

    def relax(shift: list) -> tuple[list, bool]:
        d = [dxis[k] + np.array([0.0, 0.0, shift[k][0], shift[k][1]]) for k in range(2)]
        if params.zmp_mode == 'closed_form':
            return [relax_closed_form(system, chis[k], d[k], params.q) for k in range(2)], False
        xi_x, xi_y, used = relax_constrained(system, chis[0], chis[1], d[0], d[1], params.q,
                                             poly_take, poly_land, params.zmp_margin,
                                             force_qp=force_qp)
        return [xi_x, xi_y], used

    zero = [np.zeros(2), np.zeros(2)]
    xis, used_qp = relax(zero)
    etas = [system.M @ np.concatenate([chis[k], xis[k][2:]]) for k in range(2)]

    # RKG maps (shared by x and y)
    e_take = lambda t: np.exp(-params.beta * w0 * t)  # noqa: E731
    e_land = lambda t: np.exp(-params.beta * wT * (t - params.T2))  # noqa: E731
    p_take = support_phase_maps(t_take, w2_take, e_take)
    p_land = support_phase_maps(t_land, w2_land, e_land)
    tf = params.T2 - params.T1
    flight = np.array([[1.0, tf], [0.0, 1.0]])
    pe1 = p_take[-1, :2]
    pe3 = p_land[-1, :2]

    def end_state(k: int, xz0: float, xzt: float) -> np.ndarray:
        y1 = pe1 @ np.array([x0[k], v0[k], zmp1[k], xz0])
        y2 = flight @ y1
        return pe3 @ np.array([y2[0], y2[1], xzt, zmp2[k]])

    # d(end)/d(xZ0, xZT)
    jac_end = np.column_stack([pe3[:, :2] @ flight @ pe1[:, 3], pe3[:, 2]])
    # d(xZ0, xZT)/d(shift of desired xT, vT/wT) for the closed form
    d = np.hstack([np.eye(2), -system.D2])
    qd = np.asarray(params.q)[:, None] * d.T
    k_mat = np.eye(4) - qd @ np.linalg.solve(d @ qd, d)
    jac = jac_end @ k_mat[:2, 2:4]
    target = [np.array([desired[k], desired_v[k]]) for k in range(2)]
    ends_rkg = [end_state(k, xis[k][0], xis[k][1]) for k in range(2)]
    xis_exec = xis
    ends = ends_rkg
    iterations = 0
    if params.landing_correction:
        shift = [np.zeros(2), np.zeros(2)]
        try:
            jac_inv = np.linalg.inv(jac)
        except np.linalg.LinAlgError:
            jac_inv = np.linalg.pinv(jac)
        for iterations in range(1, _MAX_CORRECTION_ITERATIONS + 1):
            errors = [target[k] - ends[k] for k in range(2)]
            if max(float(np.max(np.abs(e))) for e in errors) < _CORRECTION_TOL:
                iterations -= 1
                break
            shift = [shift[k] + jac_inv @ errors[k] for k in range(2)]
            xis_exec, used = relax(shift)
            used_qp = used_qp or used
            ends = [end_state(k, xis_exec[k][0], xis_exec[k][1]) for k in range(2)]
            if params.zmp_mode == 'closed_form':
                break

    # executed trajectory on the grids
    y0 = np.array([[x0[0], x0[1]], [v0[0], v0[1]], [zmp1[0], zmp1[1]],
                   [xis_exec[0][0], xis_exec[1][0]]])
    traj1 = p_take[:, :2] @ y0  # (n+1, 2 [pos, vel], 2 [x, y])
    lift = traj1[-1]
    land0 = flight @ lift
    y3 = np.array([land0[0], land0[1], [xis_exec[0][1], xis_exec[1][1]], [zmp2[0], zmp2[1]]])
    traj3 = p_land[:, :2] @ y3
    h1 = params.T1 / n
    h3 = (params.T - params.T2) / n
    grids = {
        'takeoff': (h1, n, traj1.reshape(n + 1, 4).tolist()),
        'landing': (h3, n, traj3.reshape(n + 1, 4).tolist()),
        'liftoff': (float(lift[0, 0]), float(lift[0, 1]), float(lift[1, 0]), float(lift[1, 1])),
    }
    zmp = {'x0': (float(xis_exec[0][0]), float(xis_exec[1][0])),
           'x1': (float(zmp1[0]), float(zmp1[1])),
           'x2': (float(zmp2[0]), float(zmp2[1])),
           'xT': (float(xis_exec[0][1]), float(xis_exec[1][1]))}

    # ZMP margin on the grids
    margins = []
    for poly, t_grid, start_key, end_key, w, t0 in (
            (poly_take, t_take, 'x0', 'x1', w0, 0.0), (poly_land, t_land, 'x2', 'xT', wT,
                                                       params.T2)):
        a, b = polygon_halfplanes(poly, 0.0)
        e = np.exp(-params.beta * w * (t_grid - t0))[:, None]
        zs = np.array(zmp[start_key])
        ze = np.array(zmp[end_key])
        if start_key == 'x0':
            pts = ze - (ze - zs) * e
        else:
            pts = ze - (ze - zs) * e
        margins.append(float(np.min(b[None, :] - pts @ a.T)))
    end_pos = np.array([traj3[-1, 0, 0], traj3[-1, 0, 1]])
    end_vel = np.array([traj3[-1, 1, 0], traj3[-1, 1, 1]])
    report = PlanReport(
        xZ0=_pair([xis[0][0], xis[1][0]]), xZT=_pair([xis[0][1], xis[1][1]]),
        xT=_pair([xis[0][2], xis[1][2]]), vT=_pair([xis[0][3] * wT, xis[1][3] * wT]),
        x1=_pair([etas[0][3], etas[1][3]]), v1=_pair([etas[0][4], etas[1][4]]),
        xZ0_executed=zmp['x0'], xZT_executed=zmp['xT'], desired_end=_pair(desired),
        end_error_plan=_pair([xis[0][2] - desired[0], xis[1][2] - desired[1]]),
        end_error_rkg=_pair([ends_rkg[0][0] - desired[0], ends_rkg[1][0] - desired[1]]),
        end_error_corrected=_pair(end_pos - desired),
        end_velocity_error_rkg=_pair([ends_rkg[0][1] - desired_v[0],
                                      ends_rkg[1][1] - desired_v[1]]),
        end_velocity_error_corrected=_pair(end_vel - desired_v),
        min_fz_margin=vertical.min_fz_margin, min_zmp_margin=min(margins), w0=w0, wT=wT,
        used_qp=bool(used_qp), correction_iterations=int(iterations))
    values = [v for f in report.__dataclass_fields__ for v in np.ravel(getattr(report, f))]
    if not np.all(np.isfinite(np.array(values, dtype=float))):
        raise InfeasibleGoal(f'the plan is not finite: {report}', condition='finite',
                             amount=float('nan'))
    return HopPlan(params, start, goal, feet, vertical, system, zmp, grids, report,
                   (poly_take, poly_land))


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


def standing_sample(start: StartState, t: float = 0.0,
                    feet: FootGeometry = FootGeometry()) -> PlanSample:
    """Return an idle hold sample: COM held at its start position at rest, ZMP under it.

    Args:
        start: The state to hold (its COM velocity is ignored: the hold is at rest).
        t: Time stamp of the sample [s], finite and >= 0.
        feet: Foot geometry (for the support polygon).

    Raises:
        ConfigError: t is negative or not finite.
    """
    try:
        t = float(t)
    except (TypeError, ValueError) as exn:
        raise ConfigError(f'sample time must be a number, got t={t!r}') from exn
    if not t >= 0.0 or t == math.inf:
        raise ConfigError(f'sample time must be finite and >= 0 s, got t={t}')
    pos = start.com.position_in_world
    left, right = start.left_foot, start.right_foot
    return PlanSample(
        t, 'settled', pos, np.zeros(3), np.zeros(3),
        np.array([pos[0], pos[1], start.ground_height]),
        sole_transform(left.position_in_world, left.yaw),
        sole_transform(right.position_in_world, right.yaw), True, True,
        _mean_yaw(left.yaw, right.yaw), 1.0, 0.0, support_polygon(left, right, feet))


_ = poly_eval
