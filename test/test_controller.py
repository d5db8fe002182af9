"""HopController: queue, sequencing, replanning from the COM estimate, cancel, never raising."""

from __future__ import annotations

import math

from nodeproc import lookahead_feeder, wait_for_lookahead
import numpy as np
import pytest

from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams, standing_start
from bcr_hop_planner.control.controller import (
    compute_lookahead, ControllerSettings, HopController, zmp_margin,
)
from bcr_hop_planner.planning.polylines import plan_polylines
from bcr_hop_planner.exceptions import ConfigError, IkError
from bcr_hop_planner.robot.ik import IkWeights, WeightedIk
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.safety import OutputLimiter

RATE_HZ = 100.0  # coarse ticks keep the suite fast; the node runs the same code at 500-1000 Hz
DT = 1.0 / RATE_HZ


@pytest.fixture(scope='module')
def robot():
    return default_robot()


def make(robot, **settings) -> HopController:
    return HopController(robot, settings=ControllerSettings(RATE_HZ, **settings))


def goal(x: float, y: float = 0.0, yaw: float = 0.0) -> HopGoal:
    return HopGoal(np.array([x, y]), yaw=yaw)


def run(controller: HopController, ticks: int, k0: int = 0) -> list:
    return [controller.step((k0 + k) * DT) for k in range(ticks)]


def test_idle_holds_a_standing_posture_and_publishes_every_joint(robot):
    controller = make(robot)
    outs = run(controller, 5)
    for out in outs:
        assert out.mode == 'idle' and out.phase == 'settled' and out.error == ''
        assert out.joint_names == robot.joint_names
        assert out.joint_positions.shape == (len(robot.joint_names),)
        assert np.all(np.isfinite(out.q))
        np.testing.assert_allclose(out.sample.com_position_in_world, [0.0, 0.0, 0.26])
    np.testing.assert_allclose(outs[-1].q, outs[-2].q, atol=1e-9)
    np.testing.assert_allclose(outs[-1].joint_velocities, 0.0, atol=1e-6)


def test_hops_run_back_to_back_and_the_com_reaches_the_last_goal(robot):
    controller = make(robot)
    controller.push_goals([goal(0.04), goal(0.08), goal(0.12)])
    outs = run(controller, 170)
    starts = [k for k, out in enumerate(outs) if out.new_plan]
    per_hop = int(round(HopParams().T / DT))
    assert starts == [0, per_hop, 2 * per_hop]  # no idle tick between hops
    assert all(out.mode == 'hopping' for out in outs[:3 * per_hop])
    assert outs[-1].mode == 'idle' and controller.hops_completed == 3
    np.testing.assert_allclose(outs[-1].sample.com_position_in_world[:2], [0.12, 0.0],
                               atol=2e-3)
    # the reference never jumps, even across hop boundaries (ballistic speeds < 2 m/s)
    com = np.array([out.sample.com_position_in_world for out in outs])
    assert np.max(np.linalg.norm(np.diff(com, axis=0), axis=1)) < 2.0 * DT
    assert all(out.error == '' for out in outs)


def test_at_500_hz_a_hop_lasts_exactly_its_ticks(robot):
    controller = HopController(robot, settings=ControllerSettings(500.0))
    controller.push_goals([goal(0.03), goal(0.06)])
    starts = [k for k in range(260) if controller.step(k * 0.002).new_plan]
    assert starts == [0, 250]


def test_overflow_rejects_the_newest_goals_and_counts_them(robot):
    controller = make(robot, goal_queue_size=2)
    controller.push_goals([goal(0.02), goal(0.04), goal(0.06), goal(0.08)])
    out = controller.step(0.0)
    assert controller.rejection_counts['queue_full'] == 2
    assert [r.reason for r in out.rejections] == ['queue_full', 'queue_full']
    assert 'goal_queue_size=2' in out.rejections[0].message
    # the two oldest were kept, in order: one is in flight, one is queued
    assert out.plan.goal.landing_midpoint_in_world[0] == pytest.approx(0.02)
    assert controller.queue_length == 1


