"""``bcr-hop check``: the whole-body check on synthetic motions with known answers, and on a bag.

Motions are built on the shipped robot standing on its two soles (``standing_configuration``);
times are stamps 2 ms apart, as the node publishes at 500 Hz.
"""

from __future__ import annotations

from dataclasses import FrozenInstanceError
import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.bags.check import (
    central_differences, check_motion, CheckThresholds, contact_change_exemption,
    RecordedMotion, tick_quantities)
from bcr_hop_planner.cli.main import main
from bcr_hop_planner.exceptions import BagError
from bcr_hop_planner.planning.config import standing_start
from bcr_hop_planner.robot.ik import standing_configuration
from bcr_hop_planner.robot.model import default_robot

GOLDEN_BAG = Path(__file__).resolve().parent / 'data' / 'golden' / 'demo_bag'
DT_NS = 2_000_000
DT = DT_NS / 1e9
GRAVITY = 9.81


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def q_stand(robot):
    q = standing_configuration(robot, standing_start())
    q.setflags(write=False)
    return q


def motion_of(robot, qs, *, support=True, joint_velocity=None, com_reference=None):
    """A RecordedMotion of configurations qs, ZMP reference under the COM when in support."""
    qs = np.asarray(qs)
    n = len(qs)
    com = np.array([robot.com_position(q) for q in qs])
    zmp = np.full((n, 3), math.nan)
    if support:
        zmp[:, :2] = com[:, :2]
        zmp[:, 2] = 0.0
    if joint_velocity is None:
        joint_velocity = np.zeros((n, len(robot.joint_names)))
    return RecordedMotion(
        stamps_ns=1_000_000_000 + DT_NS * np.arange(n), q=qs, joint_velocity=joint_velocity,
        com_reference=com if com_reference is None else com_reference, zmp_reference=zmp,
        hops=((0, n),), gravity=GRAVITY)


def translated(q_stand, displacement_in_world):
    """Configurations of the rigid robot moved by each row of displacement_in_world."""
    qs = np.repeat(q_stand[None, :], len(displacement_in_world), axis=0)
    qs[:, :3] += displacement_in_world
    return qs


def test_thresholds_default_to_the_stated_limits_and_reject_bad_values():
    th = CheckThresholds()
    assert (th.zmp_polygon_tolerance_m, th.contact_change_exempt_ticks) == (0.001, 2)
    assert (th.zmp_outside_time_max_s, th.pulling_time_max_s) == (0.0, 0.0)
    assert (th.flight_force_ratio_max, th.com_error_max_m) == (0.05, 0.001)
    assert (th.joint_acceleration_p99_max, th.joint_acceleration_max) == (300.0, 1000.0)
    assert (th.velocity_limit_ticks_max, th.effort_ratio_max) == (0, 1.0)
    with pytest.raises(FrozenInstanceError):
        th.com_error_max_m = 1.0
    for bad in (-1.0, math.nan, math.inf, True):
        with pytest.raises(BagError, match='com_error_max_m'):
            CheckThresholds(com_error_max_m=bad)


def test_a_robot_standing_still_needs_its_weight_at_its_com_projection(robot, q_stand):
    motion = motion_of(robot, [q_stand] * 40)
    ticks = tick_quantities(robot, motion)
    weight = robot.mass * GRAVITY
    inner = slice(1, -1)
    np.testing.assert_allclose(ticks.force_in_world[inner] / weight, [[0.0, 0.0, 1.0]] * 38,
                               rtol=0, atol=1e-12)
    com = robot.com_position(q_stand)
    np.testing.assert_allclose(ticks.zmp[inner, :2], np.tile(com[:2], (38, 1)), rtol=0,
                               atol=1e-12)
    assert np.all(ticks.zmp_margin[inner] > 0.0)  # the COM is above the soles
    report = check_motion(robot, motion)
    assert report.failures == () and report.passed
    overall = report.overall
    assert overall.pulling_time_s == 0.0 and overall.zmp_outside_time_s == 0.0
    assert overall.fz_min_ratio == pytest.approx(1.0, abs=1e-12)
    assert overall.zmp_error_max_m <= 1e-12 and overall.com_error_max_m == 0.0
    assert overall.joint_acceleration_max == 0.0 and overall.velocity_limit_ticks == 0
    assert 0.0 < overall.effort_ratio_max < 1.0  # standing takes torque, within the limits


