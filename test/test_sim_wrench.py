"""The MuJoCo sole wrenches: what a sole force-torque sensor would measure."""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip('mujoco')

from bcr_hop_planner.planning.config import standing_start  # noqa: E402
from bcr_hop_planner.robot.ik import standing_configuration  # noqa: E402
from bcr_hop_planner.robot.model import default_robot  # noqa: E402
from bcr_hop_planner.sim.mujoco_model import SimModel  # noqa: E402


@pytest.fixture(scope='module')
def standing():
    robot = default_robot()
    sim = SimModel(robot)
    q = standing_configuration(robot, standing_start())
    data = sim.make_data(q)
    sim.set_targets(data, robot.joint_positions(q), np.zeros(len(robot.joint_names)))
    for _ in range(400):
        mujoco.mj_step(sim.model, data)
    return robot, sim, q, data


def test_standing_the_normal_forces_carry_the_weight_and_the_cop_matches(standing):
    robot, sim, _, data = standing
    left, right = sim.sole_wrenches(data)
    weight = robot.mass * 9.81
    assert left[2] + right[2] == pytest.approx(weight, rel=0.01)
    assert left[2] == pytest.approx(right[2], rel=0.01)  # symmetric stance
    summary = sim.contacts(data)
    # the contact normal vs the sole's z axis: equal up to the sole's settling tilt (~1e-4 rad)
    assert left[2] == pytest.approx(summary.left_force, rel=1e-6)
    # centre of pressure from the sole moments (sole frames are level and yaw 0 here):
    # x = -My / Fz, y = Mx / Fz about each sole centre
    poses = sim.sole_poses(data)
    cop = sum(pose.position_in_world[:2] * w[2] + np.array([-w[4], w[3]])
              for pose, w in zip(poses, (left, right))) / (left[2] + right[2])
    np.testing.assert_allclose(cop, summary.cop_in_world, atol=1e-6)
    # the friction balances no horizontal load: tangential forces are small
    assert abs(left[0]) + abs(left[1]) < 0.01 * weight


def test_in_the_air_the_soles_measure_nothing(standing):
    robot, sim, q, _ = standing
    lifted = np.array(q)
    lifted[2] += 0.2
    data = sim.make_data(lifted)
    mujoco.mj_forward(sim.model, data)
    left, right = sim.sole_wrenches(data)
    assert not np.any(left) and not np.any(right)
