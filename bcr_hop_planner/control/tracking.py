"""Tracking: the IK and the output limiter of one tick, and the posture the controller holds.

Owns the robot model the controller commands and everything that turns a plan sample into a
command (:class:`Tracker`): the weighted IK (``WeightedIk``), the optional output limiter
(``OutputLimiter``), the configuration chain from tick to tick (the IK's own ``q_ik`` and the
published ``q``; they differ only where the limiter acted), the last safe sample (held on a
fault), and the switch to another robot model (its standing posture, or the published one
carried over when the joints are the same).

Inputs: a tick time ``t`` [s], a ``PlanSample`` (world frame [m, rad]) and the control period
``dt`` [s]. Output: :class:`TrackedTick`, with ``q`` (pinocchio order, free-flyer first) [m,
quaternion xyzw, rad], ``v`` [m/s, rad/s], the actuated joint positions [rad] and velocities
[rad/s] in URDF order, the IK residuals [m], the ZMP margin [m] and the IK wall time [s].
:func:`compute_tracking` is a pure function of its arguments, so the tick and the lookahead
(:mod:`bcr_hop_planner.control.lookahead_chain`) compute the very same thing; the only clock
read is ``time.perf_counter``, for the ``ik_s`` diagnostic.
"""

from __future__ import annotations

from itertools import count
import math
import time
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.planning.config import FootPose, StartState
from bcr_hop_planner.planning.sample import PlanSample
from bcr_hop_planner.robot.ik import standing_configuration, WeightedIk


def zmp_margin(zmp_xy: Optional[np.ndarray], polygon_ccw: np.ndarray) -> float:
    """Signed distance of a point inside a convex CCW polygon [m] (negative outside).

    Args:
        zmp_xy: Point (x, y) [m], or None (flight).
        polygon_ccw: (N, 2) vertices, counter-clockwise, N >= 3.

    Returns:
        min over edges of the signed distance to the edge line; NaN if undefined.
    """
    if zmp_xy is None or len(polygon_ccw) < 3:
        return float('nan')
    # Plain floats: faster than numpy for the 4-8 vertices of a support polygon.
    px, py = float(zmp_xy[0]), float(zmp_xy[1])
    vertices = [(float(x), float(y)) for x, y in polygon_ccw]
    best = math.inf
    for (ax, ay), (bx, by) in zip(vertices, vertices[1:] + vertices[:1]):
        ex, ey = bx - ax, by - ay
        length = math.hypot(ex, ey)
        if length > 1e-12:
            best = min(best, (ex * (py - ay) - ey * (px - ax)) / length)
    return best if best < math.inf else float('nan')


class TrackedTick:
    """One tick's tracking: the IK and the limiter at ``t`` (computed in the tick or ahead).

    A plain slotted class (built for every tick, also by ``lookahead.unpack``); never mutated.
    ``q_ik_in`` / ``q_in`` are the chain it continues (the IK's and the published
    configurations at the tick before), ``ik_velocity_in`` the IK's joint velocity that reached
    ``q_ik_in`` (the IK bounds each joint's acceleration around it), ``key`` names the segment it
    tracks (see :meth:`~bcr_hop_planner.control.sequencer.HopSequencer.segment_key`).
    """

    __slots__ = ('t', 'key', 'robot_serial', 'dt', 'limited', 'q_ik_in', 'q_in', 'sample',
                 'iterations', 'converged', 'q_ik', 'q', 'v', 'positions', 'velocities',
                 'limit_message', 'residuals', 'residual', 'margin', 'ik_s', 'ik_velocity_in',
                 'ik_velocity')

    def __init__(self, t: float, key: Any, robot_serial: int, dt: float, limited: bool,
                 q_ik_in: np.ndarray, q_in: np.ndarray, sample: Optional[PlanSample],
                 iterations: int, converged: bool, q_ik: np.ndarray, q: np.ndarray,
                 v: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                 limit_message: str, residuals: dict, residual: float, margin: float,
                 ik_s: float, ik_velocity_in: np.ndarray, ik_velocity: np.ndarray) -> None:
        self.t = t  # tick time [s]
        self.key = key  # ('plan', serial, plan_t0) or ('idle', reference serial, feet)
        self.robot_serial = robot_serial
        self.dt = dt
        self.limited = limited
        self.q_ik_in = q_ik_in  # the IK's configuration at the tick before
        self.q_in = q_in  # the published configuration at the tick before
        self.sample = sample  # None: the tick samples the plan itself
        self.iterations = iterations
        self.converged = converged
        self.q_ik = q_ik
        self.q = q
        self.v = v
        self.positions = positions
        self.velocities = velocities
        self.limit_message = limit_message
        self.residuals = residuals
        self.residual = residual
        self.margin = margin
        self.ik_s = ik_s
        self.ik_velocity_in = ik_velocity_in  # the IK's joint velocity at the tick before
        self.ik_velocity = ik_velocity  # the IK's joint velocity of this tick [rad/s]


class _TrackingError(BcrError):
    """The IK output is unusable."""


