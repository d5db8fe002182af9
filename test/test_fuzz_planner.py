"""Property-based fuzzing of the planner (hypothesis): a plan that keeps every invariant, or a
BcrError; never another exception, a warning or a NaN.

Every example runs under ``warnings.simplefilter('error')``, so a numpy RuntimeWarning (overflow,
invalid value, division by zero) or an OSQP warning fails it. Runtime is bounded:
``derandomize=True`` (the same examples on every run), fixed ``max_examples``, no deadline.
"""

from __future__ import annotations

import dataclasses

from collections import Counter
import math
from typing import Optional
import warnings

from hypothesis import given, HealthCheck, Phase, settings, strategies as st
import numpy as np
import pytest

from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal, HopParams,
                                    StartState, standing_start)
from bcr_hop_planner.control.controller import zmp_margin
from bcr_hop_planner.exceptions import BcrError, ConfigError, InfeasibleGoal
from bcr_hop_planner.planning.planner import HopPlan, plan_hop, plan_sequence, standing_sample
from bcr_hop_planner.planning.vertical import force_lower_bound

FUZZ = settings(derandomize=True, deadline=None, database=None, max_examples=600,
                phases=(Phase.explicit, Phase.generate),  # no shrinking: bounded runtime
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                       HealthCheck.data_too_large])


def floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


#: Any float at all, including NaN, +-inf, subnormals and 1e308.
WILD = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def start_states(draw) -> StartState:
    """A standing start anywhere, turned, on any ground, with a displaced and moving COM."""
    feet = FootGeometry()
    base = standing_start(feet, com_height=draw(floats(0.18, 0.34)),
                          midpoint_in_world=(draw(floats(-2.0, 2.0)), draw(floats(-2.0, 2.0))),
                          yaw=draw(floats(-math.pi, math.pi)),
                          ground_height=draw(floats(-0.2, 0.2)))
    offset = np.array([draw(floats(-0.03, 0.03)), draw(floats(-0.03, 0.03)),
                       draw(floats(-0.02, 0.02))])
    velocity = np.array([draw(floats(-0.6, 0.6)), draw(floats(-0.6, 0.6)),
                         draw(floats(-0.4, 0.4))])
    acceleration = np.array([0.0, 0.0, draw(floats(-12.0, 6.0))])
    com = ComState(base.com.position_in_world + offset, velocity, acceleration)
    return StartState(com, base.left_foot, base.right_foot)


@st.composite
def goals_from(draw, start: StartState, wide: bool = True) -> HopGoal:
    """A goal relative to the start: within reach, at its edge or beyond it (``wide``)."""
    mid = 0.5 * (start.left_foot.position_in_world[:2] + start.right_foot.position_in_world[:2])
    reach = draw(st.sampled_from([0.03, 0.08, 0.2] if wide else [0.02, 0.04]))
    turn, step = (1.0, 0.08) if wide else (0.3, 0.02)
    return HopGoal(mid + np.array([draw(floats(-reach, reach)), draw(floats(-reach, reach))]),
                   yaw=start.left_foot.yaw + draw(floats(-turn, turn)),
                   ground_height=start.ground_height + draw(floats(-step, step)),
                   com_end_offset=np.array([draw(floats(-0.02, 0.02)),
                                            draw(floats(-0.02, 0.02))]),
                   com_end_velocity=np.array([draw(floats(-0.2, 0.2)),
                                              draw(floats(-0.2, 0.2))]))


#: HopParams fields around their valid ranges (some examples fall outside: ConfigError).
PARAM_FIELDS = {
    'T1': floats(-0.05, 0.6), 'T2': floats(0.05, 0.8), 'T': floats(0.1, 1.2),
    'z1': floats(-0.05, 0.4), 'z2': floats(-0.05, 0.4), 'zT': floats(-0.05, 0.4),
    'beta': floats(0.0, 6.0), 'lift_height': floats(-0.01, 0.08), 'gravity': floats(-1.0, 20.0),
    'zmp_margin': floats(-0.001, 0.03), 'fz_margin': floats(-0.5, 5.0),
    'vertical_mode': st.sampled_from(['default', 'paper', 'other']),
    'zmp_mode': st.sampled_from(['constrained', 'closed_form', 'x']),
    'landing_correction': st.booleans(), 'rkg_steps_per_phase': st.integers(-1, 200),
    'fz_window': floats(-0.1, 1.1), 'max_hop_distance': floats(-0.01, 0.3),
    'max_yaw_change': floats(-0.1, 1.5), 'max_ground_change': floats(-0.01, 0.1),
    'end_tolerance': floats(-0.001, 0.01), 'end_velocity_tolerance': floats(-0.01, 0.2),
}


