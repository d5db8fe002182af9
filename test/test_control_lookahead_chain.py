"""The lookahead chain: the segments of the coming ticks, their computation, the buffer."""

from __future__ import annotations

from itertools import count

from fixtures import FEET
import numpy as np
import pytest

from bcr_hop_planner.control.interface import ControllerSettings
from bcr_hop_planner.control.lookahead_chain import (coming_segments, compute_lookahead,
                                                     LookaheadBuffer)
from bcr_hop_planner.control.sequencer import HopSequencer, standing_hold_sample
from bcr_hop_planner.control.tracking import compute_tracking, Tracker
from bcr_hop_planner.planning.config import FootGeometry, HopGoal, HopParams, standing_start
from bcr_hop_planner.robot.ik import IkWeights, WeightedIk
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.safety import OutputLimiter

DT = 0.01
START = standing_start(FEET)


@pytest.fixture(scope='module')
def robot():
    return default_robot()


def parts(robot, plan_ahead_s: float = 0.0):
    serials = count(1)
    settings = ControllerSettings(1 / DT, plan_ahead_s=plan_ahead_s)
    hops = HopSequencer(HopParams(), FEET, settings, START, None, serials)
    return hops, Tracker(robot, IkWeights(), START, True, serials)


def goal(x: float) -> HopGoal:
    return HopGoal(np.array([x, 0.0]))


class NotReady:
    """A plan future whose plan is still running."""

    def done(self) -> bool:
        return False

    def result(self):
        raise AssertionError('read before it was ready')


def test_from_idle_the_segments_are_the_hold_then_the_launched_hop_when_planned(robot):
    hops, _ = parts(robot, plan_ahead_s=3 * DT)
    key = hops.segment_key()
    (hold,) = coming_segments(hops, key, inputs_waiting=False)
    assert hold.plan is None and hold.until is None and hold.reference is START
    hops.launch(0.0, goal(0.04), None, [])
    hold, hop = coming_segments(hops, key, inputs_waiting=True)
    assert hold.until == hops.next.start_t and hop.serial == hops.next.serial
    assert hop.plan is hops.next.result.result()[0] and hop.t0 is None
    hops.next.result = NotReady()
    assert coming_segments(hops, key, True) == (hold,)  # its plan is not known yet...
    (_, unplanned) = coming_segments(hops, key, True, unplanned=True)
    assert unplanned.plan is None and unplanned.inputs == hops.next.inputs  # ...its inputs are
    hops.set_params(HopParams(), FootGeometry(half_separation=0.05))
    assert coming_segments(hops, key, True) == ()  # the hold's feet may change


def test_in_flight_the_hold_follows_the_hop_only_if_nothing_else_can_come(robot):
    hops, _ = parts(robot)
    hops.launch(0.0, goal(0.04), None, [])
    hops.start_next(0.0)
    key = hops.segment_key()
    hop, hold = coming_segments(hops, key, inputs_waiting=False)
    assert hop.plan is hops.plan and hop.t0 == 0.0
    assert hold.reference is hops.plan.end_start_state and hold.feet == FEET
    assert coming_segments(hops, key, inputs_waiting=True) == (hop,)
    assert coming_segments(hops, ('plan', 99, 0.0), False) == ()  # another hop's chain


def test_compute_lookahead_gives_the_ticks_own_tracking_across_the_hop_end(robot):
    hops, tracker = parts(robot)
    hops.launch(0.0, goal(0.04), None, [])
    hops.start_next(0.0)
    plan = hops.plan
    buffer = LookaheadBuffer()
    ticks = int(round(plan.duration / DT))
    times = [k * DT for k in range(ticks - 3, ticks + 3)]
    request = buffer.request(times, times[0] - DT, hops, tracker, False, DT)
    entries = compute_lookahead(request, robot, WeightedIk(robot, IkWeights()),
                                OutputLimiter(robot))
    assert [entry.t for entry in entries] == times
    assert [entry.key[0] for entry in entries] == ['plan'] * 3 + ['idle'] * 3
    chain_ik, chain_q, chain_v = tracker.q_ik, tracker.q, tracker.ik_velocity
    for entry, t in zip(entries, times):  # the very function the tick calls, tick by tick
        sample = (plan.sample(t) if entry.key[0] == 'plan'
                  else standing_hold_sample(plan.end_start_state, FEET))
        own = compute_tracking(t, entry.key, sample, WeightedIk(robot, IkWeights()),
                               OutputLimiter(robot), robot, chain_ik, chain_q, DT, 0, chain_v)
        assert own.q.tobytes() == entry.q.tobytes() and own.v.tobytes() == entry.v.tobytes()
        assert entry.q_ik_in is chain_ik and entry.q_in is chain_q
        assert entry.ik_velocity_in is chain_v
        chain_ik, chain_q, chain_v = entry.q_ik, entry.q, entry.ik_velocity
    stopped = compute_lookahead(request, robot, WeightedIk(robot, IkWeights()),
                                OutputLimiter(robot), should_stop=lambda: True)
    assert len(stopped) == 1


def test_the_buffer_keeps_only_entries_that_continue_the_chain_and_uses_them_if_exact(robot):
    hops, tracker = parts(robot)
    hops.launch(0.0, goal(0.04), None, [])
    hops.start_next(0.0)
    buffer = LookaheadBuffer()
    times = [k * DT for k in range(10, 15)]  # mid-hop: each tick moves the chain
    request = buffer.request(times, 9 * DT, hops, tracker, False, DT)
    entries = compute_lookahead(request, robot, WeightedIk(robot, IkWeights()),
                                OutputLimiter(robot))
    assert len(entries) == 5
    assert buffer.add(entries[1:], 9 * DT, tracker) == 0  # does not start from the chain
    assert buffer.add(entries, 10 * DT, tracker) == 0  # tick 10 has run: the rest does not
    assert buffer.add(entries[:3], 9 * DT, tracker) == 3 and buffer.depth == 3
    assert buffer.add(entries, 9 * DT, tracker) == 2 and buffer.depth == 5  # the rest, once
    assert buffer.request(times, 9 * DT, hops, tracker, False, DT) is None  # all computed
    key = hops.segment_key()
    assert buffer.take(10 * DT, ('plan', 2, 0.0), tracker, DT) is None  # another hop
    assert buffer.depth == 0 and buffer.hits == 0  # all dropped
    assert buffer.add(entries, 9 * DT, tracker) == 5
    entry = buffer.take(10 * DT, key, tracker, DT)
    assert entry is entries[0] and buffer.hits == 1 and buffer.depth == 4
    tracker.commit(entry, hops.sample(10 * DT))
    assert buffer.take(11 * DT, key, tracker, 2 * DT) is None  # another rate: all dropped
    assert buffer.depth == 0 and buffer.hits == 1
    other = parts(robot)[1]
    other.robot_serial = 7
    assert LookaheadBuffer().add(entries, 9 * DT, other) == 0  # computed for another robot


def test_no_request_while_a_robot_switch_is_pending(robot):
    hops, tracker = parts(robot)
    buffer = LookaheadBuffer()
    tracker.pending_robot = default_robot()
    assert buffer.request([0.0, DT], -DT, hops, tracker, False, DT) is None
    tracker.pending_robot = None
    assert buffer.request([-DT, -2 * DT], -DT, hops, tracker, False, DT) is None  # all past
