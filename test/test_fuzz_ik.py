"""Property-based fuzzing of the weighted IK (hypothesis): for any configuration and any plan
sample, reachable or not, either a finite result inside the joint limits or an IkError; never
another exception, a warning or a NaN.

Every example runs under ``warnings.simplefilter('error')``; ``derandomize=True`` and fixed
``max_examples`` keep the runtime bounded.
"""

from __future__ import annotations

from collections import Counter
import math
import warnings

from hypothesis import given, HealthCheck, Phase, settings, strategies as st
import numpy as np
import pinocchio as pin

from bcr_hop_planner.planning.config import HopGoal, HopParams, standing_start
from bcr_hop_planner.exceptions import BcrError, IkError
from bcr_hop_planner.robot.ik import (
    IkResult, IkWeights, MAX_ABS_INPUT, standing_configuration, WeightedIk,
)
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.planning.sample import PHASES, PlanSample, sole_transform
from bcr_hop_planner.robot.safety import OutputLimiter

FUZZ = settings(derandomize=True, deadline=None, database=None, max_examples=400,
                phases=(Phase.explicit, Phase.generate),  # no shrinking: bounded runtime
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
ROBOT = default_robot()
IK = WeightedIk(ROBOT)
# With the per-tick velocity bound (ik.velocity_limits)
IK_BOUNDED = WeightedIk(ROBOT, IkWeights(velocity_limits=True, method='sr'))
#: The SR-inverse: free to jump to a far target within a few ticks (the default 'qp' method
#: would take the joints there at their velocity and acceleration limits).
IK_SR = WeightedIk(ROBOT, IkWeights(method='sr'))
STAND = standing_start()
Q_STAND = np.array(standing_configuration(ROBOT, STAND))
LOWER, UPPER = ROBOT.joint_position_lower, ROBOT.joint_position_upper
DT = 0.002


def floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


WILD = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def configurations(draw, spread: float = 1.0) -> np.ndarray:
    """A random q: base near the stance or anywhere, joints in or out of their limits."""
    q = Q_STAND.copy()
    q[:3] += np.array([draw(floats(-spread, spread)) for _ in range(3)])
    quat = np.array([draw(floats(-1.0, 1.0)) for _ in range(4)])
    if np.linalg.norm(quat) > 1e-3:
        q[3:7] = quat / np.linalg.norm(quat)
    joints = np.asarray(ROBOT.joint_q_indices)
    mix = draw(st.sampled_from(['stand', 'inside', 'outside']))
    if mix == 'inside':
        q[joints] = [draw(floats(lo, hi)) for lo, hi in zip(LOWER, UPPER)]
    elif mix == 'outside':
        q[joints] = [draw(floats(lo - 1.0, hi + 1.0)) for lo, hi in zip(LOWER, UPPER)]
    return q


@st.composite
def samples(draw, reach: float = 0.05) -> PlanSample:
    """A plan sample around the stance (reach ~ cm: mostly reachable; ~ m: unreachable)."""
    com = STAND.com.position_in_world + np.array([draw(floats(-reach, reach))
                                                  for _ in range(3)])
    soles = []
    for foot in (STAND.left_foot, STAND.right_foot):
        offset = np.array([draw(floats(-reach, reach)) for _ in range(3)])
        soles.append(sole_transform(foot.position_in_world + offset,
                                    foot.yaw + draw(floats(-0.5, 0.5))))
    flight = draw(st.booleans())
    return PlanSample(
        t=0.0, phase=draw(st.sampled_from(PHASES)), com_position_in_world=com,
        com_velocity_in_world=np.zeros(3), com_acceleration_in_world=np.zeros(3),
        zmp_in_world=None if flight else np.array([com[0], com[1], 0.0]),
        transform_left_sole_to_world=soles[0], transform_right_sole_to_world=soles[1],
        left_in_contact=not flight, right_in_contact=not flight,
        trunk_yaw=draw(floats(-math.pi, math.pi)),
        weight_trunk_attitude=draw(floats(0.0, 1.0)),
        weight_angular_momentum=draw(floats(0.0, 1.0)),
        support_polygon_in_world=np.zeros((0, 2)))


def check_result(result: IkResult, q_prev: np.ndarray, dt: float,
                 velocity_bounded: bool = False) -> None:
    """Every invariant of an IK result (``velocity_bounded``: of ``IK_BOUNDED``)."""
    q, v = np.asarray(result.q), np.asarray(result.v)
    assert q.shape == (ROBOT.nq,) and v.shape == (ROBOT.nv,)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    assert abs(np.linalg.norm(q[3:7]) - 1.0) < 1e-9
    joints = ROBOT.joint_positions(q)
    prev_joints = np.asarray(q_prev)[np.asarray(ROBOT.joint_q_indices)]
    # joints exactly inside their limits (a joint that started outside is clamped in)
    assert np.all(joints >= LOWER) and np.all(joints <= UPPER), prev_joints
    q_prev_unit = np.array(q_prev, dtype=float)
    q_prev_unit[3:7] /= np.linalg.norm(q_prev_unit[3:7])
    np.testing.assert_allclose(v, pin.difference(ROBOT.model, q_prev_unit, q) / dt,
                               rtol=1e-9, atol=1e-9)
    for key, value in result.residuals.items():
        assert math.isfinite(value) and value >= 0.0, (key, value)
    assert isinstance(result.converged, bool) and result.iterations >= 0
    assert not q.flags.writeable and not v.flags.writeable
    # IK_BOUNDED bounds each joint's motion by its velocity limit (a joint that started
    # outside its position limits is brought inside first)
    if velocity_bounded:
        inside = (prev_joints >= LOWER) & (prev_joints <= UPPER)
        reach = ROBOT.joint_velocity_limit * dt
        assert np.all(np.abs(joints - prev_joints)[inside] <= reach[inside] * (1 + 1e-9) + 1e-15)


def solve_or_ik_error(q_prev, sample, dt) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            result = IK.solve(q_prev, sample, dt)
        except IkError as exn:
            assert str(exn)
            return 'IkError'
    check_result(result, q_prev, dt, velocity_bounded=True)  # the default 'qp' bounds it too
    return 'converged' if result.converged else 'best_effort'


def test_random_configurations_and_reachable_or_unreachable_samples_give_finite_results():
    outcomes: Counter = Counter()

    @FUZZ
    @given(configurations(), st.sampled_from([0.01, 0.05, 0.3, 3.0]), st.data(),
           st.sampled_from([1e-4, DT, 0.1]))
    def run(q_prev, reach, data, dt):
        outcomes[solve_or_ik_error(q_prev, data.draw(samples(reach)), dt)] += 1

    run()
    assert outcomes['IkError'] == 0, outcomes  # every input here is valid
    assert outcomes['converged'] > 5 and outcomes['best_effort'] > 100, outcomes


def test_with_velocity_limits_random_inputs_give_finite_results_within_both_limits():
    """ik.velocity_limits: for random configurations (also outside the position limits),
    targets and time steps, a finite result with every joint inside its position limits and
    moved at most its velocity limit times dt (unless it had to come back inside)."""
    outcomes: Counter = Counter()

    @FUZZ
    @given(configurations(), st.sampled_from([0.01, 0.05, 0.3, 3.0]), st.data(),
           st.sampled_from([1e-4, DT, 0.1, 1e300]))
    def run(q_prev, reach, data, dt):
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            result = IK_BOUNDED.solve(q_prev, data.draw(samples(reach)), dt)
        check_result(result, q_prev, dt, velocity_bounded=dt < 1.0)
        outcomes['converged' if result.converged else 'best_effort'] += 1

    run()
    assert outcomes['best_effort'] > 50, outcomes


def test_chained_ticks_towards_an_unreachable_target_stay_finite_and_inside_the_limits():
    @settings(FUZZ, max_examples=40)
    @given(samples(reach=1.0))
    def run(sample):
        q = Q_STAND
        for _ in range(15):
            with warnings.catch_warnings():
                warnings.simplefilter('error')
                result = IK.solve(q, sample, DT)
            check_result(result, q, DT)
            q = result.q
        joints = ROBOT.joint_positions(q)
        assert np.all(joints >= LOWER) and np.all(joints <= UPPER)

    run()


@st.composite
def plan_samples(draw) -> tuple[PlanSample, float]:
    """A sample of a random hop of the planner at a random time, and the time."""
    goal = HopGoal(np.array([draw(floats(-0.08, 0.08)), draw(floats(-0.06, 0.06))]),
                   yaw=draw(floats(-0.5, 0.5)), ground_height=draw(floats(-0.03, 0.03)))
    params = HopParams(zmp_mode=draw(st.sampled_from(['constrained', 'closed_form'])))
    try:
        plan = plan_hop(STAND, goal, params)
    except BcrError:
        plan = plan_hop(STAND, HopGoal(np.zeros(2)), params)
    t = draw(floats(0.0, plan.duration + 0.1))
    return plan.sample(t), t


def test_planned_samples_from_the_stance_converge_or_give_a_finite_best_effort():
    outcomes: Counter = Counter()

    @settings(FUZZ, max_examples=300)
    @given(plan_samples())
    def run(sample_and_t):
        sample, t = sample_and_t
        q = Q_STAND
        for _ in range(3):  # a few ticks from the stance: the warm start catches up
            with warnings.catch_warnings():
                warnings.simplefilter('error')
                result = IK_SR.solve(q, sample, DT)
            check_result(result, q, DT)
            q = result.q
        outcomes['converged' if result.converged else 'best_effort'] += 1
        if t < 0.05 or t > 0.55:  # near the stance: reachable
            assert result.converged, (t, result.residuals)

    run()
    assert outcomes['converged'] > 0.5 * sum(outcomes.values()), outcomes


BAD_Q = st.one_of(
    st.lists(WILD, min_size=27, max_size=27).filter(lambda v: not np.all(np.isfinite(v))),
    st.lists(floats(-1.0, 1.0), min_size=0, max_size=40).filter(lambda v: len(v) != 27),
    st.just([0.0] * 27),  # zero quaternion
    st.none(), st.text(max_size=3), st.just([[1.0, 2.0]]))


@FUZZ
@given(BAD_Q)
def test_malformed_configurations_raise_ik_errors(q_prev):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            IK.solve(q_prev, samples_fixed(), DT)
        except IkError as exn:
            assert 'q_prev' in str(exn)
            return
    raise AssertionError(f'{q_prev=} was accepted')


@FUZZ
@given(st.one_of(WILD, st.none(), st.text(max_size=2), st.booleans(), st.integers(-3, 3)))
def test_bad_time_steps_raise_ik_errors(dt):
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            result = IK.solve(Q_STAND, samples_fixed(), dt)
        except IkError as exn:
            assert 'dt' in str(exn)
            return
    assert isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0
    check_result(result, Q_STAND, dt)


@FUZZ
@given(st.sampled_from(['com', 'left', 'right', 'yaw', 'w0', 'wa']), WILD)
def test_non_finite_sample_targets_raise_ik_errors(where, value):
    base = samples_fixed()
    com = np.array(base.com_position_in_world)
    left = np.array(base.transform_left_sole_to_world)
    right = np.array(base.transform_right_sole_to_world)
    fields = {'trunk_yaw': base.trunk_yaw, 'weight_trunk_attitude': 1.0,
              'weight_angular_momentum': 0.0}
    if where == 'com':
        com[1] = value
    elif where == 'left':
        left[0, 3] = value
    elif where == 'right':
        right[1, 3] = value
    elif where == 'yaw':
        fields['trunk_yaw'] = value
    elif where == 'w0':
        fields['weight_trunk_attitude'] = value
    else:
        fields['weight_angular_momentum'] = value
    sample = PlanSample(0.0, 'settled', com, np.zeros(3), np.zeros(3), None, left, right,
                        True, True, fields['trunk_yaw'], fields['weight_trunk_attitude'],
                        fields['weight_angular_momentum'], np.zeros((0, 2)))
    outcome = solve_or_ik_error(Q_STAND, sample, DT)
    if math.isfinite(value) and abs(value) <= MAX_ABS_INPUT:
        assert outcome != 'IkError'
    else:
        assert outcome == 'IkError'


@FUZZ
@given(st.sampled_from([0, 1, 2, *range(7, 27)]), st.floats(1e3, 1e308), st.booleans())
def test_huge_finite_configurations_raise_ik_errors_or_give_finite_results(index, value, neg):
    """Was: 1e100 in q_prev gave a LinAlgError, 1e300 a RuntimeWarning and a NaN result."""
    q = Q_STAND.copy()
    q[index] = -value if neg else value
    outcome = solve_or_ik_error(q, samples_fixed(), DT)
    assert outcome == 'IkError' if np.max(np.abs(q)) > MAX_ABS_INPUT else outcome != 'IkError'


@FUZZ
@given(configurations(spread=0.05), samples(reach=0.3))
def test_the_output_limiter_makes_any_ik_output_safe(q_prev, sample):
    """IK output through the limiter: inside the limits, within the velocity limits, finite."""
    limiter = OutputLimiter(ROBOT)
    safe_prev, _ = limiter.limit(Q_STAND, q_prev, 1.0)  # a safe starting point
    result = IK.solve(safe_prev, sample, DT)
    q_safe, report = limiter.limit(safe_prev, result.q, DT)
    assert limiter.is_safe(safe_prev, q_safe, DT), report


def samples_fixed() -> PlanSample:
    from bcr_hop_planner.planning.planner import standing_sample
    return standing_sample(STAND)


def test_a_degenerate_sole_target_raises_an_ik_error_instead_of_returning_nan():
    base = samples_fixed()
    right = np.array(base.transform_right_sole_to_world)
    right[1, 1] = 0.0  # not a rotation: log6 of it is NaN
    sample = PlanSample(0.0, 'settled', base.com_position_in_world, np.zeros(3), np.zeros(3),
                        None, base.transform_left_sole_to_world, right, True, True, 0.0, 1.0,
                        0.0, np.zeros((0, 2)))
    assert solve_or_ik_error(Q_STAND, sample, DT) == 'IkError'
