"""`bcr-hop sim` sequences, pushes and the per-hop bounce and torque-saturation figures.

The pure parts (random goals, the counting of bounces and of saturated control steps, the
command-line checks) are tested without a simulator run; one short run goes through the ROS
node.
"""

from __future__ import annotations

import json
import math

from fixtures import run_cli
import numpy as np
import pytest

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import FootGeometry, standing_start
from bcr_hop_planner.planning.planner import plan_sequence
from bcr_hop_planner.sim.goals import RANDOM_KINDS, random_goals, RandomGoalLimits

pytest.importorskip('mujoco')

from bcr_hop_planner.sim.monitor import (  # noqa: E402 - after the mujoco skip
    BOUNCE_DEBOUNCE, count_bounces, MAX_BOUNCES, MAX_TORQUE_SATURATED_FRACTION, torque_ratios,
    torque_saturated_fraction)

DT = 0.0005   # the simulator's physics step [s]


# ---- random sequences ------------------------------------------------------------------------
def _relative_moves(goals, start=(0.0, 0.0), yaw0=0.0):
    """(distance [m], yaw change [rad]) of each goal from the previous landing pose."""
    moves = []
    position, yaw = np.array(start), yaw0
    for _, goal in goals:
        moves.append((float(np.linalg.norm(goal.landing_midpoint_in_world - position)),
                      abs(math.remainder(goal.yaw - yaw, 2.0 * math.pi))))
        position, yaw = goal.landing_midpoint_in_world, goal.yaw
    return moves


def test_a_random_sequence_is_the_same_for_a_seed_and_differs_between_seeds():
    first = random_goals(30, seed=5)
    again = random_goals(30, seed=5)
    other = random_goals(30, seed=6)
    assert [name for name, _ in first] == [name for name, _ in again]
    for (_, a), (_, b) in zip(first, again):
        np.testing.assert_array_equal(a.landing_midpoint_in_world, b.landing_midpoint_in_world)
        assert a.yaw == b.yaw
    assert any(not np.array_equal(a.landing_midpoint_in_world, b.landing_midpoint_in_world)
               for (_, a), (_, b) in zip(first, other))
    # a longer draw starts with the shorter one
    longer = random_goals(40, seed=5)
    assert [g.yaw for _, g in longer[:30]] == [g.yaw for _, g in first]


def test_random_hops_stay_within_the_limits_and_mix_every_kind():
    limits = RandomGoalLimits()
    goals = random_goals(200, seed=1)
    kinds = [name for name, _ in goals]
    assert set(kinds) == set(RANDOM_KINDS)
    assert min(kinds.count(kind) for kind in RANDOM_KINDS) >= 30   # ~50 each
    for kind, (distance, turn) in zip(kinds, _relative_moves(goals)):
        steps = kind in ('step', 'step+turn')
        turns = kind in ('turn', 'step+turn')
        if steps:
            assert limits.min_distance - 1e-12 <= distance <= limits.max_distance + 1e-12
        else:
            assert distance == 0.0, kind
        if turns:
            assert limits.min_yaw_change - 1e-12 <= turn <= limits.max_yaw_change + 1e-12
        else:
            assert turn == 0.0, kind
    # relative to the previous pose: a step goes in any direction of the robot's heading
    first = random_goals(1, seed=1, start_midpoint_in_world=(1.0, 2.0), start_yaw=0.5)
    shifted = random_goals(1, seed=1)
    offset = first[0][1].landing_midpoint_in_world - np.array([1.0, 2.0])
    base = shifted[0][1].landing_midpoint_in_world
    rotation = np.array([[math.cos(0.5), -math.sin(0.5)], [math.sin(0.5), math.cos(0.5)]])
    np.testing.assert_allclose(offset, rotation @ base, atol=1e-12)


def test_the_planner_plans_a_random_sequence_from_rest():
    goals = random_goals(40, seed=2)
    plans = plan_sequence(standing_start(FootGeometry()), [goal for _, goal in goals])
    assert len(plans) == 40


def test_random_goals_reject_bad_input():
    with pytest.raises(ConfigError, match='seed'):
        random_goals(3, seed=-1)
    with pytest.raises(ConfigError, match='count'):
        random_goals(-1, seed=0)
    with pytest.raises(ConfigError, match='max_distance'):
        RandomGoalLimits(max_distance=0.0)
    with pytest.raises(ConfigError, match='min_yaw_change'):
        RandomGoalLimits(min_yaw_change=0.5)


# ---- bounces and torque saturation on synthetic series --------------------------------------
def _series(*runs: tuple[float, bool]) -> np.ndarray:
    """A contact series of DT samples from (duration [s], in contact) runs."""
    return np.concatenate([np.full(int(round(duration / DT)), value) for duration, value in runs])