def test_an_infeasible_goal_is_rejected_with_its_reason_and_the_queue_goes_on(robot):
    controller = make(robot)
    controller.push_goals([goal(1.5), goal(0.03)])
    first = controller.step(0.0)
    assert first.mode == 'idle' and controller.rejection_counts['infeasible'] == 1
    assert first.rejections[0].reason == 'infeasible' and first.rejections[0].message
    assert first.rejections[0].goal.landing_midpoint_in_world[0] == 1.5
    second = controller.step(DT)
    assert second.new_plan and second.plan.goal.landing_midpoint_in_world[0] == 0.03


def test_each_hop_is_planned_from_the_fresh_com_estimate_position_and_velocity(robot):
    controller = make(robot, com_state_timeout_s=0.05)
    estimate = ComState(np.array([0.004, -0.003, 0.262]), np.array([0.05, -0.02, 0.01]))
    controller.push_com_estimate(estimate, stamp_s=0.0)
    controller.push_goal(goal(0.05))
    out = controller.step(0.0)
    assert out.planned_from == 'estimate' and out.com_estimate_state == 'fresh'
    np.testing.assert_array_equal(out.plan.start.com.position_in_world,
                                  estimate.position_in_world)
    np.testing.assert_array_equal(out.plan.start.com.velocity_in_world,
                                  estimate.velocity_in_world)


def test_a_stale_estimate_falls_back_to_the_reference_state_and_says_so(robot):
    controller = make(robot, com_state_timeout_s=0.05)
    controller.push_com_estimate(ComState(np.array([0.01, 0.0, 0.26])), stamp_s=0.0)
    run(controller, 10)  # 0.09 s later the estimate is stale
    controller.push_goal(goal(0.05))
    out = controller.step(10 * DT)
    assert out.com_estimate_state == 'stale' and out.planned_from == 'reference'
    np.testing.assert_array_equal(out.plan.start.com.position_in_world,
                                  controller.reference_state.com.position_in_world)


def test_inputs_take_effect_at_the_first_tick_at_or_after_their_stamp(robot):
    controller = make(robot)
    controller.push_goal(goal(0.03), stamp_s=0.05)
    outs = run(controller, 8)
    assert [out.new_plan for out in outs].index(True) == 5


def test_parameters_apply_from_the_next_hop_only(robot):
    controller = make(robot)
    controller.push_goals([goal(0.03), goal(0.06)])
    first = controller.step(0.0)
    slower = HopParams(T1=0.25, T2=0.35, T=0.6)
    controller.set_params(slower)
    outs = run(controller, 60, k0=1)
    assert first.plan.params == HopParams()
    second = next(out for out in outs if out.new_plan)
    assert second.plan.params == slower
    with pytest.raises(ConfigError):
        controller.set_params({'T1': 0.2})


def test_cancel_drops_the_queue_finishes_the_hop_in_flight_and_settles(robot):
    controller = make(robot)
    controller.push_goals([goal(0.03), goal(0.06), goal(0.09)])
    controller.step(0.0)
    controller.push_goal(goal(0.12), stamp_s=10.0)  # not taken in yet: dropped too
    assert controller.cancel() == 3
    outs = run(controller, 70, k0=1)
    assert controller.hops_completed == 1 and controller.queue_length == 0
    assert outs[-1].mode == 'idle' and not controller.busy
    np.testing.assert_allclose(outs[-1].sample.com_position_in_world[:2], [0.03, 0.0],
                               atol=2e-3)


class FailingIk:
    """A plain test double: the IK raises on every call."""

    def solve(self, q_prev, sample, dt, joint_velocity_prev=None):
        raise IkError('unreachable target (test double)')


def test_an_implausible_com_estimate_is_ignored_counted_and_reported(robot):
    controller = make(robot)
    controller.push_com_estimate(ComState(np.array([0.001, 0.0, 0.26])), stamp_s=0.0)
    controller.step(0.0)
    controller.push_com_estimate(ComState(np.array([1.0, 0.0, 0.26])), stamp_s=DT)
    controller.push_goal(goal(0.03))
    out = controller.step(DT)
    assert controller.com_estimates_rejected == 1 and 'COM estimate ignored' in out.error
    assert out.new_plan and out.planned_from == 'estimate'  # the previous, plausible one
    np.testing.assert_array_equal(out.plan.start.com.position_in_world, [0.001, 0.0, 0.26])