@st.composite
def param_sets(draw) -> dict:
    """Some HopParams fields changed (each one possibly out of range)."""
    names = draw(st.sets(st.sampled_from(sorted(PARAM_FIELDS)), max_size=6))
    return {name: draw(PARAM_FIELDS[name]) for name in sorted(names)}


def in_range_params(draw) -> HopParams:
    """Valid HopParams with random timing, heights and modes."""
    t1 = draw(floats(0.12, 0.35))
    t2 = t1 + draw(floats(0.06, 0.2))
    t = t2 + draw(floats(0.12, 0.35))
    return HopParams(T1=t1, T2=t2, T=t, z1=draw(floats(0.25, 0.29)),
                     z2=draw(floats(0.25, 0.29)), zT=draw(floats(0.24, 0.28)),
                     beta=draw(st.sampled_from([0.5, 1.5, 3.0])),
                     vertical_mode=draw(st.sampled_from(['default', 'paper'])),
                     zmp_mode=draw(st.sampled_from(['constrained', 'closed_form'])),
                     landing_correction=draw(st.booleans()),
                     rkg_steps_per_phase=draw(st.sampled_from([20, 100])),
                     max_ground_change=0.06)


# ---------------------------------------------------------------------------------- invariants
#: In a support phase the COM stays this close (horizontally) to the feet's midpoint [m]: far
#: more than any plan that a robot could execute (legs of 0.25 m).
MAX_COM_AWAY_M = 0.5


