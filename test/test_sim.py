"""Physics check in MuJoCo: model consistency with pinocchio, the 7-hop sim sequence, a push,
the ROS path (two hops)."""

import io
import json
import os
import subprocess
import sys
from contextlib import redirect_stdout

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.planning.config import HopGoal
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.sim.closed_loop import ClosedLoopSim, PushSpec, demo_goals, run_closed_loop
from bcr_hop_planner.sim.monitor import (FALL_TILT_DEG, format_table, MAX_LANDING_ERROR,
                                         MAX_TILT_DEG, MIN_FLIGHT_FRACTION)
from bcr_hop_planner.sim.mujoco_model import SimConfig, SimModel, polygon_margin, \
    support_polygon

#: Measured flight / planned flight, today, on the plan timing alone (in-process, and the node
#: with --no-contact): 0.110-0.1175 s against 0.100 s planned (docs/sim.md); and through the
#: node with the sole wrenches (the default): 0.0915-0.096 s. Each band is that range widened
#: by 1 ms each side (the 3-decimal rounding of the table); a measurement, not a goal: bringing
#: the flight to +-3 % of the plan is open work.
FLIGHT_RATIO_BAND = (1.09, 1.185)
CONTACT_FLIGHT_RATIO_BAND = (0.905, 0.97)

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def sim(robot):
    return SimModel(robot)


def _random_configuration(robot, rng):
    q = pin.randomConfiguration(robot.model, np.clip(robot.model.lowerPositionLimit, -1, 1),
                                np.clip(robot.model.upperPositionLimit, -1, 1))
    q[0:3] = rng.uniform(-0.5, 0.5, 3)
    q[3:7] = pin.Quaternion(pin.exp3(rng.uniform(-1.0, 1.0, 3))).coeffs()
    return q


def _assert_hop_passes(hop, band=FLIGHT_RATIO_BAND):
    """The acceptance criteria ``bcr-hop sim`` claims (sim/monitor.py), and today's flight."""
    label = f'hop {hop.index} ({hop.name})'
    assert hop.plan_error == '', label
    assert not hop.fell, label
    assert hop.max_tilt_deg < MAX_TILT_DEG < FALL_TILT_DEG, (label, hop.max_tilt_deg)
    assert not hop.non_sole_contact, (label, hop.non_sole_geoms)
    assert hop.flight_time_measured >= MIN_FLIGHT_FRACTION * hop.flight_time_planned, label
    low, high = band
    assert low * hop.flight_time_planned <= hop.flight_time_measured \
        <= high * hop.flight_time_planned, (label, hop.flight_time_measured)
    assert 0.0 <= hop.liftoff_time < hop.landing_time, label
    assert hop.landing_error <= MAX_LANDING_ERROR, (label, hop.landing_error)
    assert hop.failures() == [], label


def test_mujoco_and_pinocchio_agree_on_mass_com_soles_and_trunk(robot, sim):
    rng = np.random.default_rng(7)
    data = mujoco.MjData(sim.model)
    assert sim.model.body_subtreemass[sim.root_body_id] == pytest.approx(robot.mass, rel=1e-12)
    for _ in range(10):
        q = _random_configuration(robot, rng)
        sim.set_state(data, q)
        com, _ = sim.com_state(data)
        np.testing.assert_allclose(com, robot.com_position(q), atol=1e-10)
        left, right = sim.sole_poses(data)
        for pose, transform in ((left, robot.left_sole_transform(q)),
                                (right, robot.right_sole_transform(q))):
            np.testing.assert_allclose(pose.position_in_world, transform[:3, 3], atol=1e-10)
        for geom_id, transform in zip(sim.sole_geom_ids, (robot.left_sole_transform(q),
                                                          robot.right_sole_transform(q))):
            np.testing.assert_allclose(data.geom_xmat[geom_id].reshape(3, 3),
                                       transform[:3, :3], atol=1e-10)
        np.testing.assert_allclose(sim.trunk_rotation(data), robot.trunk_transform(q)[:3, :3],
                                   atol=1e-10)
        np.testing.assert_allclose(sim.pin_from_qpos(sim.qpos_from_pin(q)), q, atol=1e-12)


def test_velocity_maps_agree_on_the_com_velocity(robot, sim):
    rng = np.random.default_rng(11)
    data = mujoco.MjData(sim.model)
    pin_data = robot.model.createData()
    for _ in range(10):
        q = _random_configuration(robot, rng)
        v = rng.uniform(-1.0, 1.0, robot.nv)
        sim.set_state(data, q, v)
        _, com_velocity = sim.com_state(data)
        pin.centerOfMass(robot.model, pin_data, q, v)
        np.testing.assert_allclose(com_velocity, pin_data.vcom[0], atol=1e-10)
        np.testing.assert_allclose(sim.pin_v_from_qvel(data.qpos, data.qvel), v, atol=1e-12)


