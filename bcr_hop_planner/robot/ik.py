"""Weighted inverse kinematics of Sec. III, one controller tick at a time.

Tasks, all imposed at every tick, stacked as weighted rows of one least-squares problem
(eq. 21-25 of the paper):

* COM position, rows scaled by ``weights.com / l``;
* both soles in 6D (position and attitude, error ``log6`` in the sole frame), ``weights.feet``;
* trunk attitude (roll = pitch = 0, yaw = ``sample.trunk_yaw``; error ``log3``), scaled by
  ``weights.trunk_attitude * sample.weight_trunk_attitude`` (w_W0 of eq. 24);
* angular momentum about the COM, ``J_A dtheta = dL dt`` with dL = 0, where ``J_A`` is the
  angular part of pinocchio's centroidal momentum matrix, scaled by
  ``weights.angular_momentum * sample.weight_angular_momentum / (m l^2)`` (eq. 25);
* a weak posture term towards the robot's reference posture (resolves the redundancy).

Each Newton-Raphson step is ``dq = J# e + (I - J# J) z`` with the singularity-robust (damped
least-squares) inverse ``J# = (J^T J + k I)^-1 J^T`` of Nakamura and Hanafusa (damping ``k``)
and the posture step ``z = w_p (q_ref - q)`` on the joints (first step of a tick only), in the
tangent space with the floating base included, warm-started from the previous tick.

``weights.method`` chooses how the joint limits enter. ``'qp'`` (default): every step is the
same weighted least squares with each joint's displacement over the tick boxed by its position
limit (approached with a braking velocity), its velocity limit and an acceleration limit around
the previous tick's velocity (:mod:`bcr_hop_planner.robot.limits`), solved exactly by an active
set, with a motion cost on the upper-body joints; ``'sr'``: the paper's plain SR-inverse,
joints that would cross a position limit clamped and the tasks re-solved with the others. A
tick stops once the COM and soles are within tolerance and the soft tasks are met or settled.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import IkError, ModelError
from bcr_hop_planner.robot.limits import (solve_box_least_squares, tick_displacement_bounds,
                                         upper_body_joints,
                                          VelocityMemory)
from bcr_hop_planner.robot.model import RobotModel
from bcr_hop_planner.planning.config import StartState
from bcr_hop_planner.planning.planner import standing_sample
from bcr_hop_planner.planning.sample import PlanSample

try:  # LAPACK Cholesky solve without numpy.linalg's per-call overhead (3 us vs 10 us).
    from scipy.linalg.lapack import dposv as _dposv
except ImportError:  # pragma: no cover - scipy comes with qpsolvers/pin-pink
    _dposv = None


def _solve_spd(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``matrix x = rhs`` for a symmetric positive-definite ``matrix``."""
    if _dposv is not None:
        _, solution, info = _dposv(matrix, rhs)
        if info == 0:
            return solution
    return np.linalg.solve(matrix, rhs)

#: Number of weighted task rows: COM (3), left sole (6), right sole (6), trunk (3), L (3).
N_TASK_ROWS = 21
#: Largest magnitude accepted in ``q_prev`` and in the sample's targets [m, rad]: beyond it the
#: Jacobians and the Hessian overflow (1e100 gave a singular matrix, 1e300 a NaN result).
MAX_ABS_INPUT = 1e6
_COM, _LEFT, _RIGHT, _TRUNK, _MOMENTUM = (slice(0, 3), slice(3, 9), slice(9, 15),
                                          slice(15, 18), slice(18, 21))
#: The choices of ``IkWeights.method``.
IK_METHODS = ('qp', 'sr')


