"""``bcr-hop reach``: the farthest landing distance in each direction, from rest or moving.

For each direction (relative to the feet's yaw) the landing midpoint is moved along the ray
from the take-off midpoint: every ``SCAN_STEP`` up to ``max_hop_distance``, then a bisection
above the farthest planned point (``BISECTION_STEPS``, ~0.1 mm). A point counts as reached
when :func:`~bcr_hop_planner.planning.planner.plan_hop` returns a plan (with the default
``timing='auto'``: the planner chooses the timing). ``--plot`` writes the reachable region as
a polar map.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Optional

import numpy as np

HELP = ('print the farthest landing distance in each direction (from rest, or with '
        '--start-velocity from a moving start); --plot writes the polar map')

NAMED_DIRECTIONS = {  # name -> angle from the feet's forward axis, counter-clockwise [deg]
    'forward': 0.0, 'forward_left': 45.0, 'left': 90.0, 'backward_left': 135.0,
    'backward': 180.0, 'backward_right': 225.0, 'right': 270.0, 'forward_right': 315.0,
}
SCAN_STEP = 0.02  # [m]
BISECTION_STEPS = 7
PLOT_DIRECTIONS = 16


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the reach command's options."""
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (distances in metres)')
    parser.add_argument('--plot', metavar='F', default=None,
                        help='write the reachable region as a polar map (PNG)')
    parser.add_argument('--start-velocity', metavar='VX,VY', default=None,
                        help='also from a start moving at this COM velocity [m/s]')
    parser.add_argument('--timing', choices=('auto', 'fixed'), default='auto',
                        help='auto: the planner chooses the timing (default); fixed: '
                             'T1 0.2, T2 0.3, T 0.5 s only')
    parser.add_argument('--max-hop-distance', metavar='M', type=float, default=None,
                        help="bound of the scan [m] (default: the shipped robot's leg, hip "
                             "to sole, robot.hop_bounds; the node's hop.max_hop_distance is "
                             'smaller: what the robot executes)')


def parse_velocity(text: str) -> np.ndarray:
    """Parse ``'VX,VY'`` [m/s]."""
    from bcr_hop_planner.exceptions import ConfigError

    try:
        values = [float(part) for part in text.split(',')]
    except ValueError as exn:
        raise ConfigError(f'--start-velocity must be VX,VY in m/s, got {text!r}') from exn
    if len(values) != 2 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f'--start-velocity must be two finite numbers VX,VY, got {text!r}')
    return np.array(values)


def start_state(velocity: Optional[np.ndarray] = None):
    """The standing start of the shipped robot, optionally moving at ``velocity`` (x, y)."""
    from bcr_hop_planner.planning.config import ComState, StartState, standing_start

    rest = standing_start()
    if velocity is None:
        return rest
    com = ComState(rest.com.position_in_world, np.array([velocity[0], velocity[1], 0.0]))
    return StartState(com, rest.left_foot, rest.right_foot)


def reach_distance(start, angle: float, params) -> float:
    """Farthest reachable landing distance along ``angle`` [rad] from the take-off midpoint [m].

    0.0 when no scanned point of the ray is reachable (not even a hop in place).
    """
    from bcr_hop_planner.exceptions import InfeasibleGoal
    from bcr_hop_planner.planning.config import HopGoal
    from bcr_hop_planner.planning.planner import plan_hop

    yaw = 0.5 * (start.left_foot.yaw + start.right_foot.yaw)
    origin = 0.5 * (start.left_foot.position_in_world[:2]
                    + start.right_foot.position_in_world[:2])
    direction = np.array([math.cos(yaw + angle), math.sin(yaw + angle)])

    def reached(distance: float) -> bool:
        goal = HopGoal(origin + distance * direction, yaw=yaw)
        try:
            plan_hop(start, goal, params, explain=False)
        except InfeasibleGoal:
            return False
        return True

    limit = params.max_hop_distance
    scan = np.append(np.arange(0.0, limit, SCAN_STEP), limit)
    found = [d for d in scan if reached(float(d))]
    if not found:
        return 0.0
    low = float(found[-1])
    if low >= limit:
        return float(limit)
    high = min(low + SCAN_STEP, limit)
    for _ in range(BISECTION_STEPS):
        mid = 0.5 * (low + high)
        if reached(mid):
            low = mid
        else:
            high = mid
    return low