def test_a_free_falling_robot_needs_no_external_wrench(robot, q_stand):
    t = DT * np.arange(60)
    fall = np.stack([0.3 * t, -0.1 * t, -0.5 * GRAVITY * t ** 2], axis=1)
    motion = motion_of(robot, translated(q_stand, fall), support=False)
    report = check_motion(robot, motion)
    overall = report.overall
    assert overall.flight_ticks == 60 and overall.support_ticks == 0
    assert overall.flight_force_ratio_max_all <= 1e-9
    assert overall.flight_moment_max_nm <= 1e-9
    assert overall.flight_angular_momentum_max <= 1e-12  # translation only
    assert 'flight residual' not in ' '.join(report.failures)


def test_a_robot_falling_slower_than_gravity_in_flight_fails_the_residual(robot, q_stand):
    t = DT * np.arange(30)
    fall = np.stack([0 * t, 0 * t, -0.5 * 0.8 * GRAVITY * t ** 2], axis=1)
    report = check_motion(robot, motion_of(robot, translated(q_stand, fall), support=False))
    assert report.overall.flight_force_ratio_max == pytest.approx(0.2, abs=1e-9)
    assert any('flight residual' in line for line in report.failures)


def test_accelerating_sideways_moves_the_zmp_by_the_lipm_offset_and_out_of_the_soles(
        robot, q_stand):
    accel = 3.0  # [m/s^2] forward: the ZMP moves back by accel * com_z / g (rigid body)
    t = DT * np.arange(40)
    motion = motion_of(robot, translated(q_stand, np.stack(
        [0.5 * accel * t ** 2, 0 * t, 0 * t], axis=1)))
    ticks = tick_quantities(robot, motion)
    com = np.array([robot.com_position(q) for q in motion.q])
    expected_x = com[:, 0] - com[:, 2] * accel / GRAVITY
    np.testing.assert_allclose(ticks.zmp[1:-1, 0], expected_x[1:-1], rtol=0, atol=1e-9)
    report = check_motion(robot, motion)
    assert report.overall.zmp_outside_time_s == pytest.approx(38 * DT)
    assert report.overall.zmp_error_max_m == pytest.approx(com[0, 2] * accel / GRAVITY,
                                                           abs=1e-9)
    assert any('ZMP outside' in line for line in report.failures)


def test_a_motion_that_needs_the_ground_to_pull_is_flagged(robot, q_stand):
    t = DT * np.arange(20)
    down = np.stack([0 * t, 0 * t, -0.5 * 1.5 * GRAVITY * t ** 2], axis=1)  # faster than g
    report = check_motion(robot, motion_of(robot, translated(q_stand, down)))
    assert report.overall.fz_min_ratio == pytest.approx(-0.5, abs=1e-9)
    assert report.overall.pulling_time_s == pytest.approx(18 * DT)
    assert any('pulling' in line for line in report.failures)


def test_a_velocity_spike_trips_the_acceleration_and_velocity_limit_checks(robot, q_stand):
    n = 40
    velocity = np.zeros((n, len(robot.joint_names)))
    knee = robot.joint_names.index('l_knee')
    limit = robot.joint_velocity_limit[knee]
    velocity[20, knee] = 1.25 * limit
    report = check_motion(robot, motion_of(robot, [q_stand] * n, joint_velocity=velocity))
    overall = report.overall
    assert overall.velocity_limit_ticks == 1
    assert overall.velocity_ratio_max == pytest.approx(1.25)
    assert overall.joint_acceleration_max == pytest.approx(1.25 * limit / DT)
    assert overall.joint_acceleration_worst_joint == 'l_knee'
    failures = ' '.join(report.failures)
    assert 'velocity limits' in failures and 'acceleration max' in failures
    # the spike is 2 of the 39 differences: above the 99th percentile's rank, so p99 sees it
    assert overall.joint_acceleration_p99 > 300.0


def test_a_joint_at_its_limit_at_speed_is_counted(robot, q_stand):
    n = 10
    qs = np.repeat(q_stand[None, :], n, axis=0)
    knee = robot.joint_names.index('l_knee')
    qs[:, robot.joint_q_indices[knee]] = robot.joint_position_lower[knee]
    velocity = np.zeros((n, len(robot.joint_names)))
    velocity[3:5, knee] = 0.2  # two ticks at the limit above 0.1 rad/s
    velocity[6, knee] = 0.05   # slow: not a hit
    report = check_motion(robot, motion_of(robot, qs, joint_velocity=velocity))
    assert report.overall.position_limit_hits_at_speed == 2


