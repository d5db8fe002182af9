"""Joint-limit figures of the published motion in a planner bag (no ROS needed).

Run: ``python tools/bag_joint_limits.py /tmp/demo_ik/bag``

Prints, from /joint_states (stamps and positions; the shipped robot's URDF limits):
``robot.safety.check_joint_states`` on them, how many /diagnostics statuses report the output
limiter at work (a non-empty ``output_limited`` value), the largest per-tick velocity over its
URDF limit, and the joint accelerations (second differences) p50 / p99 / max [rad/s^2].
"""

from __future__ import annotations

import json
import sys

import numpy as np

from bcr_hop_planner.bags.bag import read_bag
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.safety import check_joint_states


def main(path: str) -> int:
    robot = default_robot()
    bag = read_bag(path, topics=['/joint_states', '/diagnostics'])
    states = bag.decoded('/joint_states')
    stamps = np.array([s.header.stamp.sec + 1e-9 * s.header.stamp.nanosec for s in states])
    names = [list(s.name) for s in states]
    order = [names[0].index(n) for n in robot.joint_names]
    positions = np.array([np.asarray(s.position)[order] for s in states])
    check = check_joint_states(robot, stamps.tolist(), names, [list(s.position) for s in states],
                               [list(s.velocity) for s in states])
    limited = 0
    statuses = 0
    for array in bag.decoded('/diagnostics'):
        for status in array.status:
            for pair in status.values:
                if pair.key == 'output_limited':
                    statuses += 1
                    limited += pair.value not in ('', '0', 'false', 'False', 'none', 'no')
    dt = np.diff(stamps)
    keep = dt > 0
    velocity = np.diff(positions, axis=0)[keep] / dt[keep, None]
    acceleration = np.abs(np.diff(velocity, axis=0)) / dt[keep][1:, None]
    print(json.dumps({
        'joint_states': len(states), 'check_ok': bool(check.ok), 'check': check.summary(),
        'diagnostics_output_limited_values': statuses, 'diagnostics_limited': limited,
        'max_velocity_ratio': float(np.max(np.abs(velocity) / robot.joint_velocity_limit)),
        'acceleration_p50': float(np.percentile(acceleration, 50)),
        'acceleration_p99': float(np.percentile(acceleration, 99)),
        'acceleration_max': float(acceleration.max()),
    }, indent=2))
    return 0 if check.ok else 1


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1]))