def test_joints_are_matched_by_name_and_every_joint_has_its_actuators(robot, sim):
    model = sim.model
    assert model.nu == 3 * len(robot.joint_names)
    for index, name in enumerate(robot.joint_names):
        assert model.joint(name).qposadr[0] == sim.joint_qpos_adr[index]
        for ids in (sim.position_actuator_ids, sim.velocity_actuator_ids,
                    sim.torque_actuator_ids):
            assert model.actuator_trnid[ids[index], 0] == model.joint(name).id
    # the URDF effort limits clamp the actuators (effort_scale = 1)
    limits = model.jnt_actfrcrange[[model.joint(n).id for n in robot.joint_names], 1]
    np.testing.assert_allclose(limits, robot.joint_effort_limit)


def test_only_the_sole_boxes_of_the_feet_collide(sim):
    model = sim.model
    foot_bodies = {int(model.geom_bodyid[g]) for g in sim.sole_geom_ids}
    for geom_id in range(model.ngeom):
        if int(model.geom_bodyid[geom_id]) in foot_bodies and geom_id not in sim.sole_geom_ids:
            assert model.geom_contype[geom_id] == 0 and model.geom_conaffinity[geom_id] == 0


def test_support_polygon_and_margin_on_random_points():
    rng = np.random.default_rng(3)
    for _ in range(50):
        points = rng.uniform(-1.0, 1.0, (12, 2))
        hull = support_polygon(points)
        for point in points:   # every point inside or on the hull
            assert polygon_margin(point, hull) >= -1e-12
        centroid = hull.mean(axis=0)
        assert polygon_margin(centroid, hull) > 0.0
        outside = np.array([2.0, rng.uniform(-1.0, 1.0)])
        assert polygon_margin(outside, hull) < 0.0
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert polygon_margin(np.array([0.5, 0.25]), square) == pytest.approx(0.25)


def test_sim_config_rejects_bad_values():
    with pytest.raises(ConfigError, match='kp'):
        SimConfig(kp=-1.0)
    with pytest.raises(ConfigError, match='substeps'):
        SimConfig(substeps=0)
    with pytest.raises(ConfigError, match='contact_timeconst'):
        SimConfig(contact_timeconst=1e-4)
    with pytest.raises(ConfigError, match='hop_index'):
        run_closed_loop(demo_goals()[:1], pushes=[PushSpec(3)])


def test_every_hop_of_the_sim_sequence_meets_the_acceptance_criteria():
    # all 7 hop kinds of `bcr-hop sim --sequence sim --no-ros` (about 6 s of CPU)
    goals = demo_goals()
    result = run_closed_loop(goals)
    assert [hop.name for hop in result.hops] == [name for name, _ in goals]
    for hop in result.hops:
        _assert_hop_passes(hop)
        assert hop.min_zmp_margin >= -1e-3   # CoP inside the support polygon (1 mm slack)
    assert result.passed and result.failures == ()
    # every later hop was planned from the measured state (not the planned rest state)
    for hop in result.hops[1:]:
        assert np.linalg.norm(hop.start_com_velocity) > 0.0, hop.name
    table = format_table(result.hops)
    assert all(name in table for name, _ in goals)


def test_a_push_before_a_hop_is_replanned_from_and_absorbed():
    goals = [('in place', HopGoal(np.array([0.0, 0.0])))]
    result = run_closed_loop(goals, pushes=[PushSpec(0, (0.0, 0.1, 0.0))])
    (push,) = result.pushes
    assert push['com_velocity_after'][1] > 0.05          # the push was real
    hop = result.hops[0]
    assert hop.start_com_velocity[1] > 0.05              # planned from the disturbed state
    _assert_hop_passes(hop)


def test_the_monitor_reports_a_fall_and_non_sole_contacts(robot):
    loop = ClosedLoopSim()
    q = np.array(loop.q_reference)
    q[2] = 0.05                                          # lying on its side on the floor
    q[3:7] = pin.Quaternion(pin.exp3(np.array([1.5, 0.0, 0.0]))).coeffs()
    loop.sim.set_state(loop.data, q)
    loop.monitor.begin(loop.data, 0, 'down', HopGoal(np.zeros(2)), loop.params, np.zeros(3),
                       np.zeros(3))
    loop.monitor.start_com_z = 0.26
    for _ in range(20):
        loop.track_configuration(q)
    hop = loop.monitor.end(loop.data)
    assert hop.fell and hop.non_sole_contact and hop.max_tilt_deg > 45.0
    reasons = hop.failures()
    assert any('fell' in reason for reason in reasons)
    assert any('non-sole contact' in reason for reason in reasons)


def test_two_hops_through_the_ros_node_in_sim_time_lockstep():
    from bcr_hop_planner.ros.sim_driver import run_ros_sim
    result = run_ros_sim(demo_goals()[:2], timeout=60.0)
    assert len(result.hops) == 2
    for hop in result.hops:
        _assert_hop_passes(hop, CONTACT_FLIGHT_RATIO_BAND)
    assert result.timing['node_ticks'] == result.control_ticks


