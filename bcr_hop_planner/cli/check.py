"""``bcr-hop check BAG``: whole-body check of what a bag's node published (exit 1 on a failure).

Reads only the published topics (``/joint_states``, ``/base_pose``, ``/com_reference``,
``/zmp_reference``) and the recorded parameters; see :mod:`bcr_hop_planner.bags.check` and
``docs/check.md``. Exit code: 0 every threshold holds, 1 one fails (each printed), 2 error.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

HELP = ('whole-body check of a recorded bag from its published topics: inverse-dynamics ZMP, '
        'pulling, flight residual, momentum, joint limits and torques, COM vs com_reference '
        '(exit 1 when a threshold fails)')

# (label, key, scale, unit) of the table's rows
_ROWS = (
    ('ZMP error max', 'zmp_error_max_m', 1e3, 'mm'),
    ('ZMP error rms', 'zmp_error_rms_m', 1e3, 'mm'),
    ('ZMP margin min', 'zmp_margin_min_m', 1e3, 'mm'),
    ('ZMP outside soles', 'zmp_outside_time_s', 1.0, 's'),
    ('pulling time', 'pulling_time_s', 1.0, 's'),
    ('Fz min / mg', 'fz_min_ratio', 1.0, '-'),
    ('flight |F| / mg', 'flight_force_ratio_max', 1.0, '-'),
    ('flight |F| / mg (all)', 'flight_force_ratio_max_all', 1.0, '-'),
    ('flight |moment| max', 'flight_moment_max_nm', 1.0, 'N m'),
    ('flight |L| max', 'flight_angular_momentum_max', 1.0, 'kg m2/s'),
    ('ticks over v limit', 'velocity_limit_ticks', 1.0, ''),
    ('|v| / limit max', 'velocity_ratio_max', 1.0, '-'),
    ('joint accel p50', 'joint_acceleration_p50', 1.0, 'rad/s2'),
    ('joint accel p99', 'joint_acceleration_p99', 1.0, 'rad/s2'),
    ('joint accel max', 'joint_acceleration_max', 1.0, 'rad/s2'),
    ('limit hits at speed', 'position_limit_hits_at_speed', 1.0, 'ticks'),
    ('torque / effort max', 'effort_ratio_max', 1.0, '-'),
    ('COM error max', 'com_error_max_m', 1e3, 'mm'),
    ('COM error rms', 'com_error_rms_m', 1e3, 'mm'),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the check options."""
    parser.add_argument('bag', type=Path, help='rosbag2 folder with the planner outputs')
    parser.add_argument('--json', action='store_true',
                        help='print the report as JSON (per hop, overall, thresholds, '
                             'passed, failures)')
    parser.add_argument('--urdf', default=None,
                        help='robot URDF (default: the recorded urdf_path parameter, else the '
                             'shipped robot)')


def _cell(value, scale: float) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '-inf' if isinstance(value, float) and value < 0 else 'n/a'
    if isinstance(value, int):
        return str(value)
    return f'{value * scale:.4g}'


def format_report(report: dict) -> str:
    """Return the human table of a report dict (``CheckReport.to_dict()``)."""
    columns = [('overall', report['overall'])] + [
        (f'hop {i + 1}', hop) for i, hop in enumerate(report['hops'])]
    lines = [f'{"metric":<24}{"unit":>8}' + ''.join(f'{name:>11}' for name, _ in columns)]
    lines.append('-' * len(lines[0]))
    spans = ''.join(f'{m["start_s"]:>5.2f}-{m["end_s"]:<5.2f}' for _, m in columns)
    lines.append(f'{"time span":<24}{"s":>8}{spans}')
    for label, key, scale, unit in _ROWS:
        lines.append(f'{label:<24}{unit:>8}' + ''.join(
            f'{_cell(m[key], scale):>11}' for _, m in columns))
    overall = report['overall']
    lines.append(f'worst accelerated joint: {overall["joint_acceleration_worst_joint"]}')
    worst = ', '.join(f'{name} {overall["effort_ratio_by_joint"][name]:.3g}'
                      for name in overall['worst_effort_joints'])
    lines.append(f'worst torque / effort limit: {worst}')
    if report['passed']:
        lines.append('PASS: every threshold holds')
    else:
        lines.append(f'FAIL: {len(report["failures"])} threshold(s)')
        lines += [f'  FAIL {line}' for line in report['failures']]
    return '\n'.join(lines)


def run(args: argparse.Namespace) -> int:
    """Check the bag; print the table (or JSON); return 0 on pass, 1 on a failed threshold."""
    from bcr_hop_planner.bags.bag import read_bag
    from bcr_hop_planner.bags.check import check_motion, motion_from_bag
    from bcr_hop_planner.bags.analysis import recorded_parameters
    from bcr_hop_planner.robot.model import default_robot, load_robot
    bag = read_bag(args.bag)
    urdf = args.urdf or str(recorded_parameters(bag).get('urdf_path', '') or '')
    robot = load_robot(urdf_path=urdf) if urdf else default_robot()
    report = check_motion(robot, motion_from_bag(bag, robot)).to_dict()
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    return 0 if report['passed'] else 1
