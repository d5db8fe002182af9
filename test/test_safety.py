"""OutputLimiter and check_joint_states: limits held over random commands, the demo and the IK."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.bags.bag import read_bag
from bcr_hop_planner.planning.config import HopGoal
from bcr_hop_planner.control.controller import ControllerSettings, HopController
from bcr_hop_planner.robot.ik import standing_configuration
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.planning.config import standing_start
from bcr_hop_planner.robot.safety import check_joint_states, OutputLimiter, UnsafeOutputError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOLDEN_BAG = os.path.join(ROOT, 'test', 'data', 'golden', 'demo_bag')
DT = 0.002
ROBOT = default_robot()


def random_configuration(rng: np.random.Generator, spread: float = 1.0) -> np.ndarray:
    """A random q: base anywhere, joints possibly far outside their limits."""
    lower, upper = ROBOT.joint_position_lower, ROBOT.joint_position_upper
    middle, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    joints = middle + half * spread * rng.uniform(-1.5, 1.5, len(lower))
    quat = rng.normal(size=4)
    base = np.concatenate([rng.normal(size=3) * 0.1, quat / np.linalg.norm(quat)])
    q = np.zeros(ROBOT.nq)
    q[:7] = base
    q[np.asarray(ROBOT.joint_q_indices)] = joints
    return q


def inside(q: np.ndarray) -> np.ndarray:
    q = q.copy()
    joints = np.asarray(ROBOT.joint_q_indices)
    q[joints] = np.clip(q[joints], ROBOT.joint_position_lower, ROBOT.joint_position_upper)
    return q


def test_random_commands_come_out_finite_inside_the_limits_and_within_the_velocity_limits():
    rng = np.random.default_rng(7)
    limiter = OutputLimiter(ROBOT)
    vmax = np.asarray(ROBOT.joint_velocity_limit)
    q_prev = inside(random_configuration(rng))
    scaled = clamped = 0
    for _ in range(2000):
        q_new = random_configuration(rng, spread=rng.choice([0.01, 0.5, 1.0]))
        if rng.random() < 0.5:  # a small step from q_prev
            q_new = pin.integrate(ROBOT.model, q_prev, rng.normal(size=ROBOT.nv) * 0.01)
        dt = float(rng.choice([0.001, 0.002, 0.01, 1.0]))
        q_safe, report = limiter.limit(q_prev, q_new, dt)
        assert np.all(np.isfinite(q_safe)) and not report.held
        joints = ROBOT.joint_positions(q_safe)
        assert np.all(joints >= ROBOT.joint_position_lower)
        assert np.all(joints <= ROBOT.joint_position_upper)
        step = pin.difference(ROBOT.model, q_prev, q_safe)[np.asarray(ROBOT.joint_v_indices)]
        assert np.all(np.abs(step) <= vmax * dt * (1 + 1e-9))
        np.testing.assert_allclose(report.velocity, pin.difference(ROBOT.model, q_prev, q_safe)
                                   / dt, atol=1e-9)
        assert limiter.is_safe(q_prev, q_safe, dt)
        assert not q_safe.flags.writeable
        scaled += report.velocity_scale < 1.0
        clamped += bool(report.clamped)
        q_prev = q_safe
    assert scaled > 500 and clamped > 100  # both mechanisms were exercised


def test_a_small_step_inside_the_limits_is_passed_through_unchanged():
    limiter = OutputLimiter(ROBOT)
    q_prev = standing_configuration(ROBOT, standing_start())
    q_new = pin.integrate(ROBOT.model, q_prev, np.full(ROBOT.nv, 1e-4))
    q_safe, report = limiter.limit(q_prev, q_new, DT)
    np.testing.assert_array_equal(q_safe, q_new)
    assert not report.modified and report.message == '' and report.velocity_scale == 1.0


def test_a_scaled_step_keeps_its_direction_and_ends_on_the_velocity_limit():
    limiter = OutputLimiter(ROBOT)
    q_prev = inside(random_configuration(np.random.default_rng(1), 0.2))
    direction = 0.1 * np.random.default_rng(2).normal(size=ROBOT.nv)
    q_new = pin.integrate(ROBOT.model, q_prev, direction)
    q_safe, report = limiter.limit(q_prev, q_new, DT)
    step = pin.difference(ROBOT.model, q_prev, q_safe)
    if not report.clamped:
        cosine = step @ direction / np.linalg.norm(step) / np.linalg.norm(direction)
        assert cosine > 1 - 1e-9
    ratio = np.abs(step[np.asarray(ROBOT.joint_v_indices)]) / (ROBOT.joint_velocity_limit * DT)
    assert 0.999 < ratio.max() <= 1.0 and report.max_velocity_ratio > 1.0


@pytest.mark.parametrize('bad', ['nan', 'inf', 'size', 'quaternion', 'text', 'none'])
def test_an_unusable_command_holds_the_previous_one(bad):
    limiter = OutputLimiter(ROBOT)
    q_prev = inside(random_configuration(np.random.default_rng(3), 0.3))
    q_new = q_prev.copy()
    if bad == 'nan':
        q_new[10] = np.nan
    elif bad == 'inf':
        q_new[0] = -np.inf
    elif bad == 'size':
        q_new = q_new[:-1]
    elif bad == 'quaternion':
        q_new[3:7] = 0.0
    elif bad == 'text':
        q_new = 'not a configuration'
    else:
        q_new = None
    q_safe, report = limiter.limit(q_prev, q_new, DT)
    np.testing.assert_array_equal(q_safe, q_prev)
    assert report.held and report.velocity_scale == 0.0 and 'holding q_prev' in report.message
    np.testing.assert_array_equal(report.velocity, np.zeros(ROBOT.nv))


def test_a_previous_command_outside_the_limits_is_clamped_first():
    limiter = OutputLimiter(ROBOT)
    q_prev = random_configuration(np.random.default_rng(4), 1.0)
    q_prev[np.asarray(ROBOT.joint_q_indices)[3]] = ROBOT.joint_position_upper[3] + 1.0
    q_safe, report = limiter.limit(q_prev, q_prev, DT)
    assert report.prev_clamped and 'q_prev outside' in report.message
    assert ROBOT.joint_positions(q_safe)[3] == ROBOT.joint_position_upper[3]


@pytest.mark.parametrize('q_prev, dt', [
    (np.full(27, np.nan), DT), (np.zeros(5), DT), (None, DT), ('q', DT),
    (np.r_[np.zeros(7), np.zeros(20)], DT),  # zero quaternion
    ('ok', 0.0), ('ok', -1.0), ('ok', float('nan')), ('ok', True), ('ok', '0.002')])
def test_the_limiter_refuses_an_invalid_reference_or_time_step(q_prev, dt):
    good = inside(random_configuration(np.random.default_rng(5), 0.1))
    q_prev = good if isinstance(q_prev, str) and q_prev == 'ok' else q_prev
    with pytest.raises(UnsafeOutputError):
        OutputLimiter(ROBOT).limit(q_prev, good, dt)


def test_the_limiter_refuses_a_bad_robot_or_fraction():
    with pytest.raises(UnsafeOutputError, match='RobotModel'):
        OutputLimiter('robot')
    for fraction in (0.0, 1.5, float('nan')):
        with pytest.raises(UnsafeOutputError, match='velocity_fraction'):
            OutputLimiter(ROBOT, fraction)


def test_a_velocity_fraction_leaves_headroom():
    limiter = OutputLimiter(ROBOT, velocity_fraction=0.5)
    q_prev = inside(random_configuration(np.random.default_rng(6), 0.2))
    q_new = pin.integrate(ROBOT.model, q_prev, np.ones(ROBOT.nv))
    q_safe, _ = limiter.limit(q_prev, q_new, DT)
    step = pin.difference(ROBOT.model, q_prev, q_safe)[np.asarray(ROBOT.joint_v_indices)]
    assert np.max(np.abs(step) / (ROBOT.joint_velocity_limit * DT)) <= 0.5 + 1e-9


def test_the_checker_finds_every_kind_of_violation():
    names = ROBOT.joint_names
    base = ROBOT.joint_positions(inside(random_configuration(np.random.default_rng(8), 0.1)))
    stamps = [0.0, 0.002, 0.004, 0.006, 0.008]
    positions = [base.copy() for _ in stamps]
    positions[1][0] = ROBOT.joint_position_upper[0] + 0.01  # position (and velocity) violation
    positions[3][5] = np.nan
    velocities = [np.zeros(len(names)) for _ in stamps]
    velocities[4][2] = 2 * ROBOT.joint_velocity_limit[2]
    check = check_joint_states(ROBOT, stamps, names, positions, velocities)
    kinds = {(v.index, v.joint, v.kind) for v in check.violations}
    assert (1, names[0], 'position') in kinds and (1, names[0], 'velocity') in kinds
    assert (3, names[5], 'nan') in kinds and (4, names[2], 'reported_velocity') in kinds
    assert not check.ok and check.max_position_excess == pytest.approx(0.01)
    assert 'violations' in check.summary()
    # a permuted name order is understood; a stamp repeated with a different value is a jump
    order = np.random.default_rng(9).permutation(len(names))
    check = check_joint_states(ROBOT, [0.0, 0.0], [[names[i] for i in order]] * 2,
                               [base[order], base[order] + 1e-3])
    assert [v.kind for v in check.violations] == ['velocity']
    with pytest.raises(UnsafeOutputError, match='not joints'):
        check_joint_states(ROBOT, [0.0], ['nope'], [[0.0]])
    with pytest.raises(UnsafeOutputError, match='one entry per sample'):
        check_joint_states(ROBOT, [0.0, 1.0], names, [base])


def run_turning_hops() -> list:
    """The demo's two chained hops (4 cm forward, then 3 cm left with a 0.3 rad turn)."""
    controller = HopController(ROBOT, settings=ControllerSettings(control_rate_hz=1 / DT))
    controller.push_goals([HopGoal(np.array([0.04, 0.0])),
                           HopGoal(np.array([0.04, 0.03]), yaw=0.3)])
    outputs = [controller.step(k * DT) for k in range(650)]
    assert controller.hops_completed == 2
    return outputs


