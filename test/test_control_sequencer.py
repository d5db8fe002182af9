"""HopSequencer: launching and starting hops, planning ahead, the planning start state."""

from __future__ import annotations

from itertools import count

from fixtures import FEET
import numpy as np
import pytest

from bcr_hop_planner.control.interface import ControllerSettings
from bcr_hop_planner.control.sequencer import HopSequencer
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, FootGeometry, HopGoal, HopParams
from bcr_hop_planner.planning.config import standing_start
from bcr_hop_planner.planning.planner import plan_hop

DT = 0.01


def goal(x: float) -> HopGoal:
    return HopGoal(np.array([x, 0.0]))


def make(plan_ahead_s: float = 0.0, plan_runner=None) -> HopSequencer:
    settings = ControllerSettings(1 / DT, plan_ahead_s=plan_ahead_s)
    return HopSequencer(HopParams(), FEET, settings, standing_start(FEET), plan_runner,
                        count(1))


def test_a_hop_launched_from_idle_starts_plan_ahead_s_later_and_ends_on_its_tick():
    hops = make(plan_ahead_s=3 * DT)
    assert hops.launch_due(0.0) and hops.segment_key() == ('idle', 0, FEET)
    hops.launch(0.0, goal(0.04), None, [])
    assert hops.launched == 1 and hops.next.start_t == pytest.approx(3 * DT)
    assert not hops.starts_now(0.0) and not hops.next_due(2 * DT) and hops.next_due(3 * DT)
    assert not hops.starts_now(2 * DT) and hops.starts_now(3 * DT)
    assert hops.start_next(3 * DT) is None
    plan = hops.plan
    assert hops.launched == 0 and hops.hop_index == 1 and hops.last_plan_t == 3 * DT
    assert hops.planned_from == 'reference' and hops.segment_key() == ('plan', 1, 3 * DT)
    assert plan.start is hops.reference and plan.goal.landing_midpoint_in_world[0] == 0.04
    ticks = int(round(plan.duration / DT))
    ends = [k for k in range(3, 3 + ticks + 2) if hops.hop_ends(k * DT)]
    assert ends[0] == 3 + ticks
    hops.finish_hop()
    assert hops.plan is None and hops.hops_completed == 1
    assert hops.reference is plan.end_start_state and hops.segment_key() == ('idle', 1, FEET)
    assert hops.hop_time((3 + ticks) * DT + 0.5) == pytest.approx(0.5)  # the hold since


def test_in_flight_the_next_plan_is_launched_plan_ahead_s_before_the_boundary():
    ahead_ticks = 4
    hops = make(plan_ahead_s=ahead_ticks * DT)
    hops.launch(0.0, goal(0.04), None, [])
    hops.start_next(hops.next.start_t)
    t0, ticks = hops.plan_t0, int(round(hops.plan.duration / DT))
    due = [k for k in range(ticks + 1) if hops.launch_due(t0 + k * DT)]
    assert due[0] == ticks - ahead_ticks and due == list(range(ticks - ahead_ticks, ticks + 1))
    launch_t = t0 + (ticks - ahead_ticks) * DT
    hops.launch(launch_t, goal(0.08), None, [])
    assert hops.next.start_t is None  # at the end of the hop in flight
    assert hops.plan is not None and not hops.starts_now(launch_t)
    assert hops.next.inputs[0] is hops.plan.end_start_state  # planned from its end


