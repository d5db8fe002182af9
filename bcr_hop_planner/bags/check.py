"""Whole-body check of a recorded motion, from the published topics only (no ROS, no planner).

A robot receives ``/joint_states`` + ``/base_pose`` (the configuration ``q`` at each tick), never
the plan. This module judges that stream with tools that did not produce it: pinocchio's
inverse dynamics (RNEA) on finite differences of ``q``, the forward kinematics and the URDF
limits. The only references are the recorded ``/com_reference`` and ``/zmp_reference``; no
controller, IK residual or plan sample is read. ``docs/check.md`` gives every metric's formula.

* Times are the published stamps. ``v_k`` and ``a_k`` are second-order central differences of
  ``q`` in the tangent space (``pin.difference``, floating base included) on the possibly uneven
  stamps; the first and last ticks have no central difference and are left out of the
  inverse-dynamics metrics.
* The base wrench of ``pin.rnea(q, v, a)`` is the total external wrench the motion needs
  (gravity from the recorded ``hop.gravity``). Its centre of pressure on the ground height of
  ``/zmp_reference`` is the inverse-dynamics ZMP.
* Support ticks are those with a ``/zmp_reference`` (the node publishes none in flight). In
  support a sole is in contact when its centre (forward kinematics) is within
  :data:`CONTACT_HEIGHT_M` of that ground height; the support polygon is the convex hull of the
  contact soles' rectangles (``feet.length`` x ``feet.width`` of the recorded parameters).
* A contact change is a tick whose set of contact soles differs from the previous tick's; the
  :attr:`CheckThresholds.contact_change_exempt_ticks` ticks on each side of it are left out of
  the ZMP-in-polygon and flight-residual checks (a central difference straddling a change mixes
  two contact states).
* Joint accelerations are backward differences of the published joint velocity
  ``(v_k - v_{k-1}) / (t_k - t_{k-1})`` (what a robot fed ``velocity`` sees).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import pinocchio as pin

from bcr_hop_planner.bags.bag import Bag
from bcr_hop_planner.bags.analysis import (
    convex_hull, hop_spans, NS_PER_S, polygon_margin, recorded_parameters, roll_pitch_yaw,
    series_from_bag, sole_corners)
from bcr_hop_planner.exceptions import BagError
from bcr_hop_planner.planning.config import FootGeometry
from bcr_hop_planner.robot.model import RobotModel
from bcr_hop_planner.robot.wholebody import MIN_NORMAL_FORCE_FRACTION, zmp_of_wrench

#: A sole is in contact (in a support tick) when its centre is this close to the ground [m].
CONTACT_HEIGHT_M = 0.002
#: A joint is "at its limit" within this distance [rad].
POSITION_LIMIT_TOLERANCE_RAD = 1e-4
#: ... and "at speed" above this published speed [rad/s].
POSITION_LIMIT_SPEED_RAD_S = 0.1
#: Joints named as the worst in the effort table.
WORST_JOINTS = 3


@dataclass(frozen=True)
class CheckThresholds:
    """Pass/fail limits of ``bcr-hop check`` (never loosen them to make a bag pass).

    Attributes:
        zmp_polygon_tolerance_m: The ZMP may be this far outside the soles' polygon [m].
        contact_change_exempt_ticks: Ticks on each side of a contact change left out of the
            ZMP-in-polygon and flight-residual checks [ticks].
        zmp_outside_time_max_s: Longest accepted time with the ZMP outside the polygon [s].
        pulling_time_max_s: Longest accepted time in support with required Fz < 0 [s].
        flight_force_ratio_max: Largest flight external force |F| / (m g) [-].
        com_error_max_m: Largest distance between the published COM and com_reference [m].
        joint_acceleration_p99_max: 99th percentile of the per-tick largest |joint
            acceleration| [rad/s^2].
        joint_acceleration_max: Largest |joint acceleration| [rad/s^2].
        velocity_limit_ticks_max: Ticks with a published |velocity| over its URDF limit.
        effort_ratio_max: Largest |inverse-dynamics torque| / URDF effort limit [-].
    """

    zmp_polygon_tolerance_m: float = 0.001
    contact_change_exempt_ticks: int = 2
    zmp_outside_time_max_s: float = 0.0
    pulling_time_max_s: float = 0.0
    flight_force_ratio_max: float = 0.05
    com_error_max_m: float = 0.001
    joint_acceleration_p99_max: float = 300.0
    joint_acceleration_max: float = 1000.0
    velocity_limit_ticks_max: int = 0
    effort_ratio_max: float = 1.0

    def __post_init__(self) -> None:
        """Every limit must be a finite number >= 0."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0:
                raise BagError(f'threshold {f.name} must be a finite number >= 0, got {value!r}')