def test_the_limiter_makes_the_controller_output_of_the_demo_hops_safe():
    outputs = run_turning_hops()
    limiter = OutputLimiter(ROBOT)
    q = outputs[0].q
    published = [ROBOT.joint_positions(q)]
    for out in outputs[1:]:
        q, _ = limiter.limit(q, out.q, DT)
        published.append(ROBOT.joint_positions(q))
    check = check_joint_states(ROBOT, [o.t for o in outputs], ROBOT.joint_names, published)
    assert check.ok, check.summary()


def test_the_controller_with_limit_output_publishes_the_demo_hops_within_every_limit():
    controller = HopController(ROBOT, settings=ControllerSettings(control_rate_hz=1 / DT,
                                                                  limit_output=True))
    controller.push_goals([HopGoal(np.array([0.04, 0.0])),
                           HopGoal(np.array([0.04, 0.03]), yaw=0.3)])
    outputs = [controller.step(k * DT) for k in range(650)]
    assert controller.hops_completed == 2
    check = check_joint_states(ROBOT, [o.t for o in outputs], ROBOT.joint_names,
                               [o.joint_positions for o in outputs],
                               [o.joint_velocities for o in outputs])
    assert check.ok, check.summary()
    assert check.max_velocity_ratio > 0.99  # the limiter was needed (the IK asks for 8x)
    final = outputs[-1].sample.com_position_in_world
    np.testing.assert_allclose(final[:2], [0.04, 0.03], atol=2e-3)  # and the hop still lands


