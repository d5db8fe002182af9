"""The flight reference on the measured COM parabola (planning.landing.MeasuredFlight) and its
switch in the controller (control.touchdown.FlightCorrection), with measured sole forces."""

from __future__ import annotations

from itertools import count

import numpy as np
import pytest

from bcr_hop_planner.control.controller import ControllerSettings, HopController
from bcr_hop_planner.control.touchdown import FlightCorrection
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import ComState, HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.landing import APPROACH_END, MeasuredFlight
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.robot.model import default_robot

P = HopParams()
DP = np.array([0.0008, -0.0005, 0.0012])  # measured - planned COM at T_MEASURED [m]
DV = np.array([0.01, -0.006, 0.045])  # [m/s]: the MuJoCo robot lifts off ~0.045 m/s fast
T_MEASURED = P.T1 + 0.012
T_BLEND, BLEND_S = P.T1 + 0.014, 0.02


@pytest.fixture(scope='module', params=[(0.05, 0.0, 0.0), (0.0, 0.04, 0.3), (0.0, 0.0, 0.0)])
def plan(request):
    x, y, yaw = request.param
    return plan_hop(standing_start(), HopGoal(np.array([x, y]), yaw=yaw), P)


def flight_times(start, end, n=41):
    return np.linspace(start, end, n)


def test_after_the_blend_the_flight_com_is_the_measured_parabola(plan):
    flight = MeasuredFlight(plan, T_MEASURED, DP, DV, T_BLEND, BLEND_S)
    g = np.array([0.0, 0.0, -P.gravity])
    for t in flight_times(T_BLEND + BLEND_S, P.T2 - 1e-6):
        a, b = plan.sample(t), flight.sample(t)
        np.testing.assert_allclose(b.com_position_in_world,
                                   a.com_position_in_world + DP + DV * (t - T_MEASURED),
                                   atol=1e-12)
        np.testing.assert_allclose(b.com_velocity_in_world, a.com_velocity_in_world + DV,
                                   atol=1e-12)
        np.testing.assert_allclose(b.com_acceleration_in_world, g, atol=1e-9)  # ballistic


def test_outside_the_flight_and_before_the_blend_the_samples_are_the_plans(plan):
    flight = MeasuredFlight(plan, T_MEASURED, DP, DV, T_BLEND, BLEND_S, approach=1.0)
    times = [*flight_times(0.0, T_BLEND, 21), *flight_times(P.T2, P.T, 21)]
    for t in times:
        a, b = plan.sample(t), flight.sample(t)
        np.testing.assert_array_equal(b.com_position_in_world, a.com_position_in_world)
        np.testing.assert_array_equal(b.transform_left_sole_to_world,
                                      a.transform_left_sole_to_world)
        np.testing.assert_array_equal(b.transform_right_sole_to_world,
                                      a.transform_right_sole_to_world)


def test_the_blended_com_reference_is_continuous_with_consistent_derivatives(plan):
    flight = MeasuredFlight(plan, T_MEASURED, DP, DV, T_BLEND, BLEND_S)
    h = 1e-6  # the grid avoids the blend's ends, where the jerk steps (not the acceleration)
    for t in flight_times(T_BLEND - 0.002, T_BLEND + BLEND_S + 0.002, 61) + 1.3e-5:
        before, at, after = (flight.sample(t + d) for d in (-h, 0.0, h))
        velocity = (after.com_position_in_world - before.com_position_in_world) / (2 * h)
        acceleration = (after.com_velocity_in_world - before.com_velocity_in_world) / (2 * h)
        np.testing.assert_allclose(velocity, at.com_velocity_in_world, atol=1e-6)
        np.testing.assert_allclose(acceleration, at.com_acceleration_in_world, atol=1e-3)


def test_with_approach_the_legs_keep_their_landing_length_at_the_end_of_the_flight(plan):
    flight = MeasuredFlight(plan, T_MEASURED, DP, DV, T_BLEND, BLEND_S, approach=1.0)
    landing = flight.com_state_at(P.T2).position_in_world[2]
    start = P.T1 + APPROACH_END * (P.T2 - P.T1)
    for t in flight_times(start, P.T2 - 1e-9):
        a, b = plan.sample(t), flight.sample(t)
        for key, end in zip(('transform_left_sole_to_world', 'transform_right_sole_to_world'),
                            plan.end_feet):
            sole = getattr(b, key)
            # the sole falls with the COM: it is as far above its landing pose as the COM is
            # above its landing height, so it meets the ground at T2 at the body's speed
            assert sole[2, 3] - end.position_in_world[2] == pytest.approx(
                b.com_position_in_world[2] - landing, abs=1e-12)
            np.testing.assert_array_equal(sole[:2, 3], getattr(a, key)[:2, 3])
            np.testing.assert_array_equal(sole[:3, :3], getattr(a, key)[:3, :3])
    end = flight.sample(P.T2 - 1e-9)
    assert end.transform_left_sole_to_world[2, 3] == pytest.approx(
        plan.end_feet[0].position_in_world[2], abs=1e-9)


def test_without_approach_the_soles_are_the_plans(plan):
    flight = MeasuredFlight(plan, T_MEASURED, DP, DV, T_BLEND, BLEND_S, approach=0.0)
    for t in flight_times(P.T1, P.T2):
        np.testing.assert_array_equal(flight.sample(t).transform_left_sole_to_world,
                                      plan.sample(t).transform_left_sole_to_world)


