"""Validation of the planner inputs: every bad value raises ConfigError naming it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bcr_hop_planner.planning.config import ComState, FootPose, HopGoal, HopParams, StartState
from bcr_hop_planner.planning.config import standing_start
from bcr_hop_planner.exceptions import BcrError, ConfigError


@pytest.mark.parametrize('kwargs, needle', [
    ({'beta': 1.0}, 'beta'),
    ({'beta': 1.0 + 1e-9}, 'beta'),
    ({'beta': -0.5}, 'beta'),
    ({'T1': 0.3, 'T2': 0.3}, 'T1'),
    ({'T1': 0.35}, 'T2'),
    ({'T': 0.3}, 'T=0.3'),
    ({'T': 0.25}, 'T=0.25'),
    ({'T1': 0.0}, 'T1'),
    ({'z1': 0.0}, 'z1'),
    ({'zT': -0.1}, 'zT'),
    ({'q': (1.0, -2.0, 0.2, 0.1)}, 'q'),
    ({'q': (1.0, 0.0, 0.2, 0.1)}, 'q'),
    ({'q': (1.0, 2.0, 0.2)}, 'q'),
    ({'T2': math.nan}, 'T2'),
    ({'gravity': math.inf}, 'gravity'),
    ({'z2': 'high'}, 'z2'),
    ({'zmp_margin': -0.001}, 'zmp_margin'),
    ({'fz_margin': -1.0}, 'fz_margin'),
    ({'fz_window': 0.0}, 'fz_window'),
    ({'fz_window': 1.0}, 'fz_window'),
    ({'max_hop_distance': 0.0}, 'max_hop_distance'),
    ({'max_yaw_change': -0.1}, 'max_yaw_change'),
    ({'max_ground_change': -0.01}, 'max_ground_change'),
    ({'end_tolerance': 0.0}, 'end_tolerance'),
    ({'end_velocity_tolerance': math.nan}, 'end_velocity_tolerance'),
    ({'vertical_mode': 'quartic'}, 'vertical_mode'),
    ({'zmp_mode': 'osqp'}, 'zmp_mode'),
    ({'rkg_steps_per_phase': 1}, 'rkg_steps_per_phase'),
    ({'rkg_steps_per_phase': 10.5}, 'rkg_steps_per_phase'),
    ({'landing_correction': 'yes'}, 'landing_correction'),
])
def test_bad_hop_params_raise_config_error_naming_the_value(kwargs, needle):
    with pytest.raises(ConfigError) as info:
        HopParams(**kwargs)
    assert needle in str(info.value)
    assert isinstance(info.value, BcrError)


def test_new_limits_have_humanoid_sized_defaults():
    params = HopParams()
    assert 0.05 < params.max_hop_distance <= 0.3
    assert 0.0 < params.max_yaw_change < math.pi / 2
    assert 0.03 <= params.max_ground_change <= 0.1
    assert 0.0 < params.fz_window < 1.0
    assert params.end_tolerance == pytest.approx(0.002)


def test_from_mapping_rejects_unknown_keys_and_accepts_new_fields():
    params = HopParams.from_mapping({'fz_window': 0.3, 'max_hop_distance': 0.1})
    assert params.fz_window == 0.3
    with pytest.raises(ConfigError, match='bogus'):
        HopParams.from_mapping({'bogus': 1.0})


def test_com_at_or_below_the_ground_is_rejected():
    start = standing_start()
    for z in (0.0, -0.1):
        with pytest.raises(ConfigError, match='above the ground'):
            StartState(ComState(np.array([0.0, 0.0, z])), start.left_foot, start.right_foot)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_states_and_goals_are_rejected(bad):
    with pytest.raises(ConfigError, match='finite'):
        ComState(np.array([0.0, bad, 0.26]))
    with pytest.raises(ConfigError, match='finite'):
        ComState(np.zeros(3) + [0, 0, 0.26], velocity_in_world=np.array([bad, 0.0, 0.0]))
    with pytest.raises(ConfigError, match='finite'):
        HopGoal(np.array([bad, 0.0]))
    with pytest.raises(ConfigError, match='yaw'):
        HopGoal(np.array([0.05, 0.0]), yaw=bad)
    with pytest.raises(ConfigError, match='finite'):
        FootPose(np.array([0.0, bad, 0.0]))


@pytest.mark.parametrize('kwargs, needle', [
    ({'T1': 1e-80}, 'T1=1e-80'),
    ({'T1': 0.2, 'T2': 0.2 + 1e-9}, 'T2 - T1'),
    ({'T': 0.3 + 1e-6}, 'T - T2'),
])
def test_degenerate_phase_durations_are_rejected(kwargs, needle):
    with pytest.raises(ConfigError, match='at least 0.01 s') as info:
        HopParams(**kwargs)
    assert needle in str(info.value)
