"""Weighted IK: task Jacobians by finite differences, fixed points, tracking and bad inputs."""

from __future__ import annotations

import dataclasses
import math

from fixtures import TALOS_CONFIG, talos_urdf_path
import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.planning.config import FootGeometry, HopGoal, HopParams, standing_start
from bcr_hop_planner.exceptions import IkError
from bcr_hop_planner.robot.ik import IkResult, IkWeights, standing_configuration, WeightedIk
from bcr_hop_planner.planning.planner import plan_hop, standing_sample
from bcr_hop_planner.robot.model import default_robot, load_robot, RobotModel
from bcr_hop_planner.planning.sample import PlanSample

DT = 0.002


@pytest.fixture(scope='module')
def robot() -> RobotModel:
    return default_robot()


@pytest.fixture(scope='module')
def talos() -> RobotModel:
    return load_robot(talos_urdf_path(), config=TALOS_CONFIG)


@pytest.fixture(scope='module')
def paper_plan():
    return plan_hop(standing_start(), HopGoal(np.array([0.05, 0.0])), HopParams())


@pytest.fixture(scope='module')
def paper_run(robot, paper_plan):
    """Track the paper example tick by tick; keep every result."""
    ik = WeightedIk(robot)
    q = standing_configuration(robot, paper_plan.start)
    n = int(round(paper_plan.duration / DT))
    samples, results = [], []
    for k in range(n + 1):
        sample = paper_plan.sample(k * DT)
        result = ik.solve(q, sample, DT)
        q = result.q
        samples.append(sample)
        results.append(result)
    return samples, results


def random_configuration(robot: RobotModel, rng: np.random.Generator) -> np.ndarray:
    joints = rng.uniform(robot.joint_position_lower, robot.joint_position_upper)
    base = pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-0.5, 0.5, 3)), rng.uniform(-0.3, 0.3, 3))
    return robot.configuration_from_joints(base.homogeneous, joints)


def sample_from(robot: RobotModel, q: np.ndarray, w_trunk: float = 0.0, w_momentum: float = 0.5,
                trunk_yaw: float = 0.0, phase: str = 'takeoff_support') -> PlanSample:
    """A sample whose COM and sole targets are exactly where ``q`` puts them."""
    com = robot.com_position(q)
    return PlanSample(
        t=0.0, phase=phase, com_position_in_world=com, com_velocity_in_world=np.zeros(3),
        com_acceleration_in_world=np.zeros(3), zmp_in_world=np.array([com[0], com[1], 0.0]),
        transform_left_sole_to_world=robot.left_sole_transform(q),
        transform_right_sole_to_world=robot.right_sole_transform(q),
        left_in_contact=True, right_in_contact=True, trunk_yaw=trunk_yaw,
        weight_trunk_attitude=w_trunk, weight_angular_momentum=w_momentum,
        support_polygon_in_world=np.zeros((0, 2)))


# ---- Jacobians by finite differences ------------------------------------------------------------
def angular_momentum_by_bodies(model: pin.Model, q: np.ndarray, direction: np.ndarray,
                               eps: float) -> np.ndarray:
    """sum_i m_i (c_i - c) x c_i' + R_i I_i w_i for q moving along ``direction`` (central FD)."""
    data_minus, data_plus, data = model.createData(), model.createData(), model.createData()
    q_minus = pin.integrate(model, q, -eps * direction)
    q_plus = pin.integrate(model, q, eps * direction)
    pin.forwardKinematics(model, data, q)
    pin.forwardKinematics(model, data_minus, q_minus)
    pin.forwardKinematics(model, data_plus, q_plus)
    com = pin.centerOfMass(model, data, q)
    total = np.zeros(3)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        lever = inertia.lever
        c_i = data.oMi[i].act(lever)
        c_dot = (data_plus.oMi[i].act(lever) - data_minus.oMi[i].act(lever)) / (2 * eps)
        rotation = data.oMi[i].rotation
        omega_local = pin.log3(data_minus.oMi[i].rotation.T @ data_plus.oMi[i].rotation) / (
            2 * eps)
        total += inertia.mass * np.cross(c_i - com, c_dot)
        total += rotation @ (np.array(inertia.inertia) @ omega_local)
    return total


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_every_task_jacobian_matches_finite_differences(robot, seed):
    rng = np.random.default_rng(seed)
    ik = WeightedIk(robot)
    q = random_configuration(robot, rng)
    jacobians = ik.task_jacobians(q)
    model, eps = robot.model, 1e-6
    left0 = robot.left_sole_transform(q)
    right0 = robot.right_sole_transform(q)
    trunk0 = robot.trunk_transform(q)[:3, :3]
    com0 = robot.com_position(q)
    columns = rng.choice(robot.nv, size=8, replace=False)
    for k in columns:
        direction = np.zeros(robot.nv)
        direction[k] = 1.0
        q_plus = pin.integrate(model, q, eps * direction)
        np.testing.assert_allclose((robot.com_position(q_plus) - com0) / eps,
                                   jacobians['com'][:, k], atol=2e-6)
        for name, start in (('left_sole', left0), ('right_sole', right0)):
            moved = robot.frame_transform(
                q_plus, robot.left_sole_frame_id if name == 'left_sole'
                else robot.right_sole_frame_id)
            delta = pin.log6(pin.SE3(start).actInv(pin.SE3(moved))).vector / eps
            np.testing.assert_allclose(delta, jacobians[name][:, k], atol=2e-6)
        delta = pin.log3(trunk0.T @ robot.trunk_transform(q_plus)[:3, :3]) / eps
        np.testing.assert_allclose(delta, jacobians['trunk'][:, k], atol=2e-6)
        momentum = angular_momentum_by_bodies(model, q, direction, 1e-6)
        np.testing.assert_allclose(momentum, jacobians['angular_momentum'] @ direction,
                                   atol=2e-7)