def check_plan(plan: HopPlan, start: StartState, goal: HopGoal, params: HopParams,
               feet: FootGeometry, far_check: Optional[bool] = None) -> None:
    """Every invariant of a plan (raises AssertionError naming the broken one).

    ``far_check`` (default: in constrained mode; the closed form of eq. 20 puts no bound on the
    ZMP, so neither on the COM): the COM stays within ``MAX_COM_AWAY_M`` of the feet in the
    support phases.
    """
    if plan.params != params:  # auto timing: a longer T1, T2, T, all else as given
        assert params.timing == 'auto' and plan.params.T > params.T
        assert plan.params == dataclasses.replace(params, T1=plan.params.T1,
                                                  T2=plan.params.T2, T=plan.params.T)
    p = params = plan.params
    far_check = p.zmp_mode == 'constrained' if far_check is None else far_check
    g = p.gravity
    assert plan.duration == p.T
    times = np.unique(np.concatenate([np.linspace(0.0, p.T, 41), [p.T1, p.T2, p.T]]))
    for t in times:
        s = plan.sample(float(t))
        for name in ('com_position_in_world', 'com_velocity_in_world',
                     'com_acceleration_in_world', 'transform_left_sole_to_world',
                     'transform_right_sole_to_world', 'support_polygon_in_world'):
            assert np.all(np.isfinite(getattr(s, name))), (name, t)
        assert math.isfinite(s.trunk_yaw)
        assert 0.0 <= s.weight_trunk_attitude <= 1.0 and 0.0 <= s.weight_angular_momentum <= 1.0
        expected = ('takeoff_support' if t <= p.T1 else 'flight' if t < p.T2
                    else 'landing_support')
        assert s.phase == expected, (t, s.phase)
        if s.phase == 'flight':
            assert s.zmp_in_world is None and not s.left_in_contact
            np.testing.assert_allclose(s.com_acceleration_in_world, [0.0, 0.0, -g], atol=1e-9)
            continue
        assert s.zmp_in_world is not None and np.all(np.isfinite(s.zmp_in_world))
        ground = start.ground_height if t <= p.T1 else goal.ground_height
        feet_xy = (0.5 * (s.transform_left_sole_to_world[:2, 3]
                          + s.transform_right_sole_to_world[:2, 3]))
        away = float(np.hypot(*(s.com_position_in_world[:2] - feet_xy)))
        if far_check:
            assert away < MAX_COM_AWAY_M, ('COM far from the feet', t, away)
        assert s.com_position_in_world[2] > ground, ('COM below the ground', t)
        if p.zmp_mode == 'constrained':
            margin = zmp_margin(s.zmp_in_world[:2], s.support_polygon_in_world)
            assert margin >= p.zmp_margin - 1e-8, ('ZMP outside the support polygon', t, margin)
        if p.vertical_mode == 'default' and min(abs(t - p.T1), abs(t - p.T2)) > 1e-9:
            u = s.com_acceleration_in_world[2] + g
            bound = force_lower_bound(np.array([t]), p,
                                      start.com.acceleration_in_world[2] + g)[0]
            assert u >= min(bound, p.fz_margin) - 1e-6, ('pulling on the ground', t, u, bound)
    # continuity of position and velocity at lift-off and landing
    for edge in (p.T1, p.T2):
        a, b = plan.sample(edge - 1e-10), plan.sample(edge + 1e-10)
        scale = 1.0 + float(np.max(np.abs(a.com_position_in_world)))
        assert np.max(np.abs(a.com_position_in_world - b.com_position_in_world)) < 1e-8 * scale
        assert np.max(np.abs(a.com_velocity_in_world - b.com_velocity_in_world)) < 1e-6 * scale
    # boundary conditions: the start state, the feet, the end state
    first = plan.sample(0.0)
    np.testing.assert_allclose(first.com_position_in_world, start.com.position_in_world,
                               atol=1e-9)
    np.testing.assert_allclose(first.com_velocity_in_world, start.com.velocity_in_world,
                               atol=1e-9)
    for sole, foot in ((first.transform_left_sole_to_world, start.left_foot),
                       (first.transform_right_sole_to_world, start.right_foot)):
        np.testing.assert_allclose(sole[:3, 3], foot.position_in_world, atol=1e-12)
    last = plan.sample(p.T)
    for sole, foot in zip((last.transform_left_sole_to_world, last.transform_right_sole_to_world),
                          goal.foot_poses(feet)):
        np.testing.assert_allclose(sole[:3, 3], foot.position_in_world, atol=1e-12)
    desired = goal.landing_midpoint_in_world + goal.com_end_offset
    end = plan.end_state
    assert np.all(np.isfinite(end.position_in_world)) and np.all(np.isfinite(
        end.velocity_in_world))
    np.testing.assert_allclose(end.position_in_world, last.com_position_in_world, atol=1e-12)
    assert end.position_in_world[2] == pytest.approx(goal.ground_height + p.zT, abs=1e-9)
    if p.landing_correction:
        miss = float(np.hypot(*(end.position_in_world[:2] - desired)))
        miss_v = float(np.hypot(*(end.velocity_in_world[:2] - goal.com_end_velocity)))
        if p.zmp_mode == 'constrained':
            assert miss <= p.end_tolerance + 1e-9 and miss_v <= p.end_velocity_tolerance + 1e-9
        elif plan.report.correction_iterations == 1:
            assert miss < 1e-6 and miss_v < 1e-5, (miss, miss_v)
    assert plan.end_start_state.com is end
    settled = plan.sample(p.T + 0.1)
    assert settled.phase == 'settled'
    np.testing.assert_array_equal(settled.com_velocity_in_world, np.zeros(3))
    for value in vars(plan.report).values():
        assert np.all(np.isfinite(np.asarray(value, dtype=float))), plan.report


def plan_or_bcr_error(start, goal, params, feet=FootGeometry()) -> str:
    """Plan under warnings-as-errors: 'plan' (invariants checked) or the BcrError class name."""
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            plan = plan_hop(start, goal, params, feet)
        except BcrError as exn:
            assert str(exn)
            return type(exn).__name__
        check_plan(plan, start, goal, params, feet)
    return 'plan'


# ---------------------------------------------------------------------------------- properties
def test_random_start_states_goals_and_valid_params_give_a_valid_plan_or_a_bcr_error():
    outcomes: Counter = Counter()

    @FUZZ
    @given(st.data())
    def run(data):
        start = data.draw(start_states())
        goal = data.draw(goals_from(start))
        params = in_range_params(data.draw)
        outcomes[plan_or_bcr_error(start, goal, params)] += 1

    run()
    total = sum(outcomes.values())
    assert total == 600
    assert outcomes['plan'] > 0.25 * total, outcomes  # the invariants were checked often
    assert outcomes['InfeasibleGoal'] > 0.1 * total, outcomes  # and the edges were reached
    assert set(outcomes) <= {'plan', 'InfeasibleGoal'}, outcomes


