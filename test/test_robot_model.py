"""Robot model layer: the shipped UT-mu2-like URDF, loading any URDF, and clear errors."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import sys
import xml.etree.ElementTree as ElementTree

from fixtures import TALOS_CONFIG, TALOS_FEET, talos_urdf_path
import numpy as np
import pinocchio as pin
import pytest

from bcr_hop_planner.planning.config import FootGeometry, standing_start
from bcr_hop_planner.exceptions import ModelError
from bcr_hop_planner.robot.ik import standing_configuration
from bcr_hop_planner.robot.model import (
    default_robot, default_urdf_path, describe, load_robot, RobotConfig, RobotModel)

LEG_JOINTS = ('hip_yaw', 'hip_roll', 'hip_pitch', 'knee', 'ankle_pitch', 'ankle_roll')
ARM_JOINTS = ('shoulder_pitch', 'shoulder_roll', 'arm_yaw', 'elbow')


@pytest.fixture(scope='module')
def robot() -> RobotModel:
    return default_robot()


@pytest.fixture(scope='module')
def talos() -> RobotModel:
    return load_robot(talos_urdf_path(), config=TALOS_CONFIG)


def upright(robot: RobotModel) -> np.ndarray:
    """All joints at 0, base raised so that the soles touch z = 0."""
    q = robot.configuration_from_joints(np.eye(4), np.zeros(len(robot.joint_names)))
    q[2] -= robot.left_sole_transform(q)[2, 3]
    return q


def urdf_tree() -> ElementTree.Element:
    return ElementTree.parse(default_urdf_path()).getroot()


# ---- the shipped robot --------------------------------------------------------------------
def test_shipped_robot_has_20_joints_6_per_leg_4_per_arm(robot):
    expected = tuple(f'{side}_{joint}' for side in 'lr' for joint in LEG_JOINTS) + tuple(
        f'{side}_{joint}' for side in 'lr' for joint in ARM_JOINTS)
    assert robot.joint_names == expected
    assert robot.nq == 7 + 20 and robot.nv == 6 + 20


def test_shipped_robot_mass_height_and_upright_com_match_ut_mu2(robot):
    q = upright(robot)
    assert robot.mass == pytest.approx(7.5, abs=0.05)
    assert robot.com_position(q)[2] == pytest.approx(0.30, abs=0.01)
    # Height: the highest point of the collision geometry when upright.
    geometry = pin.buildGeomFromUrdfString(robot.model, open(default_urdf_path()).read(),
                                           pin.GeometryType.COLLISION)
    geometry_data = geometry.createData()
    pin.forwardKinematics(robot.model, robot.data, q)
    pin.updateGeometryPlacements(robot.model, robot.data, geometry, geometry_data)
    top = -np.inf
    for index, obj in enumerate(geometry.geometryObjects):
        placement = geometry_data.oMg[index]
        shape = obj.geometry
        if hasattr(shape, 'halfSide'):
            half = np.array(shape.halfSide)
        else:  # cylinder along its z axis
            half = np.array([shape.radius, shape.radius, shape.halfLength])
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1)
                            for sz in (-1, 1)]) * half
        top = max(top, float((placement.rotation @ corners.T)[2].max()
                             + placement.translation[2]))
    assert top == pytest.approx(0.54, abs=0.005)
    specs = describe(robot)
    assert specs['height_upright_m'] == pytest.approx(top, abs=1e-12)
    assert specs['mass_kg'] == pytest.approx(robot.mass)
    assert specs['com_upright_m'][2] == pytest.approx(robot.com_position(q)[2])


def test_soles_are_on_the_ground_at_plus_minus_0_0485_when_upright(robot):
    q = upright(robot)
    left, right = robot.left_sole_transform(q), robot.right_sole_transform(q)
    np.testing.assert_allclose(left[:3, 3], [0.0, 0.0485, 0.0], atol=1e-12)
    np.testing.assert_allclose(right[:3, 3], [0.0, -0.0485, 0.0], atol=1e-12)
    np.testing.assert_allclose(left[:3, :3], np.eye(3), atol=1e-12)


def test_every_inertia_is_physically_valid(robot):
    for index, inertia in enumerate(robot.model.inertias[1:], start=1):
        eigenvalues = np.linalg.eigvalsh(np.array(inertia.inertia))
        assert inertia.mass > 0.0, robot.model.names[index]
        assert eigenvalues.min() > 0.0, robot.model.names[index]
        a, b, c = sorted(eigenvalues)
        assert a + b >= c * (1.0 - 1e-9), robot.model.names[index]


def test_joint_limits_are_finite_and_ordered(robot):
    assert np.all(robot.joint_position_lower < robot.joint_position_upper)
    assert np.all(np.isfinite(robot.joint_position_lower))
    assert np.all(robot.joint_velocity_limit > 0.0)
    assert np.all(robot.joint_effort_limit > 0.0)
    knees = [robot.joint_names.index(n) for n in ('l_knee', 'r_knee')]
    assert np.all(robot.joint_position_lower[knees] == 0.0)


def test_sole_collision_boxes_match_the_default_foot_geometry():
    feet = FootGeometry()
    links = {link.get('name'): link for link in urdf_tree().iter('link')}
    for side in 'lr':
        box = links[f'{side}_sole_plate'].find('collision/geometry/box')
        size = [float(v) for v in box.get('size').split()]
        assert size[:2] == pytest.approx([feet.length, feet.width])


def test_urdf_uses_plain_shapes_only_and_loads_in_mujoco():
    text = open(default_urdf_path()).read()
    assert '<mesh' not in text
    for geometry in urdf_tree().iter('geometry'):
        assert {child.tag for child in geometry} <= {'box', 'cylinder', 'sphere'}
    import mujoco
    model = mujoco.MjModel.from_xml_string(text)  # fixed base: 20 hinge joints
    assert model.nq == 20
    half = FootGeometry().length / 2, FootGeometry().width / 2
    sole_boxes = [model.geom_size[i][:2] for i in range(model.ngeom)
                  if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_BOX
                  and model.body(model.geom_bodyid[i]).name.endswith('_foot')
                  and np.allclose(model.geom_size[i][:2], half)]
    assert len(sole_boxes) == 2


def test_generator_reproduces_the_shipped_urdf():
    path = os.path.join(os.path.dirname(__file__), '..', 'tools', 'make_ut_mu2_urdf.py')
    spec = importlib.util.spec_from_file_location('make_ut_mu2_urdf', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    assert module.build() == open(default_urdf_path()).read()


@pytest.mark.parametrize('com_height', [0.26, 0.27, 0.28])
def test_paper_heights_are_reachable_with_bent_knees(robot, com_height):
    start = standing_start(com_height=com_height)
    q = standing_configuration(robot, start)
    np.testing.assert_allclose(robot.com_position(q), start.com.position_in_world, atol=1e-5)
    np.testing.assert_allclose(robot.left_sole_transform(q)[:3, 3],
                               start.left_foot.position_in_world, atol=1e-5)
    joints = dict(zip(robot.joint_names, robot.joint_positions(q)))
    assert joints['l_knee'] > 0.3 and joints['r_knee'] > 0.3  # far from the stretched knee
    lower, upper = robot.joint_position_lower, robot.joint_position_upper
    assert np.all(robot.joint_positions(q) >= lower) and np.all(robot.joint_positions(q) <= upper)


def test_standing_configuration_follows_footholds_anywhere(robot):
    rng = np.random.default_rng(3)
    for _ in range(3):
        mid = rng.uniform(-1.0, 1.0, 2)
        yaw = float(rng.uniform(-np.pi, np.pi))
        start = standing_start(com_height=0.27, midpoint_in_world=tuple(mid), yaw=yaw,
                               ground_height=float(rng.uniform(-0.1, 0.1)))
        q = standing_configuration(robot, start)
        np.testing.assert_allclose(robot.com_position(q), start.com.position_in_world,
                                   atol=1e-5)
        left = robot.left_sole_transform(q)
        np.testing.assert_allclose(left[:3, 3], start.left_foot.position_in_world, atol=1e-5)
        assert np.arctan2(left[1, 0], left[0, 0]) == pytest.approx(yaw, abs=1e-5)


def test_out_of_reach_stance_raises_model_error(robot):
    with pytest.raises(ModelError, match='cannot stand'):
        standing_configuration(robot, standing_start(com_height=0.45))


# ---- loading ------------------------------------------------------------------------------
def test_string_and_file_give_the_same_model(robot):
    other = load_robot(urdf_xml=open(default_urdf_path()).read())
    assert other.joint_names == robot.joint_names
    q = upright(robot)
    np.testing.assert_allclose(other.com_position(q), robot.com_position(q))


def test_joint_order_from_config_permutes_the_published_positions(robot):
    rng = np.random.default_rng(0)
    order = tuple(rng.permutation(robot.joint_names))
    permuted = load_robot(default_urdf_path(), config=RobotConfig(joint_names=order))
    assert permuted.joint_names == order
    q = robot.configuration_from_joints(
        np.eye(4), rng.uniform(robot.joint_position_lower, robot.joint_position_upper))
    by_name = dict(zip(robot.joint_names, robot.joint_positions(q)))
    np.testing.assert_allclose(permuted.joint_positions(q), [by_name[n] for n in order])
    lower = dict(zip(robot.joint_names, robot.joint_position_lower))
    np.testing.assert_allclose(permuted.joint_position_lower, [lower[n] for n in order])


def test_configuration_from_joints_round_trips(robot):
    rng = np.random.default_rng(1)
    joints = rng.uniform(robot.joint_position_lower, robot.joint_position_upper)
    base = pin.SE3.Random().homogeneous
    q = robot.configuration_from_joints(base, joints)
    np.testing.assert_allclose(robot.joint_positions(q), joints)
    np.testing.assert_allclose(pin.XYZQUATToSE3(q[:7]).homogeneous, base, atol=1e-12)


def test_robot_arrays_are_read_only(robot):
    for array in (robot.joint_position_lower, robot.joint_position_upper,
                  robot.joint_velocity_limit, robot.reference_posture):
        with pytest.raises(ValueError):
            array[0] = 1.0


# ---- a second, different humanoid with no code change ----------------------------------------
def test_talos_loads_and_stands_with_only_a_config(talos):
    assert talos.mass > 80.0 and len(talos.joint_names) > 20
    start = standing_start(TALOS_FEET, com_height=0.87)
    q = standing_configuration(talos, start)
    np.testing.assert_allclose(talos.com_position(q), start.com.position_in_world, atol=1e-5)
    np.testing.assert_allclose(talos.right_sole_transform(q)[:3, 3],
                               start.right_foot.position_in_world, atol=1e-5)
    trunk = talos.trunk_transform(q)[:3, :3]
    np.testing.assert_allclose(trunk[2], [0.0, 0.0, 1.0], atol=1e-5)  # upright


# ---- bad inputs -------------------------------------------------------------------------------
def test_malformed_xml_raises_model_error():
    with pytest.raises(ModelError, match='malformed URDF'):
        load_robot(urdf_xml='<robot name="x"><link name="a"></robot>')


def test_missing_sole_frame_names_the_frame():
    with pytest.raises(ModelError, match="left_sole_frame='left_foot_nope'"):
        load_robot(default_urdf_path(), config=RobotConfig(left_sole_frame='left_foot_nope'))


def test_missing_trunk_frame_raises():
    with pytest.raises(ModelError, match='trunk_frame'):
        load_robot(default_urdf_path(), config=RobotConfig(trunk_frame='chest'))


def test_shipped_frame_names_do_not_fit_talos():
    with pytest.raises(ModelError, match='l_sole'):
        load_robot(talos_urdf_path())


@pytest.mark.parametrize('kwargs, message', [
    ({}, 'exactly one'),
    ({'urdf_path': default_urdf_path(), 'urdf_xml': '<robot/>'}, 'exactly one'),
    ({'urdf_path': '/nonexistent/robot.urdf'}, 'not found'),
    ({'urdf_xml': 'hello'}, 'not URDF'),
])
def test_bad_sources_raise_model_error(kwargs, message):
    with pytest.raises(ModelError, match=message):
        load_robot(**kwargs)


def test_incomplete_joint_order_lists_the_missing_joints():
    with pytest.raises(ModelError, match='r_elbow'):
        load_robot(default_urdf_path(),
                   config=RobotConfig(joint_names=default_robot().joint_names[:-1]))


@pytest.mark.parametrize('kwargs', [
    {'characteristic_length': 0.0}, {'characteristic_length': float('nan')},
    {'joint_names': ('a', 'a')}, {'left_sole_frame': ''}, {'reference_posture': (float('nan'),)},
])
def test_bad_config_raises_model_error(kwargs):
    with pytest.raises(ModelError):
        RobotConfig(**kwargs)


def test_wrong_posture_size_raises():
    with pytest.raises(ModelError, match='reference_posture'):
        load_robot(default_urdf_path(), config=RobotConfig(reference_posture=(0.0, 0.1)))


def test_bad_configuration_vector_raises(robot):
    with pytest.raises(ModelError, match='nq=27'):
        robot.com_position(np.zeros(5))
    q = upright(robot)
    q[9] = np.nan
    with pytest.raises(ModelError, match='finite'):
        robot.joint_positions(q)
