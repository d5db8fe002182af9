"""The 'qp' IK's joint bounds (position with braking, velocity, acceleration) as properties.

Every hop kind is tracked from rest with ``track_plan`` and checked on the IK's output ``q``
alone (finite differences), never on the solver's internal residuals.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.exceptions import IkError
from bcr_hop_planner.planning.config import HopGoal, standing_start
from bcr_hop_planner.planning.planner import plan_hop, standing_sample
from bcr_hop_planner.robot.ik import IkWeights, standing_configuration, WeightedIk
from bcr_hop_planner.robot.limits import (braking_speed, solve_box_least_squares,
                                          tick_displacement_bounds, upper_body_joints)
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.wholebody import track_plan

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, 'tools'))
from ik_sr_reference import reference_configurations  # noqa: E402 (the frozen SR-inverse)

DT = 0.002
#: name: (landing offset (x, y) [m], yaw [rad]); flight |L| measured on the 'qp' output.
HOPS = {'forward': ((0.05, 0.0), 0.0), 'backward': ((-0.05, 0.0), 0.0),
        'lateral': ((0.0, 0.04), 0.0), 'diagonal': ((0.04, 0.03), 0.0),
        'turn': ((0.0, 0.0), 0.3)}
#: Hops whose plan asks more than the joints can give: in flight the knee needs 2.1x (backward)
#: its velocity limit; 'qp' keeps the soles and COM and lets L go (0.125 and 0.012 kg m^2/s).
L_BEYOND_LIMITS = {'backward', 'lateral'}


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def traces(robot):
    cache = {}

    def trace(name):
        if name not in cache:
            offset, yaw = HOPS[name]
            plan = plan_hop(standing_start(), HopGoal(np.array(offset), yaw=yaw))
            cache[name] = track_plan(plan, dt=DT, ik=WeightedIk(robot, IkWeights()))
        return cache[name]
    return trace


def tick_velocities(robot, q: np.ndarray) -> np.ndarray:
    """Joint velocities (q_k - q_{k-1}) / dt of every tick, at rest before the first [rad/s]."""
    joint_v = np.asarray(robot.joint_v_indices)
    steps = [np.zeros(robot.nv)] + [pin.difference(robot.model, q[k - 1], q[k])
                                    for k in range(1, len(q))]
    return np.array(steps)[:, joint_v] / DT


def test_the_default_method_is_qp_and_a_bad_method_is_refused():
    assert IkWeights().method == 'qp'
    with pytest.raises(IkError, match='method'):
        IkWeights(method='pink')
    with pytest.raises(IkError, match='braking_fraction'):
        IkWeights(braking_fraction=0.0)
    with pytest.raises(IkError, match='acceleration_limit'):
        IkWeights(acceleration_limit=-1.0)


#: Largest accepted |q - q_reference| of the frozen SR-inverse run [m, rad]: the round-off of
#: other numpy / scipy / pinocchio builds (measured 9.6e-10 with numpy 2.4.6, scipy 1.17.1,
#: pin 4.1.0 against the reference's build). A real change of the SR path moves q far more:
#: damping 1e-6 -> 1.1e-6 by 0.12, posture 0.01 -> 0.0101 by 3.5e-3, one iteration less by 0.23.
SR_REFERENCE_TOLERANCE = 1e-8


def test_the_sr_method_is_the_solver_before_qp():
    reference = np.load(os.path.join(ROOT, 'test', 'data', 'ik_sr_reference.npz'))
    # The reference was recorded with the trunk / momentum multipliers of that time.
    now = reference_configurations(IkWeights(method='sr', trunk_attitude=0.03,
                                             angular_momentum=3.0))
    assert set(now) == set(reference.files)
    for name, configurations in now.items():
        assert configurations.shape == reference[name].shape, name
        assert np.abs(configurations - reference[name]).max() <= SR_REFERENCE_TOLERANCE, name


@pytest.mark.parametrize('name', sorted(HOPS))
def test_every_joint_stays_inside_its_position_limits(robot, traces, name):
    joints = np.asarray(traces(name).q)[:, np.asarray(robot.joint_q_indices)]
    assert (joints >= robot.joint_position_lower).all()
    assert (joints <= robot.joint_position_upper).all()


@pytest.mark.parametrize('name', sorted(HOPS))
def test_every_tick_velocity_is_within_the_urdf_limit(robot, traces, name):
    velocity = tick_velocities(robot, np.asarray(traces(name).q))
    assert (np.abs(velocity) <= robot.joint_velocity_limit).all()


@pytest.mark.parametrize('name', sorted(HOPS))
def test_no_velocity_jump_exceeds_the_acceleration_bound(robot, traces, name):
    velocity = tick_velocities(robot, np.asarray(traces(name).q))
    acceleration = np.abs(np.diff(velocity, axis=0)) / DT
    # 1e-6 rad/s^2: round-off of q (1e-16 rad) over dt^2 (4e-6 s^2) is 3e-11.
    assert acceleration.max() <= IkWeights().acceleration_limit + 1e-6


@pytest.mark.parametrize('name', sorted(HOPS))
def test_com_and_soles_track_the_plan_within_15_um(robot, traces, name):
    # Measured (shipped weights): COM <= 7.0 um, soles <= 12.0 um (the backward hop, whose
    # knees need more than their velocity limit); the other hops <= 2.3 / 5.1 um.
    trace = traces(name)
    assert np.linalg.norm(trace.com_actual - trace.com_planned, axis=1).max() <= 1e-5
    for actual, planned in ((trace.left_sole_position, trace.left_sole_planned),
                            (trace.right_sole_position, trace.right_sole_planned)):
        assert np.linalg.norm(actual - planned, axis=1).max() <= 1.5e-5


def arm_acceleration_max(robot, trace) -> float:
    q = np.asarray(trace.q)
    steps = [np.zeros(robot.nv)] + [pin.difference(robot.model, q[k - 1], q[k])
                                    for k in range(1, len(q))]
    velocity = np.array(steps)[:, upper_body_joints(robot)] / DT
    return float(np.abs(np.diff(velocity, axis=0)).max() / DT)


def test_the_upper_body_joints_are_the_arms_of_the_shipped_robot(robot):
    names = [robot.model.names[j] for j in range(1, robot.model.njoints)
             if robot.model.joints[j].idx_v in set(upper_body_joints(robot).tolist())]
    assert sorted(names) == sorted(n for n in robot.joint_names
                                   if n.split('_', 1)[1] in ('shoulder_pitch', 'shoulder_roll',
                                                              'arm_yaw', 'elbow'))


@pytest.mark.parametrize('name', sorted(HOPS))
def test_the_upper_body_motion_cost_calms_the_arms(robot, traces, name):
    # Without the cost the momentum task swings the arms: peak arm acceleration measured
    # 425 / 5000 / 5000 / 1989 / 4145 rad/s^2 (forward, backward, lateral, diagonal, turn);
    # with it 220 / 2440 / 1902 / 220 / 780.
    offset, yaw = HOPS[name]
    plain = track_plan(plan_hop(standing_start(), HopGoal(np.array(offset), yaw=yaw)), dt=DT,
                       ik=WeightedIk(robot, IkWeights(upper_body_motion_cost=0.0)))
    with_cost = arm_acceleration_max(robot, traces(name))
    assert with_cost < 0.6 * arm_acceleration_max(robot, plain)
    if name not in L_BEYOND_LIMITS:
        assert with_cost < 800.0


def test_a_negative_upper_body_motion_cost_is_refused():
    with pytest.raises(IkError, match='upper_body_motion_cost'):
        IkWeights(upper_body_motion_cost=-1e-4)


@pytest.mark.parametrize('name', [pytest.param(n, marks=pytest.mark.xfail(
    strict=True, reason='the plan needs more joint velocity than the URDF gives'))
    if n in L_BEYOND_LIMITS else n for n in sorted(HOPS)])
def test_flight_angular_momentum_of_every_tick_is_within_1e_3(robot, traces, name):
    trace = traces(name)
    velocity = np.zeros((len(trace.q), robot.nv))
    for k in range(1, len(trace.q)):
        velocity[k] = pin.difference(robot.model, trace.q[k - 1], trace.q[k]) / DT
    data = robot.model.createData()
    flight = np.flatnonzero(~(trace.left_in_contact | trace.right_in_contact))
    assert flight.size > 10
    momentum = max(np.linalg.norm(pin.computeCentroidalMomentum(
        robot.model, data, trace.q[k], velocity[k]).angular) for k in flight)
    assert momentum <= 1e-3  # dL = 0: the plans carry no flight angular momentum


def test_a_joint_driven_into_its_limit_brakes_smoothly_to_rest():
    limit, acceleration, dt = 0.0, 300.0, DT
    position, velocity = -0.2, 8.0
    velocities = [velocity]
    for _ in range(400):  # always take the largest displacement the bounds allow
        _, upper = tick_displacement_bounds(
            np.array([position]), np.array([velocity]), dt, np.array([-2.0]),
            np.array([limit]), np.array([10.0]), acceleration, 0.5)
        velocity = float(upper[0]) / dt
        position += float(upper[0])
        velocities.append(velocity)
        assert position <= limit
    jumps = np.abs(np.diff(velocities)) / dt
    assert jumps.max() <= acceleration * (1 + 1e-12)
    assert abs(velocities[-1]) < 1e-3 and limit - position < 1e-5
    assert (np.diff(velocities)[np.array(velocities[1:]) < 7.9] <= 1e-12).all()


def test_braking_speed_is_zero_at_the_limit_and_stops_within_the_margin():
    margin = np.array([0.0, 1e-4, 0.01, 0.5])
    speed = braking_speed(margin, 150.0, DT)
    assert speed[0] == 0.0 and (np.diff(speed) > 0).all()
    assert (speed ** 2 / (2 * 150.0) + speed * DT <= margin * (1 + 1e-12)).all()


def test_the_ik_brakes_a_joint_moving_into_its_limit_without_a_jump(robot):
    weights = IkWeights(acceleration_limit=300.0)
    ik = WeightedIk(robot, weights)
    q0 = standing_configuration(robot, standing_start())
    sample = standing_sample(standing_start())
    index = list(robot.joint_names).index('l_elbow')
    upper = robot.joint_position_upper[index]
    q = np.array(q0)
    q[np.asarray(robot.joint_q_indices)[index]] = upper - 0.02
    velocity = np.zeros(len(robot.joint_names))
    velocity[index] = float(braking_speed(np.array([0.02]), 150.0, DT)[0]) * 0.99
    history = [velocity[index]]
    result = ik.solve(q, sample, DT, joint_velocity_prev=velocity)
    for _ in range(60):  # the rest of the chain comes from the IK's velocity memory
        elbow = result.q[np.asarray(robot.joint_q_indices)[index]]
        assert elbow <= upper
        history.append(float(result.v[np.asarray(robot.joint_v_indices)[index]]))
        result = ik.solve(result.q, sample, DT)
    jumps = np.abs(np.diff(history)) / DT
    assert jumps.max() <= 300.0 + 1e-6
    assert history[-1] <= 0.0  # stopped (or going back to the posture), never through


@pytest.mark.parametrize('seed', range(20))
def test_the_box_least_squares_meets_the_kkt_conditions(seed):
    rng = np.random.default_rng(seed)
    n, bounded = 8, np.array([1, 2, 4, 5, 7])
    factor = rng.normal(size=(n, n))
    hessian = factor @ factor.T + 0.1 * np.eye(n)
    gradient = rng.normal(size=n) * 3.0
    lower = -rng.uniform(0.0, 0.3, size=bounded.size)
    upper = rng.uniform(0.0, 0.3, size=bounded.size)
    x = solve_box_least_squares(hessian, gradient, bounded, lower, upper,
                                np.linalg.solve(hessian, gradient), max_passes=50)
    residual = gradient - hessian @ x  # minus the objective's gradient
    free = np.ones(n, dtype=bool)
    free[bounded] = False
    assert np.abs(residual[free]).max() <= 1e-9
    values, push = x[bounded], residual[bounded]
    assert ((values >= lower) & (values <= upper)).all()
    inside = (values > lower) & (values < upper)
    assert np.abs(push[inside]).max(initial=0.0) <= 1e-9
    assert (push[values == upper] >= -1e-9).all() and (push[values == lower] <= 1e-9).all()
    assert math.isfinite(float(x @ hessian @ x))
