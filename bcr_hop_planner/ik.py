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
least-squares) inverse ``J# = (J^T J + k I)^-1 J^T`` of Nakamura and Hanafusa (damping ``k``) and
the posture step ``z = w_p (q_ref - q)`` on the joints, in the tangent space (floating base included), warm-started from the previous tick. Joint
position limits are enforced by clamping the joints that would cross them and re-solving for the
others. The iteration stops as soon as every weighted task error is below tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
import pinocchio as pin

from bcr_hop_planner.config import FootGeometry, StartState
from bcr_hop_planner.exceptions import IkError
from bcr_hop_planner.robot_model import RobotModel
from bcr_hop_planner.sample import PlanSample, sole_transform

#: Number of weighted task rows: COM (3), left sole (6), right sole (6), trunk (3), L (3).
N_TASK_ROWS = 21
_COM, _LEFT, _RIGHT, _TRUNK, _MOMENTUM = (slice(0, 3), slice(3, 9), slice(9, 15),
                                          slice(15, 18), slice(18, 21))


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
    """

    com: float = 10.0
    feet: float = 10.0
    trunk_attitude: float = 1.0
    angular_momentum: float = 1.0
    posture: float = 0.01
    damping: float = 1e-8
    max_iterations: int = 4
    com_tolerance: float = 1e-6
    sole_tolerance: float = 1e-6
    soft_tolerance: float = 1e-6
    step_tolerance: float = 1e-5
    soft_progress: float = 0.8
    limit_passes: int = 3

    def __post_init__(self) -> None:
        """Validate: finite, non-negative weights; positive damping and tolerances."""
        for name in ('com', 'feet', 'trunk_attitude', 'angular_momentum', 'posture'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value < 0.0:
                raise IkError(f'IK weight {name} must be finite and >= 0, got {name}={value}')
            object.__setattr__(self, name, value)
        for name in ('damping', 'com_tolerance', 'sole_tolerance', 'soft_tolerance',
                     'step_tolerance'):
            value = float(getattr(self, name))
            if not math.isfinite(value) or value <= 0.0:
                raise IkError(f'{name} must be finite and > 0, got {name}={value}')
            object.__setattr__(self, name, value)
        for name, low in (('max_iterations', 1), ('limit_passes', 0)):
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


def _hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of 2D points."""
    pts = sorted(map(tuple, np.round(points, 12)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def sole_corners_in_world(transform_sole_to_world: np.ndarray,
                          feet: FootGeometry = FootGeometry()) -> np.ndarray:
    """The 4 sole corners (x, y) in the world [m] for a sole pose."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [feet.length / 2, feet.width / 2]
    local = np.c_[half, np.zeros(4), np.ones(4)]
    return (np.asarray(transform_sole_to_world) @ local.T).T[:, :2]


def sample_for_standing(start: StartState, feet: FootGeometry = FootGeometry()) -> PlanSample:
    """A PlanSample that holds the start state: both soles down, trunk upright, L free.

    The trunk yaw is the mean of the two foot yaws; the ZMP is the COM ground projection.
    """
    left = sole_transform(start.left_foot.position_in_world, start.left_foot.yaw)
    right = sole_transform(start.right_foot.position_in_world, start.right_foot.yaw)
    yaw = math.atan2(math.sin(start.left_foot.yaw) + math.sin(start.right_foot.yaw),
                     math.cos(start.left_foot.yaw) + math.cos(start.right_foot.yaw))
    com = start.com.position_in_world
    polygon = _hull(np.vstack([sole_corners_in_world(left, feet),
                               sole_corners_in_world(right, feet)]))
    return PlanSample(
        t=0.0, phase='settled', com_position_in_world=com,
        com_velocity_in_world=np.zeros(3), com_acceleration_in_world=np.zeros(3),
        zmp_in_world=np.array([com[0], com[1], start.ground_height]),
        transform_left_sole_to_world=left, transform_right_sole_to_world=right,
        left_in_contact=True, right_in_contact=True, trunk_yaw=yaw,
        weight_trunk_attitude=1.0, weight_angular_momentum=0.0,
        support_polygon_in_world=polygon)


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
        self._lower = np.asarray(robot.joint_position_lower)
        self._upper = np.asarray(robot.joint_position_upper)
        self._posture = np.asarray(robot.reference_posture)
        self._left_id = robot.left_sole_frame_id
        self._right_id = robot.right_sole_frame_id
        self._trunk_id = robot.trunk_frame_id
        self._jacobian = np.zeros((N_TASK_ROWS, nv))
        self._error = np.zeros(N_TASK_ROWS)
        self._hessian = np.zeros((nv, nv))
        self._rhs = np.zeros((nv, 2))
        self._posture_step = np.zeros(nv)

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
        try:
            q = np.array(q_prev, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exn:
            raise IkError(f'q_prev must be a vector of {self.robot.nq} numbers') from exn
        if q.shape != (self.robot.nq,):
            raise IkError(f'q_prev must have nq={self.robot.nq} entries, got {q.shape[0]}')
        if not np.all(np.isfinite(q)):
            raise IkError(f'q_prev must be finite, got q_prev={q.tolist()}')
        norm = float(np.linalg.norm(q[3:7]))
        if abs(norm - 1.0) > 1e-3:
            raise IkError(f'q_prev base quaternion must be unit, got norm {norm=}')
        q[3:7] /= norm
        if not isinstance(sample, PlanSample):
            raise IkError(f'sample must be a PlanSample, got {type(sample).__name__}')
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise IkError(f'dt must be a finite time step > 0 s, got {dt=}')
        for name in ('com_position_in_world', 'transform_left_sole_to_world',
                     'transform_right_sole_to_world'):
            value = getattr(sample, name)
            if not np.all(np.isfinite(value)):
                raise IkError(f'sample.{name} must be finite, got {np.asarray(value).tolist()}')
        for name in ('trunk_yaw', 'weight_trunk_attitude', 'weight_angular_momentum'):
            if not math.isfinite(getattr(sample, name)):
                raise IkError(f'sample.{name} must be finite, got {getattr(sample, name)}')
        return q

    # ---- the solver -----------------------------------------------------------------------------
    def solve(self, q_prev: np.ndarray, sample: PlanSample, dt: float) -> IkResult:
        """Run one controller tick of the weighted IK.

        Args:
            q_prev: Configuration at the previous tick (warm start and reference of ``v``).
            sample: Targets of this tick (from ``HopPlan.sample(t)``).
            dt: Tick period [s], > 0 (for ``v`` and the angular-momentum constraint).

        Returns:
            The best configuration found; ``converged`` says whether the COM and soles met
            their tolerances (an unreachable target returns a best effort, never NaN).

        Raises:
            IkError: Invalid input (wrong size or non-finite ``q_prev``, bad ``sample``/``dt``).
        """
        q_prev = self._check(q_prev, sample, dt)
        model, data, w = self._model, self._data, self.weights
        s_com = w.com / self._length
        s_feet = w.feet
        s_trunk = w.trunk_attitude * float(sample.weight_trunk_attitude)
        s_momentum = (w.angular_momentum * float(sample.weight_angular_momentum)
                      / (self._mass * self._length ** 2))
        com_target = np.asarray(sample.com_position_in_world)
        left_target = sample.transform_left_sole_to_world
        right_target = sample.transform_right_sole_to_world
        left_se3 = pin.SE3(left_target[:3, :3], left_target[:3, 3])
        right_se3 = pin.SE3(right_target[:3, :3], right_target[:3, 3])
        c, s = math.cos(sample.trunk_yaw), math.sin(sample.trunk_yaw)
        trunk_target = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        jac, err = self._jacobian, self._error
        joint_q, joint_v = self._joint_q, self._joint_v
        q = q_prev.copy()
        iterations = 0
        last_step = math.inf
        last_cost = math.inf
        while True:
            # Errors at q (cheap: kinematics, COM and momentum of the displacement so far).
            displacement = pin.difference(model, q_prev, q)
            pin.computeCentroidalMomentum(model, data, q, displacement)
            pin.updateFramePlacements(model, data)
            err[_COM] = com_target - data.com[0]
            err[_LEFT] = pin.log6(data.oMf[self._left_id].actInv(left_se3)).vector
            err[_RIGHT] = pin.log6(data.oMf[self._right_id].actInv(right_se3)).vector
            err[_TRUNK] = pin.log3(data.oMf[self._trunk_id].rotation.T @ trunk_target)
            err[_MOMENTUM] = -data.hg.angular  # dL dt - J_A dtheta, dL = 0
            hard_ok = (abs(err[_COM]).max() <= w.com_tolerance
                       and abs(err[3:15]).max() <= w.sole_tolerance)
            soft_ok = (s_trunk * abs(err[_TRUNK]).max() <= w.soft_tolerance
                       and s_momentum * abs(err[_MOMENTUM]).max() <= w.soft_tolerance)
            soft_cost = ((s_trunk * err[_TRUNK]) @ (s_trunk * err[_TRUNK])
                         + (s_momentum * err[_MOMENTUM]) @ (s_momentum * err[_MOMENTUM]))
            stalled = last_step <= w.step_tolerance or soft_cost >= w.soft_progress * last_cost
            if (hard_ok and (soft_ok or stalled)) or iterations >= w.max_iterations:
                break
            last_cost = soft_cost
            # Jacobians at q (the momentum map also gives the COM Jacobian: Ag_lin = m J_com).
            centroidal_map = pin.computeCentroidalMap(model, data, q)
            pin.updateFramePlacements(model, data)
            jac[_COM] = centroidal_map[:3]
            jac[_COM] *= s_com / self._mass
            jac[_LEFT] = pin.getFrameJacobian(model, data, self._left_id, pin.LOCAL)
            jac[_RIGHT] = pin.getFrameJacobian(model, data, self._right_id, pin.LOCAL)
            jac[3:15] *= s_feet
            jac[_TRUNK] = pin.getFrameJacobian(model, data, self._trunk_id, pin.LOCAL)[3:]
            jac[_TRUNK] *= s_trunk
            jac[_MOMENTUM] = centroidal_map[3:]
            jac[_MOMENTUM] *= s_momentum
            err[_COM] *= s_com
            err[3:15] *= s_feet
            err[_TRUNK] *= s_trunk
            err[_MOMENTUM] *= s_momentum
            np.matmul(jac.T, jac, out=self._hessian)
            self._hessian[np.diag_indices_from(self._hessian)] += w.damping
            # Column 0: the SR-inverse step J# e. Column 1: J# J z for the posture step z, so that
            # z - J# J z is z projected onto the (damped) null space of the weighted tasks.
            posture_step = self._posture_step
            # Posture only on the first step of a tick: later steps are pure Newton-Raphson.
            posture_gain = w.posture if iterations == 0 else 0.0
            posture_step[joint_v] = posture_gain * (self._posture - q[joint_q])
            np.matmul(jac.T, err, out=self._rhs[:, 0])
            np.matmul(self._hessian, posture_step, out=self._rhs[:, 1])
            self._rhs[:, 1] -= w.damping * posture_step
            solution = np.linalg.solve(self._hessian, self._rhs)
            step = solution[:, 0] + posture_step - solution[:, 1]
            step = self._bounded_step(q, step)
            last_step = float(np.abs(step).max())
            q = pin.integrate(model, q, step)
            iterations += 1
        velocity = pin.difference(model, q_prev, q) / dt
        position_l = float(np.linalg.norm(err[0 + 3:6]))
        rotation_l = float(np.linalg.norm(err[6:9]))
        position_r = float(np.linalg.norm(err[9:12]))
        rotation_r = float(np.linalg.norm(err[12:15]))
        residuals = {
            'com': float(np.linalg.norm(err[_COM])),
            'left_sole': math.hypot(position_l, rotation_l),
            'right_sole': math.hypot(position_r, rotation_r),
            'left_sole_position': position_l, 'left_sole_rotation': rotation_l,
            'right_sole_position': position_r, 'right_sole_rotation': rotation_r,
            'trunk': float(np.linalg.norm(err[_TRUNK])),
            'angular_momentum': float(np.linalg.norm(err[_MOMENTUM])) / dt,
        }
        converged = bool(residuals['com'] <= w.com_tolerance * math.sqrt(3)
                         and max(position_l, rotation_l, position_r, rotation_r)
                         <= w.sole_tolerance * math.sqrt(3))
        q.setflags(write=False)
        velocity.setflags(write=False)
        return IkResult(q=q, v=velocity, iterations=iterations, residuals=residuals,
                        converged=converged)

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
