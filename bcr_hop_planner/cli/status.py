"""``bcr-hop status``: the state, counters and last rejection of running ``planner_node`` s.

Read from ``/diagnostics`` (``msg_docs/diagnostics.md``), for machines without the ros2 CLI.
Without ``--node`` it prints every planner on the domain (one, usually); ``--json`` prints
``{name: {level, message, stamp_ns, values}}`` with every key-value the node publishes. It
exits 1 when no planner (or not the one asked for) is heard within ``--timeout``. Examples::

    bcr-hop status
    bcr-hop status --node /robot_a/planner_node --json
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

HELP = "print a running planner_node's state, counters and last rejection (/diagnostics)"

# (label, keys) of the text output; the values are printed as the node publishes them
TEXT_ROWS = (
    ('state', ('mode', 'phase', 'hop_index', 'hops_completed', 'queue_length',
               'pending_goals')),
    ('com estimate', ('com_estimate', 'planned_from', 'com_estimates_rejected')),
    ('ticks', ('ticks', 'ticks_late', 'ticks_skipped', 'ticks_from_lookahead', 'lookahead',
               'control_rate_hz', 'sim_time')),
    ('goals', ('rejected_total', 'cancelled_goals')),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``status`` options."""
    parser.add_argument('--node', metavar='NAME',
                        help='fully qualified name of the planner (e.g. /robot_a/planner_node); '
                        'default: every planner on the domain')
    parser.add_argument('--json', action='store_true',
                        help='print JSON: {name: {level, message, stamp_ns, values}}')
    parser.add_argument('--timeout', type=float, default=5.0, metavar='S',
                        help='give up when no /diagnostics arrive within this [s] (default 5)')


def format_status(status: Any) -> str:
    """The text of one planner's status (a ``ros.status_client.PlannerStatus``)."""
    values = status.values
    lines = [f'{status.name}: {status.level.upper()}: {status.message}']
    for label, keys in TEXT_ROWS:
        cells = [f'{key}={values[key]}' for key in keys if key in values]
        if label == 'goals':
            cells += [f'{key}={value}' for key, value in values.items()
                      if key.startswith('rejected_') and key != 'rejected_total']
        lines.append(f'  {label}: ' + ' '.join(cells))
    lines.append(f'  last rejection: {values.get("last_rejection") or "none"}')
    lines.append(f'  last error: {values.get("last_error") or "none"}')
    return '\n'.join(lines)


def status_json(statuses: list) -> str:
    """``{name: {level, message, stamp_ns, values}}`` of ``statuses`` as JSON."""
    return json.dumps({status.name: {'level': status.level, 'message': status.message,
                                     'stamp_ns': status.stamp_ns, 'values': status.values}
                       for status in statuses}, indent=2)


def run(args: argparse.Namespace) -> int:
    """Print the status(es); 0 when heard, 1 when nothing arrived within ``--timeout``."""
    name = None if args.node is None else '/' + args.node.lstrip('/')
    from bcr_hop_planner.ros.status_client import read_statuses
    reading = read_statuses(name, args.timeout)
    if not reading.statuses:
        heard = (f' (planners heard: {", ".join(reading.heard)})' if reading.heard else
                 ' (is planner_node running, same ROS_DOMAIN_ID?)')
        print(f'bcr-hop status: no /diagnostics from {name or "any planner_node"} within '
              f'{args.timeout} s{heard}', file=sys.stderr)
        return 1
    if args.json:
        print(status_json(reading.statuses))
    else:
        print('\n'.join(format_status(status) for status in reading.statuses))
    return 0