def test_the_controller_output_of_the_demo_hops_respects_the_velocity_limits():
    outputs = run_turning_hops()
    check = check_joint_states(ROBOT, [o.t for o in outputs], ROBOT.joint_names,
                               [o.joint_positions for o in outputs],
                               [o.joint_velocities for o in outputs])
    assert check.max_position_excess == 0.0  # positions are fine: the IK clamps them
    assert check.ok, check.summary()


def golden_joint_states():
    messages = read_bag(GOLDEN_BAG).decoded('/joint_states')
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
    return messages, stamps


def test_the_golden_demo_bag_has_finite_positions_inside_the_limits():
    messages, stamps = golden_joint_states()
    check = check_joint_states(ROBOT, stamps, [list(m.name) for m in messages],
                               [m.position for m in messages])
    assert check.samples == 651
    assert not [v for v in check.violations if v.kind in ('nan', 'position', 'format')]


def test_the_golden_demo_bag_respects_the_velocity_limits():
    """The demo records the node with its defaults (limit_output on since 4d02e25)."""
    messages, stamps = golden_joint_states()
    check = check_joint_states(ROBOT, stamps, [list(m.name) for m in messages],
                               [m.position for m in messages], [m.velocity for m in messages])
    assert check.ok, check.summary()


def test_a_robot_the_limiter_refuses_is_not_adopted_and_the_controller_goes_on():
    import re
    from bcr_hop_planner.robot.model import default_urdf_path, load_robot
    with open(default_urdf_path(), encoding='utf-8') as stream:
        text = stream.read()
    text = text.replace('<joint name="l_elbow" type="revolute">',
                        '<joint name="l_elbow" type="fixed">')
    other = load_robot(urdf_xml=re.sub(r'velocity="[0-9.]+"', 'velocity="0"', text, count=1))
    assert other.nq == ROBOT.nq - 1 and other.joint_velocity_limit[0] == 0.0
    controller = HopController(ROBOT, settings=ControllerSettings(control_rate_hz=100.0,
                                                                  limit_output=True))
    controller.step(0.0)
    controller.set_robot(other)
    outputs = [controller.step(k / 100) for k in range(1, 6)]
    assert controller.robot is ROBOT
    assert [o.mode for o in outputs[1:]] == ['idle'] * 4, [o.error for o in outputs]