def test_hop_params_in_and_out_of_range_give_a_valid_plan_or_a_bcr_error():
    outcomes: Counter = Counter()

    @settings(FUZZ, max_examples=400)
    @given(param_sets(), st.data())
    def run(changes, data):
        start = data.draw(start_states())
        goal = data.draw(goals_from(start))
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            try:
                params = HopParams(**changes)
            except ConfigError as exn:
                assert str(exn)
                outcomes['ConfigError'] += 1
                return
        outcomes[plan_or_bcr_error(start, goal, params)] += 1

    run()
    assert outcomes['plan'] > 40 and outcomes['ConfigError'] > 40, outcomes


@pytest.mark.parametrize('field', sorted(PARAM_FIELDS))
def test_any_float_in_any_hop_param_is_accepted_or_refused_with_a_config_error(field):
    @settings(FUZZ, max_examples=25)
    @given(WILD)
    def run(value):
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            try:
                params = HopParams(**{field: value})
            except ConfigError as exn:
                assert field in str(exn) or 'T' in str(exn), str(exn)
                return
            assert all(math.isfinite(getattr(params, name)) for name in (
                'T1', 'T2', 'T', 'z1', 'z2', 'zT', 'beta', 'gravity'))
            plan_or_bcr_error(standing_start(), HopGoal(np.array([0.03, 0.0])), params)

    run()


NUMBER_OR_JUNK = st.one_of(WILD, st.none(), st.text(max_size=3), st.lists(WILD, max_size=4),
                           st.booleans())


#: Where a value goes: the error must name this field (and show the bad value).
BUILDERS = {
    'COM position_in_world': (3, lambda v: StartState(ComState(v), FootPose(np.zeros(3)),
                                                      FootPose(np.zeros(3)))),
    'COM velocity_in_world': (3, lambda v: ComState(np.array([0.0, 0.0, 0.26]), v)),
    'foot position_in_world': (3, lambda v: FootPose(v, yaw=0.0)),
    'foot yaw': (None, lambda v: FootPose(np.zeros(3), yaw=v)),
    'goal landing_midpoint_in_world': (2, lambda v: HopGoal(v)),
    'goal yaw': (None, lambda v: HopGoal(np.zeros(2), yaw=v)),
    'goal ground_height': (None, lambda v: HopGoal(np.zeros(2), ground_height=v)),
    'length': (None, lambda v: FootGeometry(length=v)),
    'half_separation': (None, lambda v: FootGeometry(half_separation=v)),
}

#: (value, how the error shows it): never a finite number.
BAD_SCALARS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, None]),
    st.text(alphabet='xyz', min_size=1, max_size=3),
    st.lists(floats(-1.0, 1.0), min_size=2, max_size=4))


@st.composite
def bad_vectors(draw, size: int) -> object:
    """Never ``size`` finite numbers: wrong length, a NaN/inf entry, junk or a ragged list."""
    kind = draw(st.sampled_from(['length', 'non-finite', 'junk', 'ragged']))
    if kind == 'length':
        return draw(st.lists(floats(-1.0, 1.0), max_size=5).filter(lambda v: len(v) != size))
    if kind == 'non-finite':
        values = draw(st.lists(floats(-1.0, 1.0), min_size=size, max_size=size))
        values[draw(st.integers(0, size - 1))] = draw(st.sampled_from([math.nan, math.inf]))
        return values
    if kind == 'junk':
        return draw(st.one_of(st.none(), st.text(alphabet='xyz', min_size=1, max_size=3)))
    return [[0.0, 1.0], [2.0]][:size] + [0.0] * (size - 2)