@dataclass(frozen=True)
class RecordedMotion:
    """The published stream of N ticks, in the robot's joint order (arrays read-only).

    Attributes:
        stamps_ns: Tick stamps [ns], (N,), increasing.
        q: Configurations (base position, quaternion xyzw, joints), (N, nq).
        joint_velocity: Published joint velocities, ``robot.joint_names`` order [rad/s], (N, J).
        com_reference: Published COM reference [m], (N, 3).
        zmp_reference: Published ZMP reference [m], (N, 3); NaN where none was published.
        hops: ``(start, end)`` tick ranges of the hops (half-open).
        feet: Sole rectangles.
        gravity: Gravity of the inverse dynamics [m/s^2].
    """

    stamps_ns: np.ndarray
    q: np.ndarray
    joint_velocity: np.ndarray
    com_reference: np.ndarray
    zmp_reference: np.ndarray
    hops: tuple[tuple[int, int], ...] = ()
    feet: FootGeometry = FootGeometry()
    gravity: float = 9.81

    def __post_init__(self) -> None:
        """Check the shapes and the stamps; store read-only copies."""
        stamps = np.array(self.stamps_ns, dtype=np.int64).reshape(-1)
        n = stamps.shape[0]
        if n < 3 or np.any(np.diff(stamps) <= 0):
            raise BagError(f'a motion needs >= 3 ticks with increasing stamps, got {n=}')
        arrays = {'stamps_ns': stamps}
        for name in ('q', 'joint_velocity', 'com_reference', 'zmp_reference'):
            array = np.array(getattr(self, name), dtype=float)
            if array.ndim != 2 or array.shape[0] != n:
                raise BagError(f'{name} must have one row per tick ({n}), got {array.shape}')
            arrays[name] = array
        for key, array in arrays.items():
            array.setflags(write=False)
            object.__setattr__(self, key, array)
        for start, end in self.hops:
            if not 0 <= start < end <= n:
                raise BagError(f'hop range ({start}, {end}) is not inside the {n} ticks')
        object.__setattr__(self, 'hops', tuple((int(a), int(b)) for a, b in self.hops))
        if not self.gravity > 0.0:
            raise BagError(f'gravity must be > 0 m/s^2, got {self.gravity=}')


@dataclass(frozen=True)
class TickQuantities:
    """Per-tick results of the inverse dynamics and kinematics (N rows; see the module doc).

    Attributes:
        t: Tick times from the first stamp [s]; dt: median tick period [s].
        v, a: Central-difference velocity and acceleration, (N, nv).
        evaluated: Interior ticks (central differences exist), (N,).
        support: A /zmp_reference was published, (N,); exempt: near a contact change, (N,).
        force_in_world: Required external force [N], (N, 3).
        moment_about_com: Required external moment about the COM, world axes [N m], (N, 3).
        zmp: Inverse-dynamics ZMP on the reference ground height [m], (N, 3) (NaN: Fz <= 0).
        zmp_margin: Signed distance of the ZMP inside the soles' polygon [m] (-inf: none).
        com: Published COM (forward kinematics) [m], (N, 3).
        angular_momentum: Centroidal angular momentum [kg m^2/s], (N, 3).
        joint_torque: Inverse-dynamics joint torques, joint order [N m], (N, J).
        joint_acceleration: Backward differences of the published velocity [rad/s^2], (N, J).
    """

    t: np.ndarray
    dt: float
    v: np.ndarray
    a: np.ndarray
    evaluated: np.ndarray
    support: np.ndarray
    exempt: np.ndarray
    force_in_world: np.ndarray
    moment_about_com: np.ndarray
    zmp: np.ndarray
    zmp_margin: np.ndarray
    com: np.ndarray
    angular_momentum: np.ndarray
    joint_torque: np.ndarray
    joint_acceleration: np.ndarray

    def __post_init__(self) -> None:
        """Make every array read-only."""
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value.setflags(write=False)