def test_goals_stamped_ahead_count_against_the_queue_and_estimates_are_bounded(robot):
    controller = make(robot, goal_queue_size=3)
    for k in range(10):
        controller.push_goal(goal(0.03), stamp_s=5.0)
        controller.push_com_estimate(ComState(np.array([0.0, 0.0, 0.26 + 1e-4 * k])),
                                     stamp_s=5.0)
    assert controller.pending_goals == 3 and len(controller._inputs) == 4  # one estimate
    for k in range(100):  # distinct stamps all wait, up to a bound
        controller.push_com_estimate(ComState(np.array([0.0, 0.0, 0.26])), stamp_s=6.0 + k)
    assert sum(item.kind == 'com' for item in controller._inputs) == 64
    assert controller.com_estimates_rejected == 100 - 63
    out = controller.step(0.0)
    assert [r.reason for r in out.rejections] == ['queue_full'] * 7
    assert controller.rejection_counts['queue_full'] == 7
    out = controller.step(5.0)
    assert out.new_plan and controller.queue_length == 2 and controller.pending_goals == 0
    np.testing.assert_allclose(out.plan.start.com.position_in_world, [0.0, 0.0, 0.2609])


def test_step_never_raises_and_holds_the_last_safe_posture(robot):
    controller = make(robot)
    good = controller.step(0.0)
    for bad_time in (float('nan'), -1.0):
        out = controller.step(bad_time)
        assert out.mode == 'fault' and 'tick time' in out.error
        np.testing.assert_array_equal(out.q, good.q)
    controller._ik = FailingIk()
    out = controller.step(DT)
    assert out.mode == 'fault' and 'unreachable target' in out.error
    np.testing.assert_array_equal(out.q, good.q)
    np.testing.assert_array_equal(out.v, 0.0)


def test_a_com_estimate_below_the_ground_is_reported_and_the_hop_uses_the_reference(robot):
    controller = make(robot, com_state_max_deviation_m=1.0)
    controller.push_com_estimate(ComState(np.array([0.0, 0.0, -0.5])), stamp_s=0.0)
    controller.push_goal(goal(0.03))
    out = controller.step(0.0)
    assert out.new_plan and out.planned_from == 'reference'
    assert 'COM estimate unusable' in out.error


def test_same_inputs_give_bit_identical_outputs(robot):
    rng = np.random.default_rng(7)
    goals = [goal(*rng.uniform([-0.05, -0.04], [0.08, 0.04])) for _ in range(2)]
    estimate = ComState(np.array([0.002, 0.001, 0.26]), np.array([0.01, 0.0, 0.0]))
    outputs = []
    for _ in range(2):
        controller = make(robot)
        controller.push_goals(goals, stamp_s=0.02)
        controller.push_com_estimate(estimate, stamp_s=0.01)
        outputs.append([controller.step(k * DT) for k in range(60)])
    for a, b in zip(*outputs):
        assert a.q.tobytes() == b.q.tobytes() and a.v.tobytes() == b.v.tobytes()


def test_random_feasible_sequences_keep_the_zmp_inside_the_support_polygon(robot):
    rng = np.random.default_rng(42)
    for _ in range(3):
        controller = make(robot)
        position = np.zeros(2)
        goals = []
        for _ in range(2):
            position = position + rng.uniform([-0.06, -0.04], [0.08, 0.04])
            goals.append(HopGoal(position.copy(), yaw=float(rng.uniform(-0.2, 0.2))))
        controller.push_goals(goals)
        outs = run(controller, 110)
        assert sum(controller.rejection_counts.values()) == 0
        margins = [out.zmp_margin_m for out in outs if not math.isnan(out.zmp_margin_m)]
        assert margins and min(margins) > -1e-6
        np.testing.assert_allclose(outs[-1].sample.com_position_in_world[:2], position,
                                   atol=3e-3)