def test_a_new_model_with_the_same_joints_takes_over_within_the_velocity_limits():
    """An updated URDF of the same robot (thighs 1 cm longer: another standing posture) is
    adopted at idle from the published posture, not by jumping to its own standing posture:
    every published step stays within the velocity limits, and it settles standing."""
    from bcr_hop_planner.robot.model import default_urdf_path, load_robot
    with open(default_urdf_path(), encoding='utf-8') as stream:
        text = stream.read()
    longer = load_robot(urdf_xml=text.replace('<origin xyz="0 0 -0.12" rpy="0 0 0"/>',
                                              '<origin xyz="0 0 -0.13" rpy="0 0 0"/>'))
    dt = 1.0 / 500.0
    controller = HopController(ROBOT, settings=ControllerSettings(control_rate_hz=500.0))
    before = [controller.step(k * dt) for k in range(5)]
    controller.set_robot(longer)
    after = [controller.step(k * dt) for k in range(5, 400)]
    assert controller.robot is longer and all(o.mode == 'idle' for o in after)
    standing = np.asarray(longer.joint_positions(standing_configuration(longer,
        controller.reference_state)))
    jump = np.abs(standing - before[-1].joint_positions).max()
    assert jump > 0.02  # the new standing posture is far from the old one (one tick apart)
    positions = np.array([o.joint_positions for o in before[-1:] + after])
    ratio = np.abs(np.diff(positions, axis=0)) / (dt * longer.joint_velocity_limit)
    assert ratio.max() <= 1.0 + 1e-9, ratio.max()
    np.testing.assert_allclose(after[-1].sample.com_position_in_world,
                               longer.com_position(after[-1].q), atol=1e-5)