def reach_report(params, velocity: Optional[np.ndarray] = None,
                 plot_directions: int = 0) -> dict:
    """Return ``{'from_rest': {...}[, 'from_moving_start': {...}]}`` (distances [m]).

    Args:
        params: Hop parameters.
        velocity: Start COM velocity (x, y) [m/s] of the moving start, or None.
        plot_directions: Also sample this many evenly spaced directions for the polar map
            (``'polar'`` of each block: angles [deg] and distances [m]).
    """
    out: dict = {}
    blocks = [('from_rest', None)] + ([('from_moving_start', velocity)]
                                      if velocity is not None else [])
    for key, v in blocks:
        start = start_state(v)
        entry = {name: reach_distance(start, math.radians(angle), params)
                 for name, angle in NAMED_DIRECTIONS.items()}
        if v is not None:
            entry['start_velocity'] = [float(v[0]), float(v[1])]
        if plot_directions:
            angles = np.arange(plot_directions) * (360.0 / plot_directions)
            entry['polar'] = {
                'angle_deg': angles.tolist(),
                'distance': [entry[name] if name else reach_distance(start, math.radians(a),
                                                                     params)
                             for a, name in ((a, _named(a)) for a in angles)]}
        out[key] = entry
    out['timing'] = params.timing
    out['max_hop_distance'] = params.max_hop_distance  # the scan's end: a distance equal to it
    return out


def _named(angle: float) -> Optional[str]:
    return next((name for name, a in NAMED_DIRECTIONS.items() if abs(a - angle) < 1e-9), None)


def format_table(report: dict) -> str:
    """The human-readable table: one row per direction, one column per start."""
    blocks = [k for k in ('from_rest', 'from_moving_start') if k in report]
    header = f'{"direction":16s}' + ''.join(f'{k:>20s}' for k in blocks)
    lines = [f'farthest landing distance [m] (timing={report["timing"]}, scanned up to '
             f'max_hop_distance={report["max_hop_distance"]} m)', header]
    for name in NAMED_DIRECTIONS:
        lines.append(f'{name:16s}' + ''.join(f'{report[k][name]:20.4f}' for k in blocks))
    if 'from_moving_start' in report:
        vx, vy = report['from_moving_start']['start_velocity']
        lines.append(f'moving start: COM velocity ({vx:+.3f}, {vy:+.3f}) m/s')
    return '\n'.join(lines)


def write_plot(report: dict, path: str) -> None:
    """Write the polar map of the reachable region (PNG, matplotlib Agg)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6.0, 6.0))
    ax = fig.add_subplot(projection='polar')
    for key, style in (('from_rest', 'C0'), ('from_moving_start', 'C3')):
        if key not in report:
            continue
        polar = report[key]['polar']
        theta = np.radians(np.append(polar['angle_deg'], polar['angle_deg'][0]))
        r = np.append(polar['distance'], polar['distance'][0])
        label = key.replace('_', ' ')
        if key == 'from_moving_start':
            label += ' ({:+.2f}, {:+.2f}) m/s'.format(*report[key]['start_velocity'])
        ax.plot(theta, r, style, label=label)
        ax.fill(theta, r, style, alpha=0.15)
    ax.set_theta_zero_location('N')  # forward up
    ax.set_title(f'reachable landing midpoints [m] (timing={report["timing"]}; forward up, '
                 'left to the left)', fontsize=9)
    ax.legend(fontsize=8, loc='lower right')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Compute, print, plot; 0."""
    from bcr_hop_planner.planning.config import HopParams

    from bcr_hop_planner.robot.hop_bounds import hop_bounds
    from bcr_hop_planner.robot.model import default_robot

    velocity = parse_velocity(args.start_velocity) if args.start_velocity else None
    limit = (args.max_hop_distance if args.max_hop_distance is not None
             else round(hop_bounds(default_robot())['max_hop_distance'], 4))
    params = HopParams(timing=args.timing, max_hop_distance=limit)
    report = reach_report(params, velocity, PLOT_DIRECTIONS if args.plot else 0)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_table(report))
    if args.plot:
        write_plot(report, args.plot)
        if not args.json:
            print(f'polar map written to {args.plot}')
    return 0
