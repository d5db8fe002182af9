"""``bcr-hop plot BAG``: PNG plots and the per-hop table from a recorded bag."""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = ('write PNG plots (COM/ZMP/feet along x and y, COM height, vertical acceleration, trunk '
        'pitch, top view) and print the per-hop table of a recorded bag')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the plot options."""
    parser.add_argument('bag', type=Path, help='rosbag2 folder with the planner outputs')
    parser.add_argument('--out', type=Path, default=None,
                        help='folder for the PNG files (default: <bag>_plots next to the bag)')
    parser.add_argument('--prefix', default='demo_', help='file name prefix (default demo_)')
    parser.add_argument('--urdf', default=None,
                        help='robot URDF for the forward kinematics (default: the recorded '
                             'urdf_path parameter, else the shipped robot)')


def run(args: argparse.Namespace) -> int:
    """Write the plots, print the table and where the files are."""
    from bcr_hop_planner.bags import analysis, figures
    from bcr_hop_planner.bags.bag import read_bag
    from bcr_hop_planner.robot.model import default_robot, load_robot
    bag = read_bag(args.bag)
    urdf = args.urdf or str(analysis.recorded_parameters(bag).get('urdf_path', '') or '')
    robot = load_robot(urdf_path=urdf) if urdf else default_robot()
    series = analysis.series_from_bag(bag, robot)
    out = args.out or args.bag.resolve().parent / f'{args.bag.resolve().name}_plots'
    written = figures.write_plots(series, out, args.prefix)
    print(analysis.format_hop_table(analysis.hop_rows(series, analysis.diagnostics_by_stamp(bag))))
    for path in written:
        print(f'wrote {path}')
    return 0
