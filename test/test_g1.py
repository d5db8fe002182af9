"""Unitree G1 from config/g1.yaml: sole frames added, joints locked, values from the URDF."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.bags.bag import flat_parameters
from bcr_hop_planner.exceptions import BcrError, ConfigError, ModelError
from bcr_hop_planner.planning.config import shipped_hop_params
from bcr_hop_planner.robot.hop_bounds import hop_bounds
from bcr_hop_planner.robot.urdf_edit import parse_named_angles
from bcr_hop_planner.ros import params as ros_params

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def g1_values() -> dict:
    return flat_parameters((CONFIG / 'g1.yaml').read_text('utf8'))


def g1_robot():
    config = ros_params.config_from_values(g1_values())
    return config, ros_params.load_configured_robot(config)


def full_g1_model() -> pin.Model:
    path = ros_params.resolve_urdf_path(g1_values()['urdf_path'])
    return pin.buildModelFromUrdf(path, pin.JointModelFreeFlyer())


def test_g1_loads_from_its_params_file_with_12_leg_joints_and_added_soles():
    config, robot = g1_robot()
    assert robot.model.name == 'g1_29dof_rev_1_0'
    assert len(robot.joint_names) == 12
    assert all(('hip' in n or 'knee' in n or 'ankle' in n) for n in robot.joint_names)
    assert robot.model.existFrame('l_sole') and robot.model.existFrame('r_sole')
    assert robot.characteristic_length == 1.32
    assert abs(robot.mass - 33.34114202) < 1e-6  # locking keeps every link's mass
    assert set(config.derived) >= {'start.com_height', 'feet.length', 'hop.z1',
                                   'hop.max_com_height'}


def test_the_added_sole_frames_sit_at_the_offset_of_the_ankle_roll_links():
    _, robot = g1_robot()
    q = robot.reference_configuration()
    for side, sign in (('left', 1.0), ('right', -1.0)):
        ankle = robot.frame_transform(q, f'{side}_ankle_roll_link')
        sole = robot.frame_transform(q, f'{side[0]}_sole')
        expected = ankle[:3, :3] @ np.array([0.035, sign * 0.0, -0.035]) + ankle[:3, 3]
        np.testing.assert_allclose(sole[:3, 3], expected, atol=1e-12)
        np.testing.assert_allclose(sole[:3, :3], ankle[:3, :3], atol=1e-12)


def test_locked_joints_keep_the_links_where_the_full_model_puts_them():
    _, robot = g1_robot()
    full = full_g1_model()
    data = full.createData()
    locked = dict(parse_named_angles(g1_values()['robot.locked_joints']))
    posture = dict(parse_named_angles(g1_values()['robot.reference_posture']))
    q_full = pin.neutral(full)
    for joint_id in range(2, full.njoints):
        name = full.names[joint_id]
        q_full[full.joints[joint_id].idx_q] = locked.get(name, posture.get(name, 0.0))
    pin.framesForwardKinematics(full, data, q_full)
    q = robot.reference_configuration()
    for link in ('torso_link', 'left_wrist_yaw_link', 'right_elbow_link', 'left_ankle_roll_link'):
        expected = data.oMf[full.getFrameId(link)].homogeneous
        np.testing.assert_allclose(robot.frame_transform(q, link), expected, atol=1e-9)
    np.testing.assert_allclose(pin.centerOfMass(full, data, q_full),
                               robot.com_position(q), atol=1e-9)


def test_derived_values_match_pinocchio_directly():
    config, robot = g1_robot()
    full = full_g1_model()
    data = full.createData()
    # standing COM height: the posture, the soles' mean height at z = 0
    q = robot.reference_configuration()
    pin.framesForwardKinematics(robot.model, robot.data, q)
    soles = [robot.data.oMf[robot.model.getFrameId(n)].translation[2]
             for n in ('l_sole', 'r_sole')]
    com = pin.centerOfMass(robot.model, robot.data, q)
    assert config.start.com.position_in_world[2] == pytest.approx(com[2] - np.mean(soles),
                                                                  abs=1e-12)
    # sole size: pinocchio's collision spheres of the ankle roll link, in the sole frame
    path = ros_params.resolve_urdf_path(g1_values()['urdf_path'])
    share = str(Path(path).parents[3].parent)
    geometry = pin.buildGeomFromUrdf(full, path, pin.GeometryType.COLLISION, package_dirs=[share])
    ankle = full.getJointId('left_ankle_roll_joint')
    spheres = [g for g in geometry.geometryObjects
               if g.parentJoint == ankle and hasattr(g.geometry, 'radius')
               and not hasattr(g.geometry, 'halfLength')]
    assert len(spheres) == 4
    bottoms = np.array([g.placement.translation - [0.0, 0.0, g.geometry.radius] for g in spheres])
    in_sole = bottoms - np.array([0.035, 0.0, -0.035])
    np.testing.assert_allclose(in_sole[:, 2], 0.0, atol=1e-12)
    assert config.feet.length == pytest.approx(2 * np.abs(in_sole[:, 0]).max(), abs=1e-12)
    assert config.feet.width == pytest.approx(2 * np.abs(in_sole[:, 1]).max(), abs=1e-12)
    # feet separation: the ankle roll links' lateral distance
    pin.framesForwardKinematics(full, data, pin.neutral(full))
    y = [data.oMf[full.getFrameId(f'{side}_ankle_roll_link')].translation[1]
         for side in ('left', 'right')]
    assert config.feet.half_separation == pytest.approx(0.5 * (y[0] - y[1]), abs=1e-9)
    # heights: the shipped robot's scaled by the standing COM height; bounds from the legs
    ratio = config.start.com.position_in_world[2] / 0.26
    for name in ('z1', 'z2', 'zT'):
        assert getattr(config.params, name) == getattr(shipped_hop_params(), name) * ratio
    bounds = hop_bounds(robot, com_height=config.params.z1, gravity=config.params.gravity)
    for name in ('max_takeoff_duration', 'max_flight_apex', 'min_com_height', 'max_com_height',
                 'max_com_offset'):
        assert getattr(config.params, name) == bounds[name]


def test_the_shipped_robot_keeps_its_numbers_bit_identical():
    shipped = ros_params.config_from_values({})
    assert shipped.derived == {}
    scaled = ros_params.config_from_values({'hop.z1': 0.0, 'hop.z2': 0.0, 'hop.zT': 0.0})
    assert (scaled.params.z1, scaled.params.z2, scaled.params.zT) == (0.25, 0.255, 0.25)
    assert replace(scaled.params) == shipped.params


def test_a_g1_without_sole_parents_lists_the_candidate_frames():
    values = {k: v for k, v in g1_values().items()
              if k not in ('robot.left_sole_parent', 'robot.right_sole_parent',
                           'robot.sole_offset_xyz')}
    with pytest.raises(ModelError) as error:
        ros_params.config_from_values(values)
    text = str(error.value)
    assert "left_sole_frame='l_sole' is not a frame of model 'g1_29dof_rev_1_0'" in text
    assert 'left_ankle_roll_link' in text and 'left_sole_parent' in text
    wrong = {**g1_values(), 'robot.left_sole_parent': 'left_ankle'}
    with pytest.raises(ModelError, match="left_sole_parent='left_ankle'.*left_ankle_roll_link"):
        ros_params.config_from_values(wrong)


@pytest.mark.parametrize('name, value, error', [
    ('robot.reference_posture', 'left_knee_joint 1.4', ConfigError),
    ('robot.reference_posture', 'left_knee: 1.4', ModelError),
    ('robot.locked_joints', 'l_sole: 0.0', ModelError),
    ('robot.right_sole_parent', '', ConfigError),
])
def test_bad_robot_parameters_are_clear_errors(name, value, error):
    with pytest.raises(error) as raised:
        ros_params.config_from_values({**g1_values(), name: value})
    assert isinstance(raised.value, BcrError)


def test_mujoco_builds_g1_from_its_urdf_with_meshes_sole_boxes_and_effort_scaled_gains():
    from bcr_hop_planner.sim.mujoco_model import KP_PER_EFFORT, scaled_sim_config, SimModel
    import mujoco
    config, robot = g1_robot()
    sim = SimModel(robot, scaled_sim_config(robot), config.feet)
    assert sim.model.nmesh > 0
    assert sim.model.nu == 3 * 12
    data = sim.make_data(robot.reference_configuration())
    for geom_id, frame in zip(sim.sole_geom_ids, ('l_sole', 'r_sole')):
        bottom = data.geom_xpos[geom_id] - data.geom_xmat[geom_id].reshape(3, 3)[:, 2] * 0.005
        np.testing.assert_allclose(bottom, robot.frame_transform(
            robot.reference_configuration(), frame)[:3, 3], atol=1e-9)
    for index, name in enumerate(robot.joint_names):
        actuator = sim.position_actuator_ids[index]
        effort = robot.joint_effort_limit[index]
        assert sim.model.actuator_gainprm[actuator, 0] == pytest.approx(KP_PER_EFFORT * effort)
        joint = sim.model.joint(name).id
        assert sim.model.jnt_actfrcrange[joint, 1] == pytest.approx(effort)
    del mujoco


def run_g1_sim(*extra: str, params_file: Path = CONFIG / 'g1.yaml') -> tuple[int, dict]:
    """``bcr-hop sim --params-file config/g1.yaml --json [extra]``: exit code and report."""
    import io
    import json
    from contextlib import redirect_stdout

    from bcr_hop_planner.cli.main import main
    out = io.StringIO()
    with redirect_stdout(out):
        code = main(['sim', '--params-file', str(params_file), '--json', *extra])
    return code, json.loads(out.getvalue())


def assert_g1_hopped_the_demo(code: int, report: dict, joints: int = 12) -> None:
    from bcr_hop_planner.sim.monitor import MAX_LANDING_ERROR, MAX_TILT_DEG
    assert report['robot']['name'] == 'g1_29dof_rev_1_0' and report['robot']['joints'] == joints
    assert [hop['name'] for hop in report['hops']] == [
        'forward', 'backward', 'lateral', 'diagonal', 'turn', 'in place']
    for hop in report['hops']:
        assert not hop['fell'] and not hop['non_sole_contact'] and hop['plan_error'] == ''
        assert hop['landing_error'] <= MAX_LANDING_ERROR, hop
        assert hop['max_tilt_deg'] < MAX_TILT_DEG, hop
        assert hop['flight_time_measured'] >= 0.5 * hop['flight_time_planned'], hop
    assert report['passed'] is True and report['failures'] == [] and code == 0


def test_g1_hops_the_demo_sequence_in_mujoco_in_process():
    code, report = run_g1_sim('--no-ros')
    assert report['mode'] == 'no-ros'
    assert_g1_hopped_the_demo(code, report)


def test_g1_hops_with_its_arms_free_given_a_large_upper_body_motion_cost(tmp_path):
    import yaml
    document = yaml.safe_load((CONFIG / 'g1.yaml').read_text('utf8'))
    parameters = document['/**']['ros__parameters']
    locked = dict(parse_named_angles(parameters['robot']['locked_joints']))
    posture = dict(parse_named_angles(parameters['robot']['reference_posture']))
    arms = {name: angle for name, angle in locked.items() if 'waist' not in name}
    assert len(arms) == 14
    parameters['robot']['locked_joints'] = ', '.join(
        f'{name}: {angle}' for name, angle in locked.items() if name not in arms)
    parameters['robot']['reference_posture'] = ', '.join(
        f'{name}: {angle}' for name, angle in {**posture, **arms}.items())
    parameters['ik']['upper_body_motion_cost'] = 1e-2
    path = tmp_path / 'g1_arms_free.yaml'
    path.write_text(yaml.safe_dump(document), encoding='utf8')
    code, report = run_g1_sim('--no-ros', params_file=path)
    assert report['robot']['joints'] == 26
    assert_g1_hopped_the_demo(code, report, joints=26)


@pytest.mark.ros
def test_g1_hops_the_demo_sequence_in_mujoco_through_the_node():
    code, report = run_g1_sim()
    assert report['mode'] == 'ros'
    assert report['timing']['node_ticks'] == report['control_ticks']
    assert_g1_hopped_the_demo(code, report)


@pytest.mark.ros
def test_the_node_runs_g1_from_its_params_file_and_hops(context):
    from geometry_msgs.msg import PoseArray
    from lockstep import Lockstep, RATE_HZ
    from rclpy.parameter import Parameter

    from bcr_hop_planner.ros import messages as rm
    config, robot = g1_robot()
    run = Lockstep(context, overrides=[Parameter(name, value=value)
                                       for name, value in g1_values().items()])
    try:
        assert tuple(run.joint_states[-1].name) == robot.joint_names
        poses = rm.goal_poses([(0.0, 0.0, 0.0)])  # one hop in place
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(int(1.0 * RATE_HZ))
        assert run.node.controller.hops_completed == 1
        com = run.com[-1].point
        np.testing.assert_allclose([com.x, com.y, com.z], [0.0, 0.0, config.params.zT],
                                   atol=1e-3)
    finally:
        run.close()
