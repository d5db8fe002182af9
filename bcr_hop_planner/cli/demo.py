"""``bcr-hop demo``: run the node, hop a sequence in sim time, record a bag, print the table."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = ('run planner_node as a subprocess in sim-time lockstep, hop a sequence (forward, '
        'backward, lateral, diagonal, turn, in place), record a rosbag2 MCAP bag, print the '
        'per-hop table and write plots into one folder')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the demo's options."""
    parser.add_argument('--out', type=Path, default=None,
                        help='output folder (default: a new demo_out_<time> folder here)')
    parser.add_argument('--sequence', default=None,
                        help='hops as "x,y,yaw;x,y,yaw" landing poses [m, m, rad] '
                             '(default: the six-hop showcase)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='node params file (default: the package config/planner.yaml)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra node parameter, e.g. -p control_rate_hz:=250 (repeatable)')
    parser.add_argument('--diagnostics-rate', choices=('tick', 'file'), default='tick',
                        help="'tick': /diagnostics at every tick (IK time per tick for the "
                             "table; default); 'file': the params file's rate")
    parser.add_argument('--first-batch', type=int, default=3,
                        help='goals sent together on /hop_goals at the start; the others go '
                             'one by one on /hop_goal while hopping (default 3)')
    parser.add_argument('--clock-step', type=int, default=5,
                        help='control periods per /clock message (default 5)')
    parser.add_argument('--settle', type=float, default=0.2,
                        help='sim time recorded after the last hop [s] (default 0.2)')
    parser.add_argument('--no-com-feedback', action='store_true',
                        help='do not publish /com_state (the node plans from its reference)')
    parser.add_argument('--no-plots', action='store_true', help='do not write the PNG plots')
    parser.add_argument('--quiet', action='store_true', help='no progress line')


def run(args: argparse.Namespace) -> int:
    """Run the demo; 0 when every goal was handled."""
    from bcr_hop_planner.ros.demo import (DEFAULT_SEQUENCE, DemoSettings, interrupt_on_signals,
                                      parse_sequence, run_demo)
    from bcr_hop_planner.ros.replay import parse_overrides
    sequence = parse_sequence(args.sequence) if args.sequence else DEFAULT_SEQUENCE
    settings = DemoSettings(
        sequence=sequence, params_file=args.params_file,
        overrides=parse_overrides(args.param),
        diagnostics_every_tick=args.diagnostics_rate == 'tick', settle_s=args.settle,
        first_batch=args.first_batch, clock_step_ticks=args.clock_step,
        plots=not args.no_plots, com_feedback=not args.no_com_feedback)
    interrupt_on_signals()
    result = run_demo(args.out, settings, progress=not args.quiet)
    from bcr_hop_planner.bags.viewer import add_viewer_topics
    counts = add_viewer_topics(result.bag)
    print('  viewer   ' + ', '.join(f'{topic} {count}' for topic, count in counts.items())
          + '  (the robot in Foxglove / RViz)')
    return 0 if result.hops_completed + result.goals_rejected >= len(sequence) else 1
