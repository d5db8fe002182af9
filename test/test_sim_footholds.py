"""Twelve hops of the default sequence through the node in MuJoCo, planned from measured soles.

Before the node took the measured sole poses (``left_foot_pose``/``right_foot_pose``) this run
failed: the landing errors grew hop after hop (3.3 ... 9.2 mm, then 18.3 mm on hop 11, above
the sim's 10 mm criterion), and the node refused the goals of later hops as out of reach.
"""

import argparse
import time

import pytest

from bcr_hop_planner.cli import sim as cli_sim
from bcr_hop_planner.ros.sim_driver import run_ros_sim

pytestmark = pytest.mark.ros


def test_twelve_default_hops_through_the_node_land_within_5_mm_on_the_measured_soles():
    parser = argparse.ArgumentParser()
    cli_sim.add_arguments(parser)
    goals = cli_sim._goals(parser.parse_args(['--hops', '12']))  # what `bcr-hop sim` sends
    began = time.monotonic()
    result = run_ros_sim(goals, timeout=300.0)
    assert result.passed, result.failures
    assert len(result.hops) == 12
    worst = max(hop.landing_error for hop in result.hops)
    assert worst <= 0.005, [round(1e3 * hop.landing_error, 2) for hop in result.hops]
    assert all(hop.plan_error == '' for hop in result.hops)
    print(f'12 hops through the node: worst landing {1e3 * worst:.2f} mm, '
          f'{time.monotonic() - began:.1f} s wall')