def test_the_published_com_is_compared_with_com_reference_at_every_tick(robot, q_stand):
    n = 20
    com = np.tile(robot.com_position(q_stand), (n, 1))
    com[7, 1] += 0.003
    report = check_motion(robot, motion_of(robot, [q_stand] * n, com_reference=com))
    assert report.overall.com_error_max_m == pytest.approx(0.003, abs=1e-12)
    assert report.overall.com_error_rms_m == pytest.approx(0.003 / math.sqrt(n), abs=1e-12)
    assert any('published COM' in line for line in report.failures)


def test_contact_changes_exempt_the_ticks_on_each_side():
    flags = [(True, True)] * 5 + [(False, False)] * 5 + [(True, True)] * 5
    exempt = contact_change_exemption(flags, 2)
    assert np.flatnonzero(exempt).tolist() == [3, 4, 5, 6, 8, 9, 10, 11]
    assert not contact_change_exemption(flags, 0).any()


def smooth_motion(robot, q_stand, h):
    """q(t) = integrate(q_stand, [s(t) xi, joint sinusoids]) and its exact v and a."""
    rng = np.random.default_rng(42)
    xi = rng.uniform(-0.2, 0.2, 6)
    amplitude = rng.uniform(0.05, 0.2, len(robot.joint_names))
    omega = rng.uniform(4.0, 12.0, len(robot.joint_names))
    t = np.arange(0.0, 0.4 + h / 2, h)
    qs, vs, accels = [], [], []
    for time in t:
        s, ds, dds = (math.sin(5.0 * time), 5.0 * math.cos(5.0 * time),
                      -25.0 * math.sin(5.0 * time))
        tangent = np.zeros(robot.nv)
        v = np.zeros(robot.nv)
        a = np.zeros(robot.nv)
        tangent[:6], v[:6], a[:6] = s * xi, ds * xi, dds * xi
        phase = omega * time
        tangent[robot.joint_v_indices] = amplitude * np.sin(phase)
        v[robot.joint_v_indices] = amplitude * omega * np.cos(phase)
        a[robot.joint_v_indices] = -amplitude * omega ** 2 * np.sin(phase)
        qs.append(pin.integrate(robot.model, q_stand, tangent))
        vs.append(v)
        accels.append(a)
    return t, np.array(qs), np.array(vs), np.array(accels)


def test_finite_differences_are_second_order_accurate_on_a_smooth_motion(robot, q_stand):
    errors = []
    for h in (0.004, 0.002):
        t, qs, v_exact, a_exact = smooth_motion(robot, q_stand, h)
        v, a = central_differences(robot.model, qs, t)
        errors.append((np.abs(v - v_exact)[1:-1].max(), np.abs(a - a_exact)[1:-1].max()))
    (v_coarse, a_coarse), (v_fine, a_fine) = errors
    assert 3.5 < v_coarse / v_fine < 4.5  # halving h divides an O(h^2) error by 4
    assert 3.5 < a_coarse / a_fine < 4.5


def test_inverse_dynamics_of_the_differences_matches_pinocchio_analytic_quantities(
        robot, q_stand):
    t, qs, v_exact, a_exact = smooth_motion(robot, q_stand, 0.002)
    motion = RecordedMotion(
        stamps_ns=np.round(t * 1e9).astype(np.int64), q=qs,
        joint_velocity=v_exact[:, robot.joint_v_indices],
        com_reference=np.zeros((len(t), 3)), zmp_reference=np.full((len(t), 3), math.nan),
        gravity=GRAVITY)
    ticks = tick_quantities(robot, motion)
    model = pin.Model(robot.model)
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    data = model.createData()
    worst_torque = worst_force = 0.0
    scale_torque = scale_force = 0.0
    for k in range(1, len(t) - 1):
        tau = pin.rnea(model, data, qs[k], v_exact[k], a_exact[k])
        worst_torque = max(worst_torque, np.abs(ticks.joint_torque[k]
                                                - tau[robot.joint_v_indices]).max())
        scale_torque = max(scale_torque, np.abs(tau[robot.joint_v_indices]).max())
        # independent identity: the total external force is m (c'' - g)
        pin.centerOfMass(model, data, qs[k], v_exact[k], a_exact[k])
        force = robot.mass * (data.acom[0] - model.gravity.linear)
        worst_force = max(worst_force, np.abs(ticks.force_in_world[k] - force).max())
        scale_force = max(scale_force, np.abs(force).max())
        hg = pin.computeCentroidalMomentum(model, data, qs[k], v_exact[k])
        np.testing.assert_allclose(ticks.angular_momentum[k], hg.angular, rtol=0,
                                   atol=1e-3 * np.abs(hg.angular).max() + 1e-12)
    # relative truncation error of a sinusoid's second difference: (omega h)^2 / 12 < 1.2e-3
    assert worst_torque <= 1.2e-3 * scale_torque
    assert worst_force <= 1.2e-3 * scale_force