def test_the_node_replans_from_a_pushed_state_and_lands_upright():
    from bcr_hop_planner.ros.sim_driver import run_ros_sim
    goals = [demo_goals()[0], ('in place', HopGoal(np.array([0.04, 0.0])))]
    result = run_ros_sim(goals, pushes=[PushSpec(1, (0.0, 0.1, 0.0))], timeout=60.0)
    (push,) = result.pushes
    assert push['com_velocity_after'][1] > 0.05
    assert len(result.hops) == 2
    # the node planned the hop from the disturbed COM estimate it was sent
    assert result.hops[1].start_com_velocity[1] == pytest.approx(
        push['com_velocity_after'][1], abs=0.02)
    for hop in result.hops:
        _assert_hop_passes(hop, CONTACT_FLIGHT_RATIO_BAND)


def test_cli_sim_json_has_the_per_hop_keys():
    from bcr_hop_planner.cli.main import main
    out = io.StringIO()
    with redirect_stdout(out):
        code = main(['sim', '--no-ros', '--hops', '1', '--json'])
    report = json.loads(out.getvalue())
    assert code == 0 and report['passed'] is True
    (hop,) = report['hops']
    for key in ('flight_time_planned', 'flight_time_measured', 'landing_error', 'max_tilt_deg',
                'non_sole_contact', 'fell', 'min_zmp_margin', 'bounces',
                'torque_saturated_fraction'):
        assert key in hop
    assert hop['flight_time_planned'] == pytest.approx(0.1)


def test_offscreen_rendering_writes_an_animated_gif(tmp_path):
    script = (
        'import numpy as np\n'
        'from PIL import Image\n'
        'from bcr_hop_planner.planning.config import standing_start\n'
        'from bcr_hop_planner.robot.model import default_robot\n'
        'from bcr_hop_planner.robot.ik import standing_configuration\n'
        'from bcr_hop_planner.sim.mujoco_model import SimModel\n'
        'from bcr_hop_planner.sim.render import render_frames, write_gif\n'
        'robot = default_robot(); sim = SimModel(robot)\n'
        'q = standing_configuration(robot, standing_start())\n'
        'qpos = np.array([sim.qpos_from_pin(q)] * 3); qpos[1:, 0] += [0.02, 0.04]\n'
        'images = render_frames(sim, qpos, 64, 48)\n'
        'assert images[0].shape == (48, 64, 3) and images[0].std() > 5.0\n'
        f'print(write_gif(images, {str(tmp_path / "hops.gif")!r}))\n')
    env = dict(os.environ, MUJOCO_GL='egl')
    done = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                          text=True, timeout=60, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    from PIL import Image
    with Image.open(tmp_path / 'hops.gif') as gif:
        assert gif.n_frames == 3


def test_the_ros_sim_sends_goals_as_the_robot_consumes_them():
    """A long run never overflows the node's goal queue: at most GOAL_WINDOW goals are out."""
    from bcr_hop_planner.ros.sim_driver import _Sequencer, GOAL_WINDOW
    goals = [(f'hop {k}', HopGoal(np.array([0.01 * k, 0.0]))) for k in range(100)]
    sequencer = _Sequencer(loop=None, goals=goals, params=None)
    assert sequencer.goals_to_send(0.0, settle_time=0.3) is None  # still settling
    first = sequencer.goals_to_send(0.3, settle_time=0.3)
    assert len(first) == GOAL_WINDOW and sequencer.goals_to_send(0.31, 0.3) is None
    sent = list(first)
    for k in range(len(goals)):  # the node starts one hop after the other
        sequencer.next_goal = k + 1
        batch = sequencer.goals_to_send(0.31 + k, 0.3) or []
        sent += batch
        assert sequencer.goals_sent - sequencer.next_goal <= GOAL_WINDOW
    assert [g.landing_midpoint_in_world[0] for g in sent] == [
        g.landing_midpoint_in_world[0] for _, g in goals]


@pytest.mark.parametrize('argv', [
    ['sim', '--json'],                                          # the default run, 6 hops
    ['sim', '--json', '--sequence', 'random', '--seed', '1', '--hops', '20',
     '--push-every', '10'],                                     # 20 random hops, 2 pushes
], ids=['default', 'random-20-pushes'])
def test_the_cli_sim_runs_through_the_node_pass(argv):
    """What a newcomer runs: `bcr-hop sim` and a 20-hop random run with pushes, both PASS."""
    from bcr_hop_planner.cli.main import main
    out = io.StringIO()
    with redirect_stdout(out):
        code = main(argv)
    report = json.loads(out.getvalue())
    assert code == 0 and report['passed'] is True, report.get('failures')
    hops = int(argv[argv.index('--hops') + 1]) if '--hops' in argv else 6
    assert len(report['hops']) == hops
    for hop in report['hops']:
        assert hop['landing_error'] <= 0.010 and hop['max_tilt_deg'] < 20.0, hop
        assert not hop['fell'] and not hop['non_sole_contact'], hop
