"""robot.* parameters: another humanoid (Talos) from a params file, frames validated by name."""

from __future__ import annotations

from pathlib import Path

from fixtures import talos_urdf_path
from geometry_msgs.msg import PoseArray
from lockstep import Lockstep, RATE_HZ
import numpy as np
import pytest
from rclpy.parameter import Parameter

from bcr_hop_planner.bags.bag import flat_parameters
from bcr_hop_planner.exceptions import ModelError
from bcr_hop_planner.robot.model import default_robot, load_robot, RobotConfig
from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.ros import params as rm_params

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def talos_values() -> dict:
    values = flat_parameters((CONFIG / 'talos.yaml').read_text('utf8'))
    values['urdf_path'] = talos_urdf_path()
    return values


def test_a_wrong_frame_is_refused_with_the_candidate_frames():
    values = {'urdf_path': talos_urdf_path()}  # the shipped robot's frames: not Talos'
    config = rm_params.config_from_values(values)
    with pytest.raises(ModelError) as error:
        rm_params.load_configured_robot(config)
    text = str(error.value)
    assert "left_sole_frame='l_sole' is not a frame of model 'talos'" in text
    assert 'left_sole_link' in text and 'right_sole_link' in text


def test_the_characteristic_length_is_derived_from_the_urdf_unless_given():
    shipped = rm_params.load_configured_robot(rm_params.config_from_values({}))
    assert shipped.characteristic_length == default_robot().characteristic_length == 0.54
    assert shipped.joint_names == default_robot().joint_names
    talos = rm_params.load_configured_robot(rm_params.config_from_values(talos_values()))
    assert talos.characteristic_length == 1.75
    assert talos.config.left_sole_frame == 'left_sole_link'
    assert talos.config.trunk_frame == 'torso_2_link'
    derived = rm_params.load_configured_robot(rm_params.config_from_values(
        {**talos_values(), 'robot.characteristic_length': 0.0}))
    assert 1.2 < derived.characteristic_length < 1.75  # joints only: Talos' meshes not loaded


def test_empty_frame_names_and_negative_lengths_are_config_errors():
    from bcr_hop_planner.exceptions import ConfigError
    with pytest.raises(ConfigError, match='robot.trunk_frame'):
        rm_params.config_from_values({'robot.trunk_frame': ''})
    with pytest.raises(ConfigError, match='robot.characteristic_length'):
        rm_params.config_from_values({'robot.characteristic_length': -1.0})


@pytest.mark.ros
def test_the_node_runs_talos_from_its_params_file_and_hops(context):
    overrides = [Parameter(name, value=value) for name, value in talos_values().items()
                 if name != 'control_rate_hz']
    run = Lockstep(context, overrides=overrides)
    try:
        talos = load_robot(talos_urdf_path(), config=RobotConfig(
            'left_sole_link', 'right_sole_link', 'torso_2_link', characteristic_length=1.75))
        assert tuple(run.joint_states[-1].name) == talos.joint_names
        assert len(talos.joint_names) == 32
        poses = rm.goal_poses([(0.0, 0.0, 0.0)])  # one hop in place
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(int(0.5 * RATE_HZ) + 20)
        assert run.node.controller.hops_completed == 1
        com = run.com[-1].point
        np.testing.assert_allclose([com.x, com.y, com.z], [0.0, 0.0, 0.9], atol=1e-3)
    finally:
        run.close()