def central_differences(model: pin.Model, q: np.ndarray, t: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    r"""Second-order velocity and acceleration of a configuration sequence on uneven times.

    With ``d- = q_k - q_{k-1}``, ``d+ = q_{k+1} - q_k`` (``pin.difference``) and steps ``h-``,
    ``h+``:

    .. math::
        v_k = \frac{h_- d_+/h_+ + h_+ d_-/h_-}{h_- + h_+}, \quad
        a_k = 2 \frac{d_+/h_+ - d_-/h_-}{h_- + h_+}

    The first and last ticks take the one-sided velocity and the neighbouring acceleration.

    Args:
        model: Pinocchio model of ``q``.
        q: Configurations, (N, nq), N >= 3.
        t: Times [s], (N,), increasing.

    Returns:
        ``(v, a)``, each (N, nv).
    """
    steps = np.array([pin.difference(model, q[k], q[k + 1]) for k in range(len(q) - 1)])
    h = np.diff(t)
    rate = steps / h[:, None]  # (N-1, nv): d/h of each interval
    v = np.empty((len(q), model.nv))
    a = np.empty_like(v)
    h_minus, h_plus = h[:-1, None], h[1:, None]
    v[1:-1] = (h_minus * rate[1:] + h_plus * rate[:-1]) / (h_minus + h_plus)
    a[1:-1] = 2.0 * (rate[1:] - rate[:-1]) / (h_minus + h_plus)
    v[0], v[-1] = rate[0], rate[-1]
    a[0], a[-1] = a[1], a[-2]
    return v, a


def _contacts(model: pin.Model, data: pin.Data, robot: RobotModel, motion: RecordedMotion,
              support: np.ndarray) -> tuple[list[tuple[bool, bool]], list[list[np.ndarray]]]:
    """Which soles touch the ground at each tick, and their rectangles (4x2 corners)."""
    flags, rectangles = [], []
    for k, q in enumerate(motion.q):
        pin.framesForwardKinematics(model, data, q)
        touching, corners = [], []
        for frame_id in (robot.left_sole_frame_id, robot.right_sole_frame_id):
            placement = data.oMf[frame_id]
            on_ground = bool(support[k]) and abs(
                placement.translation[2] - motion.zmp_reference[k, 2]) <= CONTACT_HEIGHT_M
            touching.append(on_ground)
            if on_ground:
                yaw = roll_pitch_yaw(placement.rotation)[2]
                corners.append(sole_corners(placement.translation, yaw, motion.feet))
        flags.append((touching[0], touching[1]))
        rectangles.append(corners)
    return flags, rectangles


def contact_change_exemption(flags: Sequence[tuple[bool, bool]], ticks: int) -> np.ndarray:
    """Ticks within ``ticks`` of a contact change (k is a change when flags[k] != flags[k-1]).

    The exempt ticks of a change at k are ``k - ticks, ..., k + ticks - 1``: ``ticks`` on each
    side.
    """
    exempt = np.zeros(len(flags), dtype=bool)
    for k in range(1, len(flags)):
        if flags[k] != flags[k - 1]:
            exempt[max(0, k - ticks):k + ticks] = True
    return exempt


def tick_quantities(robot: RobotModel, motion: RecordedMotion,
                    thresholds: CheckThresholds = CheckThresholds()) -> TickQuantities:
    """Run the finite differences, the RNEA and the kinematics at every tick.

    Raises:
        BagError: ``q`` or the joint velocities do not fit the robot.
    """
    if motion.q.shape[1] != robot.nq or motion.joint_velocity.shape[1] != len(robot.joint_names):
        raise BagError(f'motion has {motion.q.shape[1]=} and {motion.joint_velocity.shape[1]=} '
                       f'but the robot has nq={robot.nq} and {len(robot.joint_names)} joints')
    model = pin.Model(robot.model)
    model.gravity.linear = np.array([0.0, 0.0, -motion.gravity])
    data = model.createData()
    q = motion.q
    n = len(q)
    t = (motion.stamps_ns - motion.stamps_ns[0]) / NS_PER_S
    v, a = central_differences(model, q, t)
    evaluated = np.ones(n, dtype=bool)
    evaluated[[0, -1]] = False
    support = np.all(np.isfinite(motion.zmp_reference), axis=1)
    force = np.zeros((n, 3))
    moment = np.zeros((n, 3))
    zmp = np.full((n, 3), math.nan)
    margin = np.full(n, -math.inf)
    com = np.zeros((n, 3))
    momentum = np.zeros((n, 3))
    torque = np.zeros((n, len(robot.joint_names)))
    flags, contacts = _contacts(model, data, robot, motion, support)
    for k in range(n):
        # computeCentroidalMomentum runs the forward kinematics of q[k] (oMi); rnea does not
        # update oMi, so the base placement is read before it
        hg = pin.computeCentroidalMomentum(model, data, q[k], v[k])
        base_to_world = data.oMi[1].copy()
        com[k] = data.com[0]
        momentum[k] = hg.angular
        tau = pin.rnea(model, data, q[k], v[k], a[k])
        wrench = base_to_world.act(pin.Force(tau[:6]))  # about the world origin, world axes
        force[k] = wrench.linear
        moment[k] = wrench.angular - np.cross(com[k], wrench.linear)
        torque[k] = tau[robot.joint_v_indices]
        if support[k]:
            zmp[k] = zmp_of_wrench(np.concatenate([wrench.linear, wrench.angular]),
                                   motion.zmp_reference[k, 2])
            if contacts[k] and np.all(np.isfinite(zmp[k])):
                margin[k] = polygon_margin(zmp[k, :2], convex_hull(np.vstack(contacts[k])))
    velocity = motion.joint_velocity
    acceleration = np.zeros_like(velocity)
    acceleration[1:] = np.diff(velocity, axis=0) / np.diff(t)[:, None]
    return TickQuantities(
        t=t, dt=float(np.median(np.diff(t))), v=v, a=a, evaluated=evaluated, support=support,
        exempt=contact_change_exemption(flags, thresholds.contact_change_exempt_ticks),
        force_in_world=force,
        moment_about_com=moment, zmp=zmp, zmp_margin=margin, com=com,
        angular_momentum=momentum, joint_torque=torque, joint_acceleration=acceleration)


@dataclass(frozen=True)
class CheckMetrics:
    """The metrics of a tick range (SI units; see docs/check.md for each formula).

    Attributes:
        start_s / end_s: First and last tick time of the range [s]; ticks: its size.
        support_ticks / flight_ticks: Ticks with / without a published ZMP reference.
        zmp_error_max_m / zmp_error_rms_m: |inverse-dynamics ZMP - zmp_reference| (x, y) over
            evaluated, non-exempt support ticks with Fz >= 5 % of m g (near Fz = 0 the ZMP is
            ill-conditioned; the polygon and pulling checks cover those ticks) [m].
        zmp_margin_min_m: Smallest signed distance of the ZMP inside the polygon over the
            judged support ticks [m] (-inf: Fz <= 0 or no sole on the ground at one of them).
        zmp_outside_time_s: Time with the ZMP farther than the tolerance outside the polygon
            (or undefined, Fz <= 0), exempt ticks excepted [s].
        pulling_time_s: Support time with required Fz < 0 [s]; fz_min_ratio: min Fz / (m g).
        flight_force_ratio_max: Max |F| / (m g) in flight, exempt ticks excepted [-];
            flight_force_ratio_max_all includes them.
        flight_moment_max_nm: Max |moment about the COM| in flight (non-exempt) [N m].
        flight_angular_momentum_max: Max |L| in flight [kg m^2/s].
        velocity_limit_ticks: Ticks with a published |v_j| over its limit; velocity_ratio_max:
            max |v_j| / limit_j.
        joint_acceleration_p50 / _p99 / _max: Of the per-tick largest |joint acceleration|
            [rad/s^2]; joint_acceleration_worst_joint: where the max is.
        position_limit_hits_at_speed: Ticks with a joint at its limit (1e-4 rad) and |v| > 0.1.
        effort_ratio_max: Max |tau_j| / effort_j; effort_ratio_by_joint: per joint;
            worst_effort_joints: the joints with the largest ratios.
        com_error_max_m / com_error_rms_m: |published COM - com_reference| over every tick [m].
    """

    start_s: float
    end_s: float
    ticks: int
    support_ticks: int
    flight_ticks: int
    zmp_error_max_m: float
    zmp_error_rms_m: float
    zmp_margin_min_m: float
    zmp_outside_time_s: float
    pulling_time_s: float
    fz_min_ratio: float
    flight_force_ratio_max: float
    flight_force_ratio_max_all: float
    flight_moment_max_nm: float
    flight_angular_momentum_max: float
    velocity_limit_ticks: int
    velocity_ratio_max: float
    joint_acceleration_p50: float
    joint_acceleration_p99: float
    joint_acceleration_max: float
    joint_acceleration_worst_joint: str
    position_limit_hits_at_speed: int
    effort_ratio_max: float
    effort_ratio_by_joint: Mapping[str, float]
    worst_effort_joints: tuple[str, ...]
    com_error_max_m: float
    com_error_rms_m: float


def _max(values: np.ndarray, default: float = 0.0) -> float:
    return float(np.max(values)) if values.size else default


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values ** 2))) if values.size else 0.0


