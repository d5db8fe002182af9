"""The landing support replanned from the measured touchdown (BCR from an arbitrary state).

A hop plan assumes that the feet touch the ground at ``T2``. A real robot touches down a little
earlier or later, at a COM state that differs from the plan. :func:`replan_landing` plans the
landing support phase again from the measured COM state at the measured touchdown instant
``t_td``, for the same support duration ``h = T - T2`` (so the hop now ends at ``t_td + h``):

- **Vertical:** :func:`~bcr_hop_planner.planning.vertical.plan_landing_vertical`, from the
  measured height and vertical velocity (``z'' = -g`` at touchdown, continuous with the flight)
  to the planned end height at rest, never pulling.
- **Horizontal:** the BCR ZMP of the landing phase (eq. 13), ``xZ(s) = xZT - (xZT - xZ2)
  exp(-beta wT s)`` from the landing support centre ``xZ2``, and the COM given by eq. 4,
  ``x'' = w^2(t) (x - xZ)``, with the true ``w^2(t) = (z'' + g) / (z - zground)`` of the new
  vertical profile, integrated (RK4, ``STEPS`` steps) from the measured ``(x, x')``. The ODE is
  linear in ``xZT``, so the end state is an affine function of ``xZT``, obtained exactly from two
  integrations; ``xZT`` is the BCR relaxation (eq. 19) with that true end state: it minimises
  ``(xZT - xZT_d)^2 / q2 + (xT - xT_d)^2 / q3 + ((vT - vT_d) / wT)^2 / q4`` with the desired
  values of the original plan (support centre, the goal's end COM state), subject to the ZMP
  staying inside the landing polygon shrunk by ``zmp_margin`` (it moves on a segment from the
  centre, so its end point decides; the constrained optimum is a weighted projection onto a
  convex polygon, found exactly edge by edge). No interference is left: the sampled COM
  satisfies eq. 4 with the sampled ZMP up to the integration error.

:class:`LandingReplan` has the interface the controller uses of a
:class:`~bcr_hop_planner.planning.planner.HopPlan` (``sample``, ``duration``, ``end_state``,
``end_start_state``, ``end_feet``, ``start``, ``goal``, ``params``, ``feet``): before ``t_td``
it is the original plan, after it the new landing. :func:`flight_sample` extends a flight whose
touchdown has not come at ``T2``: feet held at their landing poses, the COM reference at its
planned landing height.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, StartState
from bcr_hop_planner.planning.feet import blend
from bcr_hop_planner.planning.horizontal import polygon_halfplanes
from bcr_hop_planner.planning.sample import PlanSample, sole_transform
from bcr_hop_planner.planning.vertical import plan_landing_vertical, poly_eval, poly_grid

STEPS = 200  # RK4 steps over the landing support
#: Landing support durations tried, as multiples of T - T2, until the soles need not limit the
#: ZMP (a longer support brakes the same velocity with a smaller ZMP excursion).
SUPPORT_STRETCHES = (1.0, 1.25, 1.5)
MAX_TOUCHDOWN_POSITION_ERROR_M = 0.05
#: MeasuredFlight: the soles' descent joins the body's between these fractions of the flight.
APPROACH_START, APPROACH_END = 0.5, 0.8  # a measured COM farther than this from the plan: refused


def _shrunk_vertices(polygon: np.ndarray, margin: float) -> np.ndarray:
    """Vertices (CCW) of a convex CCW polygon shrunk by ``margin`` [m]."""
    normals, offsets = polygon_halfplanes(polygon, margin)
    n = len(normals)
    out = []
    for k in range(n):  # vertex k+1 is the intersection of edges k and k+1
        a = np.array([normals[k], normals[(k + 1) % n]])
        b = np.array([offsets[k], offsets[(k + 1) % n]])
        out.append(np.linalg.solve(a, b))
    return np.array(out)


def _weighted_projection(target: np.ndarray, weights: np.ndarray,
                         vertices: np.ndarray) -> np.ndarray:
    """Argmin over the convex polygon of ``sum(weights * (p - target)^2)`` (exact)."""
    normals, offsets = polygon_halfplanes(vertices, 0.0)
    if np.all(normals @ target <= offsets + 1e-12):
        return target
    best, best_cost = None, math.inf
    for k in range(len(vertices)):
        a, b = vertices[k], vertices[(k + 1) % len(vertices)]
        e = b - a
        denominator = float(np.sum(weights * e * e))
        lam = 0.0 if denominator <= 0.0 else float(np.sum(weights * e * (target - a))
                                                     / denominator)
        point = a + min(max(lam, 0.0), 1.0) * e
        cost = float(np.sum(weights * (point - target) ** 2))
        if cost < best_cost:
            best, best_cost = point, cost
    return best


class LandingReplan:
    """A hop whose landing support was replanned from the measured touchdown.

    Attributes:
        original: The plan that was in flight.
        t_touchdown: Hop time of the measured touchdown [s].
        duration: New end of the hop, ``t_touchdown + stretch (T - T2)`` [s].
        stretch: The landing support lasts ``stretch`` times the planned one.
        params, start, goal, feet, end_feet: Those of the original plan.
        ground_height: Ground height under the landing feet [m].
        end_state: COM state at ``duration``.
        end_start_state: ``StartState(end_state, *end_feet)``.
        zmp_end_in_world: The relaxed end ZMP target ``(xZT, yZT)`` [m].
        end_error_m: Distance of the end COM (x, y) from the original plan's end [m].
        zmp_limited: Whether the soles limited the ZMP, so that the landing ends
            ``end_error_m`` away from the planned end instead of on it.
        min_fz_margin: min of ``z'' + g`` over the new landing support [m/s^2].
    """

    def __init__(self, original: Any, t_touchdown: float, com: ComState,
                 ground_height: float, stretch: float = 1.0) -> None:
        """Plan the new landing (use :func:`replan_landing`, which validates the inputs)."""
        p = original.params
        g = p.gravity
        h = (p.T - p.T2) * stretch
        self.stretch = float(stretch)
        self.original = original
        self.params, self.start, self.goal, self.feet = (original.params, original.start,
                                                         original.goal, original.feet)
        self.t_touchdown = float(t_touchdown)
        self.duration = self.t_touchdown + h
        self.ground_height = float(ground_height)
        z_end = self.ground_height + p.zT
        pos = np.asarray(com.position_in_world, dtype=float)
        vel = np.asarray(com.velocity_in_world, dtype=float)
        coeffs, u = plan_landing_vertical(float(pos[2]), float(vel[2]), z_end, h, p)
        self._coeffs = coeffs
        self.min_fz_margin = float(np.min(u))
        w_t = math.sqrt(g / p.zT)
        beta = p.beta
        left, right = original.end_feet
        shift = np.array([0.0, 0.0, self.ground_height - original.goal.ground_height])
        self.end_feet = (replace(left, position_in_world=left.position_in_world + shift),
                         replace(right, position_in_world=right.position_in_world + shift))
        self._transforms = tuple(sole_transform(f.position_in_world, f.yaw)
                                 for f in self.end_feet)
        centre = 0.5 * (self.end_feet[0].position_in_world[:2]
                        + self.end_feet[1].position_in_world[:2])
        # the landing soles only move vertically (to the measured ground): same polygon
        self._polygon = np.array(original.sample(p.T).support_polygon_in_world)
        # two integrations of the linear ODE (superposition in xZT), x and y together
        step = h / STEPS
        # columns: (base x, base y, unit x, unit y): the measured start with xZT = xZ2, and
        # the response to a unit xZT - xZ2 from rest
        rows = self._integrate(np.concatenate([pos[:2], np.zeros(2)]),
                               np.concatenate([vel[:2], np.zeros(2)]),
                               np.concatenate([centre, np.zeros(2)]),
                               np.array([0.0, 0.0, 1.0, 1.0]), step)
        base = np.concatenate([rows[:, 0, :2], rows[:, 1, :2]], axis=1)
        unit = np.concatenate([rows[:, 0, 2:], rows[:, 1, 2:]], axis=1)
        target_pos = np.asarray(original.end_state.position_in_world[:2], dtype=float)
        # the end COM lands on the original plan's end (the planner's landing correction, in
        # one step: the end position is affine in d = xZT - xZ2); the end velocity follows
        xe, ue = base[-1, 0:2], unit[-1, 0:2]
        d_exact = (target_pos - xe) / ue
        # the ZMP ends at centre + k d (k < 1): keep that point in the shrunk polygon; if it
        # cannot, the closest end (metric ue^2) the soles allow
        k = 1.0 - float(math.exp(-beta * w_t * h))
        vertices = (_shrunk_vertices(self._polygon, p.zmp_margin) - centre) / k
        d = _weighted_projection(d_exact, ue * ue, vertices)
        self.zmp_end_in_world = centre + d
        self._centre = centre
        self._decay_rate = beta * w_t
        self._step = step
        self._rows = base + unit * np.concatenate([d, d])  # (x, y, vx, vy) per grid point
        end = self._com(self.duration)
        self.end_state = ComState(np.array(end[0]), np.array(end[1]), np.array(end[2]))
        self.end_start_state = StartState(self.end_state, *self.end_feet)
        self.end_error_m = float(np.linalg.norm(np.array(end[0][:2]) - target_pos))
        #: The ZMP needed to end on the planned end would leave the soles: the landing keeps
        #: the ZMP on the sole edge (the safe choice) and ends ``end_error_m`` away.
        self.zmp_limited = bool(np.any(d != d_exact))

    def _vertical(self, s: float) -> tuple[float, float, float]:
        return poly_eval(self._coeffs, min(max(s, 0.0), self.duration - self.t_touchdown))

    def _w2(self, s: float) -> float:
        z, _, az = self._vertical(s)
        return max((az + self.params.gravity) / (z - self.ground_height), 0.0)

    def _integrate(self, x0: np.ndarray, v0: np.ndarray, zmp0: np.ndarray, d: np.ndarray,
                   step: float) -> np.ndarray:
        """RK4 of x'' = w^2(s) (x - xZ(s)), xZ = zmp0 + d (1 - exp(-beta wT s)), columnwise.

        ``x0``, ``v0``, ``zmp0`` and ``d`` have one entry per column (axis and case). The ODE is
        linear, so each RK4 step is an affine map ``y -> A_n y + c_n`` of ``y = (x, v)``; the
        maps are built for all steps at once from w^2 and the ZMP at the half steps, then
        applied in turn. Returns (STEPS + 1, 2, columns): x and v at every grid point.
        """
        p = self.params
        rate = p.beta * math.sqrt(p.gravity / p.zT)
        half = np.arange(2 * STEPS + 1) * (0.5 * step)
        z = poly_grid(np.array(self._coeffs), half, 0)
        az = poly_grid(np.array(self._coeffs), half, 2)
        w2 = np.maximum((az + p.gravity) / (z - self.ground_height), 0.0)
        zmp = zmp0[None, :] + d[None, :] * (1.0 - np.exp(-rate * half))[:, None]
        m = np.zeros((2 * STEPS + 1, 2, 2))
        m[:, 0, 1] = 1.0
        m[:, 1, 0] = w2
        f = np.zeros((2 * STEPS + 1, 2, len(d)))
        f[:, 1, :] = -w2[:, None] * zmp
        m0, mh, m1 = m[0:-1:2], m[1::2], m[2::2]
        f0, fh, f1 = f[0:-1:2], f[1::2], f[2::2]
        eye = np.eye(2)
        p1 = m0
        p2 = mh @ (eye + 0.5 * step * p1)
        p3 = mh @ (eye + 0.5 * step * p2)
        p4 = m1 @ (eye + step * p3)
        a_maps = eye + step / 6.0 * (p1 + 2.0 * p2 + 2.0 * p3 + p4)
        q1 = f0
        q2 = mh @ (0.5 * step * q1) + fh
        q3 = mh @ (0.5 * step * q2) + fh
        q4 = m1 @ (step * q3) + f1
        c_maps = step / 6.0 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
        rows = np.zeros((STEPS + 1, 2, len(d)))
        y = np.array([x0, v0], dtype=float)
        rows[0] = y
        for n in range(STEPS):
            y = a_maps[n] @ y + c_maps[n]
            rows[n + 1] = y
        return rows

    def zmp_xy(self, t: float) -> np.ndarray:
        """The replanned ZMP (x, y) at hop time t >= t_touchdown [m]."""
        s = min(max(t - self.t_touchdown, 0.0), self.duration - self.t_touchdown)
        return self._centre + (self.zmp_end_in_world - self._centre) * (
            1.0 - math.exp(-self._decay_rate * s))

    def _com(self, t: float) -> tuple[list, list, list]:
        s = min(max(t - self.t_touchdown, 0.0), self.duration - self.t_touchdown)
        z, vz, az = self._vertical(s)
        h = self._step
        n = min(int(s / h), STEPS - 1)
        tau = s / h - n
        a, b = self._rows[n], self._rows[n + 1]
        t2, t3 = tau * tau, tau * tau * tau
        h00, h10, h01, h11 = 2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + tau, -2 * t3 + 3 * t2, t3 - t2
        d00, d10 = (6 * t2 - 6 * tau) / h, 3 * t2 - 4 * tau + 1
        d01, d11 = (-6 * t2 + 6 * tau) / h, 3 * t2 - 2 * tau
        xy = h00 * a[0:2] + h10 * h * a[2:4] + h01 * b[0:2] + h11 * h * b[2:4]
        vxy = d00 * a[0:2] + d10 * a[2:4] + d01 * b[0:2] + d11 * b[2:4]
        axy = self._w2(s) * (xy - self.zmp_xy(t))
        return [*xy, z], [*vxy, vz], [*axy, az]

    def sample(self, t: float) -> PlanSample:
        """The hop at time t [s]: the original plan before the touchdown, then the new landing.

        Raises:
            ConfigError: t is negative, NaN or infinite.
        """
        t = float(t)
        if not t >= 0.0 or t == math.inf:
            raise ConfigError(f'sample time must be finite and >= 0 s, got t={t}')
        if t < self.t_touchdown:
            return self.original.sample(t)
        p = self.params
        # trunk yaw and task weights as in the original landing phase, by time since touchdown
        reference = self.original.sample(min(p.T2 + (t - self.t_touchdown) / self.stretch,
                                             p.T))
        left, right = self._transforms
        if t > self.duration:
            pos = self.end_state.position_in_world
            return PlanSample(t, 'settled', pos, np.zeros(3), np.zeros(3),
                              np.array([pos[0], pos[1], self.ground_height]), left, right,
                              True, True, reference.trunk_yaw, 1.0, 0.0, self._polygon)
        pos, vel, acc = self._com(t)
        zmp = self.zmp_xy(t)
        return PlanSample(t, 'landing_support', np.array(pos), np.array(vel), np.array(acc),
                          np.array([zmp[0], zmp[1], self.ground_height]), left, right, True,
                          True, reference.trunk_yaw, reference.weight_trunk_attitude,
                          reference.weight_angular_momentum, self._polygon)


def replan_landing(plan: Any, t_touchdown: float, com: ComState,
                   ground_height: Optional[float] = None) -> LandingReplan:
    """Replan the landing support of ``plan`` from the measured touchdown.

    Args:
        plan: The :class:`~bcr_hop_planner.planning.planner.HopPlan` in flight.
        t_touchdown: Hop time of the measured touchdown [s], in ``(T1, T)``.
        com: Measured COM state at the touchdown (world frame).
        ground_height: Ground height under the landing feet [m] (default: the goal's).

    Returns:
        The hop with its new landing support: the first of :data:`SUPPORT_STRETCHES` whose
        ZMP the soles need not limit, else the one that ends closest to the planned end.

    Raises:
        ConfigError: Not a state in flight (t outside (T1, T), non-finite numbers, a COM more
            than ``MAX_TOUCHDOWN_POSITION_ERROR_M`` from the plan or below the ground).
        InfeasibleGoal: No vertical profile of the landing keeps the feet from pulling.
    """
    p = plan.params
    t = float(t_touchdown)
    if not (p.T1 < t < p.T):
        raise ConfigError(f'a touchdown must come after lift-off (T1={p.T1} s) and before the '
                          f'end of the hop (T={p.T} s), got t_touchdown={t}')
    if not isinstance(com, ComState):
        raise ConfigError(f'com must be a ComState, got {type(com).__name__}')
    ground = plan.goal.ground_height if ground_height is None else float(ground_height)
    values = np.concatenate([com.position_in_world, com.velocity_in_world, [ground]])
    if not np.all(np.isfinite(values)):
        raise ConfigError(f'touchdown state must be finite, got {com} and {ground=}')
    expected = np.asarray(flight_sample(plan, t).com_position_in_world if t >= p.T2
                          else plan.sample(t).com_position_in_world)
    error = float(np.linalg.norm(com.position_in_world - expected))
    if error > MAX_TOUCHDOWN_POSITION_ERROR_M:
        raise ConfigError(f'the touchdown COM {com.position_in_world.tolist()} is {error:.3f} m '
                          f'from the plan ({expected.round(4).tolist()}): more than '
                          f'{MAX_TOUCHDOWN_POSITION_ERROR_M} m, not this hop')
    if com.position_in_world[2] - ground <= 0.0:
        raise ConfigError(f'the touchdown COM height {com.position_in_world[2]} m is not above '
                          f'the ground ({ground} m)')
    best = None
    for stretch in SUPPORT_STRETCHES:
        replan = LandingReplan(plan, t, com, ground, stretch)
        if not replan.zmp_limited:
            return replan
        if best is None or replan.end_error_m < best.end_error_m:
            best = replan
    return best


def _mid_flight(plan: Any) -> PlanSample:
    """The plan at the middle of its flight (any instant of the ballistic flight would do)."""
    p = plan.params
    return plan.sample(p.T1 + 0.5 * (p.T2 - p.T1))


def ballistic_velocity(plan: Any, t: float) -> np.ndarray:
    """The COM velocity of the planned flight continued ballistically to time t [m/s]."""
    p = plan.params
    before = _mid_flight(plan)
    return before.com_velocity_in_world - np.array([0.0, 0.0, p.gravity * (t - before.t)])


def flight_sample(plan: Any, t: float) -> PlanSample:
    """The flight of ``plan`` continued past ``T2`` while no touchdown is measured.

    The soles are held at their landing poses (not in contact; no ZMP) and the COM reference at
    its planned landing height ``z(T2)``, moving on horizontally at the planned flight
    velocity. The legs then keep the length they have at the planned touchdown, so the feet
    reach the ground exactly when the real COM has fallen to the planned landing height,
    whatever the flight's error (a COM reference that went on falling ballistically would
    carry the feet down with the body, a constant offset above the ground).

    Raises:
        ConfigError: ``t`` before ``T2``.
    """
    p = plan.params
    if not t >= p.T2:
        raise ConfigError(f'flight_sample continues the flight after T2={p.T2} s, got t={t}')
    before = _mid_flight(plan)
    g = p.gravity
    s2 = p.T2 - before.t
    at_t2 = (before.com_position_in_world + before.com_velocity_in_world * s2
             - np.array([0.0, 0.0, 0.5 * g * s2 * s2]))
    velocity = np.array([*before.com_velocity_in_world[:2], 0.0])
    pos = at_t2 + velocity * (t - p.T2)
    left, right = (sole_transform(f.position_in_world, f.yaw) for f in plan.end_feet)
    yaw = plan.sample(p.T2).trunk_yaw  # the yaw the plan reaches at the planned touchdown
    return PlanSample(t, 'flight', pos, velocity, np.zeros(3), None, left, right,
                      False, False, yaw, 0.0, 1.0, np.zeros((0, 2)))


def _smoothstep(x: float) -> tuple[float, float, float]:
    """The sole swing's quintic blend (``feet.blend``), held at 0 before 0 and at 1 after 1."""
    return blend(min(max(x, 0.0), 1.0))