def test_a_clean_landing_has_no_bounce_also_when_one_sole_lands_later():
    both = _series((0.05, True))
    late = _series((0.003, False), (0.047, True))        # lands 3 ms after the other sole
    assert count_bounces(np.column_stack([both, both]), DT) == 0
    assert count_bounces(np.column_stack([both, late]), DT) == 0
    leaves = _series((0.02, True), (0.03, False))         # lifts off and stays up
    assert count_bounces(np.column_stack([both, leaves]), DT) == 0
    assert count_bounces(np.zeros((0, 2), dtype=bool), DT) == 0


def test_a_sole_retouching_after_leaving_counts_as_a_bounce():
    bounce = _series((0.01, True), (0.005, False), (0.035, True))
    twice = _series((0.01, True), (0.004, False), (0.01, True), (0.003, False), (0.023, True))
    steady = _series((0.05, True))
    assert count_bounces(np.column_stack([bounce, steady]), DT) == 1
    assert count_bounces(np.column_stack([bounce, bounce]), DT) == 2    # summed over soles
    assert count_bounces(np.column_stack([twice, steady]), DT) == 2
    # late first touchdown, then a bounce of that sole
    late = _series((0.004, False), (0.006, True), (0.004, False), (0.036, True))
    assert count_bounces(np.column_stack([steady, late]), DT) == 1


def test_contact_flicker_shorter_than_the_debounce_is_no_bounce():
    flicker = _series((0.01, True), (DT, False), (0.01, True), (0.0015, False), (0.03, True))
    steady = np.ones_like(flicker)
    assert BOUNCE_DEBOUNCE == pytest.approx(0.002)
    assert count_bounces(np.column_stack([flicker, steady]), DT) == 0
    at_debounce = _series((0.01, True), (BOUNCE_DEBOUNCE, False), (0.01, True))
    assert count_bounces(at_debounce[:, None], DT) == 1
    assert count_bounces(flicker[:, None], DT, debounce=0.0) == 2
    with pytest.raises(ConfigError, match='one column per sole|N, S'):
        count_bounces(flicker, DT)     # one column per sole
    with pytest.raises(ConfigError, match='dt > 0'):
        count_bounces(flicker[:, None], 0.0)


def test_the_saturated_fraction_counts_steps_with_any_joint_at_its_limit():
    limits = np.array([10.0, 6.0, 0.0])              # the last joint has no limit
    torques = np.array([[1.0, 1.0, 50.0],            # no limit on joint 2: not saturated
                        [-10.0, 0.0, 0.0],           # at the limit (negative side)
                        [0.0, 6.0, 0.0],             # at the limit of joint 1
                        [9.99, 5.99, 0.0],           # just under
                        [0.0, 0.0, 0.0]])
    ratios = torque_ratios(torques, limits)
    np.testing.assert_allclose(ratios, [1 / 6, 1.0, 1.0, 0.999, 0.0])
    assert torque_saturated_fraction(ratios) == pytest.approx(2 / 5)
    assert torque_saturated_fraction(ratios, saturation_ratio=0.99) == pytest.approx(3 / 5)
    assert math.isnan(torque_saturated_fraction(np.zeros(0)))


def test_bounces_and_saturation_are_reported_not_failures():
    from bcr_hop_planner.sim.monitor import HopMetrics
    hop = HopMetrics(
        index=0, name='x', goal_x=0.0, goal_y=0.0, goal_yaw=0.0, t_start=0.0,
        flight_time_planned=0.1, flight_time_measured=0.12, liftoff_time=0.2,
        landing_time=0.32, bounces=MAX_BOUNCES + 2, landing_error=0.001,
        landing_yaw_error=0.0, max_tilt_deg=5.0, non_sole_contact=False, non_sole_geoms=(),
        fell=False, min_zmp_margin=0.0, zmp_edge_fraction=0.0, com_end_error=0.0,
        max_joint_error=0.0, max_torque_ratio=1.0,
        torque_saturated_fraction=MAX_TORQUE_SATURATED_FRACTION + 0.2,
        start_com_velocity=(0.0, 0.0, 0.0))
    assert hop.failures() == []
    notes = hop.notes()
    assert len(notes) == 2 and 'bounces=2' in notes[0]
    assert 'torque_saturated_fraction' in notes[1]
    from bcr_hop_planner.cli.sim import _reported
    lines = _reported([hop])
    assert len(lines) == 2 and '0 (2)' in lines[0] and '1 of 1 hops (30-30 %)' in lines[1]