def test_zmp_margin_is_the_signed_distance_to_the_nearest_edge():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    rng = np.random.default_rng(3)
    for point in rng.uniform(-0.5, 1.5, size=(50, 2)):
        inside = bool(np.all((point >= 0.0) & (point <= 1.0)))
        margin = zmp_margin(point, square)
        if inside:
            assert margin == pytest.approx(min(point[0], point[1], 1 - point[0], 1 - point[1]))
        else:
            assert margin < 0.0
    assert math.isnan(zmp_margin(None, square))
    assert math.isnan(zmp_margin(np.zeros(2), np.zeros((0, 2))))


def test_plan_polylines_sample_the_whole_hop(robot):
    controller = make(robot)
    controller.push_goal(goal(0.05))
    plan = controller.step(0.0).plan
    com, zmp = plan_polylines(plan, 20)
    assert com.shape == (20, 3) and 0 < zmp.shape[0] < 20  # no ZMP in flight
    np.testing.assert_allclose(com[0], standing_start().com.position_in_world, atol=1e-9)
    with pytest.raises(ConfigError):
        plan_polylines(plan, 1)


def test_settings_are_validated():
    for bad in ({'control_rate_hz': 0.0}, {'com_state_timeout_s': -1.0},
                {'goal_queue_size': 0}, {'control_rate_hz': math.nan}):
        with pytest.raises(ConfigError):
            ControllerSettings(**bad)


def test_the_optional_output_limiter_keeps_every_joint_within_its_urdf_limits(robot):
    from bcr_hop_planner.robot.safety import check_joint_states
    dt = 0.002
    # the SR-inverse IK without its own velocity bound, so that the limiter has work to do
    controller = HopController(robot, settings=ControllerSettings(1 / dt, limit_output=True),
                               ik_weights=IkWeights(velocity_limits=False, method='sr'))
    controller.push_goals([goal(0.04), goal(0.04, 0.03, 0.3)])  # the demo's turning hops
    outs = [controller.step(k * dt) for k in range(650)]
    assert controller.hops_completed == 2
    check = check_joint_states(robot, [o.t for o in outs], robot.joint_names,
                               [o.joint_positions for o in outs],
                               [o.joint_velocities for o in outs])
    assert check.ok, check.summary()
    assert any(o.limit_message for o in outs)  # it did have to limit something


class RecordingRunner:
    """A plan_runner that runs the job in a worker thread and records the launch times."""

    def __init__(self, controller_time):
        from concurrent.futures import ThreadPoolExecutor
        self.pool = ThreadPoolExecutor(max_workers=1)
        self.launched: list[float] = []
        self.controller_time = controller_time

    def __call__(self, job):
        self.launched.append(self.controller_time[0])
        return self.pool.submit(job)


def test_planning_ahead_launches_before_the_boundary_and_starts_on_it(robot):
    ahead_ticks = 3
    now = [0.0]
    runner = RecordingRunner(now)
    controller = HopController(robot, settings=ControllerSettings(
        RATE_HZ, plan_ahead_s=ahead_ticks * DT), plan_runner=runner)
    controller.push_goals([goal(0.04), goal(0.08), goal(0.12)])
    outs = []
    for k in range(170):
        now[0] = k * DT
        outs.append(controller.step(k * DT))
    per_hop = int(round(HopParams().T / DT))
    starts = [k for k, out in enumerate(outs) if out.new_plan]
    # from idle: the hop starts plan_ahead_s after its goal was taken in; then back to back
    assert starts == [ahead_ticks, ahead_ticks + per_hop, ahead_ticks + 2 * per_hop]
    launches = [round(t / DT) for t in runner.launched]
    assert launches == [0, starts[1] - ahead_ticks, starts[2] - ahead_ticks]
    assert controller.hops_completed == 3 and all(out.error == '' for out in outs)
    # a launched goal counts as queued until its hop starts
    assert outs[0].queue_length == 3 and outs[ahead_ticks].queue_length == 2
    runner.pool.shutdown()


