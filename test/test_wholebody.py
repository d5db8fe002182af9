"""Whole-body verification: inverse-dynamics ZMP, momentum, slip and the Fig. 6 (D)-(E) PNG."""

from __future__ import annotations

import math

from fixtures import assert_wholebody_documented
import numpy as np
import pytest

from bcr_hop_planner.planning.config import HopGoal, HopParams, standing_start
from bcr_hop_planner.exceptions import BcrError, IkError
from bcr_hop_planner.robot.ik import WeightedIk
from bcr_hop_planner.planning.planner import plan_hop, plan_sequence
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.wholebody import (
    point_in_polygon, track_plan, wholebody_summary, WholebodyTrace, write_wholebody_figure,
    zmp_of_wrench)

REQUIRED_KEYS = ('zmp_error_max', 'zmp_outside_support_s', 'flight_angular_momentum_max',
                 'com_tracking_error_max', 'stance_foot_drift_max', 'ik_tick_ms_median',
                 'ik_tick_ms_p99', 'trunk_pitch_range_rad', 'foot_slip_max')


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def paper_plan():
    return plan_hop(standing_start(), HopGoal(np.array([0.05, 0.0])), HopParams())


@pytest.fixture(scope='module')
def trace(robot, paper_plan) -> WholebodyTrace:
    return track_plan(paper_plan, robot=robot)


@pytest.fixture(scope='module')
def summary(trace) -> dict:
    return wholebody_summary(trace)


def interior_support_ticks(trace: WholebodyTrace, margin: int = 4) -> np.ndarray:
    """Support ticks at least ``margin`` ticks away from any contact change and the ends."""
    support = trace.left_in_contact | trace.right_in_contact
    keep = support.copy()
    for k in np.flatnonzero(np.diff(support.astype(int)) != 0):
        keep[max(0, k - margin):k + margin + 2] = False
    keep[:margin] = False
    keep[-margin:] = False
    return np.flatnonzero(keep)


# ---- summary of the paper example ------------------------------------------------------------
def test_summary_has_every_required_key_as_a_finite_number(summary):
    for key in REQUIRED_KEYS:
        assert isinstance(summary[key], float), key
        assert math.isfinite(summary[key]), key


def test_paper_example_tracking_bounds(summary):
    assert summary['com_tracking_error_max'] < 1e-3
    assert summary['stance_foot_drift_max'] < 1e-4
    assert summary['foot_slip_max'] < 0.01          # [m/s], soles in contact barely move
    assert summary['ik_converged_fraction'] == 1.0


def test_paper_example_flight_angular_momentum_is_small(summary, trace):
    # Scale: m l^2 x 1 rad/s = 7.5 * 0.54^2 ~ 2.2 kg m^2/s; in support L reaches ~0.1.
    assert_wholebody_documented(summary, 'flight_angular_momentum_max')
    support = trace.left_in_contact | trace.right_in_contact
    assert summary['flight_angular_momentum_max'] < np.linalg.norm(
        trace.angular_momentum[support], axis=1).max()


def test_paper_example_trunk_pitch_varies_but_stays_bounded(summary):
    # Sec. IV: 'trunk pitch varies although its reference is 0' -- but not wildly.
    assert 0.01 < summary['trunk_pitch_range_rad'] < 0.6


def test_paper_example_inverse_dynamics_zmp_follows_the_plan_mostly(summary, trace):
    # The paper reports deviations around lift-off and landing only; away from them the
    # inverse-dynamics ZMP stays close to the planned one and inside the support polygon.
    ticks = interior_support_ticks(trace, margin=10)
    error = np.linalg.norm(trace.zmp_wholebody[ticks, :2] - trace.zmp_planned[ticks, :2], axis=1)
    assert np.median(error) < 0.02
    # 14 ms outside with the shipped weights (0 with trunk 0.03 / momentum 10: docs/ik.md)
    assert summary['zmp_outside_support_s'] == pytest.approx(0.014, abs=1e-9)
    assert_wholebody_documented(summary, 'zmp_error_max')
    assert_wholebody_documented(summary, 'zmp_error_rms')


def test_flight_ticks_have_no_zmp_and_no_contact_force(trace):
    flight = ~(trace.left_in_contact | trace.right_in_contact)
    interior = np.flatnonzero(flight)[3:-3]
    assert np.all(np.isnan(trace.zmp_wholebody[flight, 0]))
    weight = trace.mass * trace.gravity
    # Ballistic COM + conserved L: the floating base needs (almost) no external wrench.
    assert np.abs(trace.contact_wrench_in_world[interior, 2]).max() < 0.05 * weight