@pytest.mark.parametrize('kwargs', [
    {'t_measured': P.T1 - 0.01}, {'t_measured': P.T2 + 0.01}, {'blend_s': 0.0},
    {'t_blend': P.T2 - 0.01, 'blend_s': 0.02}, {'offset_position': [np.nan, 0.0, 0.0]},
    {'offset_velocity': [0.0, 0.0]}, {'approach': 1.5}, {'approach': -0.1}])
def test_bad_measured_flights_are_refused(kwargs):
    plan = plan_hop(standing_start(), HopGoal(np.array([0.03, 0.0])), P)
    args = {'t_measured': T_MEASURED, 'offset_position': DP, 'offset_velocity': DV,
            't_blend': T_BLEND, 'blend_s': BLEND_S, **kwargs}
    with pytest.raises(ConfigError):
        MeasuredFlight(plan, **args)


@pytest.mark.parametrize('kwargs', [{'settle_s': 0.0}, {'blend_s': -1.0},
                                    {'max_offset_m': float('nan')}, {'approach': 2.0}])
def test_bad_flight_correction_settings_are_refused(kwargs):
    with pytest.raises(ConfigError):
        FlightCorrection(count(), **kwargs)


RATE_HZ = 500.0
DT = 1.0 / RATE_HZ


@pytest.fixture(scope='module')
def robot():
    return default_robot()


def run(robot, offset=None, forces=True, estimate_from_s=P.T1 + 0.01):
    """One hop at t = 0 with the sole forces of an ideal robot and, from ``estimate_from_s``
    (hop time) to T2, COM estimates on the planned flight moved by ``offset`` = (dp, dv)."""
    controller = HopController(robot, settings=ControllerSettings(RATE_HZ))
    weight = float(robot.mass) * P.gravity
    controller.push_goal(HopGoal(np.array([0.04, 0.0])))
    outs = []
    plan, t0 = None, 0.0
    for k in range(int(0.7 * RATE_HZ)):
        t = k * DT
        s = t - t0  # hop time (the hop starts at the first tick)
        if forces:
            loaded = s < P.T1 + 0.004 or s >= P.T2
            for side in ('left', 'right'):
                controller.push_contact(side, t, 0.5 * weight if loaded else 0.0)
        if offset is not None and plan is not None and estimate_from_s <= s < P.T2:
            sample = plan.sample(s)
            controller.push_com_estimate(ComState(
                sample.com_position_in_world + offset[0] + offset[1] * (s - P.T1),
                sample.com_velocity_in_world + offset[1]), t)
        out = controller.step(t)
        if plan is None and out.plan is not None:
            plan, t0 = out.plan, out.t - out.hop_time
        outs.append(out)
    return plan, outs


def test_the_published_flight_follows_the_measured_parabola_and_the_soles_land_at_t2(robot):
    dp, dv = np.array([0.0005, 0.0, 0.0007]), np.array([0.0, 0.0, 0.04])
    plan, outs = run(robot, (dp, dv))
    events = [o.contact_event for o in outs if 'flight measured' in o.contact_event]
    assert len(events) == 1, events
    for out in outs:
        s = out.hop_time
        if out.plan is not None and P.T1 + 0.05 <= s < P.T2 - 1e-9:
            expected = plan.sample(s).com_position_in_world + dp + dv * (s - P.T1)
            np.testing.assert_allclose(out.sample.com_position_in_world, expected, atol=1e-9)
    touchdown = [o for o in outs if 'measured touchdown' in o.contact_event]
    assert len(touchdown) == 1 and touchdown[0].hop_time == pytest.approx(P.T2, abs=DT)
    at_t2 = touchdown[0].sample
    for key, end in zip(('transform_left_sole_to_world', 'transform_right_sole_to_world'),
                        plan.end_feet):
        np.testing.assert_allclose(getattr(at_t2, key)[:3, 3], end.position_in_world,
                                   atol=1e-9)


def test_only_an_estimate_settle_s_after_t1_counts(robot):
    _, outs = run(robot, (np.zeros(3), np.array([0.0, 0.0, 0.04])), estimate_from_s=P.T1)
    events = [o for o in outs if 'flight measured' in o.contact_event]
    assert len(events) == 1 and events[0].hop_time >= P.T1 + 0.01 - 1e-9


def test_an_estimate_far_off_the_plan_does_not_move_the_flight(robot):
    _, plain = run(robot)
    _, outs = run(robot, (np.array([0.0, 0.0, 0.03]), np.zeros(3)))
    assert not any('flight measured' in o.contact_event for o in outs)
    for a, b in zip(plain, outs):
        if a.plan is not None and P.T1 < a.hop_time < P.T2:
            np.testing.assert_array_equal(a.q, b.q)


def test_without_sole_forces_the_estimates_do_not_move_the_flight(robot):
    _, plain = run(robot, forces=False)
    _, outs = run(robot, (np.zeros(3), np.array([0.0, 0.0, 0.04])), forces=False)
    assert not any(o.contact_event for o in outs)
    for a, b in zip(plain, outs):
        if a.plan is not None and P.T1 < a.hop_time < P.T2:
            np.testing.assert_array_equal(a.q, b.q)
