"""Output safety: the last line between the IK and the motors, and a checker for tests.

Two tools, both pure (numpy + pinocchio; no ROS, no clock):

* :class:`OutputLimiter` turns whatever the IK produced this tick into a command that is safe
  to publish, relative to the previous published command::

      limiter = OutputLimiter(robot)
      q_safe, report = limiter.limit(q_prev, q_new, dt)   # full configurations (nq)
      # publish robot.joint_positions(q_safe) and report.velocity[robot.joint_v_indices]

  Guarantees, for ``q_prev`` finite with its joints inside the URDF limits (true of every
  ``q_safe`` this returns, so chaining ``q_prev = q_safe`` keeps them forever):

  1. **No NaN**: a ``q_new`` of the wrong size, with a NaN/inf or a degenerate base quaternion
     is refused and ``q_prev`` is held (``report.held``, zero velocity).
  2. **Velocity**: the tangent step ``difference(q_prev, q_new)`` is scaled by one factor
     ``s`` in (0, 1] (``report.velocity_scale``; the direction is kept, the base moves with the
     joints) so that every joint moves at most ``velocity_fraction * velocity_limit * dt``.
  3. **Position**: every joint is then clamped into ``[lower, upper]`` (``report.clamped``).
     Clamping moves a joint towards ``q_prev``'s side of the bound, so it never increases a
     step: guarantee 2 still holds afterwards.

  A ``q_prev`` outside the limits (e.g. the first command after a robot model change) is
  first clamped into them; positions then win over velocity for that one tick
  (``report.prev_clamped``).

* :func:`check_joint_states` checks recorded joint states (e.g. the ``joint_states`` topic of a
  bag or of a test run) against the same limits: finiteness, positions within the limits,
  finite-difference velocity between consecutive stamps and reported velocities within the
  velocity limits. It returns an :class:`OutputCheck` listing every violation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.robot.model import RobotModel

#: Relative slack of the checker's velocity bound, for stamps rounded to integer ns and float
#: round-off in ``difference``/``integrate`` [-].
VELOCITY_CHECK_RTOL = 1e-6


class UnsafeOutputError(BcrError):
    """The limiter cannot produce a safe command (its own reference ``q_prev`` is invalid)."""


@dataclass(frozen=True)
class LimitReport:
    """What :meth:`OutputLimiter.limit` did to one command.

    Attributes:
        held: ``q_new`` was refused (non-finite, wrong size, degenerate quaternion) and
            ``q_prev`` is held.
        velocity_scale: Factor applied to the tangent step, in [0, 1] (1: not scaled; 0 when
            held) [-].
        clamped: Names of the joints clamped into their position limits.
        prev_clamped: ``q_prev`` itself was outside the position limits and was clamped first.
        velocity: Tangent velocity of the safe step, ``difference(q_prev, q_safe) / dt``
            (pinocchio order: base linear, base angular, joints) [m/s, rad/s], read-only.
        max_velocity_ratio: Largest ``|joint step| / (velocity_limit * dt)`` asked by ``q_new``
            before scaling (NaN when held) [-].
        message: '' when nothing was changed, else a human-readable summary.
    """

    held: bool
    velocity_scale: float
    clamped: tuple[str, ...]
    prev_clamped: bool
    velocity: np.ndarray
    max_velocity_ratio: float
    message: str = ''

    @property
    def modified(self) -> bool:
        """Whether the published command differs from ``q_new``."""
        return bool(self.held or self.velocity_scale < 1.0 or self.clamped or self.prev_clamped)


class OutputLimiter:
    """Make each tick's configuration safe to publish (see the module docstring).

    Args:
        robot: The robot whose URDF limits apply (``joint_position_lower/upper``,
            ``joint_velocity_limit``).
        velocity_fraction: Fraction of the URDF velocity limit allowed, in (0, 1] [-].

    Raises:
        UnsafeOutputError: ``robot`` is not a RobotModel, ``velocity_fraction`` out of range,
            or a velocity limit of the URDF is not > 0.
    """

    robot: RobotModel
    velocity_fraction: float

    def __init__(self, robot: RobotModel, velocity_fraction: float = 1.0) -> None:
        if not isinstance(robot, RobotModel):
            raise UnsafeOutputError(f'robot must be a RobotModel, got {type(robot).__name__}')
        fraction = float(velocity_fraction)
        if not (math.isfinite(fraction) and 0.0 < fraction <= 1.0):
            raise UnsafeOutputError(f'velocity_fraction must be in (0, 1], got {fraction=}')
        velocity_limit = np.asarray(robot.joint_velocity_limit, dtype=float)
        if not np.all(np.isfinite(velocity_limit) & (velocity_limit > 0.0)):
            bad = [name for name, limit in zip(robot.joint_names, velocity_limit)
                   if not (math.isfinite(limit) and limit > 0.0)]
            raise UnsafeOutputError(f'every joint needs a URDF velocity limit > 0 for the '
                                    f'limiter; missing or zero for {bad}')
        # Instance attributes
        self.robot = robot
        self.velocity_fraction = fraction
        self._model = robot.model
        self._joint_q = np.asarray(robot.joint_q_indices, dtype=int)
        self._joint_v = np.asarray(robot.joint_v_indices, dtype=int)
        self._lower = np.asarray(robot.joint_position_lower, dtype=float)
        self._upper = np.asarray(robot.joint_position_upper, dtype=float)
        self._velocity_limit = fraction * velocity_limit
        self._names = tuple(robot.joint_names)
        self._nq = int(robot.nq)
        self._nv = int(robot.nv)

    def _check_prev(self, q_prev: np.ndarray) -> np.ndarray:
        try:
            q = np.array(q_prev, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exn:
            raise UnsafeOutputError(f'q_prev must be {self._nq} numbers, got {q_prev!r}') \
                from exn
        if q.shape != (self._nq,) or not np.isfinite(q).all():
            raise UnsafeOutputError(f'q_prev must be {self._nq} finite numbers (the last safe '
                                    f'command), got shape {q.shape} q_prev={q.tolist()}')
        norm = math.sqrt(float(q[3:7] @ q[3:7]))
        if not norm > 1e-6:
            raise UnsafeOutputError(f'q_prev base quaternion is degenerate: {q[3:7].tolist()}')
        if abs(norm - 1.0) > 1e-12:
            q[3:7] /= norm
        return q

    def _usable_new(self, q_new: np.ndarray) -> tuple[Optional[np.ndarray], str]:
        try:
            q = np.array(q_new, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            return None, f'q_new is not numeric ({type(q_new).__name__}): holding q_prev'
        if q.shape != (self._nq,):
            return None, f'q_new has {q.shape[0]} entries, expected nq={self._nq}: holding q_prev'
        if not np.isfinite(q).all():
            bad = np.flatnonzero(~np.isfinite(q)).tolist()
            return None, f'q_new is not finite at indices {bad}: holding q_prev'
        norm = math.sqrt(float(q[3:7] @ q[3:7]))
        if abs(norm - 1.0) > 0.1:
            return None, f'q_new base quaternion has norm {norm:.3g}: holding q_prev'
        if abs(norm - 1.0) > 1e-12:
            q[3:7] /= norm
        return q, ''

    def limit(self, q_prev: np.ndarray, q_new: np.ndarray, dt: float
              ) -> tuple[np.ndarray, LimitReport]:
        """Return the safe command for this tick and what was done to get it.

        Args:
            q_prev: Last published (safe) configuration, pinocchio order (nq) [m, -, rad].
            q_new: This tick's configuration from the IK (anything: it is checked) [m, -, rad].
            dt: Time since ``q_prev`` was published [s], finite and > 0.

        Returns:
            (``q_safe``, a new read-only array of size nq; the :class:`LimitReport`).

        Raises:
            UnsafeOutputError: ``q_prev`` is not a finite configuration or ``dt`` is not > 0
                (caller bugs: the limiter has nothing safe to hold then).
        """
        prev = self._check_prev(q_prev)
        if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not (
                math.isfinite(dt) and dt > 0.0):
            raise UnsafeOutputError(f'dt must be a finite time step > 0 s, got {dt=}')
        dt = float(dt)
        joints_prev = prev[self._joint_q]
        prev_clamped = bool((joints_prev < self._lower).any() or (joints_prev > self._upper).any())
        messages = []
        if prev_clamped:
            prev[self._joint_q] = np.clip(joints_prev, self._lower, self._upper)
            messages.append('q_prev outside the position limits: clamped')
        new, why = self._usable_new(q_new)
        if new is None:
            prev.setflags(write=False)
            velocity = np.zeros(self._nv)
            velocity.setflags(write=False)
            messages.append(why)
            return prev, LimitReport(True, 0.0, (), prev_clamped, velocity, float('nan'),
                                     '; '.join(messages))
        step = np.asarray(pin.difference(self._model, prev, new), dtype=float)
        joint_step = step[self._joint_v]
        ratio = float((np.abs(joint_step) / (self._velocity_limit * dt)).max())
        scale = 1.0
        if not math.isfinite(ratio):  # cannot happen with finite inputs; be safe anyway
            prev.setflags(write=False)
            velocity = np.zeros(self._nv)
            velocity.setflags(write=False)
            messages.append('non-finite step: holding q_prev')
            return prev, LimitReport(True, 0.0, (), prev_clamped, velocity, ratio,
                                     '; '.join(messages))
        if ratio > 1.0:
            # A hair below 1/ratio so that round-off in integrate cannot exceed the limit.
            scale = (1.0 - 1e-12) / ratio
            step = step * scale
            messages.append(f'step scaled by {scale:.4g} (joint velocity {ratio:.3g} x limit)')
            q = np.asarray(pin.integrate(self._model, prev, step), dtype=float)
        else:
            q = new  # unchanged: bit-identical to the (normalized) q_new
        joints = q[self._joint_q]
        over = (joints < self._lower) | (joints > self._upper)
        clamped: tuple[str, ...] = ()
        if over.any():
            q[self._joint_q] = np.clip(joints, self._lower, self._upper)
            clamped = tuple(name for name, flag in zip(self._names, over) if flag)
            messages.append(f'clamped into the position limits: {list(clamped)}')
        velocity = np.asarray(pin.difference(self._model, prev, q), dtype=float) / dt
        if not (np.isfinite(q).all() and np.isfinite(velocity).all()):
            prev.setflags(write=False)
            velocity = np.zeros(self._nv)
            velocity.setflags(write=False)
            messages.append('non-finite result: holding q_prev')
            return prev, LimitReport(True, 0.0, (), prev_clamped, velocity, ratio,
                                     '; '.join(messages))
        q.setflags(write=False)
        velocity.setflags(write=False)
        return q, LimitReport(False, scale, clamped, prev_clamped, velocity, ratio,
                              '; '.join(messages))

    def is_safe(self, q_prev: np.ndarray, q: np.ndarray, dt: float,
                rtol: float = VELOCITY_CHECK_RTOL) -> bool:
        """Whether ``q`` is finite, inside the position limits and reachable from ``q_prev``.

        Args:
            q_prev: Previous configuration (nq).
            q: Configuration to check (nq).
            dt: Time between them [s], > 0.
            rtol: Relative slack on the velocity bound [-].
        """
        q = np.asarray(q, dtype=float).reshape(-1)
        q_prev = np.asarray(q_prev, dtype=float).reshape(-1)
        if q.shape != (self._nq,) or q_prev.shape != (self._nq,):
            return False
        if not (np.isfinite(q).all() and np.isfinite(q_prev).all()):
            return False
        joints = q[self._joint_q]
        if (joints < self._lower).any() or (joints > self._upper).any():
            return False
        step = np.asarray(pin.difference(self._model, q_prev, q))[self._joint_v]
        return bool(np.all(np.abs(step) <= self._velocity_limit * dt * (1.0 + rtol) + 1e-12))


@dataclass(frozen=True)
class Violation:
    """One limit violation found by :func:`check_joint_states`.

    Attributes:
        index: Index of the message (sample) in the recording.
        joint: Joint name ('' for a whole-message problem).
        kind: ``'nan'``, ``'position'``, ``'velocity'`` (finite difference between this sample
            and the previous one), ``'reported_velocity'`` or ``'format'``.
        value: The offending value [rad, rad/s] (NaN for ``'format'``).
        limit: The bound it crossed [rad, rad/s].
    """

    index: int
    joint: str
    kind: str
    value: float
    limit: float


@dataclass(frozen=True)
class OutputCheck:
    """Result of :func:`check_joint_states`.

    Attributes:
        samples: Number of samples checked.
        violations: Every violation (empty when everything is safe).
        max_position_excess: Largest distance outside a position limit (0 if none) [rad].
        max_velocity_ratio: Largest finite-difference ``|velocity| / velocity_limit`` [-].
        max_reported_velocity_ratio: Largest reported ``|velocity| / velocity_limit`` [-].
    """

    samples: int
    violations: tuple[Violation, ...] = field(default_factory=tuple)
    max_position_excess: float = 0.0
    max_velocity_ratio: float = 0.0
    max_reported_velocity_ratio: float = 0.0

    @property
    def ok(self) -> bool:
        """Whether there is no violation."""
        return not self.violations

    def summary(self, limit: int = 5) -> str:
        """A one-paragraph summary naming the first ``limit`` violations."""
        head = (f'{self.samples} samples, {len(self.violations)} violations, max position '
                f'excess {self.max_position_excess:.3g} rad, max velocity ratio '
                f'{self.max_velocity_ratio:.4g} (reported {self.max_reported_velocity_ratio:.4g})')
        if not self.violations:
            return head
        return head + ': ' + '; '.join(
            f'#{v.index} {v.joint or "-"} {v.kind} {v.value:.6g} vs {v.limit:.6g}'
            for v in self.violations[:limit])


def check_joint_states(robot: RobotModel, stamps_s: Sequence[float],
                       names: Sequence[Sequence[str]] | Sequence[str],
                       positions: Sequence[Sequence[float]],
                       velocities: Optional[Sequence[Sequence[float]]] = None,
                       position_tolerance: float = 1e-9,
                       velocity_rtol: float = VELOCITY_CHECK_RTOL) -> OutputCheck:
    """Check recorded joint states against the robot's URDF limits.

    Args:
        robot: The robot (limits in ``joint_names`` order).
        stamps_s: Time of each sample [s], non-decreasing (e.g. ``header.stamp``).
        names: Joint names of each sample, or one list shared by all samples.
        positions: Joint positions of each sample, in its ``names`` order [rad].
        velocities: Reported joint velocities of each sample (None: not checked; an empty
            entry is allowed, as JointState allows) [rad/s].
        position_tolerance: Slack on the position limits [rad].
        velocity_rtol: Relative slack on the velocity limits [-].

    Returns:
        The :class:`OutputCheck`. The finite-difference velocity is taken between consecutive
        samples with a positive time difference (samples with equal stamps must be equal).

    Raises:
        UnsafeOutputError: The sequences have different lengths or a name is not a joint.
    """
    count = len(positions)
    if len(stamps_s) != count or (velocities is not None and len(velocities) != count):
        raise UnsafeOutputError(f'stamps_s, positions and velocities must have one entry per '
                                f'sample: {len(stamps_s)=} {count=} '
                                f'{None if velocities is None else len(velocities)=}')
    shared = len(names) > 0 and isinstance(names[0], str)
    index_of = {name: i for i, name in enumerate(robot.joint_names)}
    lower = np.asarray(robot.joint_position_lower)
    upper = np.asarray(robot.joint_position_upper)
    vmax = np.asarray(robot.joint_velocity_limit)
    violations: list[Violation] = []
    max_excess = 0.0
    max_ratio = 0.0
    max_reported = 0.0
    prev: Optional[np.ndarray] = None
    prev_t = 0.0
    order_cache: dict[tuple[str, ...], np.ndarray] = {}
    for k in range(count):
        sample_names = tuple(names if shared else names[k])
        order = order_cache.get(sample_names)
        if order is None:
            unknown = [name for name in sample_names if name not in index_of]
            if unknown:
                raise UnsafeOutputError(f'sample {k}: {unknown} are not joints of '
                                        f'{robot.model.name!r}')
            order = np.array([index_of[name] for name in sample_names], dtype=int)
            order_cache[sample_names] = order
        p = np.asarray(positions[k], dtype=float).reshape(-1)
        if p.shape != order.shape or len(set(sample_names)) != len(robot.joint_names):
            violations.append(Violation(k, '', 'format', float('nan'), float('nan')))
            prev = None
            continue
        full = np.empty(len(robot.joint_names))
        full[order] = p
        t = float(stamps_s[k])
        if not np.isfinite(full).all() or not math.isfinite(t):
            for j in np.flatnonzero(~np.isfinite(full)):
                violations.append(Violation(k, robot.joint_names[j], 'nan', float(full[j]),
                                            float('nan')))
            if not math.isfinite(t):
                violations.append(Violation(k, '', 'nan', t, float('nan')))
            prev = None
            continue
        excess = np.maximum(lower - full, full - upper)
        max_excess = max(max_excess, float(np.max(excess)))
        for j in np.flatnonzero(excess > position_tolerance):
            bound = lower[j] if full[j] < lower[j] else upper[j]
            violations.append(Violation(k, robot.joint_names[j], 'position', float(full[j]),
                                        float(bound)))
        if velocities is not None and len(velocities[k]):
            reported = np.asarray(velocities[k], dtype=float).reshape(-1)
            if reported.shape != order.shape:
                violations.append(Violation(k, '', 'format', float('nan'), float('nan')))
            else:
                full_v = np.empty(len(robot.joint_names))
                full_v[order] = reported
                if not np.isfinite(full_v).all():
                    for j in np.flatnonzero(~np.isfinite(full_v)):
                        violations.append(Violation(k, robot.joint_names[j], 'nan',
                                                    float(full_v[j]), float('nan')))
                else:
                    ratio_v = np.abs(full_v) / vmax
                    max_reported = max(max_reported, float(np.max(ratio_v)))
                    for j in np.flatnonzero(ratio_v > 1.0 + velocity_rtol):
                        violations.append(Violation(k, robot.joint_names[j],
                                                    'reported_velocity', float(full_v[j]),
                                                    float(vmax[j])))
        if prev is not None:
            elapsed = t - prev_t
            delta = np.abs(full - prev)
            if elapsed > 0.0:
                ratio = delta / (vmax * elapsed)
                max_ratio = max(max_ratio, float(np.max(ratio)))
                for j in np.flatnonzero(ratio > 1.0 + velocity_rtol):
                    violations.append(Violation(k, robot.joint_names[j], 'velocity',
                                                float(delta[j] / elapsed), float(vmax[j])))
            elif (delta > position_tolerance).any():
                j = int(np.argmax(delta))
                violations.append(Violation(k, robot.joint_names[j], 'velocity', math.inf,
                                            float(vmax[j])))
        prev = full
        prev_t = t
    return OutputCheck(count, tuple(violations), max_excess, max_ratio, max_reported)