def range_metrics(robot: RobotModel, motion: RecordedMotion, ticks: TickQuantities,
                  start: int, end: int, thresholds: CheckThresholds = CheckThresholds()
                  ) -> CheckMetrics:
    """Metrics of the ticks ``[start, end)`` (see :class:`CheckMetrics`)."""
    rows = np.zeros(len(ticks.t), dtype=bool)
    rows[start:end] = True
    weight = robot.mass * motion.gravity
    fz = ticks.force_in_world[:, 2]
    support = rows & ticks.support & ticks.evaluated
    flight = rows & ~ticks.support & ticks.evaluated
    judged = support & ~ticks.exempt
    loaded = judged & (fz >= MIN_NORMAL_FORCE_FRACTION * weight)  # the ZMP is well defined
    zmp_error = np.linalg.norm(ticks.zmp[:, :2] - motion.zmp_reference[:, :2], axis=1)
    outside = judged & ~(ticks.zmp_margin >= -thresholds.zmp_polygon_tolerance_m)
    force_ratio = np.linalg.norm(ticks.force_in_world, axis=1) / weight
    moment = np.linalg.norm(ticks.moment_about_com, axis=1)
    speed = np.abs(motion.joint_velocity)
    over = speed > robot.joint_velocity_limit
    ratio_v = speed / robot.joint_velocity_limit
    joints = motion.q[:, robot.joint_q_indices]
    at_limit = ((joints <= robot.joint_position_lower + POSITION_LIMIT_TOLERANCE_RAD)
                | (joints >= robot.joint_position_upper - POSITION_LIMIT_TOLERANCE_RAD))
    accel_rows = rows.copy()
    accel_rows[0] = False  # no backward difference at the first tick
    accel = np.abs(ticks.joint_acceleration[accel_rows])
    per_tick = accel.max(axis=1) if accel.size else np.zeros(0)
    worst = (robot.joint_names[int(np.argmax(accel.max(axis=0)))] if accel.size else '')
    effort = np.abs(ticks.joint_torque[rows & ticks.evaluated]) / robot.joint_effort_limit
    by_joint = (effort.max(axis=0) if effort.size else np.zeros(len(robot.joint_names)))
    order = np.argsort(-by_joint)[:WORST_JOINTS]
    com_error = np.linalg.norm(ticks.com[rows] - motion.com_reference[rows], axis=1)
    return CheckMetrics(
        start_s=float(ticks.t[start]), end_s=float(ticks.t[end - 1]), ticks=int(end - start),
        support_ticks=int(np.count_nonzero(rows & ticks.support)),
        flight_ticks=int(np.count_nonzero(rows & ~ticks.support)),
        zmp_error_max_m=_max(zmp_error[loaded]), zmp_error_rms_m=_rms(zmp_error[loaded]),
        zmp_margin_min_m=float(np.min(ticks.zmp_margin[judged])) if judged.any() else 0.0,
        zmp_outside_time_s=float(np.count_nonzero(outside) * ticks.dt),
        pulling_time_s=float(np.count_nonzero(support & (fz < 0.0)) * ticks.dt),
        fz_min_ratio=float(np.min(fz[support]) / weight) if support.any() else 0.0,
        flight_force_ratio_max=_max(force_ratio[flight & ~ticks.exempt]),
        flight_force_ratio_max_all=_max(force_ratio[flight]),
        flight_moment_max_nm=_max(moment[flight & ~ticks.exempt]),
        flight_angular_momentum_max=_max(
            np.linalg.norm(ticks.angular_momentum[rows & ~ticks.support], axis=1)),
        velocity_limit_ticks=int(np.count_nonzero(over[rows].any(axis=1))),
        velocity_ratio_max=_max(ratio_v[rows]),
        joint_acceleration_p50=float(np.percentile(per_tick, 50)) if per_tick.size else 0.0,
        joint_acceleration_p99=float(np.percentile(per_tick, 99)) if per_tick.size else 0.0,
        joint_acceleration_max=_max(per_tick), joint_acceleration_worst_joint=worst,
        position_limit_hits_at_speed=int(np.count_nonzero(
            (at_limit & (speed > POSITION_LIMIT_SPEED_RAD_S))[rows].any(axis=1))),
        effort_ratio_max=_max(by_joint),
        effort_ratio_by_joint=dict(zip(robot.joint_names, by_joint.tolist())),
        worst_effort_joints=tuple(robot.joint_names[i] for i in order),
        com_error_max_m=_max(com_error), com_error_rms_m=_rms(com_error))