def test_angular_momentum_jacobian_on_a_random_velocity(robot):
    rng = np.random.default_rng(7)
    q = random_configuration(robot, rng)
    v = rng.normal(size=robot.nv)
    j_a = WeightedIk(robot).task_jacobians(q)['angular_momentum']
    np.testing.assert_allclose(j_a @ v, angular_momentum_by_bodies(robot.model, q, v, 1e-6),
                               atol=2e-6)


def test_task_errors_are_first_order_consistent_with_the_jacobians(robot):
    rng = np.random.default_rng(11)
    ik = WeightedIk(robot)
    q = random_configuration(robot, rng)
    step = 1e-4 * rng.normal(size=robot.nv)
    target = sample_from(robot, pin.integrate(robot.model, q, step))
    errors = ik.task_errors(q, target)
    jacobians = ik.task_jacobians(q)
    for name in ('com', 'left_sole', 'right_sole'):
        np.testing.assert_allclose(errors[name], jacobians[name] @ step, atol=1e-7)


# ---- fixed points -------------------------------------------------------------------------------
@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_zero_step_when_already_on_target(robot, seed):
    rng = np.random.default_rng(seed)
    q = random_configuration(robot, rng)
    sample = sample_from(robot, q, w_trunk=0.0, w_momentum=float(rng.uniform(0.0, 1.0)))
    result = WeightedIk(robot).solve(q, sample, DT)
    assert result.iterations == 0
    assert result.converged
    np.testing.assert_array_equal(result.q, q)
    np.testing.assert_array_equal(result.v, np.zeros(robot.nv))
    assert max(v for k, v in result.residuals.items() if k != 'trunk') < 1e-9  # trunk: weight 0


def test_zero_step_with_trunk_task_on_an_upright_stance(robot):
    start = standing_start(com_height=0.27, yaw=0.4)
    q = standing_configuration(robot, start)
    sample = sample_from(robot, q, w_trunk=1.0, w_momentum=0.3, trunk_yaw=0.4)
    result = WeightedIk(robot).solve(q, sample, DT)
    assert result.iterations == 0
    np.testing.assert_array_equal(result.q, q)


# ---- the paper example --------------------------------------------------------------------------
def test_paper_example_com_tracks_within_1_mm(robot, paper_run):
    samples, results = paper_run
    for sample, result in zip(samples, results):
        error = np.linalg.norm(robot.com_position(result.q) - sample.com_position_in_world)
        assert error < 1e-3, sample.t
        assert result.residuals['com'] == pytest.approx(error, abs=1e-9)


def test_paper_example_supporting_feet_stay_put_within_0_1_mm(robot, paper_run):
    samples, results = paper_run
    first = {}
    for sample, result in zip(samples, results):
        for side, contact, target in (
                ('left', sample.left_in_contact, sample.transform_left_sole_to_world),
                ('right', sample.right_in_contact, sample.transform_right_sole_to_world)):
            actual = (robot.left_sole_transform(result.q) if side == 'left'
                      else robot.right_sole_transform(result.q))
            if contact:
                assert np.linalg.norm(actual[:3, 3] - target[:3, 3]) < 1e-4, sample.t
                key = (side, sample.phase)
                first.setdefault(key, actual[:3, 3])
                assert np.linalg.norm(actual[:3, 3] - first[key]) < 1e-4, sample.t
                assert np.linalg.norm(pin.log3(actual[:3, :3].T @ target[:3, :3])) < 1e-4
            else:  # swing foot follows its lifted trajectory
                assert np.linalg.norm(actual[:3, 3] - target[:3, 3]) < 1e-3, sample.t


