"""The hop follows the measured contacts: touchdown replans the landing, late touchdowns wait,
a failed lift-off aborts the hop; without fresh forces, the plan's timing as before."""

from __future__ import annotations

import numpy as np
import pytest

from bcr_hop_planner.control.controller import ControllerSettings, HopController
from bcr_hop_planner.planning.config import HopGoal, HopParams
from bcr_hop_planner.robot.model import default_robot

RATE_HZ = 500.0
DT = 1.0 / RATE_HZ
P = HopParams()


@pytest.fixture(scope='module')
def robot():
    return default_robot()


def run(robot, touchdown_s=None, liftoff=True, forces=True, ticks=None, goal_x=0.04):
    """One hop at t = 0 with sole forces of an ideal robot: loaded until T1 (+4 ms when
    ``liftoff``), free in flight, loaded again from ``touchdown_s`` (hop time) on."""
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ))
    weight = float(robot.mass) * P.gravity
    controller.push_goal(HopGoal(np.array([goal_x, 0.0])))
    outs = []
    ticks = ticks if ticks is not None else int(0.8 * RATE_HZ)
    for k in range(ticks):
        t = k * DT
        s = t - DT  # the hop starts at the second tick (goal taken in at the first)
        if forces:
            loaded = s < P.T1 + 0.004 or not liftoff or (
                touchdown_s is not None and s >= touchdown_s)
            for side in ('left', 'right'):
                controller.push_contact(side, t, 0.5 * weight if loaded else 0.0)
        outs.append(controller.step(t))
    return controller, outs


def phases(outs):
    return [o.phase for o in outs]


def test_without_fresh_forces_the_hop_follows_the_plan_timing_bit_for_bit(robot):
    _, plain = run(robot, forces=False)
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ))
    controller.push_goal(HopGoal(np.array([0.04, 0.0])))
    stale = []
    for k in range(len(plain)):
        if k == 0:  # one old force of each sole, never refreshed: stale from then on
            controller.push_contact('left', -1.0, 30.0)
            controller.push_contact('right', -1.0, 30.0)
        stale.append(controller.step(k * DT))
    assert all(a.q.tobytes() == b.q.tobytes() for a, b in zip(plain, stale))
    assert not any(o.contact_event for o in stale)


@pytest.mark.parametrize('delta_s', [-0.016, 0.0, 0.02])
def test_the_measured_touchdown_switches_to_the_replanned_landing_at_once(robot, delta_s):
    touchdown = P.T2 + delta_s
    controller, outs = run(robot, touchdown_s=touchdown)
    events = [(k, o.contact_event) for k, o in enumerate(outs) if o.contact_event]
    k_td = next(k for k, text in events if 'measured touchdown' in text)
    assert abs((k_td - 1) * DT - touchdown) <= DT / 2 + 1e-9  # at the first loaded tick
    assert outs[k_td].phase == 'landing_support' and outs[k_td - 1].phase == 'flight'
    if delta_s > 0:  # waited in flight past T2
        assert any('no touchdown at T2' in text for _, text in events)
    assert controller.contact_counts['touchdowns'] == 1
    # the hop ends one landing support after the touchdown, landed where planned
    ends = [k for k in range(1, len(outs)) if outs[k].hop_index == 1 and outs[k].mode == 'idle'
            and outs[k - 1].mode == 'hopping']
    assert ends and abs((ends[0] - 1) * DT - (touchdown + P.T - P.T2)) <= 1.5 * DT
    assert controller.hops_completed == 1
    com = [o.sample.com_position_in_world for o in outs]
    np.testing.assert_allclose(com[-1][:2], [0.04, 0.0], atol=2e-3)
    # the COM reference is continuous across the switch (within one tick of its motion)
    jump = np.linalg.norm(com[k_td] - com[k_td - 1])
    speed = np.linalg.norm(outs[k_td - 1].sample.com_velocity_in_world)
    assert jump <= speed * DT * 1.5 + 1e-6


def test_a_touchdown_that_never_comes_is_assumed_after_the_wait(robot):
    controller, outs = run(robot, touchdown_s=None)
    texts = [o.contact_event for o in outs if o.contact_event]
    assert any('landing assumed' in text for text in texts)
    assert controller.contact_counts == {'touchdowns': 0, 'late_timeouts': 1,
                                         'liftoff_failures': 0}
    assert controller.hops_completed == 1


def test_a_lift_off_that_does_not_happen_keeps_the_robot_in_support_and_says_so(robot):
    controller, outs = run(robot, liftoff=False)
    rejected = [r for o in outs for r in o.rejections]
    assert [r.reason for r in rejected] == ['liftoff_failed']
    assert 'no lift-off measured' in rejected[0].message
    assert controller.hops_completed == 0 and controller.contact_counts['liftoff_failures'] == 1
    after = outs[outs.index(next(o for o in outs if o.rejections)):]
    assert all(o.phase == 'settled' and o.sample.left_in_contact for o in after)
    assert all(o.mode == 'idle' for o in after[1:])
    # the feet stay where they took off
    np.testing.assert_allclose(after[-1].sample.transform_left_sole_to_world,
                               outs[0].sample.transform_left_sole_to_world, atol=1e-12)
