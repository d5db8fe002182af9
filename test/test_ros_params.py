"""Parameter specs, descriptors, validation and the shipped params file (real rclpy nodes)."""

from __future__ import annotations

import dataclasses

from dataclasses import fields
import os

import pytest
import rclpy
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
from rcl_interfaces.msg import ParameterType
import yaml

from bcr_hop_planner.ros import params as ros_params
from bcr_hop_planner.planning.config import FootGeometry, HopParams, shipped_hop_params
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.robot.ik import IkWeights

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(ROOT, 'config', 'planner.yaml')


def test_every_dataclass_field_is_a_parameter_with_a_description_and_unit():
    names = {spec.name for spec in ros_params.PARAMETER_SPECS}
    assert {f'hop.{f.name}' for f in fields(HopParams)} <= names
    assert {f'feet.{f.name}' for f in fields(FootGeometry)} <= names
    assert {f'ik.{f.name}' for f in fields(IkWeights)} <= names
    assert all(spec.read_only for spec in ros_params.IK_SPECS)  # the IK is built at start
    for required in ('control_rate_hz', 'world_frame', 'com_state_timeout_s',
                     'goal_queue_size', 'urdf_path'):
        assert required in names
    for spec in ros_params.PARAMETER_SPECS:
        descriptor = spec.descriptor()
        assert descriptor.description and f'[{spec.unit}]' in descriptor.description
        if spec.ros_type == ParameterType.PARAMETER_DOUBLE and spec.low is not None:
            assert descriptor.floating_point_range[0].from_value <= spec.default
            assert spec.default <= descriptor.floating_point_range[0].to_value


#: The node's hop defaults: the dataclass's (the paper's numbers), except what
#: ros_params.NODE_DEFAULTS sets for the shipped robot (measured in MuJoCo).
NODE_HOP_PARAMS = dataclasses.replace(HopParams(), z1=0.25, z2=0.255, zT=0.25,
                                      lift_height=0.01, touchdown_force=30.0,
                                      max_hop_distance=0.06)


def test_defaults_build_the_dataclass_defaults():
    assert ros_params.NODE_DEFAULTS == {
        'hop.z1': 0.25, 'hop.z2': 0.255, 'hop.zT': 0.25, 'hop.lift_height': 0.01,
        'hop.touchdown_force': 30.0, 'hop.max_hop_distance': 0.06}
    assert NODE_HOP_PARAMS == shipped_hop_params()
    assert HopParams().max_hop_distance == 0.28  # the planner's reach: the leg
    assert (HopParams().z1, HopParams().z2, HopParams().zT) == (0.27, 0.28, 0.27)  # Sec. IV
    config = ros_params.config_from_values({})
    assert config.params == NODE_HOP_PARAMS and config.feet == FootGeometry()
    assert config.ik_weights == IkWeights()  # the IK's own defaults, unchanged
    assert config.settings.limit_output  # output safety is on unless switched off
    assert not ros_params.config_from_values({'limit_output': False}).settings.limit_output
    assert config.control_rate_hz == 500 and config.world_frame == 'world'
    assert config.diagnostics_every_ticks == 50


@pytest.mark.parametrize('values, message', [
    ({'hop.T2': 0.1}, 'T2'),                       # cross-field: T2 after T1
    ({'hop.q': [1.0, 2.0, 0.0, 1.0]}, 'q'),
    ({'hop.zmp_mode': 'magic'}, 'zmp_mode'),
    ({'hop.beta': 1.0}, 'beta'),
    ({'feet.width': 0.2}, 'overlap'),
    ({'control_rate_hz': 5000}, 'control_rate_hz'),
    ({'world_frame': ''}, 'world_frame'),
    ({'no_such': 1}, 'unknown'),
    ({'ik.posture': 1.5}, 'ik.posture'),            # ROS range
    ({'ik.soft_progress': 0.0}, 'soft_progress'),   # IkWeights' own check
    ({'plan_ahead_s': -0.01}, 'plan_ahead_s'),
])
def test_bad_values_are_rejected_naming_the_value(values, message):
    with pytest.raises(ConfigError, match=message):
        ros_params.config_from_values(values)


