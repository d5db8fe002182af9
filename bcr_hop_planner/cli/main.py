"""The ``bcr-hop`` command line: one entry point, one module per subcommand.

Each subcommand lives in :mod:`bcr_hop_planner.cli` as a module with ``HELP`` (one line),
``add_arguments(parser)`` and ``run(args) -> int``; it is imported only when it runs, so
``bcr-hop plan`` never imports rclpy.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import Optional, Sequence

from bcr_hop_planner.exceptions import BcrError

# command name (= its module in bcr_hop_planner.cli) -> one-line summary for `bcr-hop --help`.
# The summary is kept here so that listing the commands imports none of them
# (test/test_cli_help.py checks that every command module is listed and that the listing
# imports none).
SUBCOMMANDS = {
    'plan': 'plan one hop (the paper example or a goal) and print the table',
    'reach': 'print (and plot) the farthest landing distance in each direction',
    'goal': 'send hop goals (one, or a sequence) to a running planner_node',
    'status': "print a running planner_node's state from /diagnostics",
    'demo': 'run planner_node in sim-time lockstep on a hop sequence',
    'record': "record the planner node's input and output topics",
    'replay': 'replay a recorded bag into a fresh in-process planner node',
    'plot': 'write PNG plots',
    'sim': 'hop the shipped robot in MuJoCo',
    'check': 'judge a recorded bag by whole-body inverse dynamics',
}


def _load(name: str):
    return importlib.import_module(f'bcr_hop_planner.cli.{name}')


def strip_ros_args(argv: Sequence[str]) -> list[str]:
    """Drop every ``--ros-args ... [--]`` span, as ``rclpy.utilities.remove_ros_args`` does.

    Pure, so that ``bcr-hop plan`` started by ``ros2 run`` still never imports rclpy.
    """
    out: list[str] = []
    inside = False
    for arg in argv:
        if arg == '--ros-args':
            inside = True
        elif inside and arg == '--':
            inside = False
        elif not inside:
            out.append(arg)
    return out


def build_parser(argv: Sequence[str]) -> argparse.ArgumentParser:
    """Build the parser; only the chosen subcommand's module is imported."""
    parser = argparse.ArgumentParser(
        prog='bcr-hop', description='Enhanced-BCR hopping planner for bipeds (ROS 2 Jazzy).',
        epilog="Run 'bcr-hop COMMAND --help' for a command's options.")
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                title='commands')
    chosen = next((arg for arg in argv if not arg.startswith('-')), None)
    for name, summary in SUBCOMMANDS.items():
        if name == chosen:
            module = _load(name)
            p = sub.add_parser(name, help=summary, description=module.HELP)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
        else:
            sub.add_parser(name, help=summary, add_help=False)
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run ``bcr-hop``; return the process exit code."""
    if argv is None:
        argv = sys.argv[1:]
        argv = strip_ros_args(argv)  # started by ros2 run: drop the ROS arguments
    argv = list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not hasattr(args, '_run'):
        parser.error(f'subcommand {args.command!r} is not available')
    try:
        return int(args._run(args) or 0)
    except BcrError as exn:
        print(f'bcr-hop {args.command}: error: {exn}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