def compute_tracking(t: float, key: Any, sample: PlanSample, solver: Any, limiter: Any,
                     robot: Any, q_ik_prev: np.ndarray, q_prev: np.ndarray,
                     dt: float, robot_serial: int,
                     ik_velocity_prev: np.ndarray) -> TrackedTick:
    """The IK from the IK's previous solution, then the limiter from the published one.

    The IK tracks the plan from its own previous solution; the limiter then moves the
    published command towards it within the limits (a lagging command never becomes the IK's
    start, which would make it iterate to its maximum every tick). A pure function of its
    arguments: the tick and the lookahead call it alike.

    Raises:
        Exception: Whatever the IK or the limiter raised, or ``_TrackingError``.
    """
    began = time.perf_counter()
    result = solver.solve(q_ik_prev, sample, dt, joint_velocity_prev=ik_velocity_prev)
    q = np.array(result.q, dtype=float)
    v = np.array(result.v, dtype=float)
    nv = int(robot.nv)
    if q.shape != q_prev.shape or v.shape != (nv,):
        raise _TrackingError(f'IK returned q of shape {q.shape} and v of shape {v.shape}, '
                             f'expected {q_prev.shape} and {(nv,)}')
    if not (np.isfinite(q).all() and np.isfinite(v).all()):
        raise _TrackingError('IK returned a non-finite configuration')
    q_ik = q
    ik_velocity = v[np.asarray(robot.joint_v_indices)]
    ik_velocity.setflags(write=False)
    limit_message = ''
    if limiter is not None:
        # v: of the published step (from the published q, not from the IK's)
        q, report = limiter.limit(q_prev, q, dt)
        q, v = np.array(q, dtype=float), np.array(report.velocity, dtype=float)
        limit_message = report.message
    positions = np.asarray(robot.joint_positions(q), dtype=float)
    velocities = v[np.asarray(robot.joint_v_indices)]
    q.setflags(write=False)
    v.setflags(write=False)
    q_ik.setflags(write=False)
    residuals = dict(getattr(result, 'residuals', {}) or {})
    tracked = [float(residuals[name]) for name in ('com', 'left_sole', 'right_sole')
               if name in residuals]
    zmp_xy = None if sample.zmp_in_world is None else sample.zmp_in_world[:2]
    margin = zmp_margin(zmp_xy, np.asarray(sample.support_polygon_in_world))
    return TrackedTick(t=t, key=key, robot_serial=robot_serial, dt=dt,
                       limited=limiter is not None, q_ik_in=q_ik_prev, q_in=q_prev,
                       sample=sample, iterations=int(getattr(result, 'iterations', 0)),
                       converged=bool(getattr(result, 'converged', True)), q_ik=q_ik,
                       q=q, v=v, positions=positions, velocities=velocities,
                       limit_message=limit_message, residuals=residuals,
                       residual=max(tracked) if tracked else float('nan'), margin=margin,
                       ik_s=time.perf_counter() - began, ik_velocity_in=ik_velocity_prev,
                       ik_velocity=ik_velocity)


