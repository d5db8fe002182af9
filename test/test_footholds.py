"""Measured footholds: the shift's math, and hops planned from measured soles in the controller."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcr_hop_planner.control import footholds as footholds_module
from bcr_hop_planner.control.controller import ControllerSettings, HopController
from bcr_hop_planner.control.footholds import (fade, fit_foothold_shift, FootholdPlan,
                                               FootholdShift, plan_from_inputs, plan_inputs)
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal, HopParams,
                                             StartState, standing_start)
from bcr_hop_planner.planning.sample import PlanSample, sole_transform
from bcr_hop_planner.robot.model import default_robot

RATE_HZ = 100.0
DT = 1.0 / RATE_HZ
START = standing_start(FootGeometry())
REFERENCE_SOLES = (START.left_foot, START.right_foot)


def moved_soles(dx: float, dy: float, dyaw: float, spread: float = 0.0,
                pivot=(0.0, 0.0)) -> tuple[FootPose, FootPose]:
    """The reference soles turned by dyaw about pivot, moved by (dx, dy), spread apart in y."""
    c, s = math.cos(dyaw), math.sin(dyaw)
    out = []
    for sole, sign in zip(REFERENCE_SOLES, (1.0, -1.0)):
        x, y = sole.position_in_world[:2] - pivot
        out.append(FootPose([c * x - s * y + pivot[0] + dx,
                             s * x + c * y + pivot[1] + dy + sign * spread, 0.0],
                            sole.yaw + dyaw))
    return out[0], out[1]


def yaw_of(transform: np.ndarray) -> float:
    return math.atan2(transform[1, 0], transform[0, 0])


def test_the_fade_is_one_then_zero_with_its_derivatives():
    tau = 0.2
    assert fade(0.0, tau) == (1.0, 0.0, 0.0) and fade(tau, tau) == (0.0, 0.0, 0.0)
    h = 1e-6
    for t in np.linspace(0.01, 0.19, 7):
        s_minus, s0, s_plus = fade(t - h, tau), fade(t, tau), fade(t + h, tau)
        assert s0[1] == pytest.approx((s_plus[0] - s_minus[0]) / (2 * h), abs=1e-6)
        assert s0[2] == pytest.approx((s_plus[1] - s_minus[1]) / (2 * h), abs=1e-4)


def test_the_shift_maps_the_measured_soles_onto_the_reference_ones_exactly():
    rng = np.random.default_rng(42)
    for _ in range(20):
        dx, dy, spread = rng.uniform(-0.005, 0.005, 3)
        dyaw = rng.uniform(-0.05, 0.05)
        measured = moved_soles(dx, dy, dyaw, spread, pivot=rng.uniform(-0.1, 0.1, 2))
        shift = fit_foothold_shift(REFERENCE_SOLES, measured)
        sample = PlanSample(0.0, 'takeoff_support', np.array([0.0, 0.0, 0.26]), np.zeros(3),
                            np.zeros(3), np.zeros(3),
                            sole_transform(measured[0].position_in_world, measured[0].yaw),
                            sole_transform(measured[1].position_in_world, measured[1].yaw),
                            True, True, 0.0, 1.0, 0.0, np.zeros((0, 2)))
        published = shift.apply(sample, (1.0, 0.0, 0.0))
        for sole, transform in zip(REFERENCE_SOLES, (published.transform_left_sole_to_world,
                                                     published.transform_right_sole_to_world)):
            np.testing.assert_allclose(transform[:3, 3], sole.position_in_world, atol=1e-15)
            assert yaw_of(transform) == pytest.approx(sole.yaw, abs=1e-14)
        # without a spread the difference is rigid: nothing is left to the soles themselves
        rigid = fit_foothold_shift(REFERENCE_SOLES, moved_soles(dx, dy, dyaw))
        np.testing.assert_allclose(rigid.left_residual, 0.0, atol=1e-15)
        np.testing.assert_allclose(rigid.right_residual, 0.0, atol=1e-15)
    assert fit_foothold_shift(REFERENCE_SOLES, REFERENCE_SOLES) is None


def test_the_published_com_velocity_and_acceleration_are_those_of_its_position():
    """A COM moving on a known cubic, shifted and faded: v and a match finite differences."""
    shift = fit_foothold_shift(REFERENCE_SOLES, moved_soles(0.003, -0.002, 0.02, 0.001))
    tau = 0.2

    def published(t: float) -> PlanSample:
        p = np.array([0.01 + 0.1 * t + 0.5 * t ** 3, -0.02 * t ** 2, 0.26 + 0.01 * t])
        v = np.array([0.1 + 1.5 * t ** 2, -0.04 * t, 0.01])
        a = np.array([3.0 * t, -0.04, 0.0])
        left, right = REFERENCE_SOLES
        sample = PlanSample(t, 'takeoff_support', p, v, a, np.array([p[0], p[1], 0.0]),
                            sole_transform(left.position_in_world, left.yaw),
                            sole_transform(right.position_in_world, right.yaw), True, True,
                            0.0, 1.0, 0.0, np.zeros((0, 2)))
        return shift.apply(sample, fade(t, tau))

    h = 1e-6
    for t in np.linspace(0.005, 0.195, 12):
        before, now, after = published(t - h), published(t), published(t + h)
        velocity = (after.com_position_in_world - before.com_position_in_world) / (2 * h)
        acceleration = (after.com_velocity_in_world - before.com_velocity_in_world) / (2 * h)
        np.testing.assert_allclose(now.com_velocity_in_world, velocity, atol=1e-7)
        np.testing.assert_allclose(now.com_acceleration_in_world, acceleration, atol=1e-5)


def test_a_plan_from_measured_soles_starts_on_the_reference_and_is_the_plans_from_lift_off():
    measured = moved_soles(0.003, -0.002, 0.015, 0.0008)
    shift = fit_foothold_shift(REFERENCE_SOLES, measured)
    reference = ComState(START.com.position_in_world, np.array([0.01, 0.0, 0.0]))
    carried = shift.to_plan_frame(reference)
    estimate = ComState(carried.position_in_world + [0.0004, -0.0003, 0.0],
                        carried.velocity_in_world)
    start = StartState(estimate, *measured)
    plan = plan_from_inputs(start, HopGoal(np.array([0.04, 0.0])), HopParams(), FootGeometry(),
                            carried, shift)
    assert isinstance(plan, FootholdPlan) and plan.plan.reference_blend is not None
    first = plan.sample(0.0)
    np.testing.assert_allclose(first.com_position_in_world, reference.position_in_world,
                               atol=1e-12)
    np.testing.assert_allclose(first.com_velocity_in_world, reference.velocity_in_world,
                               atol=1e-12)
    for sole, transform in zip(REFERENCE_SOLES, (first.transform_left_sole_to_world,
                                                 first.transform_right_sole_to_world)):
        np.testing.assert_allclose(transform[:3, 3], sole.position_in_world, atol=1e-12)
        assert yaw_of(transform) == pytest.approx(sole.yaw, abs=1e-12)
    for t in (plan.params.T1, 0.5 * (plan.params.T1 + plan.params.T2), plan.duration - 0.01):
        inner, outer = plan.plan.sample(t), plan.sample(t)
        np.testing.assert_array_equal(outer.com_position_in_world, inner.com_position_in_world)
        np.testing.assert_array_equal(outer.transform_left_sole_to_world,
                                      inner.transform_left_sole_to_world)
    # the swing leaves from the measured soles: at lift-off they are there
    lift_off = plan.sample(plan.params.T1)
    np.testing.assert_allclose(lift_off.transform_right_sole_to_world[:3, 3],
                               measured[1].position_in_world, atol=1e-12)
    assert plan.end_start_state is plan.plan.end_start_state
    # the lookahead process re-plans from the inputs: the same samples, bit for bit
    again = plan_from_inputs(*plan_inputs(plan))
    for t in np.linspace(0.0, plan.duration, 9):
        np.testing.assert_array_equal(again.sample(t).transform_left_sole_to_world,
                                      plan.sample(t).transform_left_sole_to_world)
        np.testing.assert_array_equal(again.sample(t).com_position_in_world,
                                      plan.sample(t).com_position_in_world)


def test_a_shift_with_a_nan_is_refused():
    with pytest.raises(ConfigError, match='translation_xy'):
        FootholdShift(np.zeros(2), [np.nan, 0.0], 0.0, np.zeros(3), np.zeros(3))
    with pytest.raises(ConfigError, match='yaw'):
        FootholdShift(np.zeros(2), np.zeros(2), math.inf, np.zeros(3), np.zeros(3))


# ---- through the controller ---------------------------------------------------------------
@pytest.fixture(scope='module')
def robot():
    return default_robot()


def hop_through(robot, shift_xy=(0.0, 0.0), shift_yaw=0.0, feet=True, blend=True,
                monkeypatch=None, spread=0.0) -> tuple[HopController, list]:
    """One hop, then a second one whose take-off soles are measured rigidly moved.

    The COM estimate moves with the soles (the whole robot stands elsewhere, same posture);
    ``spread`` [m] moves the right sole further to the right (a change of posture).
    """
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ))
    if not blend:
        monkeypatch.setattr('bcr_hop_planner.control.sequencer.plan_from_inputs',
                            lambda *inputs: footholds_module.plan_from_inputs(*inputs[:5]))
    controller.push_goals([HopGoal(np.array([0.04, 0.0])), HopGoal(np.array([0.08, 0.0]))])
    outs = []
    per_hop = int(round(HopParams().T / DT))
    c, s = math.cos(shift_yaw), math.sin(shift_yaw)
    pivot = np.array([0.04, 0.0])
    for k in range(2 * per_hop + 5):
        if k >= per_hop - 3 and outs:  # the first hop has landed: measure soles and COM
            sample = outs[-1].sample
            for side, transform in (('left', sample.transform_left_sole_to_world),
                                    ('right', sample.transform_right_sole_to_world)):
                xy = transform[:2, 3] - pivot
                moved = [c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]] + pivot + shift_xy
                if side == 'right':
                    moved = moved + spread * np.array([s, -c])
                if feet and k < per_hop + 2:
                    controller.push_foot_pose(side, FootPose([*moved, 0.0],
                                                             yaw_of(transform) + shift_yaw),
                                              k * DT)
            if k < per_hop + 2:
                com = sample.com_position_in_world
                xy = com[:2] - pivot
                moved = [c * xy[0] - s * xy[1], s * xy[0] + c * xy[1]] + pivot + shift_xy
                controller.push_com_estimate(ComState([*moved, com[2]],
                                                      sample.com_velocity_in_world), k * DT)
        outs.append(controller.step(k * DT))
    return controller, outs


def second_start(outs) -> int:
    starts = [k for k, out in enumerate(outs) if out.new_plan]
    assert len(starts) == 2, starts
    return starts[1]


def test_a_hop_is_planned_from_the_measured_take_off_soles_and_lands_on_the_goal(robot):
    controller, outs = hop_through(robot, (0.003, -0.002), 0.01)
    k = second_start(outs)
    out = outs[k]
    assert out.footholds_from == 'measured' and out.planned_from == 'estimate'
    assert outs[k - 1].footholds_from == 'reference'  # the first hop: none measured yet
    planned = outs[k].plan.start
    expected = outs[k - 1].sample.transform_left_sole_to_world[:2, 3]  # the reference sole...
    assert np.linalg.norm(planned.left_foot.position_in_world[:2] - expected) > 0.002  # moved
    # ...and where the plan lands is the goal, in the world, whatever the take-off soles
    landing = outs[k].plan.end_feet
    midpoint = 0.5 * (landing[0].position_in_world + landing[1].position_in_world)
    np.testing.assert_allclose(midpoint[:2], [0.08, 0.0], atol=1e-12)
    assert out.foot_pose_state == 'fresh' and controller.foot_poses_rejected == 0


def test_the_published_motion_is_continuous_where_the_soles_switch_to_the_measured_ones(
        robot, monkeypatch):
    """Sole targets and posture do not step; planning from them without the shift would."""
    _, still = hop_through(robot, feet=False)
    k = second_start(still)

    def around_the_switch(outs):
        """Largest sole target step per tick [m]; joint and base accelerations [rad/s^2, m/s^2]."""
        assert second_start(outs) == k
        window = outs[k - 3:k + 4]
        soles = np.array([np.concatenate([out.sample.transform_left_sole_to_world[:3, 3],
                                          out.sample.transform_right_sole_to_world[:3, 3]])
                          for out in window])
        q = np.array([out.q for out in window])
        return (np.max(np.abs(np.diff(soles, axis=0))), np.diff(q[:, 7:], 2, axis=0) / DT ** 2,
                np.max(np.abs(np.diff(q[:, :3], 2, axis=0))) / DT ** 2)

    _, still_joints, still_base = around_the_switch(still)
    for spread in (0.0, 0.001):  # rigid; then the right sole 1 mm further out (a new posture)
        _, moved = hop_through(robot, (0.003, -0.002), 0.01, spread=spread)
        sole_step, joints, base = around_the_switch(moved)
        assert sole_step < 1e-4  # [m] per tick (3.6 mm faded out over T1 = 0.2 s)
        assert np.max(np.abs(joints - still_joints)) < 8.0  # measured 3.5-3.6 rad/s^2
        assert base < still_base + 1.0  # [m/s^2]: the frame moves smoothly
    # planned from the measured soles without the shift, the targets and the posture step
    _, stepped = hop_through(robot, (0.003, -0.002), 0.01, blend=False,
                             monkeypatch=monkeypatch, spread=0.001)
    sole_step, joints, base = around_the_switch(stepped)
    assert sole_step > 0.003 and base > still_base + 20.0
    assert np.max(np.abs(joints - still_joints)) > 16.0  # measured 24 rad/s^2


# ---- the intake ---------------------------------------------------------------------------
def intake_with(settings=ControllerSettings(RATE_HZ, foot_pose_timeout_s=0.05)):
    from bcr_hop_planner.control.intake import GoalIntake
    return GoalIntake(settings)


SOLE_REFERENCES = {'left': START.left_foot.position_in_world,
                   'right': START.right_foot.position_in_world}


def test_measured_sole_poses_are_timed_fresh_while_both_are_young_then_stale():
    intake = intake_with()
    left, right = moved_soles(0.002, 0.0, 0.0)
    intake.push_foot_pose('left', left, 0.10)
    intake.take_due(0.09, START.com.position_in_world, 0, [], SOLE_REFERENCES)
    assert intake.foot_pose_state(0.09) == 'none'  # stamped ahead: not taken in yet
    intake.take_due(0.10, START.com.position_in_world, 0, [], SOLE_REFERENCES)
    assert intake.foot_pose_state(0.10) == 'none' and intake.fresh_foot_poses(0.10) is None
    intake.push_foot_pose('right', right, 0.12)
    intake.take_due(0.12, START.com.position_in_world, 0, [], SOLE_REFERENCES)
    assert intake.foot_pose_state(0.12) == 'fresh'
    assert intake.fresh_foot_poses(0.12) == (left, right)
    assert intake.foot_pose_state(0.16) == 'stale'  # the left one is 60 ms old (> 50 ms)
    assert intake.fresh_foot_poses(0.16) is None


def test_an_implausible_sole_pose_is_ignored_counted_and_reported():
    intake = intake_with()
    far = FootPose(START.left_foot.position_in_world + [0.06, 0.0, 0.0])
    intake.push_foot_pose('left', far, None)
    intake.take_due(0.0, START.com.position_in_world, 0, [], SOLE_REFERENCES)
    assert intake.foot_poses['left'] is None and intake.foot_poses_rejected == 1
    assert 'left foot pose ignored: 0.060 m from the sole reference' in \
        intake.take_estimate_error()
    near = FootPose(START.left_foot.position_in_world + [0.049, 0.0, 0.0])
    intake.push_foot_pose('left', near, None)
    intake.take_due(0.01, START.com.position_in_world, 0, [], SOLE_REFERENCES)
    assert intake.foot_poses['left'] is near and intake.foot_poses_rejected == 1


def test_bad_sole_pose_inputs_raise_config_errors():
    intake = intake_with()
    with pytest.raises(ConfigError, match="'left' or 'right'"):
        intake.push_foot_pose('middle', START.left_foot, None)
    with pytest.raises(ConfigError, match='FootPose'):
        intake.push_foot_pose('left', (0.0, 0.0, 0.0), None)
    with pytest.raises(ConfigError, match='foot_pose_timeout_s'):
        ControllerSettings(RATE_HZ, foot_pose_timeout_s=0.0)
    with pytest.raises(ConfigError, match='foot_pose_max_deviation_m'):
        ControllerSettings(RATE_HZ, foot_pose_max_deviation_m=math.nan)


def test_a_cancel_drops_the_goals_but_keeps_the_sole_poses_waiting():
    intake = intake_with()
    intake.push_goals([HopGoal(np.array([0.04, 0.0]))], 0.5, 0.0, 0)
    intake.push_foot_pose('left', START.left_foot, 0.5)
    assert intake.drop_goals() == 1
    assert [item.kind for item in intake.inputs] == ['foot']


def test_soles_measured_in_the_air_at_the_launch_are_not_used(robot):
    """plan_ahead_s reaching into the flight: the soles measured then are no footholds."""
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ, plan_ahead_s=0.25))
    controller.push_goals([HopGoal(np.array([0.04, 0.0])), HopGoal(np.array([0.08, 0.0]))])
    outs = []
    for k in range(90):
        for side, sole in zip(('left', 'right'), REFERENCE_SOLES):
            controller.push_foot_pose(side, sole, k * DT)
        outs.append(controller.step(k * DT))
    starts = [k for k, out in enumerate(outs) if out.new_plan]
    assert outs[starts[0]].footholds_from == 'measured'  # launched standing
    assert outs[starts[1]].footholds_from == 'reference'  # launched 0.25 s before the end
    assert any('measured soles not used: the hop in flight is in its flight phase' in out.error
               for out in outs)


def test_the_lookahead_process_replans_hops_from_measured_soles_bit_identically(robot):
    """The node's lookahead child re-plans each hop from its inputs, the foothold shift
    included: the outputs are bit-identical to computing every tick in place."""

    from nodeproc import lookahead_feeder, wait_for_lookahead
    from test_controller import _tick_fingerprint

    from bcr_hop_planner.control.lookahead import LookaheadProcess

    def scenario(controller, feed=None):
        controller.push_goals([HopGoal(np.array([0.04, 0.0])), HopGoal(np.array([0.08, 0.01])),
                               HopGoal(np.array([0.08, 0.01]), yaw=0.2)])
        outs = []
        for k in range(170):
            if outs:  # the soles measured 1.5 mm off the sole targets, turned by 5 mrad
                sample = outs[-1].sample
                for side, transform in (('left', sample.transform_left_sole_to_world),
                                        ('right', sample.transform_right_sole_to_world)):
                    controller.push_foot_pose(side, FootPose(
                        transform[:3, 3] + [0.0015, -0.001, 0.0], yaw_of(transform) + 0.005),
                        k * DT)
                controller.push_com_estimate(ComState(
                    sample.com_position_in_world + [0.0015, -0.001, 0.0],
                    sample.com_velocity_in_world), k * DT)
            outs.append(controller.step(k * DT))
            if feed is not None:
                feed(controller, k)
        assert sum(out.new_plan for out in outs) == 3
        assert all(out.footholds_from == 'measured' for out in outs[60:])
        assert all(isinstance(out.plan, FootholdPlan) for out in outs[60:] if out.plan)
        return outs

    process = LookaheadProcess(HopController(robot)._ik_weights)
    wait_for_lookahead(process)

    feed = lookahead_feeder(process, DT)

    settings = ControllerSettings(RATE_HZ, plan_ahead_s=0.05)
    try:
        plain = scenario(HopController(robot, settings=settings))
        ahead_controller = HopController(robot, settings=settings)
        ahead = scenario(ahead_controller, feed)
    finally:
        process.close()
    assert [_tick_fingerprint(out) for out in ahead] == [_tick_fingerprint(out) for out in plain]
    assert ahead_controller.lookahead_hits > 0.5 * len(ahead), ahead_controller.lookahead_hits


def test_the_shift_is_small_across_the_yaw_wrap_at_pi():
    start = standing_start(FootGeometry(), 0.26, (0.3, -0.2), math.pi - 0.002)
    reference = (start.left_foot, start.right_foot)
    measured = tuple(FootPose(sole.position_in_world + [0.001, 0.002, 0.0],
                              sole.yaw + 0.004 - 2.0 * math.pi) for sole in reference)
    shift = fit_foothold_shift(reference, measured)
    assert shift.yaw == pytest.approx(-0.004, abs=1e-12)
    assert np.max(np.abs(shift.left_residual)) < 1e-3  # no 2 pi anywhere
    carried = shift.to_plan_frame(start.com)
    assert np.linalg.norm(carried.position_in_world - start.com.position_in_world) < 0.003


def test_without_a_com_estimate_the_hop_starts_from_the_reference_carried_with_the_soles(
        robot):
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ))
    measured = moved_soles(0.002, 0.001, 0.01)
    for side, sole in zip(('left', 'right'), measured):
        controller.push_foot_pose(side, sole, 0.0)
    idle = controller.step(0.0)
    controller.push_goal(HopGoal(np.array([0.04, 0.0])))
    out = controller.step(DT)
    assert out.new_plan and out.planned_from == 'reference'
    assert out.footholds_from == 'measured'
    plan = out.plan
    assert plan.plan.reference is None  # the start is the carried reference itself
    np.testing.assert_allclose(plan.start.com.position_in_world,
                               plan.shift.to_plan_frame(controller.reference_state.com)
                               .position_in_world, atol=1e-15)
    # published: exactly where the standing hold was
    np.testing.assert_allclose(out.sample.com_position_in_world,
                               idle.sample.com_position_in_world, atol=1e-12)
    np.testing.assert_allclose(out.sample.transform_left_sole_to_world,
                               idle.sample.transform_left_sole_to_world, atol=1e-12)