@dataclass(frozen=True)
class IkWeights:
    """Task weights (row scales) and the iteration settings of :class:`WeightedIk`.

    Attributes:
        com: COM task weight; the rows are divided by the characteristic length l [-].
        feet: Sole task weight (both soles, position rows [1/m] and attitude rows [1/rad]).
        trunk_attitude: Multiplies the plan's w_W0 (eq. 24) [-].
        angular_momentum: Multiplies the plan's bracket of eq. 25; rows divided by m l^2 [-].
        posture: Gain of the weak posture step towards the reference posture, projected onto
            the null space of the weighted tasks [1/iteration], in [0, 1].
        damping: Damping k of the singularity-robust inverse [-], > 0.
        max_iterations: Newton-Raphson iterations per tick, >= 1.
        com_tolerance: COM error under which the COM task counts as met [m].
        sole_tolerance: Sole position [m] / attitude [rad] error under which a sole is met.
        soft_tolerance: Weighted trunk / angular-momentum row error under which they are met.
        step_tolerance: Once the COM and soles are met, stop when the last step was below this
            (the soft tasks conflict and are settled) [rad or m].
        soft_progress: Once the COM and soles are met, stop when a step did not bring the
            weighted soft-task cost below this fraction of its previous value, in (0, 1].
        limit_passes: Clamp-and-re-solve passes for the joint limits, >= 0.
        velocity_limits: Also bound each joint's motion in a tick by its URDF velocity limit
            times ``dt`` (clamped and re-solved like the position limits), so that the IK
            itself never asks for more (off: ``safety.OutputLimiter`` scales down what
            exceeds them). On, the clamped joints cost the angular-momentum task (flight |L|
            0.19 kg m^2/s on the turning hop, docs/ik.md). Only used by ``method='sr'``.
        method: ``'qp'``: joint position, velocity and acceleration bounds inside every
            step (box-constrained least squares); ``'sr'``: the paper's SR-inverse with the
            clamp-and-re-solve position limits above (the solver before ``'qp'``) [-].
        acceleration_limit: ``'qp'``: bound on every joint's acceleration a_max
            [rad/s^2], > 0. The URDF has none. The plans' flight foot trajectories need
            ~1,800 rad/s^2 at hip and knee (5 cm forward hop, benchmarks/ik_limits.py);
            below that the soles fall behind and the COM and base follow them off the plan
            (1000: COM 12 mm off). 5000 keeps COM and soles within 7 / 12 um on the five hop
            kinds and the largest torque within ~2x the URDF efforts (SR-inverse: 25x).
        braking_fraction: ``'qp'``: the deceleration with which a joint may approach a
            position limit, as a fraction of ``acceleration_limit``, in (0, 1] [-].
        active_set_passes: ``'qp'``: active-set passes of each box-constrained step, >= 1.
        upper_body_motion_cost: ``'qp'``: weight of ``|dq_j - z_j|^2`` for the joints outside
            the leg chains (arms, head, waist; ``limits.upper_body_joints``), z the posture
            step [-], >= 0. With 0 the momentum task swings the arms as momentum wheels into
            their limits (demo: 2,900 rad/s^2 p99, 2.3x the URDF efforts); with it the trunk
            takes the momentum (docs/ik.md, "Upper-body motion cost").

    The COM and soles get 10: they must be met to 1e-6 whatever the soft tasks ask. The
    trunk / angular-momentum multipliers (0.01, 10) let the momentum task win over eq. 24: a
    trunk rotation of 1 rad changes ``J_A dtheta / (m l^2)`` by only ~(rho/l)^2 ~ 0.03 (rho:
    radius of gyration). (0.03, 3) tracks the plan's ZMP more closely on the paper example
    (docs/ik.md) but snaps the trunk back after landing; in MuJoCo the 0.02 m backward hop then
    tilts 23 deg (fails), 16 deg with (0.01, 10) (docs/sim.md).
    """

    com: float = 10.0
    feet: float = 10.0
    trunk_attitude: float = 0.01
    angular_momentum: float = 10.0
    posture: float = 0.01
    damping: float = 1e-6
    max_iterations: int = 4
    com_tolerance: float = 1e-6
    sole_tolerance: float = 1e-6
    soft_tolerance: float = 1e-6
    step_tolerance: float = 1e-5
    soft_progress: float = 0.8
    limit_passes: int = 3
    velocity_limits: bool = False
    method: str = 'qp'
    acceleration_limit: float = 5000.0
    braking_fraction: float = 0.5
    active_set_passes: int = 12
    upper_body_motion_cost: float = 3e-4

    def __post_init__(self) -> None:
        """Validate: finite, non-negative weights; positive damping and tolerances."""
        for name in ('com', 'feet', 'trunk_attitude', 'angular_momentum', 'posture',
                     'upper_body_motion_cost'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise IkError(f'IK weight {name} must be finite and >= 0, got {name}={value}')
            object.__setattr__(self, name, value)
        if self.posture > 1.0:
            raise IkError(f'posture is a gain per iteration in [0, 1], got posture={self.posture}')
        if not 0.0 < float(self.soft_progress) <= 1.0:
            raise IkError(f'soft_progress must be in (0, 1], got {self.soft_progress=}')
        object.__setattr__(self, 'soft_progress', float(self.soft_progress))
        if self.method not in IK_METHODS:
            raise IkError(f'method must be one of {IK_METHODS}, got method={self.method!r}')
        if not 0.0 < float(self.braking_fraction) <= 1.0:
            raise IkError(f'braking_fraction must be in (0, 1], got {self.braking_fraction=}')
        object.__setattr__(self, 'braking_fraction', float(self.braking_fraction))
        for name in ('damping', 'com_tolerance', 'sole_tolerance', 'soft_tolerance',
                     'step_tolerance', 'acceleration_limit'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise IkError(f'{name} must be finite and > 0, got {name}={value}')
            object.__setattr__(self, name, value)
        if not isinstance(self.velocity_limits, (bool, np.bool_)):
            raise IkError(f'velocity_limits must be a bool, got {self.velocity_limits!r}')
        object.__setattr__(self, 'velocity_limits', bool(self.velocity_limits))
        for name, low in (('max_iterations', 1), ('limit_passes', 0),
                          ('active_set_passes', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise IkError(f'{name} must be an integer >= {low}, got {value!r}')
            object.__setattr__(self, name, int(value))


@dataclass(frozen=True)
class IkResult:
    """Output of one IK tick.

    Attributes:
        q: Configuration (floating base included), read-only.
        v: ``(q - q_prev) / dt`` in the tangent space [m/s, rad/s], read-only.
        iterations: Newton-Raphson steps taken (0 when already on target).
        residuals: Unweighted task errors at ``q``: ``com`` [m]; ``left_sole`` and
            ``right_sole`` (norm of the 6D log error, mixed [m] and [rad]) with their
            ``*_position`` [m] and ``*_rotation`` [rad] parts; ``trunk`` [rad];
            ``angular_momentum`` (of ``v``, about the COM) [kg m^2/s].
        converged: Whether the COM and both soles are within tolerance.
    """

    q: np.ndarray
    v: np.ndarray
    iterations: int
    residuals: dict[str, float] = field(default_factory=dict)
    converged: bool = False


class WeightedIk:
    """Per-tick weighted IK for one robot (owns its pinocchio data and buffers; not shared).

    Attributes:
        robot: The robot model.
        weights: Task weights and iteration settings.
    """

    robot: RobotModel
    weights: IkWeights

    def __init__(self, robot: RobotModel, weights: IkWeights = IkWeights()) -> None:
        """Allocate the buffers of the stacked problem.

        Raises:
            IkError: ``robot`` is not a RobotModel or ``weights`` not IkWeights.
        """
        if not isinstance(robot, RobotModel):
            raise IkError(f'robot must be a RobotModel, got {type(robot).__name__}')
        if not isinstance(weights, IkWeights):
            raise IkError(f'weights must be IkWeights, got {type(weights).__name__}')
        nv = robot.nv
        joint_v = np.asarray(robot.joint_v_indices)
        # Instance attributes
        self.robot = robot
        self.weights = weights
        self._model = robot.model
        self._data = robot.model.createData()
        self._mass = robot.mass
        self._length = robot.characteristic_length
        self._joint_q = np.asarray(robot.joint_q_indices)
        self._joint_v = joint_v
        self._position_lower = np.asarray(robot.joint_position_lower)
        self._position_upper = np.asarray(robot.joint_position_upper)
        self._lower = self._position_lower  # bounds of this tick (velocity_limits: narrower)
        self._upper = self._position_upper
        self._velocity_limit = np.asarray(robot.joint_velocity_limit, dtype=float)
        self._posture = np.asarray(robot.reference_posture)
        self._left_id = robot.left_sole_frame_id
        self._right_id = robot.right_sole_frame_id
        self._trunk_id = robot.trunk_frame_id
        self._raw_jacobian = np.zeros((N_TASK_ROWS, nv))
        self._jacobian = np.zeros((N_TASK_ROWS, nv))
        self._error = np.zeros(N_TASK_ROWS)
        self._weighted = np.zeros(N_TASK_ROWS)
        # Row scales; the trunk and momentum rows are set per tick from the sample's weights.
        self._row_scale = np.zeros(N_TASK_ROWS)
        self._row_scale[_COM] = weights.com / robot.characteristic_length
        self._row_scale[3:15] = weights.feet
        self._row_scale_column = self._row_scale[:, None]
        self._hessian = np.zeros((nv, nv))
        self._rhs = np.zeros((nv, 2))
        self._posture_step = np.zeros(nv)
        self._velocity_memory = VelocityMemory(len(joint_v))
        # 'qp': damping plus the motion cost of the upper-body joints, per tangent index.
        self._regularization = np.full(nv, weights.damping)
        if weights.method == 'qp':
            self._regularization[upper_body_joints(robot)] += weights.upper_body_motion_cost

    # ---- task errors and Jacobians (exposed for tests and the benchmark) -------------------
    def task_errors(self, q: np.ndarray, sample: PlanSample,
                    q_prev: np.ndarray | None = None, dt: float = 1.0) -> dict[str, np.ndarray]:
        """Unweighted task errors at ``q`` (target minus current, in the task's frame).

        Returns:
            ``com`` (3, world) [m], ``left_sole``/``right_sole`` (6, log6 in the sole frame,
            linear first) [m, rad], ``trunk`` (3, log3 in the trunk frame) [rad],
            ``angular_momentum`` (3, ``J_A (q - q_prev)/dt``) [kg m^2/s].
        """
        q_prev = q if q_prev is None else q_prev
        v = pin.difference(self._model, q_prev, q) / dt
        data = self._data
        pin.computeCentroidalMomentum(self._model, data, q, v)
        pin.updateFramePlacements(self._model, data)
        return {
            'com': np.asarray(sample.com_position_in_world) - data.com[0],
            'left_sole': self._sole_error(self._left_id, sample.transform_left_sole_to_world),
            'right_sole': self._sole_error(self._right_id,
                                           sample.transform_right_sole_to_world),
            'trunk': self._trunk_error(sample.trunk_yaw),
            'angular_momentum': np.array(data.hg.angular),
        }

    def task_jacobians(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """Unweighted task Jacobians at ``q`` (d task / d v, v in pinocchio's tangent space).

        Returns:
            ``com`` (3, nv) world; ``left_sole``/``right_sole`` (6, nv) in the sole frame;
            ``trunk`` (3, nv) angular, trunk frame; ``angular_momentum`` (3, nv), J_A about
            the COM in world axes [kg m^2].
        """
        data = self._data
        centroidal_map = pin.computeCentroidalMap(self._model, data, q)
        pin.updateFramePlacements(self._model, data)
        return {
            'com': np.array(centroidal_map[:3]) / self._mass,
            'left_sole': pin.getFrameJacobian(self._model, data, self._left_id, pin.LOCAL),
            'right_sole': pin.getFrameJacobian(self._model, data, self._right_id, pin.LOCAL),
            'trunk': pin.getFrameJacobian(self._model, data, self._trunk_id, pin.LOCAL)[3:],
            'angular_momentum': np.array(centroidal_map[3:]),
        }

    def _sole_error(self, frame_id: int, transform_target_to_world: np.ndarray) -> np.ndarray:
        target = pin.SE3(transform_target_to_world[:3, :3], transform_target_to_world[:3, 3])
        return pin.log6(self._data.oMf[frame_id].actInv(target)).vector

    def _trunk_error(self, yaw: float) -> np.ndarray:
        c, s = math.cos(yaw), math.sin(yaw)
        rotation_target = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return pin.log3(self._data.oMf[self._trunk_id].rotation.T @ rotation_target)

    # ---- input checks -------------------------------------------------------------------------
    def _check(self, q_prev: np.ndarray, sample: PlanSample, dt: float) -> np.ndarray:
        """Return a normalized float copy of ``q_prev`` after validating every input."""
        try:
            q = np.array(q_prev, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exn:
            raise IkError(f'q_prev must be a vector of {self.robot.nq} numbers, '
                          f'got {q_prev!r}') from exn
        if q.shape[0] != self.robot.nq:
            raise IkError(f'q_prev must have nq={self.robot.nq} entries, got {q.shape[0]}')
        if not np.abs(q).max() <= MAX_ABS_INPUT:  # also False for NaN (no warning)
            if not np.isfinite(q).all():
                raise IkError(f'q_prev must be finite, got q_prev={q.tolist()}')
            raise IkError(f'q_prev entries must be within +-{MAX_ABS_INPUT:g}, got '
                          f'q_prev={q.tolist()}')
        norm = math.sqrt(q[3:7] @ q[3:7])
        if abs(norm - 1.0) > 1e-3:
            raise IkError(f'q_prev base quaternion q_prev[3:7] must be unit, got {norm=}')
        if abs(norm - 1.0) > 1e-12:
            q[3:7] /= norm
        if not isinstance(sample, PlanSample):
            raise IkError(f'sample must be a PlanSample, got {type(sample).__name__}')
        if (isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating))
                or not math.isfinite(dt) or dt <= 0.0):
            raise IkError(f'dt must be a finite time step > 0 s, got {dt=}')
        targets = (sample.com_position_in_world, sample.transform_left_sole_to_world,
                   sample.transform_right_sole_to_world)
        scalars = (sample.trunk_yaw, sample.weight_trunk_attitude,
                   sample.weight_angular_momentum)
        largest = max(np.abs(targets[0]).max(), np.abs(targets[1]).max(),
                      np.abs(targets[2]).max(), abs(scalars[0]), abs(scalars[1]),
                      abs(scalars[2]))
        if not largest <= MAX_ABS_INPUT or any(math.isnan(x) for x in scalars):
            raise IkError(
                f'sample targets must be finite and within +-{MAX_ABS_INPUT:g}, got '
                f'com_position_in_world={sample.com_position_in_world.tolist()}, '
                f'transform_left_sole_to_world={sample.transform_left_sole_to_world.tolist()}, '
                f'transform_right_sole_to_world={sample.transform_right_sole_to_world.tolist()}'
                f', trunk_yaw={sample.trunk_yaw}, '
                f'weight_trunk_attitude={sample.weight_trunk_attitude}, '
                f'weight_angular_momentum={sample.weight_angular_momentum}')
        return q

    # ---- the solver -----------------------------------------------------------------------------
    def solve(self, q_prev: np.ndarray, sample: PlanSample, dt: float,
              joint_velocity_prev: np.ndarray | None = None) -> IkResult:
        """Run one controller tick of the weighted IK.

        Args:
            q_prev: Configuration at the previous tick (warm start and reference of ``v``).
            sample: Targets of this tick (from ``HopPlan.sample(t)``).
            dt: Tick period [s], > 0 (for ``v`` and the angular-momentum constraint).
            joint_velocity_prev: ``'qp'``: the joints' velocity of the tick that ended at
                ``q_prev`` [rad/s] (its acceleration bound is taken around it). None: the
                velocity this solver output with ``q_prev`` if it is one of its latest
                ``limits.VELOCITY_MEMORY`` outputs, else unknown (no acceleration bound this tick;
                the position and velocity bounds stay). Ignored by ``'sr'``.

        Returns:
            The best configuration found; ``converged`` says whether the COM and soles met
            their tolerances (an unreachable target returns a best effort, never NaN).

        Raises:
            IkError: Invalid input (wrong size, non-finite or beyond ``MAX_ABS_INPUT``
                ``q_prev``, bad ``sample``/``dt``), or a numerical failure (singular system,
                non-finite result) instead of a NaN configuration.
        """
        w = self.weights
        qp = w.method == 'qp'
        key = q_prev.tobytes() if qp and isinstance(q_prev, np.ndarray) else None
        q_prev = self._check(q_prev, sample, dt)
        model, data = self._model, self._data
        if qp:
            joints_prev = q_prev[self._joint_q]
            lower, upper = tick_displacement_bounds(
                joints_prev, self._velocity_memory.recall(key, joint_velocity_prev), dt,
                self._position_lower, self._position_upper, self._velocity_limit,
                w.acceleration_limit, w.braking_fraction)
            # Absolute bounds of this tick, exactly inside the position limits (round-off).
            self._lower = np.clip(joints_prev + lower, self._position_lower,
                                  self._position_upper)
            self._upper = np.clip(joints_prev + upper, self._position_lower,
                                  self._position_upper)
            standing_still_ok = bool((lower <= 0.0).all() and (upper >= 0.0).all())
        elif w.velocity_limits:  # this tick's joint bounds: position and velocity limits
            joints_prev = q_prev[self._joint_q]
            with np.errstate(over='ignore'):  # a huge dt: no velocity bound (inf)
                reach = self._velocity_limit * (dt * (1.0 - 1e-9))  # inside: no limiter round-off
            lower = np.maximum(self._position_lower, joints_prev - reach)
            upper = np.minimum(self._position_upper, joints_prev + reach)
            outside = lower > upper  # q_prev beyond a position limit: the position limit wins
            if outside.any():
                nearest = np.clip(joints_prev, self._position_lower, self._position_upper)
                lower[outside] = nearest[outside]
                upper[outside] = nearest[outside]
            self._lower, self._upper = lower, upper
        scale = self._row_scale
        s_trunk = w.trunk_attitude * float(sample.weight_trunk_attitude)
        s_momentum = (w.angular_momentum * float(sample.weight_angular_momentum)
                      / (self._mass * self._length ** 2))
        scale[_TRUNK] = s_trunk
        scale[_MOMENTUM] = s_momentum
        com_target = sample.com_position_in_world
        left_target = sample.transform_left_sole_to_world
        right_target = sample.transform_right_sole_to_world
        left_se3 = pin.SE3(left_target[:3, :3], left_target[:3, 3])
        right_se3 = pin.SE3(right_target[:3, :3], right_target[:3, 3])
        c, s = math.cos(sample.trunk_yaw), math.sin(sample.trunk_yaw)
        trunk_target = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        raw, jac, err, werr = self._raw_jacobian, self._jacobian, self._error, self._weighted
        joint_q, joint_v = self._joint_q, self._joint_v
        left_id, right_id, trunk_id = self._left_id, self._right_id, self._trunk_id
        com_tol2 = w.com_tolerance ** 2
        sole_tol2 = w.sole_tolerance ** 2
        soft_tol2 = w.soft_tolerance ** 2
        local = pin.LOCAL
        q = q_prev
        iterations = 0
        last_step = math.inf
        last_cost = math.inf
        while True:
            # Kinematics, COM, Jacobians and the centroidal map in one pass at q.
            centroidal_map = pin.computeCentroidalMap(model, data, q)
            pin.updateFramePlacements(model, data)
            displacement = pin.difference(model, q_prev, q)
            err[_COM] = com_target - data.com[0]
            err[_LEFT] = pin.log6(data.oMf[left_id].actInv(left_se3)).vector
            err[_RIGHT] = pin.log6(data.oMf[right_id].actInv(right_se3)).vector
            err[_TRUNK] = pin.log3(data.oMf[trunk_id].rotation.T @ trunk_target)
            err[_MOMENTUM] = centroidal_map[3:] @ displacement  # J_A dtheta; target dL dt = 0
            np.negative(err[_MOMENTUM], out=err[_MOMENTUM])
            np.multiply(err, scale, out=werr)
            com_err, left_err, right_err = err[_COM], err[_LEFT], err[_RIGHT]
            hard_ok = (com_err @ com_err <= com_tol2 and left_err @ left_err <= sole_tol2
                       and right_err @ right_err <= sole_tol2)
            soft = werr[15:]
            soft_cost = soft @ soft
            if hard_ok and (soft_cost <= soft_tol2 or last_step <= w.step_tolerance
                            or soft_cost >= w.soft_progress * last_cost) and (
                                not qp or iterations or standing_still_ok):
                break
            if iterations >= w.max_iterations:
                break
            last_cost = soft_cost
            # Weighted Jacobian (the momentum map's linear rows are m J_com).
            raw[_COM] = centroidal_map[:3]
            raw[_COM] *= 1.0 / self._mass
            raw[_LEFT] = pin.getFrameJacobian(model, data, left_id, local)
            raw[_RIGHT] = pin.getFrameJacobian(model, data, right_id, local)
            raw[_TRUNK] = pin.getFrameJacobian(model, data, trunk_id, local)[3:]
            raw[_MOMENTUM] = centroidal_map[3:]
            np.multiply(raw, self._row_scale_column, out=jac)
            hessian = self._hessian
            np.matmul(jac.T, jac, out=hessian)
            # Damping k (and, 'qp', the upper-body motion cost) on the diagonal.
            hessian.flat[::self.robot.nv + 1] += self._regularization
            # Column 0: the SR-inverse step J# e. Column 1: J# J z for the posture step z, so
            # that z - J# J z is z projected onto the (damped) null space of the weighted tasks.
            # Posture only on the first step of a tick: later steps are pure Newton-Raphson.
            posture_step = self._posture_step
            posture_gain = w.posture if iterations == 0 else 0.0
            posture_step[joint_v] = posture_gain * (self._posture - q[joint_q])
            np.matmul(jac.T, werr, out=self._rhs[:, 0])
            np.matmul(hessian, posture_step, out=self._rhs[:, 1])
            self._rhs[:, 1] -= self._regularization * posture_step
            try:
                solution = _solve_spd(hessian, self._rhs)
                step = solution[:, 0] + posture_step - solution[:, 1]
                if qp:  # the same objective, H step = J^T e + k z, inside this tick's box
                    joints = q[joint_q]
                    step = solve_box_least_squares(
                        hessian, self._rhs[:, 0] + self._regularization * posture_step, joint_v,
                        self._lower - joints, self._upper - joints, step, w.active_set_passes)
                else:
                    step = self._bounded_step(q, step)
            except np.linalg.LinAlgError as exn:
                raise IkError(f'IK step failed (singular system) at q={q.tolist()}') from exn
            last_step = float(np.abs(step).max())
            q = pin.integrate(model, q, step)
            iterations += 1
        velocity = displacement / dt
        position_l = math.sqrt(err[3:6] @ err[3:6])
        rotation_l = math.sqrt(err[6:9] @ err[6:9])
        position_r = math.sqrt(err[9:12] @ err[9:12])
        rotation_r = math.sqrt(err[12:15] @ err[12:15])
        residuals = {
            'com': math.sqrt(err[_COM] @ err[_COM]),
            'left_sole': math.hypot(position_l, rotation_l),
            'right_sole': math.hypot(position_r, rotation_r),
            'left_sole_position': position_l, 'left_sole_rotation': rotation_l,
            'right_sole_position': position_r, 'right_sole_rotation': rotation_r,
            'trunk': math.sqrt(err[_TRUNK] @ err[_TRUNK]),
            'angular_momentum': math.sqrt(err[_MOMENTUM] @ err[_MOMENTUM]) / dt,
        }
        q = np.array(q)
        if iterations:
            # integrate adds the clamped step to the joints: clip its round-off (1 ulp) too,
            # so that the joints are exactly inside their limits
            joints = q[joint_q]
            np.maximum(joints, self._lower, out=joints)
            np.minimum(joints, self._upper, out=joints)
            q[joint_q] = joints
        if not (np.isfinite(q).all() and np.isfinite(velocity).all()):
            raise IkError(f'IK produced a non-finite configuration from q_prev={q_prev.tolist()}')
        q.setflags(write=False)
        velocity.setflags(write=False)
        if qp:
            self._velocity_memory.remember(q, (q[joint_q] - q_prev[joint_q]) / dt)
        return IkResult(q=q, v=velocity, iterations=iterations, residuals=residuals,
                        converged=bool(hard_ok))

    def _bounded_step(self, q: np.ndarray, step: np.ndarray) -> np.ndarray:
        """Clamp the joints that would cross a limit and re-solve the tasks with the others."""
        joint_q, joint_v = self._joint_q, self._joint_v
        joints = q[joint_q]
        fixed = np.zeros(self.robot.nv, dtype=bool)
        fixed_step = np.zeros(self.robot.nv)
        gradient = self._rhs[:, 0]
        for _ in range(self.weights.limit_passes):
            target = joints + step[joint_v]
            over = (target > self._upper) | (target < self._lower)
            if not over.any():
                return step
            fixed[joint_v[over]] = True
            fixed_step[joint_v[over]] = (np.clip(target[over], self._lower[over],
                                                 self._upper[over]) - joints[over])
            free = ~fixed
            rhs = gradient[free] - self._hessian[np.ix_(free, fixed)] @ fixed_step[fixed]
            step = fixed_step.copy()
            step[free] = np.linalg.solve(self._hessian[np.ix_(free, free)], rhs)
        target = joints + step[joint_v]
        step[joint_v] = np.clip(target, self._lower, self._upper) - joints
        return step


def standing_configuration(robot: RobotModel, start: StartState) -> np.ndarray:
    """Full ``q`` with the soles on the start footholds and the COM at the start COM.

    Solved by the weighted IK from the reference posture (trunk upright, yaw = mean foot
    yaw, zero angular-momentum weight); a good warm start for the first tick of a plan.

    Args:
        robot: The robot.
        start: Start state (COM position and the two footholds).

    Returns:
        The configuration (a new writable array).

    Raises:
        ModelError: The stance is out of reach (COM or soles missed by > 0.01 mm).
    """
    sample = standing_sample(start)
    left = sample.transform_left_sole_to_world
    right = sample.transform_right_sole_to_world
    # Seed: reference posture, base yawed and translated so that the soles' midpoint and
    # the COM roughly match the targets.
    q = robot.reference_configuration()
    com = robot.com_position(q)
    robot._kinematics(q)
    mid_sole = 0.5 * (robot.data.oMf[robot.left_sole_frame_id].translation
                      + robot.data.oMf[robot.right_sole_frame_id].translation)
    yaw = float(sample.trunk_yaw)
    rotation = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
    target_mid = 0.5 * (left[:3, 3] + right[:3, 3])
    base = np.eye(4)
    base[:3, :3] = rotation
    base[:3, 3] = target_mid - rotation @ mid_sole
    base[0:2, 3] += (start.com.position_in_world[:2] - (rotation @ com + base[:3, 3])[:2])
    q = robot.configuration_from_joints(base, robot.reference_posture)
    # Repeated ticks, each with a strong null-space posture pull (the posture step is taken
    # once per tick; tolerances below reach so that every tick steps), trunk upright; then
    # the default settings to report the residuals.
    # A static solve (dt = 1 s, no motion to bound): the SR-inverse, whatever the default.
    settle = WeightedIk(robot, IkWeights(max_iterations=3, posture=0.3, trunk_attitude=1.0,
                                         com_tolerance=1e-14, sole_tolerance=1e-14,
                                         soft_tolerance=1e-14, method='sr'))
    for _ in range(60):
        q = np.array(settle.solve(q, sample, dt=1.0).q)
    result = WeightedIk(robot, IkWeights(max_iterations=20, trunk_attitude=1.0,
                                         method='sr')).solve(
        q, sample, dt=1.0)
    q = np.array(result.q)
    worst = max(result.residuals['com'], result.residuals['left_sole'],
                result.residuals['right_sole'])
    if worst > 1e-5:
        raise ModelError(f'cannot stand on the start footholds with the COM at '
                         f'{start.com.position_in_world.tolist()}: residuals '
                         f'{result.residuals}')
    return q
