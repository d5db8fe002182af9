"""Named planner scenarios shared by the tests (the paper's example, 20+ varied goals) and the
documented whole-body figures of the paper example."""

from __future__ import annotations

from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
import importlib.metadata
import io
import math

import numpy as np

from bcr_hop_planner.planning.config import (
    ComState, FootGeometry, HopGoal, StartState, standing_start,
)
from bcr_hop_planner.robot.model import RobotConfig

FEET = FootGeometry()


@dataclass(frozen=True)
class Scenario:
    """One hop to plan: a name, a start state and a goal."""

    name: str
    start: StartState
    goal: HopGoal


def paper_example() -> Scenario:
    """Sec. IV of the paper: at rest, COM at 0.26 m, hop 0.05 m forward."""
    return Scenario('paper', standing_start(FEET), HopGoal(np.array([0.05, 0.0])))


def moving_start(velocity, position_offset=(0.0, 0.0, 0.0), acceleration=(0.0, 0.0, 0.0),
                 midpoint=(0.0, 0.0), yaw=0.0, ground_height=0.0) -> StartState:
    """A standing start whose COM is displaced and moving."""
    base = standing_start(FEET, midpoint_in_world=midpoint, yaw=yaw,
                          ground_height=ground_height)
    com = ComState(base.com.position_in_world + np.asarray(position_offset),
                   np.asarray(velocity, dtype=float), np.asarray(acceleration, dtype=float))
    return StartState(com, base.left_foot, base.right_foot)


def _goal(x, y, yaw=0.0, ground=0.0, offset=(0.0, 0.0), velocity=(0.0, 0.0)) -> HopGoal:
    return HopGoal(np.array([x, y]), yaw=yaw, ground_height=ground,
                   com_end_offset=np.array(offset), com_end_velocity=np.array(velocity))


def varied_scenarios() -> list[Scenario]:
    """At least 20 goals: forward, backward, lateral, diagonal, in place, turning, moving start."""
    rest = standing_start(FEET)
    away = standing_start(FEET, midpoint_in_world=(0.3, -0.2), yaw=0.5)
    c, s = math.cos(0.5), math.sin(0.5)
    out = [
        paper_example(),
        Scenario('in_place', rest, _goal(0.0, 0.0)),
        Scenario('forward_3cm', rest, _goal(0.03, 0.0)),
        Scenario('forward_6cm', rest, _goal(0.06, 0.0)),
        Scenario('backward_3cm', rest, _goal(-0.03, 0.0)),
        Scenario('backward_6cm', rest, _goal(-0.06, 0.0)),
        Scenario('left_4cm', rest, _goal(0.0, 0.04)),
        Scenario('right_4cm', rest, _goal(0.0, -0.04)),
        Scenario('left_8cm', rest, _goal(0.0, 0.08)),
        Scenario('diagonal_fl', rest, _goal(0.06, 0.04)),
        Scenario('diagonal_br', rest, _goal(-0.05, -0.05)),
        Scenario('diagonal_fr', rest, _goal(0.05, -0.05)),
        Scenario('turn_left', rest, _goal(0.03, 0.0, yaw=0.3)),
        Scenario('turn_in_place', rest, _goal(0.0, 0.0, yaw=-0.4)),
        Scenario('moving_forward', moving_start((0.1, 0.0, 0.0)), _goal(0.05, 0.0)),
        Scenario('moving_sideways', moving_start((0.0, -0.08, 0.0)), _goal(0.0, -0.03)),
        Scenario('moving_up', moving_start((0.0, 0.0, 0.05)), _goal(0.04, 0.0)),
        Scenario('moving_back_left', moving_start((-0.05, 0.05, 0.0)), _goal(-0.02, 0.03)),
        Scenario('displaced_com', moving_start((0.0, 0.0, 0.0), (0.01, -0.005, 0.0)),
                 _goal(0.05, 0.0)),
        Scenario('accelerating_start', moving_start((0.02, 0.0, 0.0), acceleration=(0.0, 0.0,
                                                                                     1.0)),
                 _goal(0.05, 0.0)),
        Scenario('com_end_offset', rest, _goal(0.05, 0.0, offset=(0.01, 0.005))),
        Scenario('step_up_3cm', rest, _goal(0.05, 0.0, ground=0.03)),
        Scenario('step_down_3cm', standing_start(FEET, ground_height=0.03),
                 _goal(0.05, 0.0, ground=0.0)),
        Scenario('forward_limit_qp', rest, _goal(0.075, 0.04)),
        Scenario('away_and_turned', away,
                 _goal(0.3 + 0.05 * c, -0.2 + 0.05 * s, yaw=0.6)),
    ]
    return out