def test_paper_example_every_tick_converges_and_respects_limits(robot, paper_run):
    _, results = paper_run
    assert all(r.converged for r in results)
    assert np.mean([r.iterations for r in results]) < 2.0  # warm start: ~1 step per tick
    for result in results:
        joints = robot.joint_positions(result.q)
        assert np.all(joints >= robot.joint_position_lower - 1e-12)
        assert np.all(joints <= robot.joint_position_upper + 1e-12)
        assert all(math.isfinite(v) for v in result.residuals.values())


def test_paper_example_flight_conserves_angular_momentum(robot, paper_run):
    samples, results = paper_run
    flight = [r for s, r in zip(samples, results) if s.phase == 'flight']
    assert len(flight) > 20
    # L of the IK velocity about the COM; the scale of L here is m l^2 * 1 rad/s ~ 2 kg m^2/s.
    assert max(r.residuals['angular_momentum'] for r in flight) < 0.02


def test_paper_example_reaches_lift_off_and_landing_heights_with_bent_knees(robot, paper_run):
    samples, results = paper_run
    knees = [robot.joint_names.index('l_knee'), robot.joint_names.index('r_knee')]
    for sample, result in zip(samples, results):
        assert np.all(robot.joint_positions(result.q)[knees] > 0.2), sample.t


def test_velocity_is_the_tangent_difference_over_dt(robot, paper_run):
    _, results = paper_run
    for before, after in zip(results[40:60], results[41:61]):
        expected = pin.difference(robot.model, before.q, after.q) / DT
        np.testing.assert_allclose(after.v, expected, atol=1e-12)


# ---- weights ------------------------------------------------------------------------------------
def test_sampled_weights_are_continuous_in_time(paper_plan):
    params = paper_plan.params
    step = 1e-4
    slope = 1.0 / min(params.T1, params.T - params.T2)
    times = np.arange(0.0, params.T + 5 * step, step)
    weights = np.array([(paper_plan.sample(t).weight_trunk_attitude,
                         paper_plan.sample(t).weight_angular_momentum) for t in times])
    assert np.all((weights >= 0.0) & (weights <= 1.0))
    assert np.abs(np.diff(weights, axis=0)).max() <= slope * step * 1.001 + 1e-12


def test_ik_output_is_continuous_in_the_weights(robot, paper_plan):
    q = standing_configuration(robot, paper_plan.start)
    ik = WeightedIk(robot)
    for k in range(60):  # into the take-off phase, where both weights are inside (0, 1)
        q = ik.solve(q, paper_plan.sample(k * DT), DT).q
    base = paper_plan.sample(60 * DT)
    assert 0.0 < base.weight_trunk_attitude < 1.0
    outputs = []
    for delta in (0.0, 1e-5, 2e-5):
        sample = dataclasses.replace(base, weight_trunk_attitude=base.weight_trunk_attitude
                                     + delta,
                                     weight_angular_momentum=base.weight_angular_momentum
                                     - delta)
        outputs.append(np.array(WeightedIk(robot).solve(q, sample, DT).q))
    first, second = (np.linalg.norm(pin.difference(robot.model, outputs[0], o))
                     for o in outputs[1:])
    assert second < 1e-3 and first < 1e-3
    assert first <= second + 1e-9


# ---- a second humanoid, no code change ----------------------------------------------------------
def test_talos_tracks_a_moving_com_with_the_same_code(talos):
    start = standing_start(FootGeometry(length=0.20, width=0.10, half_separation=0.085),
                           com_height=0.87)
    q = standing_configuration(talos, start)
    hold = standing_sample(start)
    ik = WeightedIk(talos)
    for k in range(150):
        t = k * DT
        com = start.com.position_in_world + [0.03 * math.sin(4 * t), 0.02 * math.sin(6 * t),
                                             -0.03 * (1 - math.cos(3 * t))]
        sample = dataclasses.replace(hold, com_position_in_world=com,
                                     weight_trunk_attitude=1.0 - t / 0.3,
                                     weight_angular_momentum=t / 0.3)
        result = ik.solve(q, sample, DT)
        q = result.q
        assert np.linalg.norm(talos.com_position(q) - com) < 1e-3
        assert np.linalg.norm(talos.left_sole_transform(q)[:3, 3]
                              - start.left_foot.position_in_world) < 1e-4
        assert result.converged