@settings(FUZZ, max_examples=400)
@given(st.sampled_from(sorted(BUILDERS)), st.data())
def test_malformed_start_states_and_goals_raise_config_errors(where, data):
    size, build = BUILDERS[where]
    if size is not None:
        value = data.draw(bad_vectors(size))
    elif where in ('length', 'half_separation'):   # also: a sole dimension must be > 0
        value = data.draw(st.one_of(BAD_SCALARS, floats(-1.0, 0.0)))
    else:
        value = data.draw(BAD_SCALARS)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        with pytest.raises(ConfigError) as raised:
            build(value)
    message = str(raised.value)
    assert where in message, message
    assert repr(value) in message or str(value) in message, (value, message)


@settings(FUZZ, max_examples=400)
@given(st.lists(NUMBER_OR_JUNK, min_size=1, max_size=4), st.sampled_from(sorted(BUILDERS)))
def test_junk_in_start_states_and_goals_builds_or_raises_a_config_error_naming_the_field(
        values, where):
    size, build = BUILDERS[where]
    value = values if size is not None else values[0]
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            build(value)
        except ConfigError as exn:   # anything else (TypeError, a warning) fails the test
            assert where in str(exn) or 'above the ground' in str(exn), str(exn)


def test_hop_sequences_chain_from_a_moving_end_state_or_raise_a_bcr_error():
    outcomes: Counter = Counter()

    @settings(FUZZ, max_examples=120)
    @given(st.data())
    def run(data):
        start = data.draw(start_states())
        params = in_range_params(data.draw)
        goals = []
        state = start
        for _ in range(data.draw(st.integers(2, 4))):
            goals.append(data.draw(goals_from(state, wide=False)))
            mid = goals[-1]
            left, right = mid.foot_poses(FootGeometry())
            state = StartState(ComState(np.array([*mid.landing_midpoint_in_world,
                                                  mid.ground_height + params.zT])), left, right)
        with warnings.catch_warnings():
            warnings.simplefilter('error')
            try:
                plans = plan_sequence(start, goals, params)
            except BcrError:
                outcomes['error'] += 1
                return
        previous = start
        for plan, goal in zip(plans, goals):
            assert plan.start is previous
            check_plan(plan, previous, goal, params, FootGeometry())
            previous = plan.end_start_state
        outcomes['plans'] += 1

    run()
    assert outcomes['plans'] > 10, outcomes


@FUZZ
@given(st.one_of(WILD, st.none(), st.text(max_size=2)), st.booleans())
def test_sampling_at_any_time_gives_a_finite_sample_or_a_config_error(t, standing):
    start = standing_start()
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            if standing:
                sample = standing_sample(start, t)
            else:
                sample = PLAN.sample(t)
        except ConfigError as exn:
            assert 'sample time' in str(exn)
            return
    assert float(t) >= 0.0 and math.isfinite(float(t))
    assert np.all(np.isfinite(sample.com_position_in_world))


PLAN = plan_hop(standing_start(), HopGoal(np.array([0.05, 0.0])))


def test_plans_of_rejected_inputs_name_the_condition():
    with pytest.raises(InfeasibleGoal) as info:
        plan_hop(standing_start(), HopGoal(np.array([0.5, 0.0])))
    assert info.value.condition == 'max_hop_distance' and info.value.amount > 0.0


@settings(FUZZ, max_examples=300)
@given(st.data())
def test_every_value_the_ros_parameter_ranges_allow_gives_a_plan_or_a_bcr_error(data):
    """What a running node can be set to (ROS ranges, then HopParams validation)."""
    from bcr_hop_planner.ros.params import HOP_SPECS
    changes = {}
    for spec in data.draw(st.lists(st.sampled_from(HOP_SPECS), max_size=5,
                                             unique_by=lambda spec: spec.name)):
        name = spec.name.split('.', 1)[1]
        if spec.choices:
            changes[name] = data.draw(st.sampled_from(spec.choices))
        elif isinstance(spec.default, bool):
            changes[name] = data.draw(st.booleans())
        elif isinstance(spec.default, int) and spec.low is not None:
            changes[name] = data.draw(st.integers(int(spec.low), min(int(spec.high), 200)))
        elif spec.low is not None:
            changes[name] = data.draw(floats(spec.low, spec.high))
        elif isinstance(spec.default, float):
            changes[name] = data.draw(floats(-1.0, 1.0))
    start = data.draw(start_states())
    goal = data.draw(goals_from(start))
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        try:
            params = HopParams(**changes)
        except ConfigError:
            return
    plan_or_bcr_error(start, goal, params)