class MeasuredFlight:
    """A hop whose flight reference follows the measured ballistic COM.

    In flight nothing changes the COM's parabola, so a COM reference off the real one only
    moves the feet: a robot that left the ground a little faster than planned is higher at
    ``T2``, and with the plan's legs its soles are still above the ground then (3 mm for a lift-off
    0.03 m/s fast, a touchdown 18 ms late). Here the COM reference of the flight is the plan's
    plus the measured offset ``dp + dv (t - t_measured)`` (exact for two parabolas), brought in
    with a quintic blend over ``blend_s`` from ``t_blend``; the soles keep their planned poses
    in the world, so the legs lengthen or shorten by the offset and the soles reach the ground
    at ``T2`` where the plan puts them. Outside ``(T1, T2)`` the samples are the plan's.

    Has the plan interface of the controller (``sample``, ``duration``, ``params``, ``start``,
    ``goal``, ``feet``, ``end_feet``, ``end_state``, ``end_start_state``).

    Args:
        original: The plan in flight (a ``HopPlan`` or anything with its interface).
        t_measured: Hop time of the COM measurement [s], in ``(T1, T2)``.
        offset_position: Measured minus planned COM position at ``t_measured`` [m] (3,).
        offset_velocity: Measured minus planned COM velocity at ``t_measured`` [m/s] (3,).
        t_blend: Hop time from which the offset is blended in [s].
        blend_s: Duration of the blend [s], > 0.
        approach: How much of the body's descent the soles share at the end of the flight
            [-], in [0, 1]: their height moves from the plan's swing (whose soles reach the
            ground at zero speed, so that a sole 0.5 mm low touches 10 ms early) towards legs
            of constant length (soles falling with the COM) between ``APPROACH_START`` and
            ``APPROACH_END`` of the flight. 0: the plan's soles.

    Raises:
        ConfigError: Non-finite offsets or times, a measurement outside the flight, or a blend
            that does not end before ``T2``.
    """

    def __init__(self, original: Any, t_measured: float, offset_position: Any,
                 offset_velocity: Any, t_blend: float, blend_s: float,
                 approach: float = 0.0) -> None:
        p = original.params
        if not (isinstance(approach, (int, float)) and 0.0 <= approach <= 1.0):
            raise ConfigError(f'approach must be a number in [0, 1], got {approach!r}')
        self.approach = float(approach)
        dp = np.array(offset_position, dtype=float).reshape(-1)
        dv = np.array(offset_velocity, dtype=float).reshape(-1)
        times = (float(t_measured), float(t_blend), float(blend_s))
        if dp.shape != (3,) or dv.shape != (3,) or not (
                np.all(np.isfinite(dp)) and np.all(np.isfinite(dv))
                and all(math.isfinite(v) for v in times)):
            raise ConfigError(f'a measured flight needs finite 3-vector offsets and times, got '
                              f'{offset_position=}, {offset_velocity=}, {times=}')
        if not (p.T1 < times[0] < p.T2 and times[2] > 0.0
                and p.T1 <= times[1] and times[1] + times[2] <= p.T2):
            raise ConfigError(f'a measured flight needs T1 < t_measured < T2 and a blend within '
                              f'[T1, T2] (T1={p.T1}, T2={p.T2}), got t_measured={times[0]}, '
                              f't_blend={times[1]}, blend_s={times[2]}')
        for array in (dp, dv):
            array.setflags(write=False)
        # Instance attributes
        self.original = original
        self.params, self.start, self.goal, self.feet = (original.params, original.start,
                                                         original.goal, original.feet)
        self.end_feet = original.end_feet
        self.duration = original.duration
        self.end_state = original.end_state
        self.end_start_state = original.end_start_state
        self.t_measured, self.t_blend, self.blend_s = times
        self.offset_position = dp
        self.offset_velocity = dv

    def offset(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The offset added to the plan's COM at hop time t: position, velocity, acceleration."""
        w, w1, w2 = _smoothstep((t - self.t_blend) / self.blend_s)
        w1, w2 = w1 / self.blend_s, w2 / self.blend_s ** 2
        off = self.offset_position + self.offset_velocity * (t - self.t_measured)
        dv = self.offset_velocity
        return w * off, w * dv + w1 * off, w2 * off + 2.0 * w1 * dv

    def com_state_at(self, t: float) -> ComState:
        """The measured flight's COM state at hop time ``t >= T2`` (the parabola continued)."""
        p = self.params
        end = self.original.sample(p.T2)  # the flight's end (z is C1 at T2)
        pos = end.com_position_in_world + self.offset_position + self.offset_velocity * (
            p.T2 - self.t_measured)
        vel = end.com_velocity_in_world + self.offset_velocity
        s = max(float(t) - p.T2, 0.0)
        g = np.array([0.0, 0.0, p.gravity])
        return ComState(pos + vel * s - 0.5 * g * s * s, vel - g * s)

    def sample(self, t: float) -> PlanSample:
        """The plan's sample at ``t`` [s], its flight COM on the measured parabola."""
        sample = self.original.sample(t)
        p = self.params
        if not (p.T1 < sample.t < p.T2):
            return sample
        dp, dv, da = self.offset(sample.t)
        com = sample.com_position_in_world + dp
        out = replace(sample, com_position_in_world=com,
                      com_velocity_in_world=sample.com_velocity_in_world + dv,
                      com_acceleration_in_world=sample.com_acceleration_in_world + da)
        if self.approach <= 0.0:
            return out
        # the soles' descent joins the body's (legs at their landing length) before T2
        tau = (sample.t - p.T1) / (p.T2 - p.T1)
        w = self.approach * _smoothstep((tau - APPROACH_START) / (APPROACH_END
                                                                   - APPROACH_START))[0]
        if w <= 0.0:
            return out
        drop = float(com[2] - self.com_state_at(p.T2).position_in_world[2])
        transforms = []
        for transform, end in zip((sample.transform_left_sole_to_world,
                                   sample.transform_right_sole_to_world), self.end_feet):
            moved = np.array(transform)
            locked = float(end.position_in_world[2]) + drop
            moved[2, 3] = (1.0 - w) * moved[2, 3] + w * locked
            transforms.append(moved)
        return replace(out, transform_left_sole_to_world=transforms[0],
                       transform_right_sole_to_world=transforms[1])