def failed_checks(metrics: CheckMetrics, thresholds: CheckThresholds) -> tuple[str, ...]:
    """Return one line per threshold the metrics break (empty: the motion passes)."""
    m, th = metrics, thresholds
    tolerance_mm = th.zmp_polygon_tolerance_m * 1e3
    # (what, value, limit, unit) of each check
    checks = (
        (f'ZMP outside the soles (+{tolerance_mm:g} mm)', m.zmp_outside_time_s,
         th.zmp_outside_time_max_s, 's'),
        ('pulling (Fz < 0 in support)', m.pulling_time_s, th.pulling_time_max_s, 's'),
        ('flight residual force |F|', m.flight_force_ratio_max, th.flight_force_ratio_max,
         'm g'),
        ('published COM from com_reference', m.com_error_max_m * 1e3, th.com_error_max_m * 1e3,
         'mm'),
        ('joint acceleration p99', m.joint_acceleration_p99, th.joint_acceleration_p99_max,
         'rad/s^2'),
        (f'joint acceleration max ({m.joint_acceleration_worst_joint})',
         m.joint_acceleration_max, th.joint_acceleration_max, 'rad/s^2'),
        ('ticks over the velocity limits', m.velocity_limit_ticks, th.velocity_limit_ticks_max,
         'ticks'),
        (f'torque / effort limit ({", ".join(m.worst_effort_joints)})', m.effort_ratio_max,
         th.effort_ratio_max, 'x'),
    )
    return tuple(f'{what}: {value:.4g} {unit} > {limit:g} {unit}'
                 for what, value, limit, unit in checks if not value <= limit)


