"""Tracker and compute_tracking: the IK and limiter of one tick, the chain, the model switch."""

from __future__ import annotations

from itertools import count
import math

from fixtures import FEET
import numpy as np
import pytest

from bcr_hop_planner.control.sequencer import standing_hold_sample
from bcr_hop_planner.control.tracking import (carried_configuration, compute_tracking,
                                              Tracker, zmp_margin)
from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams
from bcr_hop_planner.planning.config import StartState, standing_start
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.robot.ik import IkWeights, WeightedIk
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.safety import OutputLimiter

DT = 0.002
START = standing_start(FEET)


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def plan():
    return plan_hop(START, HopGoal(np.array([0.04, 0.0])), HopParams(), FEET)


def make(robot, limit_output: bool = True, weights=None) -> Tracker:
    return Tracker(robot, weights or IkWeights(), START, limit_output, count(1))


def test_zmp_margin_is_invariant_under_a_rigid_motion_of_point_and_polygon():
    rng = np.random.default_rng(11)
    hexagon = np.array([[np.cos(a), np.sin(a)] for a in np.linspace(0, 2 * np.pi, 7)[:-1]])
    for _ in range(30):
        point = rng.uniform(-1.5, 1.5, size=2)
        angle, shift = rng.uniform(-np.pi, np.pi), rng.uniform(-5.0, 5.0, size=2)
        rotation = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
        moved = zmp_margin(rotation @ point + shift, hexagon @ rotation.T + shift)
        assert moved == pytest.approx(zmp_margin(point, hexagon), abs=1e-12)
    # the inscribed circle of the regular hexagon: margin = apothem at the centre
    assert zmp_margin(np.zeros(2), hexagon) == pytest.approx(np.cos(np.pi / 6), abs=1e-15)


def test_compute_tracking_is_a_pure_function_of_its_arguments(robot, plan):
    tracker = make(robot)
    sample = plan.sample(0.1)
    outs = []
    for _ in range(2):  # a fresh solver and limiter each time: the same bits
        outs.append(compute_tracking(0.1, ('plan', 1, 0.0), sample, WeightedIk(robot, IkWeights()),
                                     OutputLimiter(robot), robot, tracker.q_ik, tracker.q, DT, 0,
                                     tracker.ik_velocity))
    a, b = outs
    for name in ('q_ik', 'q', 'v', 'positions', 'velocities'):
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name
    assert (a.iterations, a.residuals, a.limit_message) == (b.iterations, b.residuals,
                                                            b.limit_message)
    assert not (a.q.flags.writeable or a.v.flags.writeable or a.q_ik.flags.writeable)
    assert a.q_ik_in is tracker.q_ik and a.q_in is tracker.q and a.limited
    np.testing.assert_array_equal(a.positions, robot.joint_positions(a.q))
    np.testing.assert_array_equal(a.velocities, a.v[np.asarray(robot.joint_v_indices)])
    assert a.residual == max(a.residuals[k] for k in ('com', 'left_sole', 'right_sole'))


def test_without_a_limiter_the_published_command_is_the_ik_solution(robot, plan):
    tracker = make(robot, limit_output=False)
    entry = tracker.track(0.1, plan.sample(0.1), DT)
    assert tracker.limiter is None and not entry.limited and entry.limit_message == ''
    assert entry.q is entry.q_ik


def test_track_does_not_move_the_chain_and_commit_does(robot, plan):
    tracker = make(robot)
    q0 = tracker.q
    first = tracker.track(0.1, plan.sample(0.1), DT)  # mid-hop: away from the standing q0
    assert tracker.q is q0 and tracker.continues(first)
    tracker.commit(first, plan.sample(0.1))
    assert tracker.q is first.q and tracker.q_ik is first.q_ik
    assert not tracker.continues(first)  # it starts from the chain before
    second = tracker.track(0.1 + DT, plan.sample(0.1 + DT), DT)
    assert tracker.continues(second) and second.q_in is first.q
    unlimited = make(robot, limit_output=False)
    unlimited.q, unlimited.q_ik = tracker.q, tracker.q_ik
    assert not unlimited.continues(second)  # computed with the limiter: not for this one


class NonFiniteIk:
    def solve(self, q_prev, sample, dt, joint_velocity_prev=None):
        return type('Result', (), {'q': np.full(q_prev.shape, np.nan),
                                   'v': np.zeros(len(q_prev) - 1)})()


def test_an_unusable_ik_output_raises_a_bcr_error_and_nothing_is_committed(robot, plan):
    tracker = make(robot)
    tracker.ik = NonFiniteIk()
    q0 = tracker.q
    with pytest.raises(BcrError, match='non-finite'):
        tracker.track(0.0, plan.sample(0.0), DT)
    assert tracker.q is q0 and tracker.last_safe_sample is None


def test_the_held_posture_is_the_last_safe_one_with_zero_velocity(robot, plan):
    tracker = make(robot)
    q, v, positions, velocities, sample = tracker.held(START)
    assert q is tracker.q and sample.phase == 'settled' and not v.flags.writeable
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(velocities, 0.0)
    np.testing.assert_array_equal(sample.com_position_in_world, START.com.position_in_world)
    entry = tracker.track(0.1, plan.sample(0.1), DT)
    tracker.commit(entry, plan.sample(0.1))
    q, _, positions, _, sample = tracker.held(START)
    assert q is entry.q and sample.phase == plan.sample(0.1).phase
    np.testing.assert_array_equal(positions, entry.positions)


def test_a_model_with_the_same_joints_goes_on_from_the_published_posture(robot, plan):
    tracker = make(robot)
    entry = tracker.track(0.1, plan.sample(0.1), DT)
    tracker.commit(entry, plan.sample(0.1))
    other = default_robot()
    tracker.pending_robot = other
    assert tracker.adopt_pending(START, limit_output=True) == ''
    assert tracker.robot is other and tracker.pending_robot is None
    assert tracker.robot_serial == 1 and tracker.last_safe_sample is None
    assert tracker.q is tracker.q_ik and not tracker.q.flags.writeable
    np.testing.assert_array_equal(tracker.q, carried_configuration(other, robot, entry.q))
    np.testing.assert_allclose(other.joint_positions(tracker.q), robot.joint_positions(entry.q),
                               rtol=0, atol=1e-12)
    assert tracker.adopt_pending(START, limit_output=True) == ''  # nothing pending
    assert tracker.robot_serial == 1


def test_a_model_that_cannot_stand_is_not_adopted_and_the_current_one_stays(robot):
    tracker = make(robot)
    q0, ik0 = tracker.q, tracker.ik
    out_of_reach = StartState(ComState(np.array([0.0, 0.0, 0.9])), START.left_foot,
                              START.right_foot)
    tracker.pending_robot = default_robot()
    message = tracker.adopt_pending(out_of_reach, limit_output=False)
    assert message.startswith('new robot model not adopted')
    assert tracker.robot is robot and tracker.q is q0 and tracker.ik is ik0
    assert tracker.robot_serial == 0 and tracker.limiter is not None
    assert tracker.pending_robot is None  # not tried again


def test_the_standing_hold_is_tracked_at_rest(robot):
    tracker = make(robot)
    sample = standing_hold_sample(START, FEET)
    for k in range(3):
        entry = tracker.track(k * DT, sample, DT)
        tracker.commit(entry, sample)
    np.testing.assert_allclose(entry.velocities, 0.0, atol=1e-6)
    assert entry.residual < 1e-5 and not math.isnan(entry.margin) and entry.margin > 0.0