# ---- the command line -----------------------------------------------------------------------
@pytest.mark.parametrize('argv, message', [
    (['--goals', '0.05,0,x'], "--goals: hop 0: expected x,y[,yaw] numbers, got '0.05,0,x'"),
    (['--goals', '0.05,0,0,1'], '--goals: hop 0: expected 2 or 3 finite numbers'),
    (['--goals', '0.05,nan'], '--goals: hop 0: expected 2 or 3 finite numbers'),
    (['--goals', ' ; '], '--goals: the hop sequence is empty'),
    (['--goals', '0.02,0;0.04,0,abc'], '--goals: hop 1:'),
    (['--sequence', 'sim', '--goals', '0,0'], 'not allowed with argument --sequence'),
    (['--seed', '3'], '--seed applies to --sequence random only'),
    (['--sequence', 'random', '--seed', '-1'], '--seed must be >= 0'),
    (['--sequence', 'random', '--step', '0'], '--step of --sequence random must be in'),
    (['--push-every', '-1'], '--push-every must be >= 0'),
    (['--push-every', '2', '--push-speed', 'inf'], '--push-speed must be in'),
])
def test_bad_sequence_options_exit_2_with_a_message(argv, message):
    code, out, err = run_cli('sim', '--no-ros', *argv)
    assert code == 2 and out == ''
    assert message in err and 'Traceback' not in err


def test_goals_and_pushes_become_the_sequence_the_command_runs():
    from bcr_hop_planner.cli.main import build_parser
    from bcr_hop_planner.cli.sim import _goals, _pushes

    def parse(*argv):
        argv = ['sim', *argv]
        return build_parser(argv).parse_args(argv)

    args = parse('--goals', '0.03,0;0.03,0.02,0.2')
    goals = _goals(args)
    assert [name for name, _ in goals] == ['goal 0', 'goal 1']
    np.testing.assert_allclose(goals[1][1].landing_midpoint_in_world, [0.03, 0.02])
    assert goals[1][1].yaw == pytest.approx(0.2)
    args = parse('--sequence', 'random', '--seed', '4', '--hops', '7', '--push-every', '3',
                 '--push-speed', '-0.05')
    goals = _goals(args)
    assert len(goals) == 7
    assert [g.yaw for _, g in goals] == [g.yaw for _, g in random_goals(7, 4)]
    pushes = _pushes(args, goals)
    assert [p.hop_index for p in pushes] == [2, 5]      # before hops 3 and 6 (from 1)
    assert all(p.velocity_change_in_world == (0.0, -0.05, 0.0) for p in pushes)
    args = parse('--push', '--push-every', '2')
    assert [p.hop_index for p in _pushes(args, _goals(args))] == [1, 3, 5]
    args = parse('--push')
    assert [p.hop_index for p in _pushes(args, _goals(args))] == [5]


def test_the_ros_sim_splits_the_goals_at_every_push():
    from bcr_hop_planner.planning.config import HopGoal
    from bcr_hop_planner.ros.sim_driver import _Sequencer
    from bcr_hop_planner.sim.closed_loop import PushSpec
    goals = [(f'hop {k}', HopGoal(np.array([0.01 * k, 0.0]))) for k in range(7)]
    sequencer = _Sequencer(loop=None, goals=goals, params=None,
                           pushes=[PushSpec(5), PushSpec(2)])
    assert [[name for name, _ in batch] for batch in sequencer.batches] == [
        ['hop 0', 'hop 1'], ['hop 2', 'hop 3', 'hop 4'], ['hop 5', 'hop 6']]
    assert sequencer.goals_to_send(0.3, settle_time=0.3) == [g for _, g in goals[:2]]
    assert sequencer.pending_push.hop_index == 2
    sequencer.next_goal = 2       # both started; no goal of the next batch before the push
    assert sequencer.goals_to_send(0.4, 0.3) is None


def test_a_short_random_run_through_the_ros_node_reports_the_new_keys():
    code, out, err = run_cli('sim', '--sequence', 'random', '--seed', '1', '--hops', '3',
                          '--json', '--timeout', '90')
    report = json.loads(out)
    assert len(report['hops']) == 3, report['failures']
    assert [hop['name'] for hop in report['hops']] == [name for name, _ in random_goals(3, 1)]
    for hop in report['hops']:
        assert isinstance(hop['bounces'], int) and hop['bounces'] >= 0
        assert 0.0 <= hop['torque_saturated_fraction'] <= 1.0
        assert hop['plan_error'] == ''
    assert isinstance(report['notes'], list)
    assert code == (0 if report['passed'] else 1)