def test_a_motion_that_does_not_fit_the_robot_is_a_bag_error(robot, q_stand):
    with pytest.raises(BagError, match='increasing'):
        motion_of(robot, [q_stand] * 2)
    motion = motion_of(robot, [q_stand] * 5)
    short = RecordedMotion(motion.stamps_ns, motion.q[:, :-1], motion.joint_velocity,
                           motion.com_reference, motion.zmp_reference)
    with pytest.raises(BagError, match='nq'):
        check_motion(robot, short)


def test_the_command_on_the_golden_bag_prints_json_whose_verdict_is_the_exit_code(capsys):
    code = main(['check', str(GOLDEN_BAG), '--json'])
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {'passed', 'failures', 'thresholds', 'overall', 'hops'}
    assert code == (0 if report['passed'] else 1)
    assert report['passed'] == (report['failures'] == [])
    assert report['thresholds'] == {
        'zmp_polygon_tolerance_m': 0.001, 'contact_change_exempt_ticks': 2,
        'zmp_outside_time_max_s': 0.0, 'pulling_time_max_s': 0.0,
        'flight_force_ratio_max': 0.05, 'com_error_max_m': 0.001,
        'joint_acceleration_p99_max': 300.0, 'joint_acceleration_max': 1000.0,
        'velocity_limit_ticks_max': 0, 'effort_ratio_max': 1.0}
    assert len(report['hops']) == 2  # the golden demo hops twice
    keys = set(report['overall'])
    for metrics in report['hops']:
        assert set(metrics) == keys
    for key in ('zmp_error_max_m', 'zmp_error_rms_m', 'zmp_outside_time_s', 'pulling_time_s',
                'flight_force_ratio_max', 'flight_moment_max_nm', 'flight_angular_momentum_max',
                'velocity_limit_ticks', 'joint_acceleration_p50', 'joint_acceleration_p99',
                'joint_acceleration_max', 'position_limit_hits_at_speed', 'effort_ratio_max',
                'com_error_max_m', 'com_error_rms_m'):
        assert isinstance(report['overall'][key], (int, float)), key
        assert math.isfinite(report['overall'][key]), key
    overall = report['overall']
    assert overall['ticks'] == overall['support_ticks'] + overall['flight_ticks'] == 651
    assert set(overall['effort_ratio_by_joint']) == set(default_robot().joint_names)
    assert overall['effort_ratio_max'] == max(overall['effort_ratio_by_joint'].values())


def test_the_table_names_each_failed_threshold(capsys):
    code = main(['check', str(GOLDEN_BAG)])
    out = capsys.readouterr().out
    assert 'overall' in out and 'hop 1' in out and 'hop 2' in out
    json_code = main(['check', str(GOLDEN_BAG), '--json'])
    report = json.loads(capsys.readouterr().out)
    assert code == json_code
    for line in report['failures']:
        assert f'FAIL {line}' in out
    assert ('PASS' in out) == report['passed']


def test_urdf_option_picks_the_robot(capsys):
    from bcr_hop_planner.robot.model import default_urdf_path
    main(['check', str(GOLDEN_BAG), '--json'])
    default = json.loads(capsys.readouterr().out)
    main(['check', str(GOLDEN_BAG), '--json', '--urdf', default_urdf_path()])
    assert json.loads(capsys.readouterr().out) == default  # the bag records no urdf_path
    assert main(['check', str(GOLDEN_BAG), '--urdf', '/nonexistent.urdf']) == 2
    assert 'URDF file not found' in capsys.readouterr().err