# ---- inverse dynamics against Newton and Euler --------------------------------------------------
def test_rnea_force_equals_mass_times_com_acceleration_plus_gravity(trace):
    dt = trace.dt
    com = trace.com_actual
    ticks = interior_support_ticks(trace)
    acceleration = (com[ticks + 1] - 2 * com[ticks] + com[ticks - 1]) / dt ** 2
    expected = trace.mass * (acceleration + [0.0, 0.0, trace.gravity])
    force = trace.contact_wrench_in_world[ticks, :3]
    np.testing.assert_allclose(force, expected, atol=0.02 * trace.mass * trace.gravity)


def test_rnea_moment_about_com_equals_angular_momentum_rate(trace):
    dt = trace.dt
    ticks = interior_support_ticks(trace)
    rate = (trace.angular_momentum[ticks + 1] - trace.angular_momentum[ticks - 1]) / (2 * dt)
    force = trace.contact_wrench_in_world[ticks, :3]
    moment_origin = trace.contact_wrench_in_world[ticks, 3:]
    moment_com = moment_origin - np.cross(trace.com_actual[ticks], force)
    scale = trace.mass * trace.gravity * 0.05   # 5 cm of ZMP shift
    np.testing.assert_allclose(moment_com, rate, atol=0.1 * scale)


def test_planned_com_is_what_the_ik_produced(trace):
    np.testing.assert_allclose(trace.com_actual, trace.com_planned, atol=1e-3)


# ---- helpers ------------------------------------------------------------------------------------
def test_zmp_of_a_point_force_is_its_point():
    rng = np.random.default_rng(0)
    for _ in range(20):
        point = np.array([*rng.uniform(-1, 1, 2), 0.3])
        force = np.array([*rng.uniform(-5, 5, 2), rng.uniform(1, 50)])
        moment = np.cross(point, force)
        np.testing.assert_allclose(zmp_of_wrench(np.r_[force, moment], 0.3), point, atol=1e-12)
    assert np.isnan(zmp_of_wrench(np.array([0, 0, -1.0, 0, 0, 0]), 0.0)[0])


def test_point_in_polygon_on_a_square():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    assert point_in_polygon(np.array([0.5, 0.5]), square)
    assert point_in_polygon(np.array([1.0, 0.5]), square)
    assert not point_in_polygon(np.array([1.1, 0.5]), square)
    assert not point_in_polygon(np.array([np.nan, 0.5]), square)
    assert not point_in_polygon(np.array([0.5, 0.5]), np.zeros((0, 2)))


# ---- chaining, figure, errors -------------------------------------------------------------------
def test_chained_hops_are_tracked_end_to_end(robot):
    plans = plan_sequence(standing_start(), [HopGoal(np.array([0.04, 0.0])),
                                             HopGoal(np.array([0.08, 0.0]))])
    trace = track_plan(plans, robot=robot, dt=0.004)
    total = sum(p.duration for p in plans)
    assert trace.t[-1] == pytest.approx(total, abs=1e-9)
    assert np.all(np.diff(trace.t) > 0)
    flight_ticks = (plans[0].params.T2 - plans[0].params.T1) / 0.004
    assert trace.phase.count('flight') > 2 * 0.9 * flight_ticks
    summary = wholebody_summary(trace)
    assert summary['com_tracking_error_max'] < 1e-3
    assert summary['stance_foot_drift_max'] < 1e-4
    np.testing.assert_allclose(trace.left_sole_position[-1, :2],
                               plans[-1].end_feet[0].position_in_world[:2], atol=1e-4)


def test_figure_is_a_png(trace, tmp_path):
    path = tmp_path / 'fig6_de.png'
    write_wholebody_figure(trace, str(path))
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    assert len(data) > 20_000


def test_figure_to_a_bad_path_raises(trace, tmp_path):
    with pytest.raises(BcrError, match='cannot write'):
        write_wholebody_figure(trace, str(tmp_path / 'missing_dir' / 'x.png'))


def test_trace_arrays_are_read_only(trace):
    with pytest.raises(ValueError):
        trace.q[0, 0] = 1.0


@pytest.mark.parametrize('dt', [0.0, -1.0, float('nan')])
def test_bad_dt_raises(paper_plan, robot, dt):
    with pytest.raises(IkError, match='dt'):
        track_plan(paper_plan, robot=robot, dt=dt)


def test_empty_plan_list_raises(robot):
    with pytest.raises(IkError, match='at least one'):
        track_plan([], robot=robot)


def test_ik_of_another_robot_raises(paper_plan, robot):
    with pytest.raises(IkError, match='ik.robot'):
        track_plan(paper_plan, robot=robot, ik=WeightedIk(default_robot()))


def test_summary_of_a_non_trace_raises():
    with pytest.raises(BcrError, match='WholebodyTrace'):
        wholebody_summary({'t': []})