def unreachable_scenarios() -> list[Scenario]:
    """Goals the given timing cannot reach with the ZMP in the feet (``timing='fixed'``)."""
    rest = standing_start(FEET)
    return [
        Scenario('forward_9cm', rest, _goal(0.09, 0.0)),
        Scenario('backward_9cm', rest, _goal(-0.09, 0.0)),
        Scenario('forward_14cm', rest, _goal(0.14, 0.0)),
        Scenario('beyond_max_distance', rest, _goal(0.2, 0.0)),
    ]


def scenario(name: str) -> Scenario:
    """Return the varied scenario called ``name``."""
    for item in varied_scenarios():
        if item.name == name:
            return item
    raise KeyError(name)


# The second humanoid of the model and IK tests and of benchmarks/bench_ik.py: Talos from the
# example-robot-data wheel (offline), loaded with no code change, only this configuration.
TALOS_CONFIG = RobotConfig(left_sole_frame='left_sole_link', right_sole_frame='right_sole_link',
                           trunk_frame='torso_2_link', characteristic_length=1.75)
TALOS_FEET = FootGeometry(length=0.20, width=0.10, half_separation=0.085)


def talos_urdf_path() -> str:
    """Locate talos_reduced.urdf inside the installed example-robot-data wheel (no network)."""
    dist = importlib.metadata.distribution('example-robot-data')
    for file in dist.files or ():
        if str(file).endswith('talos_data/robots/talos_reduced.urdf'):
            return str(dist.locate_file(file))
    raise FileNotFoundError('talos_reduced.urdf not found in the example-robot-data wheel')


# What `bcr-hop plan --example paper --wholebody` prints and the README states
# (its measured table, "whole-body check"), to the digits it states:
# ZMP error max / rms 118.1 / 17.5 mm, 14 ms outside the support, flight |L| 0.0024 kg m^2/s
# (shipped IK weights trunk 0.01 / momentum 10: docs/ik.md).
# A figure is its rounding interval (9.8 mm: [9.75, 9.85] mm),
# widened by PLATFORM_MARGIN = 1 %: the IK is deterministic here (the same digits on every
# run), the margin covers other BLAS / pinocchio / OSQP builds changing the IK's last
# iterations; it is far below the 5x / 10x slack these checks had.
#: key -> (documented figure, half of its last stated digit), SI units.
WHOLEBODY_DOCUMENTED = {'zmp_error_max': (118.1e-3, 0.05e-3), 'zmp_error_rms': (17.5e-3, 0.05e-3),
                        'flight_angular_momentum_max': (0.0024, 0.00005)}
PLATFORM_MARGIN = 0.01


def assert_wholebody_documented(summary: dict, key: str) -> None:
    """``summary[key]`` is the documented figure, to its stated digits + PLATFORM_MARGIN."""
    value, half_digit = WHOLEBODY_DOCUMENTED[key]
    low = (value - half_digit) * (1.0 - PLATFORM_MARGIN)
    high = (value + half_digit) * (1.0 + PLATFORM_MARGIN)
    assert low <= summary[key] <= high, (key, summary[key], (low, high))


def run_cli(*argv: str) -> tuple[int, str, str]:
    """Run ``bcr-hop ARGV`` in-process; return (exit code, stdout, stderr)."""
    from bcr_hop_planner.cli.main import main
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        try:
            code = main(list(argv))
        except SystemExit as exn:     # argparse errors
            code = exn.code
    return code, out.getvalue(), err.getvalue()
