"""Text of a whole-body check report (:mod:`bcr_hop_planner.bags.check`).

The table of ``bcr-hop check`` and the per-hop check columns of ``bcr-hop demo``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

# (label, key, scale, unit) of the table's rows
REPORT_ROWS = (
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


def _cell(value: Any, scale: float) -> str:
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
    for label, key, scale, unit in REPORT_ROWS:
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


#: (header, key, scale, format) of the per-hop check columns of ``bcr-hop demo``.
DEMO_COLUMNS = (
    ('ZMP out [ms]', 'zmp_outside_time_s', 1e3, '.0f'),
    ('pull [ms]', 'pulling_time_s', 1e3, '.0f'),
    ('flight |F|/mg', 'flight_force_ratio_max', 1.0, '.3f'),
    ('acc p99 [rad/s2]', 'joint_acceleration_p99', 1.0, '.0f'),
    ('acc max [rad/s2]', 'joint_acceleration_max', 1.0, '.0f'),
    ('v over [ticks]', 'velocity_limit_ticks', 1.0, 'd'),
    ('tau/effort', 'effort_ratio_max', 1.0, '.2f'),
    ('COM err [mm]', 'com_error_max_m', 1e3, '.3f'),
)


def format_demo_check(report: Mapping[str, Any]) -> str:
    """The per-hop check columns (one row per hop, then the overall row and the verdict)."""
    widths = [max(len(header), 9) for header, *_ in DEMO_COLUMNS]
    lines = ['whole-body check of the published motion (bcr-hop check):',
             f'{"hop":>5} ' + ' '.join(f'{h:>{w}}' for (h, *_), w in zip(DEMO_COLUMNS, widths))]
    lines.append('-' * len(lines[1]))

    def row(name: str, metrics: Mapping[str, Any]) -> str:
        cells = []
        for (_, key, scale, spec), width in zip(DEMO_COLUMNS, widths):
            value = metrics[key]
            if value is None:
                cells.append(f'{"n/a":>{width}}')
            elif spec == 'd':
                cells.append(f'{int(value):>{width}d}')
            else:
                cells.append(f'{value * scale:>{width}{spec}}')
        return f'{name:>5} ' + ' '.join(cells)

    for index, hop in enumerate(report['hops']):
        lines.append(row(str(index + 1), hop))
    lines.append(row('all', report['overall']))
    if report['passed']:
        lines.append('check: PASS, every threshold holds')
    else:
        lines.append(f'check: FAIL, {len(report["failures"])} threshold(s)')
        lines += [f'  FAIL {line}' for line in report['failures']]
    return '\n'.join(lines)
