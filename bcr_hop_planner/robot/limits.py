"""Joint bounds of one IK tick and the box-constrained least squares that respects them.

The ``'qp'`` method of :class:`~bcr_hop_planner.robot.ik.WeightedIk` bounds each joint's
displacement over a tick, ``d = q - q_prev`` [rad], by the intersection of

* the velocity limit: ``|d| <= v_max dt`` (URDF ``velocity``);
* the acceleration limit around the previous tick's velocity ``v_prev``:
  ``|d - v_prev dt| <= a_max dt^2`` (the URDF has none: ``IkWeights.acceleration_limit``);
* the position limits, approached with a braking velocity: after the tick the joint must still
  be able to stop before the limit at the braking deceleration ``a_b`` (a fraction
  ``IkWeights.braking_fraction`` of ``a_max``), ``v^2 / (2 a_b) <= margin - v dt``, i.e.
  ``v <= -a_b dt + sqrt((a_b dt)^2 + 2 a_b margin)``. The bound shrinks to 0 with the margin,
  so a joint slows down smoothly to rest at its limit instead of stopping within one tick; with
  ``a_b <= a_max`` the next tick's acceleration bound always leaves a feasible velocity
  (the braking bound of the next margin is at least ``v - a_b dt``).

When the intersection is empty (``v_prev`` beyond the braking or velocity bound, e.g. a
configuration given from outside), the safe interval (position, braking, velocity) wins and the
acceleration bound gives way: the result is the safe point nearest to the acceleration interval.

:func:`solve_box_least_squares` then minimises ``0.5 x^T H x - g^T x`` with the bounds on a
subset of the variables (the floating base is free) by a primal active set: clamp the free
variables that leave their box, release the clamped ones whose gradient points inside, repeat.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from bcr_hop_planner.exceptions import IkError

if TYPE_CHECKING:
    from bcr_hop_planner.robot.model import RobotModel

#: Relative shrink of the velocity bound, so that the output limiter (which compares with the
#: URDF limit) never sees a round-off excess.
VELOCITY_MARGIN = 1e-9
#: Outputs of the latest ticks whose joint velocity a :class:`VelocityMemory` keeps.
VELOCITY_MEMORY = 64


def braking_speed(margin_rad: np.ndarray, deceleration: float, dt: float) -> np.ndarray:
    """Largest speed towards a limit ``margin_rad`` away that can still stop before it [rad/s].

    Args:
        margin_rad: Distance to the limit at the start of the tick, >= 0 [rad].
        deceleration: Braking deceleration a_b, > 0 [rad/s^2].
        dt: Tick period, > 0 [s].

    Returns:
        ``-a_b dt + sqrt((a_b dt)^2 + 2 a_b margin)``, 0 at the limit.
    """
    reach = deceleration * dt
    return np.sqrt(reach * reach + 2.0 * deceleration * np.maximum(margin_rad, 0.0)) - reach


def tick_displacement_bounds(joints_prev: np.ndarray, velocity_prev: np.ndarray | None,
                             dt: float, position_lower: np.ndarray,
                             position_upper: np.ndarray, velocity_limit: np.ndarray,
                             acceleration_limit: float, braking_fraction: float,
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Bounds on each joint's displacement over one tick (see the module doc).

    Args:
        joints_prev: Joint positions at the previous tick [rad].
        velocity_prev: Joint velocities of the previous tick [rad/s]; None: unknown (no
            acceleration bound this tick).
        dt: Tick period, > 0 [s].
        position_lower: URDF lower position limits [rad].
        position_upper: URDF upper position limits [rad].
        velocity_limit: URDF velocity limits, > 0 [rad/s].
        acceleration_limit: a_max, > 0 [rad/s^2].
        braking_fraction: a_b / a_max, in (0, 1].

    Returns:
        ``(lower, upper)`` displacement bounds [rad], ``lower <= upper``.
    """
    deceleration = braking_fraction * acceleration_limit
    braking_reach = deceleration * dt
    margin_up = position_upper - joints_prev
    margin_down = joints_prev - position_lower
    if braking_reach * braking_reach < 1e300 and dt < 1e100:  # every tick of a controller
        reach = velocity_limit * (dt * (1.0 - VELOCITY_MARGIN))
        twice = 2.0 * deceleration
        square = braking_reach * braking_reach
        upper = np.minimum(reach, dt * (np.sqrt(square + twice * np.maximum(margin_up, 0.0))
                                        - braking_reach))
        lower = -np.minimum(reach, dt * (np.sqrt(square + twice * np.maximum(margin_down, 0.0))
                                         - braking_reach))
        change = acceleration_limit * dt * dt
    else:  # a huge dt: inf - inf = NaN braking speeds; the position margins bound those
        with np.errstate(over='ignore', invalid='ignore'):
            reach = velocity_limit * (dt * (1.0 - VELOCITY_MARGIN))
            upper = np.minimum(reach, np.nan_to_num(
                dt * braking_speed(margin_up, deceleration, dt), nan=np.inf))
            lower = -np.minimum(reach, np.nan_to_num(
                dt * braking_speed(margin_down, deceleration, dt), nan=np.inf))
            change = acceleration_limit * dt * dt
    np.minimum(upper, np.maximum(margin_up, 0.0), out=upper)
    np.maximum(lower, np.minimum(-margin_down, 0.0), out=lower)
    if margin_up.min() < 0.0 or margin_down.min() < 0.0:
        # Outside a position limit: straight back to it (the safe interval is that one point).
        above, below = margin_up < 0.0, margin_down < 0.0
        upper[above] = lower[above] = margin_up[above]
        upper[below] = lower[below] = -margin_down[below]
    if velocity_prev is not None and math.isfinite(change):
        with np.errstate(over='ignore', invalid='ignore'):
            centre = np.asarray(velocity_prev) * dt
        if np.isfinite(centre).all():
            # The safe point nearest to the acceleration interval when they do not meet.
            new_lower = np.clip(centre - change, lower, upper)
            new_upper = np.clip(centre + change, lower, upper)
            lower, upper = new_lower, new_upper
    return lower, upper