def same_configuration(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two configurations are the same object or equal bit for bit."""
    return a is b or (a.shape == b.shape and a.tobytes() == b.tobytes())


class Tracker:
    """The robot model, its IK and limiter, and the configuration chain from tick to tick.

    Args:
        robot: A ``RobotModel`` (``bcr_hop_planner.robot.model``).
        weights: ``IkWeights`` of the IK (kept for the robot models adopted later).
        start: The standing state of the first posture.
        limit_output: Pass every IK output through an ``OutputLimiter``.
        serials: Gives the serial of each robot model adopted (shared with the plans).

    Raises:
        BcrError: The robot cannot stand at ``start`` (from the robot model).
    """

    def __init__(self, robot: Any, weights: Any, start: StartState, limit_output: bool,
                 serials: count) -> None:
        solver = WeightedIk(robot, weights)
        q0 = np.array(standing_configuration(robot, start), dtype=float)
        limiter = _limiter(robot) if limit_output else None
        q0.setflags(write=False)
        # Instance attributes
        self.robot = robot
        self.weights = weights
        self.ik = solver
        self.limiter = limiter
        self.q = q0  # the last published configuration (read-only)
        self.q_ik = q0  # the IK's own state (differs from q only when the limiter acted)
        self.ik_velocity = _at_rest(robot)  # the IK's joint velocity that reached q_ik
        self.nv = int(robot.nv)
        self.robot_serial = 0  # changes whenever another robot model is adopted
        self.pending_robot: Any = None  # adopted at the next tick with no hop in flight
        self.last_safe_sample: Optional[PlanSample] = None
        self._serials = serials

    def track(self, t: float, sample: PlanSample, dt: float) -> TrackedTick:
        """The tracking of ``sample`` at ``t`` from the current chain (not committed).

        Raises:
            Exception: Whatever the IK or the limiter raised (see :func:`compute_tracking`).
        """
        return compute_tracking(t, None, sample, self.ik, self.limiter, self.robot,
                                self.q_ik, self.q, dt, self.robot_serial, self.ik_velocity)

    def commit(self, entry: TrackedTick, sample: PlanSample) -> None:
        """Make ``entry`` (tracking ``sample``) the published posture and the chain's end."""
        self.q = entry.q
        self.q_ik = entry.q_ik
        self.ik_velocity = entry.ik_velocity
        self.last_safe_sample = sample

    def continues(self, entry: TrackedTick) -> bool:
        """Whether ``entry`` starts from this chain's end with this robot and limiter."""
        return (same_configuration(entry.q_ik_in, self.q_ik)
                and same_configuration(entry.q_in, self.q)
                and same_configuration(entry.ik_velocity_in, self.ik_velocity)
                and entry.robot_serial == self.robot_serial
                and entry.limited == (self.limiter is not None))

    def adopt_pending(self, reference: StartState, limit_output: bool) -> str:
        """Switch to the robot of ``pending_robot`` if any; '' or why it was not adopted.

        Everything the new model needs is built before any of it is adopted: a model that
        cannot stand at ``reference`` leaves the current one in place.
        """
        robot = self.pending_robot
        if robot is None:
            return ''
        self.pending_robot = None
        try:
            solver = WeightedIk(robot, self.weights)
            q0 = np.array(standing_configuration(robot, reference), dtype=float)
            limiter = _limiter(robot) if limit_output else None
            if tuple(robot.joint_names) == tuple(self.robot.joint_names):
                # The same joints (e.g. an updated URDF): go on from the published posture,
                # so that the IK and the limiter move from it to the new model's standing
                # (a jump to it would break the velocity limits). Other joints: the new
                # robot starts at its own standing posture.
                q0 = carried_configuration(robot, self.robot, self.q)
        except BcrError as exn:
            return f'new robot model not adopted: {exn}'
        q0.setflags(write=False)
        self.robot, self.ik, self.q, self.nv = robot, solver, q0, int(robot.nv)
        self.robot_serial = next(self._serials)
        self.q_ik = q0
        self.ik_velocity = _at_rest(robot)
        self.limiter = limiter
        self.last_safe_sample = None
        return ''

    def held(self, reference: StartState) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                   np.ndarray, PlanSample]:
        """The last safe posture, held on a fault: ``(q, v = 0, positions, velocities, sample)``.

        ``reference``: the state whose standing sample stands for the sample before any IK
        succeeded.
        """
        q = self.q
        v = np.zeros(self.nv)
        v.setflags(write=False)
        try:
            positions = np.asarray(self.robot.joint_positions(q), dtype=float)
            velocities = np.asarray(v, dtype=float)[np.asarray(self.robot.joint_v_indices)]
        except Exception:  # noqa: BLE001
            positions = np.asarray(q[7:], dtype=float)
            velocities = np.zeros(positions.shape)
        sample = self.last_safe_sample
        if sample is None:
            sample = hold_sample(reference, q)
        return q, v, positions, velocities, sample


def carried_configuration(robot: Any, previous: Any, q_previous: np.ndarray) -> np.ndarray:
    """``q_previous`` of ``previous`` as a configuration of ``robot`` (same joint names).

    The same base pose and the same joint positions, clamped into the new model's limits.
    """
    import pinocchio as pin
    base = pin.XYZQUATToSE3(np.asarray(q_previous[:7], dtype=float)).homogeneous
    joints = np.clip(np.asarray(previous.joint_positions(q_previous), dtype=float),
                     robot.joint_position_lower, robot.joint_position_upper)
    return np.array(robot.configuration_from_joints(base, joints), dtype=float)


def _at_rest(robot: Any) -> np.ndarray:
    """Zero joint velocities (read-only): the chain's start, from rest."""
    velocity = np.zeros(len(robot.joint_names))
    velocity.setflags(write=False)
    return velocity


def _limiter(robot: Any) -> Any:
    from bcr_hop_planner.robot.safety import OutputLimiter
    return OutputLimiter(robot)


def hold_sample(reference: StartState, q: np.ndarray) -> PlanSample:
    """A 'settled' sample at the reference state (used only before any IK succeeded)."""
    from bcr_hop_planner.planning.sample import sole_transform
    left: FootPose = reference.left_foot
    right: FootPose = reference.right_foot
    com = reference.com.position_in_world
    mid = 0.5 * (left.position_in_world + right.position_in_world)
    return PlanSample(
        t=0.0, phase='settled', com_position_in_world=com, com_velocity_in_world=np.zeros(3),
        com_acceleration_in_world=np.zeros(3), zmp_in_world=mid,
        transform_left_sole_to_world=sole_transform(left.position_in_world, left.yaw),
        transform_right_sole_to_world=sole_transform(right.position_in_world, right.yaw),
        left_in_contact=True, right_in_contact=True, trunk_yaw=0.5 * (left.yaw + right.yaw),
        weight_trunk_attitude=1.0, weight_angular_momentum=0.0,
        support_polygon_in_world=np.zeros((0, 2)))
