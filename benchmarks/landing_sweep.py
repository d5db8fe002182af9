"""Flight time and landing of the demo hops in MuJoCo for vertical-profile options.

Run: ``.venv/bin/python benchmarks/landing_sweep.py [--ros] '{}' '{"touchdown_force": 30}'``.
Each argument is a JSON object of ``HopParams`` fields (``--ros``: passed to the node as its
``hop.*`` parameters); each runs the six hops of ``bcr-hop demo`` (what ``bcr-hop sim`` runs,
``--no-ros`` unless ``--ros``) and prints, per hop, the measured flight against the planned one
[%], the bounces, and the largest landing error and trunk tilt. Simulated time is
deterministic, so the numbers do not depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from bcr_hop_planner.planning.config import HopGoal, HopParams
from bcr_hop_planner.ros.demo import DEFAULT_SEQUENCE

NAMES = ('forward', 'backward', 'lateral', 'diagonal', 'turn', 'in place')


def main() -> None:
    """Run every variant and print one line per variant."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('variants', nargs='+', help='JSON objects of HopParams fields')
    parser.add_argument('--ros', action='store_true', help='the ROS node in the loop')
    args = parser.parse_args()
    goals = [(name, HopGoal(np.array([t.x, t.y]), yaw=t.yaw))
             for name, t in zip(NAMES, DEFAULT_SEQUENCE)]
    print(f'{"variant":44s} {"flight error per hop [%]":36s} {"bounces":18s} '
          f'{"landing [mm]":>12s} {"tilt [deg]":>10s} result')
    for text in args.variants:
        fields = json.loads(text)
        HopParams(**fields)  # validate before starting a simulation
        if args.ros:
            from bcr_hop_planner.ros.sim_driver import run_ros_sim
            result = run_ros_sim(goals, node_parameters={  # ROS types: 20 is not 20.0
                f'hop.{name}': float(value) if isinstance(value, int) else value
                for name, value in fields.items()})
        else:
            from bcr_hop_planner.sim.closed_loop import run_closed_loop
            result = run_closed_loop(goals, HopParams(**fields))
        errors = ' '.join(f'{100.0 * (h.flight_time_measured / h.flight_time_planned - 1):+.1f}'
                          for h in result.hops)
        bounces = ' '.join(str(h.bounces) for h in result.hops)
        landing = max(1e3 * h.landing_error for h in result.hops)
        tilt = max(h.max_tilt_deg for h in result.hops)
        print(f'{text:44s} {errors:36s} {bounces:18s} {landing:12.1f} {tilt:10.1f} '
              f'{"PASS" if result.passed else "FAIL"}')


if __name__ == '__main__':
    main()