def test_an_estimate_is_carried_forward_to_the_boundary_along_the_plan_in_flight():
    hops = make()
    hops.launch(0.0, goal(0.04), None, [])
    hops.start_next(0.0)
    plan, t = hops.plan, 0.17
    now = plan.sample(t)
    end = plan.end_start_state
    # an estimate on the reference: the start is the boundary state itself
    start, source = hops.planning_start(t, ComState(now.com_position_in_world,
                                                    now.com_velocity_in_world))
    assert source == 'estimate'
    np.testing.assert_allclose(start.com.position_in_world, end.com.position_in_world,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(start.com.velocity_in_world, end.com.velocity_in_world,
                               rtol=0, atol=1e-15)
    assert start.left_foot is end.left_foot and start.right_foot is end.right_foot
    # a deviation from the reference persists to the boundary
    offset, velocity_offset = np.array([2e-3, -1e-3, 1e-3]), np.array([0.01, 0.02, -0.01])
    start, _ = hops.planning_start(t, ComState(now.com_position_in_world + offset,
                                               now.com_velocity_in_world + velocity_offset))
    np.testing.assert_allclose(start.com.position_in_world - end.com.position_in_world,
                               offset, rtol=0, atol=1e-15)
    np.testing.assert_allclose(start.com.velocity_in_world - end.com.velocity_in_world,
                               velocity_offset, rtol=0, atol=1e-15)
    start, source = hops.planning_start(t, None)
    assert start is end and source == 'reference'


def test_an_unusable_estimate_is_reported_and_the_hop_planned_from_the_reference():
    hops = make()
    errors = []
    hops.launch(0.0, goal(0.04), ComState(np.array([0.0, 0.0, -0.5])), errors)
    assert len(errors) == 1 and 'COM estimate unusable' in errors[0]
    assert hops.next.source == 'reference' and hops.next.inputs[0] is hops.reference


def shut_down_runner(job):
    raise RuntimeError('the worker pool is shut down')


@pytest.mark.parametrize('runner, reason', [(None, 'infeasible'),
                                            (shut_down_runner, 'internal')])
def test_a_failed_plan_becomes_the_rejection_of_its_goal_at_its_start(runner, reason):
    hops = make(plan_runner=runner)
    far = goal(1.5)
    hops.launch(0.0, far, None, [])
    failure = hops.start_next(0.0)
    assert failure is not None and failure[0] == reason and failure[2] is far
    assert failure[1] and (reason != 'internal' or 'shut down' in failure[1])
    assert hops.plan is None and hops.next is None and hops.hop_index == 0


def test_parameters_apply_from_the_next_launch_and_feet_from_the_next_start():
    hops = make(plan_ahead_s=5 * DT)
    hops.launch(0.0, goal(0.04), None, [])
    slower, wider = HopParams(T1=0.25, T2=0.35, T=0.6), FootGeometry(half_separation=0.05)
    hops.set_params(slower, wider)
    hops.start_next(hops.next.start_t)
    assert hops.plan.params == HopParams() and hops.feet == wider  # idle: feet at the start
    hops.set_params(HopParams(z1=0.275), FootGeometry(half_separation=0.06))
    launch_t = hops.plan_t0 + hops.plan.duration - 5 * DT
    hops.launch(launch_t, goal(0.08), None, [])
    assert hops.params == HopParams(z1=0.275) and hops.next.inputs[2] == HopParams(z1=0.275)
    assert hops.feet == wider  # in flight: the feet of the hop in flight stay...
    assert hops.next.inputs[3] == FootGeometry(half_separation=0.06)  # ...the next uses new
    with pytest.raises(ConfigError, match='HopParams'):
        hops.set_params({'T1': 0.2})


def test_cancel_drops_a_launched_hop_and_its_plan_is_ignored():
    hops = make(plan_ahead_s=3 * DT)
    hops.launch(0.0, goal(0.04), None, [])
    assert hops.cancel() == 1 and hops.cancel() == 0
    assert not hops.next_due(1.0) and hops.plan is None
    hops.mark_idle(0.0)
    assert hops.idle_t0 == 0.0 and hops.sample(0.5).phase == 'settled'


def test_the_plans_are_those_of_plan_hop_and_serials_are_shared():
    serials = count(1)
    hops = HopSequencer(HopParams(), FEET, ControllerSettings(1 / DT), standing_start(FEET),
                        None, serials)
    hops.launch(0.0, goal(0.04), None, [])
    assert hops.starts_now(0.0) and hops.next.start_t == 0.0  # plan_ahead_s = 0: at once
    assert next(serials) == 2  # the robot models take theirs from the same counter
    hops.start_next(0.0)
    expected = plan_hop(standing_start(FEET), goal(0.04), HopParams(), FEET)
    for t in np.linspace(0.0, expected.duration, 7):
        assert (hops.sample(t).com_position_in_world.tobytes()
                == expected.sample(t).com_position_in_world.tobytes())
    hops.launch(0.1, goal(0.08), None, [])
    assert hops.next.serial == 3
