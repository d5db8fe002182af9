"""``bcr-hop replay BAG``: feed a bag's inputs to a fresh in-process node, compare its outputs."""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

HELP = ('replay a recorded bag (goals, COM state, clock) into a fresh in-process planner node '
        'in sim-time lockstep, compare its outputs topic by topic with the recorded ones; exit '
        '1 beyond the tolerance')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the replay's options."""
    parser.add_argument('bag', type=Path, help='recorded rosbag2 folder (e.g. from bcr-hop demo)')
    parser.add_argument('--tolerance', type=float, default=1e-6,
                        help='largest accepted deviation of any compared field (default 1e-6)')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the bag of the replayed outputs (default: a temp dir)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='override a recorded node parameter (repeatable)')
    parser.add_argument('--topics', default=None,
                        help='comma-separated output topics to compare (default: all recorded '
                             'outputs except /diagnostics, which holds wall-clock timing)')
    parser.add_argument('--quiet', action='store_true', help='no progress line')


def run(args: argparse.Namespace) -> int:
    """Replay, print the comparison; 0 if within the tolerance, 1 otherwise."""
    from bcr_hop_planner.ros.replay import parse_overrides, replay_bag
    topics = None
    if args.topics:
        topics = [name if name.startswith('/') else '/' + name
                  for name in args.topics.split(',') if name]
    tty = sys.stderr.isatty() and not args.quiet

    def progress(index: int, count: int) -> None:
        if tty and (index % 50 == 0 or index == count):
            sys.stderr.write(f'\r[replay] clock {index}/{count}')
            if index == count:
                sys.stderr.write('\n')
            sys.stderr.flush()
    result = replay_bag(args.bag, out=args.out, tolerance=args.tolerance,
                        overrides=parse_overrides(args.param), topics=topics,
                        progress=progress)
    print(f'replayed {args.bag}: {result.ticks} ticks, {result.sim_time_s:.3f} s sim time in '
          f'{result.wall_time_s:.1f} s wall; replayed outputs in {result.replayed_bag}')
    print(result.comparison.format_table())
    return 0 if result.comparison.ok else 1