def flatten(tree: dict, prefix: str = '') -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def test_the_params_file_lists_every_parameter_with_a_unit_comment():
    with open(PARAMS_FILE, encoding='utf-8') as stream:
        text = stream.read()
    values = flatten(yaml.safe_load(text)['/**']['ros__parameters'])
    assert set(values) == set(ros_params.SPECS_BY_NAME)
    assert ros_params.config_from_values(values).params == NODE_HOP_PARAMS
    lines_by_name = {}
    group = ''
    for line in text.splitlines():
        key = line.strip().partition(':')[0]
        if line.startswith('    ') and not line.startswith('      '):
            group = key if line.rstrip().endswith(':') else ''
            if group:
                continue
        lines_by_name[f'{group}.{key}' if group and line.startswith('      ') else key] = line
    for spec in ros_params.PARAMETER_SPECS:
        assert f'# [{spec.unit}]' in lines_by_name[spec.name]


def test_the_params_file_loads_through_ros_arguments(context):
    node = rclpy.create_node('planner_node', context=context,
                             cli_args=['--ros-args', '--params-file', PARAMS_FILE])
    try:
        config = ros_params.declare_parameters(node)
        assert config.params == NODE_HOP_PARAMS
        assert node.describe_parameter('hop.T1').description.startswith('Lift-off time')
    finally:
        node.destroy_node()


def test_ik_weights_from_a_params_file_reach_the_nodes_ik(context, tmp_path):
    from bcr_hop_planner.ros.node import HopPlannerNode
    params = tmp_path / 'ik.yaml'
    params.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n    ik:\n'
                      '      trunk_attitude: 0.01\n      angular_momentum: 10.0\n'
                      '      max_iterations: 6\n')
    node = HopPlannerNode(context=context, cli_args=['--ros-args', '--params-file',
                                                     str(params)])
    try:
        weights = node.controller._ik.weights
        assert (weights.trunk_attitude, weights.angular_momentum) == (0.01, 10.0)
        assert weights.max_iterations == 6 and weights.com == IkWeights().com
        assert node.describe_parameter('ik.angular_momentum').read_only
    finally:
        node.destroy_node()


def test_overrides_out_of_range_are_refused_by_ros(context):
    node = rclpy.create_node('planner_node', context=context, parameter_overrides=[
        Parameter('hop.T1', value=-0.5)])
    try:
        with pytest.raises(InvalidParameterValueException):
            ros_params.declare_parameters(node)
    finally:
        node.destroy_node()


def test_the_on_set_check_rejects_inconsistent_changes_with_a_reason(context):
    node = rclpy.create_node('planner_node', context=context)
    try:
        ros_params.declare_parameters(node)
        node.add_on_set_parameters_callback(
            lambda parameters: ros_params.validate_changes(node.get_parameter, parameters)[0])
        result = node.set_parameters([Parameter('hop.T1', value=0.35)])[0]  # after T2
        assert not result.successful and 'T2' in result.reason
        assert node.get_parameter('hop.T1').value == 0.2
        result = node.set_parameters([Parameter('hop.zmp_mode', value='wrong')])[0]
        assert not result.successful and 'zmp_mode' in result.reason
        both = node.set_parameters_atomically([Parameter('hop.T2', value=0.4),
                                               Parameter('hop.T', value=0.6)])
        assert both.successful
        assert node.get_parameter('hop.T').value == 0.6
        result = node.set_parameters([Parameter('control_rate_hz', value=1000)])[0]
        assert not result.successful  # read-only: needs a restart
    finally:
        node.destroy_node()


def test_the_parameter_table_has_one_row_per_parameter():
    table = ros_params.parameter_table_markdown().splitlines()
    assert len(table) == 2 + len(ros_params.PARAMETER_SPECS)
    assert all(f'`{spec.name}`' in '\n'.join(table) for spec in ros_params.PARAMETER_SPECS)


def test_the_readme_parameter_table_is_the_generated_one():
    with open(os.path.join(ROOT, 'docs', 'parameters.md'), encoding='utf-8') as stream:
        readme = stream.read()
    assert ros_params.parameter_table_markdown() in readme, (
        'regenerate it: python -m bcr_hop_planner.ros.params --table')
