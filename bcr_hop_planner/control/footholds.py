r"""Measured footholds: a hop planned from where the soles are, its published motion continuous.

A hop planned from the *measured* take-off soles (not from the landing poses the previous plan
intended) starts its samples somewhere else than the published reference ended: the soles a
few mm and a fraction of a degree away, and the COM with them. A step there is a step in the
IK's sole and COM targets, so in the joint commands. :class:`FootholdShift` takes the
difference apart:

- a **rigid planar part** (yaw :math:`\varphi` about the measured soles' midpoint :math:`m`,
  translation :math:`\delta`): the whole robot is elsewhere, its posture is the same. It maps
  the measured soles' midpoint and mean yaw onto the reference ones;
- a **residual per sole** :math:`e_i` (position and yaw left after the rigid part): the soles'
  placement relative to each other changed (a real change of posture).

The plan is BCR from the measured state; its samples are published through the shift faded
out over the take-off support (``T1`` of the plan), with :math:`s(t) = \sigma(t / T_1)`,
:math:`\sigma(u) = 1 - (10 u^3 - 15 u^4 + 6 u^5)` (1 at the hop start, 0 from lift-off on):

.. math::
    x_{pub} = R(s \varphi)(x - m) + m + s \delta \quad \text{(COM, ZMP, soles, polygon)},
    \qquad \text{sole}_i: \; + s\, e_i, \qquad \text{trunk yaw}: \; + s \varphi,

with the COM velocity and acceleration differentiated through :math:`s(t)`. At the hop start
the published soles are the reference ones exactly and the COM is the reference's (the
planner's own COM blend, :mod:`bcr_hop_planner.planning.blend`, joins the estimate to the
reference carried into the plan's frame, :meth:`FootholdShift.to_plan_frame`); from lift-off
on the samples are the plan's, in the world: the swing leaves from the measured sole and
lands on the goal. The rigid part moves the whole published motion, not the posture, so it
asks no force of the robot (a controller that differentiates the published base pose sees a
frame acceleration of at most :math:`5.8\,|\delta| / T_1^2`, 0.4 m/s^2 for 3 mm over 0.2 s);
the residuals move the commanded soles relative to the body by at most ``e_i`` (sub-mm).

Everything here is pure: :func:`plan_from_inputs` (``plan_hop`` then the shift) is what the
controller and the lookahead process both call, so their samples are bit-identical.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, FootPose
from bcr_hop_planner.planning.feet import blend, wrap_angle
from bcr_hop_planner.planning.sample import PlanSample

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # d R(theta) / d theta = J R(theta)


def _rotation(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def midpoint_yaw(left: FootPose, right: FootPose) -> float:
    """Yaw of the feet's midpoint frame [rad] (as the standing hold's trunk yaw)."""
    return left.yaw + 0.5 * wrap_angle(right.yaw - left.yaw)


def fade(t: float, duration_s: float) -> tuple[float, float, float]:
    r"""``(s, s', s'')`` of :math:`s(t) = \sigma(t / \tau)`: 1 at 0, 0 from ``duration_s`` on."""
    if t >= duration_s:
        return 0.0, 0.0, 0.0
    rise, d_rise, dd_rise = blend(max(t, 0.0) / duration_s)
    return 1.0 - rise, -d_rise / duration_s, -dd_rise / (duration_s * duration_s)


@dataclass(frozen=True)
class FootholdShift:
    r"""From measured soles to the reference soles: a rigid planar part and residuals per sole.

    Attributes:
        pivot_xy: :math:`m`, the measured soles' midpoint, world frame [m], (2,).
        translation_xy: :math:`\delta`, reference midpoint - measured midpoint [m], (2,).
        yaw: :math:`\varphi`, reference midpoint yaw - measured midpoint yaw [rad].
        left_residual: Left sole (dx, dy [m], dyaw [rad]) left after the rigid part, (3,).
        right_residual: The same for the right sole, (3,).
    """

    pivot_xy: np.ndarray
    translation_xy: np.ndarray
    yaw: float
    left_residual: np.ndarray
    right_residual: np.ndarray

    def __post_init__(self) -> None:
        """Validate (finite) and freeze."""
        for name, size in (('pivot_xy', 2), ('translation_xy', 2), ('left_residual', 3),
                           ('right_residual', 3)):
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != (size,) or not np.all(np.isfinite(value)):
                raise ConfigError(f'FootholdShift {name} must be {size} finite numbers, got '
                                  f'{getattr(self, name)!r}')
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        yaw = float(self.yaw)
        if not math.isfinite(yaw):
            raise ConfigError(f'FootholdShift yaw must be finite, got {yaw}')
        object.__setattr__(self, 'yaw', yaw)
        # the same values as Python floats, for apply()
        object.__setattr__(self, '_pivot', tuple(self.pivot_xy.tolist()))
        object.__setattr__(self, '_translation', tuple(self.translation_xy.tolist()))
        object.__setattr__(self, '_left', tuple(self.left_residual.tolist()))
        object.__setattr__(self, '_right', tuple(self.right_residual.tolist()))

    def rigid(self, xy: np.ndarray, s: float) -> np.ndarray:
        """The rigid part at level ``s`` applied to points ``xy`` [m], (..., 2)."""
        rotation = _rotation(s * self.yaw)
        return (np.asarray(xy, dtype=float) - self.pivot_xy) @ rotation.T + self.pivot_xy \
            + s * self.translation_xy

    def to_plan_frame(self, com: ComState) -> ComState:
        """A reference COM state carried with the soles, into the plan's (measured) frame.

        The inverse of the rigid part at ``s = 1``: where the reference COM would be if the
        whole robot stood on the measured soles in the same posture (the planner's COM blend
        then joins the estimate to it).
        """
        inverse = _rotation(-self.yaw)
        position = np.array(com.position_in_world, dtype=float)
        velocity = np.array(com.velocity_in_world, dtype=float)
        position[:2] = inverse @ (position[:2] - self.pivot_xy - self.translation_xy) \
            + self.pivot_xy
        velocity[:2] = inverse @ velocity[:2]
        return ComState(position, velocity)

    def apply(self, sample: PlanSample, levels: tuple[float, float, float]) -> PlanSample:
        """``sample`` published through the shift at ``levels = (s, s', s'')``.

        Scalar arithmetic where it can (this runs in the control tick, over the take-off
        support: ~60 us per sample on top of the plan's own, measured).

        Args:
            sample: The plan's sample (world frame, measured soles).
            levels: :func:`fade` of the sample's time.
        """
        s, ds, dds = levels
        phi = self.yaw
        mx, my = self._pivot
        dx, dy = self._translation
        c, sn = math.cos(s * phi), math.sin(s * phi)
        # x_pub = R x + offset, R = R(s phi), offset = m + s delta - R m
        ox, oy = mx + s * dx - (c * mx - sn * my), my + s * dy - (sn * mx + c * my)
        px, py, pz = sample.com_position_in_world.tolist()
        vx, vy, vz = sample.com_velocity_in_world.tolist()
        ax, ay, az = sample.com_acceleration_in_world.tolist()
        ux, uy = px - mx, py - my
        rx, ry = c * ux - sn * uy, sn * ux + c * uy  # R u
        kx, ky = -ry * phi + dx, rx * phi + dy  # d x_pub / d s at a fixed x
        tvx, tvy = c * vx - sn * vy, sn * vx + c * vy  # R v
        w = ds * phi
        position = (rx + mx + s * dx, ry + my + s * dy, pz)
        velocity = (tvx + ds * kx, tvy + ds * ky, vz)
        acceleration = (c * ax - sn * ay - 2.0 * w * tvy + dds * kx - w * w * rx,
                        sn * ax + c * ay + 2.0 * w * tvx + dds * ky - w * w * ry, az)
        zmp = sample.zmp_in_world
        if zmp is not None:
            zx, zy, zz = zmp.tolist()
            zmp = (c * zx - sn * zy + ox, sn * zx + c * zy + oy, zz)
        frame = np.array([[c, -sn, 0.0, ox], [sn, c, 0.0, oy], [0.0, 0.0, 1.0, 0.0],
                          [0.0, 0.0, 0.0, 1.0]])
        soles = []
        for sole, residual in ((sample.transform_left_sole_to_world, self._left),
                               (sample.transform_right_sole_to_world, self._right)):
            moved = frame @ sole
            moved[0, 3] += s * residual[0]
            moved[1, 3] += s * residual[1]
            ct, st = math.cos(s * residual[2]), math.sin(s * residual[2])
            moved[:3, :2] = moved[:3, :2] @ np.array([[ct, -st], [st, ct]])
            soles.append(moved)
        polygon = sample.support_polygon_in_world
        if len(polygon):
            polygon = polygon @ frame[:2, :2].T + frame[:2, 3]
        return PlanSample(
            sample.t, sample.phase, position, velocity, acceleration, zmp, soles[0], soles[1],
            sample.left_in_contact, sample.right_in_contact, sample.trunk_yaw + s * phi,
            sample.weight_trunk_attitude, sample.weight_angular_momentum, polygon)


def fit_foothold_shift(reference: tuple[FootPose, FootPose],
                       measured: tuple[FootPose, FootPose]) -> Optional[FootholdShift]:
    """The shift from the ``measured`` (left, right) soles to the ``reference`` ones.

    Only x, y and yaw count (the soles' heights are the ground's, taken from the reference).

    Returns:
        None when the soles are exactly the reference ones.
    """
    reference_mid = 0.5 * (reference[0].position_in_world[:2]
                           + reference[1].position_in_world[:2])
    measured_mid = 0.5 * (measured[0].position_in_world[:2] + measured[1].position_in_world[:2])
    phi = wrap_angle(midpoint_yaw(*reference) - midpoint_yaw(*measured))
    rotation = _rotation(phi)
    residuals = []
    for ref, meas in zip(reference, measured):
        moved = rotation @ (meas.position_in_world[:2] - measured_mid) + reference_mid
        residuals.append([*(ref.position_in_world[:2] - moved),
                          wrap_angle(ref.yaw - (meas.yaw + phi))])
    translation = reference_mid - measured_mid
    if phi == 0.0 and not np.any(translation) and not np.any(residuals):
        return None
    return FootholdShift(measured_mid, translation, phi, residuals[0], residuals[1])


class FootholdPlan:
    """A hop plan published through a :class:`FootholdShift` faded out over its ``T1``.

    Has the plan interface the controller uses (``sample``, ``duration``, ``params``,
    ``start``, ``goal``, ``feet``, ``end_state``, ``end_feet``, ``end_start_state``,
    ``reference``, ...); everything but :meth:`sample` is the plan's own (the shift is over
    before the hop ends, so its end is the plan's, in the world).

    Args:
        plan: The ``HopPlan`` from the measured soles.
        shift: The shift to the reference soles.
    """

    def __init__(self, plan: Any, shift: FootholdShift) -> None:
        # Instance attributes
        self.plan = plan
        self.shift = shift
        self.shift_duration_s = float(plan.params.T1)
        self.params, self.start, self.goal, self.feet = (plan.params, plan.start, plan.goal,
                                                         plan.feet)
        self.duration = plan.duration
        self.end_state, self.end_feet = plan.end_state, plan.end_feet
        self.end_start_state = plan.end_start_state
        self.reference = plan.reference

    def sample(self, t: float) -> PlanSample:
        """The plan's sample at ``t`` [s], through the shift until lift-off."""
        sample = self.plan.sample(t)
        if sample.t >= self.shift_duration_s:
            return sample
        return self.shift.apply(sample, fade(sample.t, self.shift_duration_s))

    def __getattr__(self, name: str) -> Any:
        """Everything else (``report``, ``vertical``, ``reference_blend``, ...): the plan's."""
        if name == 'plan':  # not built yet (e.g. unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.plan, name)


def plan_from_inputs(start: Any, goal: Any, params: Any, feet: Any, reference: Any = None,
                     shift: Optional[FootholdShift] = None) -> Any:
    """``plan_hop(start, goal, params, feet, reference=reference)``, through ``shift`` if any.

    The one function that turns a hop's inputs (``NextHop.inputs``) into its plan, in the
    controller and in the lookahead process.
    """
    from bcr_hop_planner.planning.planner import plan_hop
    plan = plan_hop(start, goal, params, feet, reference=reference)
    return plan if shift is None else FootholdPlan(plan, shift)


def plan_inputs(plan: Any) -> tuple:
    """The inputs of :func:`plan_from_inputs` that give ``plan`` (a HopPlan or FootholdPlan)."""
    if isinstance(plan, FootholdPlan):
        inner = plan.plan
        return (inner.start, inner.goal, inner.params, inner.feet, inner.reference, plan.shift)
    return (plan.start, plan.goal, plan.params, plan.feet, plan.reference, None)


__all__ = ['fade', 'fit_foothold_shift', 'FootholdPlan', 'FootholdShift', 'midpoint_yaw',
           'plan_from_inputs', 'plan_inputs']
