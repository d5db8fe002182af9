"""GoalIntake: timed inputs, the bounded goal queue, COM estimates and the rejection record."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcr_hop_planner.control.intake import GoalIntake, MAX_PENDING_ESTIMATES
from bcr_hop_planner.control.interface import ControllerSettings, REJECTION_REASONS
from bcr_hop_planner.planning.config import ComState, HopGoal

REFERENCE_COM = np.array([0.0, 0.0, 0.26])


def goal(x: float) -> HopGoal:
    return HopGoal(np.array([x, 0.0]))


def estimate(x: float = 0.0) -> ComState:
    return ComState(REFERENCE_COM + np.array([x, 0.0, 0.0]))


def xs(intake: GoalIntake) -> list[float]:
    return [float(g.landing_midpoint_in_world[0]) for g in intake.queue]


def test_inputs_are_taken_in_at_their_stamp_by_stamp_then_arrival():
    intake = GoalIntake(ControllerSettings())
    intake.push_goals([goal(0.3)], 0.03, t=0.0, launched=0)
    intake.push_goals([goal(0.1)], 0.01, t=0.0, launched=0)
    intake.push_goals([goal(0.2), goal(0.25)], 0.01, t=0.0, launched=0)  # same stamp: later
    intake.push_goals([goal(0.0)], None, t=0.0, launched=0)  # None: at the next tick
    intake.push_goals([goal(0.05)], math.inf, t=0.0, launched=0)  # not finite: next tick
    rejections = []
    intake.take_due(0.0, REFERENCE_COM, 0, rejections)
    assert xs(intake) == [0.0, 0.05] and intake.pending_goals == 4
    intake.take_due(0.02, REFERENCE_COM, 0, rejections)
    assert xs(intake) == [0.0, 0.05, 0.1, 0.2, 0.25] and intake.pending_goals == 1
    intake.take_due(0.03, REFERENCE_COM, 0, rejections)
    assert xs(intake) == [0.0, 0.05, 0.1, 0.2, 0.25, 0.3] and intake.pending_goals == 0
    assert rejections == [] and not intake.inputs
    # due together at a late tick: by stamp first, whatever the arrival
    intake.push_goals([goal(0.8)], None, t=0.03, launched=0)  # None: the tick's own time
    intake.push_goals([goal(0.7)], 0.05, t=0.03, launched=0)
    intake.push_goals([goal(0.6)], 0.04, t=0.03, launched=0)
    intake.take_due(0.045, REFERENCE_COM, 0, rejections)
    assert xs(intake)[6:] == [0.6, 0.8]
    intake.push_goals([goal(0.9)], 0.2, t=0.05, launched=0)
    intake.take_due(0.3, REFERENCE_COM, 0, rejections)
    assert xs(intake)[6:] == [0.6, 0.8, 0.7, 0.9]


def test_the_queue_bound_counts_queued_launched_and_pending_goals_and_rejects_the_newest():
    intake = GoalIntake(ControllerSettings(goal_queue_size=4))
    intake.push_goals([goal(0.01)], None, t=0.0, launched=0)
    intake.take_due(0.0, REFERENCE_COM, 0, [])
    intake.push_goals([goal(0.02)], 5.0, t=0.0, launched=1)  # 1 queued + 1 launched + this
    assert intake.free_slots(launched=1) == 1
    intake.push_goals([goal(0.03), goal(0.04), 'not a goal'], 5.0, t=0.5, launched=1)
    rejections = intake.take_push_rejections()
    assert [(r.reason, r.t) for r in rejections] == [('queue_full', 0.5), ('invalid', 0.5)]
    assert rejections[0].goal.landing_midpoint_in_world[0] == 0.04  # the newest is refused
    assert 'goal_queue_size=4' in rejections[0].message
    assert intake.take_push_rejections() == []  # reported once
    assert intake.free_slots(launched=1) == 0 and intake.pending_goals == 2
    # a launch meanwhile fills the queue: the goal taken in last does not fit any more
    late = []
    intake.take_due(5.0, REFERENCE_COM, 2, late)
    assert xs(intake) == [0.01, 0.02] and [r.reason for r in late] == ['queue_full']
    assert intake.rejection_counts == {**dict.fromkeys(REJECTION_REASONS, 0),
                                       'queue_full': 2, 'invalid': 1}


def test_rejections_are_counted_per_reason_and_only_the_most_recent_are_kept():
    intake = GoalIntake(ControllerSettings(recent_rejections_kept=3))
    for k in range(5):
        rejection = intake.reject(0.1 * k, 'infeasible', f'number {k}', goal(k))
        assert rejection.t == pytest.approx(0.1 * k) and rejection.reason == 'infeasible'
    intake.reject(1.0, 'no such reason', 'unknown')
    assert [r.message for r in intake.recent_rejections] == ['number 3', 'number 4', 'unknown']
    assert intake.recent_rejections[-1].reason == 'invalid'
    assert intake.rejection_counts['infeasible'] == 5 and intake.rejection_counts['invalid'] == 1


def test_an_estimate_replaces_the_waiting_one_of_its_stamp_and_at_most_64_wait():
    intake = GoalIntake(ControllerSettings())
    intake.push_com_estimate(estimate(0.001), 1.0)
    intake.push_com_estimate(estimate(0.002), 1.0)
    assert len(intake.inputs) == 1 and intake.inputs[0].payload.position_in_world[0] == 0.002
    for k in range(MAX_PENDING_ESTIMATES + 5):
        intake.push_com_estimate(estimate(), 2.0 + k)
    assert len(intake.inputs) == MAX_PENDING_ESTIMATES
    assert intake.com_estimates_rejected == 6
    assert f'{MAX_PENDING_ESTIMATES} estimates' in intake.take_estimate_error()
    assert intake.take_estimate_error() == ''  # reported once


def test_an_implausible_estimate_is_ignored_and_the_last_plausible_one_is_kept():
    settings = ControllerSettings(com_state_max_deviation_m=0.05)
    intake = GoalIntake(settings)
    intake.push_com_estimate(estimate(0.049), 0.0)
    intake.take_due(0.0, REFERENCE_COM, 0, [])
    assert intake.estimate.position_in_world[0] == 0.049 and intake.estimate_t == 0.0
    intake.push_com_estimate(estimate(0.051), 0.01)
    intake.take_due(0.01, REFERENCE_COM, 0, [])
    assert intake.estimate.position_in_world[0] == 0.049 and intake.com_estimates_rejected == 1
    assert 'com_state_max_deviation_m=0.05' in intake.take_estimate_error()
    # checked against the reference given, not against the estimate kept
    intake.push_com_estimate(estimate(0.09), None)
    intake.take_due(0.02, REFERENCE_COM + np.array([0.08, 0.0, 0.0]), 0, [])
    assert intake.estimate.position_in_world[0] == 0.09 and intake.estimate_t == 0.02


def test_an_estimate_is_fresh_until_its_timeout_then_stale():
    intake = GoalIntake(ControllerSettings(com_state_timeout_s=0.1))
    assert intake.estimate_state(0.0) == 'none' and intake.fresh_estimate(0.0) is None
    intake.push_com_estimate(estimate(), 0.5)
    intake.take_due(0.6, REFERENCE_COM, 0, [])
    assert intake.estimate_t == 0.5  # its stamp, not the tick that took it in
    assert intake.estimate_state(0.6) == 'fresh' and intake.fresh_estimate(0.6) is not None
    assert intake.estimate_state(0.6000001) == 'stale' and intake.fresh_estimate(0.61) is None
    intake.settings = ControllerSettings(com_state_timeout_s=0.2)  # read at each call
    assert intake.estimate_state(0.65) == 'fresh'
    intake = GoalIntake(ControllerSettings(com_state_timeout_s=0.25))
    intake.push_com_estimate(estimate(), 0.25)
    intake.take_due(0.25, REFERENCE_COM, 0, [])
    assert intake.estimate_state(0.5) == 'fresh'  # exactly the timeout old: not older
    assert intake.estimate_state(float(np.nextafter(0.5, 1.0))) == 'stale'


def test_drop_goals_drops_the_queue_and_the_goals_not_taken_in_but_keeps_the_estimates():
    intake = GoalIntake(ControllerSettings())
    intake.push_goals([goal(0.01), goal(0.02)], None, t=0.0, launched=0)
    intake.take_due(0.0, REFERENCE_COM, 0, [])
    intake.push_goals([goal(0.03)], 9.0, t=0.0, launched=0)
    intake.push_com_estimate(estimate(), 9.0)
    assert intake.waiting and intake.drop_goals() == 3
    assert not intake.queue and intake.pending_goals == 0
    assert [item.kind for item in intake.inputs] == ['com'] and intake.waiting
    intake.take_due(9.0, REFERENCE_COM, 0, [])
    assert not intake.waiting and intake.estimate is not None