@dataclass(frozen=True)
class CheckReport:
    """Result of :func:`check_motion`.

    Attributes:
        hops: Metrics of each hop, in order.
        overall: Metrics of the whole motion.
        thresholds: The limits applied (to ``overall``).
        failures: One line per broken threshold.
    """

    hops: tuple[CheckMetrics, ...]
    overall: CheckMetrics
    thresholds: CheckThresholds
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """Whether every threshold holds."""
        return not self.failures

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``{'passed', 'failures', 'thresholds', 'overall', 'hops'}``.

        Non-finite numbers (a -inf margin) become ``None`` (JSON null).
        """
        return {'passed': self.passed, 'failures': list(self.failures),
                'thresholds': asdict(self.thresholds), 'overall': _jsonable(self.overall),
                'hops': [_jsonable(hop) for hop in self.hops]}


def _jsonable(metrics: CheckMetrics) -> dict[str, Any]:
    out = {key: (value if not isinstance(value, float) or math.isfinite(value) else None)
           for key, value in asdict(metrics).items()}
    out['effort_ratio_by_joint'] = dict(metrics.effort_ratio_by_joint)
    out['worst_effort_joints'] = list(metrics.worst_effort_joints)
    return out


def check_motion(robot: RobotModel, motion: RecordedMotion,
                 thresholds: CheckThresholds = CheckThresholds(),
                 ticks: Optional[TickQuantities] = None) -> CheckReport:
    """Judge a published motion against the thresholds (per hop and overall).

    Args:
        robot: The robot that published it.
        motion: The published motion.
        thresholds: The limits.
        ticks: ``tick_quantities(robot, motion, thresholds)`` if already computed.

    Raises:
        BagError: The motion does not fit the robot.
    """
    if ticks is None:
        ticks = tick_quantities(robot, motion, thresholds)
    overall = range_metrics(robot, motion, ticks, 0, len(ticks.t), thresholds)
    hops = tuple(range_metrics(robot, motion, ticks, start, end, thresholds)
                 for start, end in motion.hops)
    return CheckReport(hops, overall, thresholds, failed_checks(overall, thresholds))


def motion_from_bag(bag: Bag, robot: RobotModel) -> RecordedMotion:
    """Read the published motion of a bag (ticks with joint_states, base_pose, com_reference).

    Raises:
        BagError: Missing topics, joints the robot lacks, or too few ticks.
    """
    series = series_from_bag(bag, None)
    velocity_by_stamp = {}
    for message in bag.decoded('/joint_states'):
        stamp = int(message.header.stamp.sec) * NS_PER_S + int(message.header.stamp.nanosec)
        velocity_by_stamp[stamp] = np.asarray(message.velocity, dtype=float)
    index = {name: i for i, name in enumerate(series.joint_names)}
    missing = [name for name in robot.joint_names if name not in index]
    if missing:
        raise BagError(f'joint_states lack the robot joints {missing}')
    order = [index[name] for name in robot.joint_names]
    joints = series.joint_positions[:, order]
    velocity = _velocities(series.stamps_ns, joints, velocity_by_stamp, order)
    q = np.zeros((len(joints), robot.nq))
    for k, (position, rotation) in enumerate(zip(series.base_position, series.base_rotation)):
        transform = np.eye(4)
        transform[:3, :3], transform[:3, 3] = rotation, position
        q[k] = robot.configuration_from_joints(transform, joints[k])
    gravity = float(recorded_parameters(bag).get('hop.gravity', series.params.gravity))
    hops = tuple((span.start, span.end) for span in hop_spans(series))
    return RecordedMotion(series.stamps_ns, q, velocity, series.com_reference,
                          series.zmp_reference, hops, series.feet, gravity)


def _velocities(stamps: np.ndarray, joints: np.ndarray, by_stamp: Mapping[int, np.ndarray],
                order: Sequence[int]) -> np.ndarray:
    """Published velocities; backward differences of the positions where none was filled.

    A ``velocity`` array that is empty (or not one entry per joint, against the JointState
    contract) is replaced by ``(q_k - q_{k-1}) / (t_k - t_{k-1})`` (0 at the first tick).
    """
    fallback = np.zeros_like(joints)
    fallback[1:] = np.diff(joints, axis=0) / (np.diff(stamps)[:, None] / NS_PER_S)
    out = fallback.copy()
    for k, stamp in enumerate(stamps):
        published: Optional[np.ndarray] = by_stamp.get(int(stamp))
        if published is not None and published.size == joints.shape[1]:
            out[k] = published[order]
    return out