def solve_box_least_squares(hessian: np.ndarray, gradient: np.ndarray, bounded: np.ndarray,
                            lower: np.ndarray, upper: np.ndarray, unconstrained: np.ndarray,
                            max_passes: int) -> np.ndarray:
    """Minimise ``0.5 x^T H x - g^T x`` subject to ``lower <= x[bounded] <= upper``.

    Args:
        hessian: Symmetric positive-definite H, (n, n).
        gradient: g, (n,).
        bounded: Indices of the bounded variables, (m,).
        lower: Lower bounds of ``x[bounded]``, (m,).
        upper: Upper bounds of ``x[bounded]``, (m,), ``lower <= upper``.
        unconstrained: ``H^-1 g`` (already solved by the caller), (n,).
        max_passes: Active-set passes, >= 1; the last iterate is clipped into the box.

    Returns:
        The minimiser x (exact when the active set settled within ``max_passes``).
    """
    x = unconstrained
    values = x[bounded]
    if ((values >= lower) & (values <= upper)).all():
        return x
    n = hessian.shape[0]
    at_lower = np.zeros(bounded.shape[0], dtype=bool)
    at_upper = np.zeros(bounded.shape[0], dtype=bool)
    for _ in range(max_passes):
        values = x[bounded]
        free_bounded = ~(at_lower | at_upper)
        new_lower = free_bounded & (values < lower)
        new_upper = free_bounded & (values > upper)
        if not (new_lower.any() or new_upper.any()):
            # Primal feasible: release the clamped variables whose gradient points inside.
            residual = (gradient - hessian @ x)[bounded]
            release = (at_lower & (residual > 0.0)) | (at_upper & (residual < 0.0))
            if not release.any():
                return x
            at_lower &= ~release
            at_upper &= ~release
        at_lower |= new_lower
        at_upper |= new_upper
        fixed_index = bounded[at_lower | at_upper]
        fixed_value = np.where(at_lower, lower, upper)[at_lower | at_upper]
        free = np.ones(n, dtype=bool)
        free[fixed_index] = False
        x = np.zeros(n)
        x[fixed_index] = fixed_value
        rhs = gradient[free] - hessian[free][:, fixed_index] @ fixed_value
        x[free] = np.linalg.solve(hessian[np.ix_(free, free)], rhs)
    values = np.clip(x[bounded], lower, upper)
    x[bounded] = values
    return x


class VelocityMemory:
    """The joint velocities of an IK's latest outputs, looked up by the output configuration.

    A tick that starts from one of the IK's own latest outputs (bit for bit) gets the velocity
    that output was reached with, so callers that chain ticks need not pass it.
    """

    def __init__(self, n_joints: int, size: int = VELOCITY_MEMORY) -> None:
        """Start empty; keep at most ``size`` entries (the oldest goes first)."""
        self._n_joints = n_joints
        self._size = size
        self._velocities: dict[bytes, np.ndarray] = {}

    def remember(self, q: np.ndarray, joint_velocity: np.ndarray) -> None:
        """Keep ``joint_velocity`` [rad/s] as the velocity that reached configuration ``q``."""
        if len(self._velocities) >= self._size:
            del self._velocities[next(iter(self._velocities))]
        self._velocities[q.tobytes()] = joint_velocity

    def recall(self, key: bytes | None, given: np.ndarray | None) -> np.ndarray | None:
        """``given`` (validated) if not None, else the velocity kept for ``key`` (or None).

        Raises:
            IkError: ``given`` is not a finite vector with one entry per joint.
        """
        if given is None:
            return None if key is None else self._velocities.get(key)
        try:
            velocity = np.array(given, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exn:
            raise IkError(f'joint_velocity_prev must be a vector of {self._n_joints} numbers, '
                          f'got {given!r}') from exn
        if velocity.shape[0] != self._n_joints or not np.isfinite(velocity).all():
            raise IkError(f'joint_velocity_prev must have {self._n_joints} finite entries, got '
                          f'{velocity.tolist()}')
        return velocity


def upper_body_joints(robot: RobotModel) -> np.ndarray:
    """Return the tangent indices of the joints outside both leg chains (root to each sole).

    The leg chains are the joints that support the sole frames' parent joints, so the result
    is the arms, head and waist of any humanoid whatever their names (the floating base is
    never included).
    """
    model = robot.model
    legs: set[int] = set()
    for frame_id in (robot.left_sole_frame_id, robot.right_sole_frame_id):
        legs.update(int(j) for j in model.supports[model.frames[frame_id].parentJoint])
    return np.array([int(model.joints[j].idx_v) for j in range(1, model.njoints)
                     if j not in legs and model.joints[j].nv == 1], dtype=int)