def test_planning_ahead_from_the_reference_gives_the_same_hops_as_at_the_boundary(robot):
    # without a COM estimate the start of the next hop is known ahead: same plans, same ticks
    goals = [goal(0.04), goal(0.04, 0.03, 0.3)]
    runs = []
    for ahead in (0.0, 5 * DT):
        controller = make(robot, plan_ahead_s=ahead)
        controller.push_goals(goals)
        runs.append([controller.step(k * DT) for k in range(120)])
    shift = 5
    plans_a = [out.plan for out in runs[0] if out.new_plan]
    plans_b = [out.plan for out in runs[1] if out.new_plan]
    assert len(plans_a) == len(plans_b) == 2
    for a, b in zip(plans_a, plans_b):
        assert a.start.com.position_in_world.tobytes() == b.start.com.position_in_world.tobytes()
        assert a.duration == b.duration
    starts_a = [k for k, out in enumerate(runs[0]) if out.new_plan]
    starts_b = [k for k, out in enumerate(runs[1]) if out.new_plan]
    assert starts_b == [k + shift for k in starts_a]


def test_planning_ahead_carries_the_estimate_forward_along_the_plan_in_flight(robot):
    ahead_ticks = 4
    controller = make(robot, plan_ahead_s=ahead_ticks * DT, com_state_timeout_s=0.05)
    controller.push_goals([goal(0.04), goal(0.08)])
    offset = np.array([0.002, -0.001, 0.001])
    velocity_offset = np.array([0.01, 0.02, -0.01])
    outs = []
    for k in range(60):
        out = controller.step(k * DT)
        outs.append(out)
        # an estimate that deviates from the reference by a constant offset
        sample = out.sample
        controller.push_com_estimate(ComState(sample.com_position_in_world + offset,
                                              sample.com_velocity_in_world + velocity_offset))
    starts = [k for k, out in enumerate(outs) if out.new_plan]
    second = outs[starts[1]]
    assert second.planned_from == 'estimate'
    end = outs[starts[0]].plan.end_start_state.com
    launch = starts[1] - ahead_ticks
    # the estimate taken in at the launch tick was pushed after the tick before it, and it is
    # carried forward by the reference's change from the launch tick to the boundary
    estimate, now = outs[launch - 1].sample, outs[launch].sample
    np.testing.assert_allclose(
        second.plan.start.com.position_in_world,
        estimate.com_position_in_world + offset + end.position_in_world
        - now.com_position_in_world, atol=1e-12)
    np.testing.assert_allclose(
        second.plan.start.com.velocity_in_world,
        estimate.com_velocity_in_world + velocity_offset + end.velocity_in_world
        - now.com_velocity_in_world, atol=1e-12)


def test_a_plan_launched_ahead_that_fails_is_rejected_at_its_start_and_cancel_drops_one(robot):
    ahead_ticks = 3
    controller = make(robot, plan_ahead_s=ahead_ticks * DT)
    controller.push_goals([goal(0.04), goal(1.5), goal(0.03)])
    per_hop = int(round(HopParams().T / DT))
    outs = run(controller, ahead_ticks + per_hop + 1)
    end = outs[ahead_ticks + per_hop]  # the first hop ended; the infeasible one fails there
    assert [r.reason for r in end.rejections] == ['infeasible']
    assert end.mode == 'idle'
    # the next goal was launched at once; cancel drops it before it starts
    assert controller.queue_length == 1
    assert controller.cancel() == 1 and not controller.busy
    outs = run(controller, ahead_ticks + 2, k0=ahead_ticks + per_hop + 1)
    assert not any(out.new_plan for out in outs) and outs[-1].mode == 'idle'


def test_a_threaded_plan_runner_gives_bit_identical_outputs(robot):
    from concurrent.futures import ThreadPoolExecutor
    goals = [goal(0.04), goal(0.02, 0.02, 0.2)]
    outputs = []
    for pool in (None, ThreadPoolExecutor(max_workers=1)):
        controller = HopController(robot, settings=ControllerSettings(
            RATE_HZ, plan_ahead_s=0.05), plan_runner=None if pool is None else pool.submit)
        controller.push_goals(goals)
        outs = []
        for k in range(120):
            out = controller.step(k * DT)
            outs.append(out)
            controller.push_com_estimate(ComState(out.sample.com_position_in_world + 1e-3,
                                                  out.sample.com_velocity_in_world))
        outputs.append(outs)
        if pool is not None:
            pool.shutdown()
    assert sum(out.new_plan for out in outputs[0]) == 2
    for a, b in zip(*outputs):
        assert a.q.tobytes() == b.q.tobytes() and a.v.tobytes() == b.v.tobytes()