# ---- best effort and limits ---------------------------------------------------------------------
def test_unreachable_target_returns_a_finite_best_effort(robot):
    q = standing_configuration(robot, standing_start())
    sample = standing_sample(standing_start())
    far = dataclasses.replace(sample, com_position_in_world=np.array([0.0, 0.0, 1.0]))
    result = WeightedIk(robot).solve(q, far, DT)
    assert not result.converged
    assert np.all(np.isfinite(result.q))
    assert all(math.isfinite(v) for v in result.residuals.values())
    # COM 0.74 m above its reach: the weighted compromise misses the COM, the soles or both.
    missed = result.residuals['com'] + result.residuals['left_sole_position']
    assert missed > 0.05
    joints = robot.joint_positions(result.q)
    assert np.all(joints >= robot.joint_position_lower - 1e-12)
    assert np.all(joints <= robot.joint_position_upper + 1e-12)


def test_random_far_targets_never_violate_joint_limits(robot):
    rng = np.random.default_rng(5)
    ik = WeightedIk(robot)
    q = standing_configuration(robot, standing_start())
    for _ in range(30):
        target = sample_from(robot, random_configuration(robot, rng), w_trunk=0.5)
        q = ik.solve(q, target, DT).q
        joints = robot.joint_positions(q)
        assert np.all(joints >= robot.joint_position_lower - 1e-12)
        assert np.all(joints <= robot.joint_position_upper + 1e-12)
        assert abs(np.linalg.norm(q[3:7]) - 1.0) < 1e-9


def test_inputs_are_not_aliased_and_results_are_read_only(robot):
    q = standing_configuration(robot, standing_start())
    q_copy = q.copy()
    sample = dataclasses.replace(standing_sample(standing_start()),
                                 com_position_in_world=np.array([0.01, 0.0, 0.265]))
    result = WeightedIk(robot).solve(q, sample, DT)
    np.testing.assert_array_equal(q, q_copy)
    assert isinstance(result, IkResult)
    with pytest.raises(ValueError):
        result.q[0] = 1.0
    with pytest.raises(ValueError):
        result.v[0] = 1.0


# ---- bad inputs ---------------------------------------------------------------------------------
@pytest.fixture(scope='module')
def stance(robot):
    return standing_configuration(robot, standing_start()), standing_sample(standing_start())


def test_nan_configuration_raises(robot, stance):
    q, sample = stance
    bad = q.copy()
    bad[10] = np.nan
    with pytest.raises(IkError, match='q_prev must be finite'):
        WeightedIk(robot).solve(bad, sample, DT)


def test_wrong_size_configuration_raises(robot, stance):
    _, sample = stance
    with pytest.raises(IkError, match='nq=27'):
        WeightedIk(robot).solve(np.zeros(20), sample, DT)


def test_non_unit_quaternion_raises(robot, stance):
    q, sample = stance
    bad = q.copy()
    bad[3:7] = [0.0, 0.0, 0.0, 2.0]
    with pytest.raises(IkError, match='quaternion'):
        WeightedIk(robot).solve(bad, sample, DT)


@pytest.mark.parametrize('dt', [0.0, -0.001, float('nan'), float('inf')])
def test_bad_dt_raises(robot, stance, dt):
    q, sample = stance
    with pytest.raises(IkError, match='dt'):
        WeightedIk(robot).solve(q, sample, dt)


def test_nan_target_raises(robot, stance):
    q, sample = stance
    with pytest.raises(IkError, match='finite'):
        WeightedIk(robot).solve(q, dataclasses.replace(
            sample, com_position_in_world=np.array([0.0, np.nan, 0.26])), DT)


def test_non_sample_raises(robot, stance):
    q, _ = stance
    with pytest.raises(IkError, match='PlanSample'):
        WeightedIk(robot).solve(q, {'com': [0, 0, 0.26]}, DT)


@pytest.mark.parametrize('kwargs', [
    {'com': -1.0}, {'feet': float('nan')}, {'damping': 0.0}, {'max_iterations': 0},
    {'max_iterations': 1.5}, {'com_tolerance': -1e-6}, {'posture': 2.0}, {'soft_progress': 0.0},
])
def test_bad_weights_raise(kwargs):
    with pytest.raises(IkError):
        IkWeights(**kwargs)


def test_ik_needs_a_robot_model():
    with pytest.raises(IkError, match='RobotModel'):
        WeightedIk('ut_mu2')
