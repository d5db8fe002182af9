"""``bcr-hop check BAG``: whole-body check of what a bag's node published (exit 1 on a failure).

Reads only the published topics (``/joint_states``, ``/base_pose``, ``/com_reference``,
``/zmp_reference``) and the recorded parameters; see :mod:`bcr_hop_planner.bags.check` and
``docs/check.md``. Exit code: 0 every threshold holds, 1 one fails (each printed), 2 error.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HELP = ('whole-body check of a recorded bag from its published topics: inverse-dynamics ZMP, '
        'pulling, flight residual, momentum, joint limits and torques, COM vs com_reference '
        '(exit 1 when a threshold fails)')

def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the check options."""
    parser.add_argument('bag', type=Path, help='rosbag2 folder with the planner outputs')
    parser.add_argument('--json', action='store_true',
                        help='print the report as JSON (per hop, overall, thresholds, '
                             'passed, failures)')
    parser.add_argument('--urdf', default=None,
                        help='robot URDF (default: the recorded urdf_path parameter, else the '
                             'shipped robot)')


def run(args: argparse.Namespace) -> int:
    """Check the bag; print the table (or JSON); return 0 on pass, 1 on a failed threshold."""
    from bcr_hop_planner.bags.bag import read_bag
    from bcr_hop_planner.bags.check import check_motion, motion_from_bag
    from bcr_hop_planner.bags.check_report import format_report
    from bcr_hop_planner.bags.analysis import recorded_parameters
    from bcr_hop_planner.robot.model import default_robot, load_robot
    bag = read_bag(args.bag)
    urdf = args.urdf or str(recorded_parameters(bag).get('urdf_path', '') or '')
    robot = load_robot(urdf_path=urdf) if urdf else default_robot()
    report = check_motion(robot, motion_from_bag(bag, robot)).to_dict()
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    return 0 if report['passed'] else 1