def test_the_limiter_filters_the_published_command_and_never_becomes_the_iks_start(robot):
    from bcr_hop_planner.robot.safety import check_joint_states
    dt = 0.002
    runs = []
    for limit_output in (False, True):
        controller = HopController(robot, settings=ControllerSettings(
            1 / dt, limit_output=limit_output),
            ik_weights=IkWeights(velocity_limits=False, method='sr'))
        controller.push_goals([goal(0.04), goal(0.0)])
        runs.append([controller.step(k * dt) for k in range(520)])
    raw, limited = runs
    # the IK tracks the plan from its own previous solution: the same work with or without it
    assert [o.ik_iterations for o in raw] == [o.ik_iterations for o in limited]
    assert [o.ik_residual for o in raw] == [o.ik_residual for o in limited]
    assert any(o.limit_message for o in limited)
    check = check_joint_states(robot, [o.t for o in limited], robot.joint_names,
                               [o.joint_positions for o in limited],
                               [o.joint_velocities for o in limited])
    assert check.ok, check.summary()
    # the published command catches up with the IK once the motion is slow again
    np.testing.assert_allclose(limited[-1].q, raw[-1].q, atol=1e-6)


def _tick_fingerprint(out) -> tuple:
    return (out.t, out.mode, out.phase, out.q.tobytes(), out.v.tobytes(),
            out.joint_positions.tobytes(), out.joint_velocities.tobytes(),
            out.sample.com_position_in_world.tobytes(), out.ik_iterations,
            np.float64(out.ik_residual).tobytes(), out.limit_message,
            np.float64(out.zmp_margin_m).tobytes(), out.hop_index, out.error,
            tuple((r.reason, r.message) for r in out.rejections))


def lookahead_scenario(controller, feed=None) -> list:
    """Hops back to back, an infeasible goal, new parameters, a cancel in flight, a robot
    switch at idle and COM estimates every tick; ``feed(controller, k)`` after each tick."""
    outs = []
    controller.push_goals([goal(0.04), goal(0.0), goal(0.5), goal(0.04), goal(0.0)])
    for k in range(360):
        t = k * DT
        if k == 40:
            controller.set_params(HopParams(z1=0.275))
        if k == 140:
            controller.cancel()
        if k == 200:
            controller.set_robot(default_robot())  # another model object: entries dropped
        if k == 230:
            controller.push_goals([goal(0.03), goal(0.0)])
        reference = outs[-1].sample.com_position_in_world if outs else np.array(
            [0.0, 0.0, 0.26])
        controller.push_com_estimate(ComState(reference + 1e-3 * np.array([1.0, -1.0, 0.0]),
                                              np.zeros(3)), t)
        outs.append(controller.step(t))
        if feed is not None:
            feed(controller, k)
    assert sum(out.new_plan for out in outs) >= 4 and outs[-1].mode == 'idle'
    assert any(r.reason == 'infeasible' for out in outs for r in out.rejections)
    return outs


