"""``bcr-hop record --out BAG``: record the planner's topics of a running system into a bag."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = ("record the planner node's input and output topics (and /clock) from a running system "
        'into a rosbag2 MCAP bag, until --duration or Ctrl-C')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the record options."""
    parser.add_argument('--out', type=Path, required=True, help='bag folder to create')
    parser.add_argument('--duration', type=float, default=None,
                        help='stop after this many wall-clock seconds (default: until Ctrl-C)')
    parser.add_argument('--node', default='planner_node',
                        help='name of the planner node whose parameters are stored in the bag '
                             '(default planner_node)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='store these parameters instead of asking the node for them')
    parser.add_argument('--discovery', type=float, default=2.0,
                        help='seconds to discover publishers (their QoS) before subscribing')


def run(args: argparse.Namespace) -> int:
    """Record until the duration elapsed or Ctrl-C; print the message counts."""
    from bcr_hop_planner.bags.bag import flat_parameters
    from bcr_hop_planner.ros.record import record_running_system
    values = (flat_parameters(args.params_file.read_text('utf8'))
              if args.params_file is not None else None)
    return record_running_system(args.out, duration_s=args.duration, node_name=args.node,
                                 parameters=values, discovery_s=args.discovery)