@pytest.mark.parametrize('plan_ahead_s', [0.0, 0.05])
def test_the_lookahead_gives_bit_identical_outputs_through_every_event(robot, plan_ahead_s):
    """Tracking computed ahead (as the node does, here in random chunks, late or stopped
    early) is used only when the tick would compute the very same thing: every event of
    ``lookahead_scenario`` gives the same outputs bit for bit as without it."""
    rng = np.random.default_rng(7)
    pending = []
    tools = {}  # robot model -> its own IK solver and limiter, as a worker would have

    def feed(controller, k):
        while pending and rng.random() < 0.8:  # some results arrive ticks late
            controller.add_lookahead(pending.pop(0))
        request = controller.lookahead_request([(k + 1 + controller.lookahead_depth + i) * DT
                                                for i in range(int(rng.integers(0, 12)))])
        if request is not None:
            budget = [int(rng.integers(1, 15))]  # should_stop after this many ticks

            def should_stop(budget=budget):
                budget[0] -= 1
                return budget[0] <= 0

            model = controller.robot
            if model not in tools:
                tools[model] = (WeightedIk(model, controller._ik_weights), OutputLimiter(model))
            solver, limiter = tools[model]
            pending.append(compute_lookahead(request, model, solver,
                                             limiter if request.limited else None, should_stop))

    plain = lookahead_scenario(make(robot, plan_ahead_s=plan_ahead_s))
    ahead_controller = make(robot, plan_ahead_s=plan_ahead_s)
    ahead = lookahead_scenario(ahead_controller, feed)
    assert [_tick_fingerprint(out) for out in ahead] == [_tick_fingerprint(out) for out in plain]
    assert ahead_controller.lookahead_hits > 0.5 * len(ahead)


def test_the_lookahead_process_gives_bit_identical_outputs(robot):
    """The same in the child process the node uses (robot rebuilt from its URDF text, hops
    re-planned from their inputs): bit-identical outputs, most ticks served from it."""
    from bcr_hop_planner.control.lookahead import LookaheadProcess
    process = LookaheadProcess(make(robot)._ik_weights)
    wait_for_lookahead(process)

    feed = lookahead_feeder(process, DT)

    try:
        plain = lookahead_scenario(make(robot, plan_ahead_s=0.05))
        ahead_controller = make(robot, plan_ahead_s=0.05)
        ahead = lookahead_scenario(ahead_controller, feed)
    finally:
        process.close()
    assert [_tick_fingerprint(out) for out in ahead] == [_tick_fingerprint(out) for out in plain]
    assert ahead_controller.lookahead_hits > 0.5 * len(ahead), ahead_controller.lookahead_hits



def test_the_velocity_bounded_ik_needs_no_limiter_and_keeps_the_com_on_the_plan(robot):
    """With ``velocity_limits`` the SR-inverse IK bounds each joint's motion per tick by its URDF
    velocity limit (and re-solves the tasks with the others): on the demo's turning hops the
    limiter never acts and the whole-body COM stays on the plan; without it the limiter scales
    ~25 % of the ticks down and the COM lags the plan by millimetres."""
    dt = 0.002
    results = {}
    for bounded in (True, False):
        controller = HopController(robot, settings=ControllerSettings(1 / dt),
                                   ik_weights=IkWeights(velocity_limits=bounded, method='sr'))
        controller.push_goals([goal(0.04), goal(0.04, 0.03, 0.3)])
        outs = [controller.step(k * dt) for k in range(650)]
        assert controller.hops_completed == 2
        lag = max(float(np.linalg.norm(robot.com_position(o.q) - o.sample.com_position_in_world))
                  for o in outs)
        results[bounded] = (sum(bool(o.limit_message) for o in outs) / len(outs), lag)
    (limited_bounded, lag_bounded), (limited_raw, lag_raw) = results[True], results[False]
    assert limited_bounded == 0.0 and lag_bounded < 1e-4, results
    assert limited_raw > 0.1 and lag_raw > 1e-3, results


def test_the_default_qp_ik_leaves_the_limiter_idle_and_the_com_on_the_plan(robot):
    """The default 'qp' IK bounds position, velocity and acceleration inside its solve: on the
    demo's turning hops the output limiter never acts and the COM stays within 2 um of the
    plan (measured 1.21 um)."""
    dt = 0.002
    controller = HopController(robot, settings=ControllerSettings(1 / dt, limit_output=True))
    controller.push_goals([goal(0.04), goal(0.04, 0.03, 0.3)])
    outs = [controller.step(k * dt) for k in range(650)]
    assert controller.hops_completed == 2
    assert not any(o.limit_message for o in outs)
    assert max(float(np.linalg.norm(robot.com_position(o.q) - o.sample.com_position_in_world))
               for o in outs) < 2e-6
