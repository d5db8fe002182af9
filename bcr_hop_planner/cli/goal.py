"""``bcr-hop goal``: send hop goals to a running ``planner_node``.

One goal goes to ``hop_goal`` (``geometry_msgs/PoseStamped``), a sequence to ``hop_goals``
(``geometry_msgs/PoseArray``). The command waits for the node to subscribe, sends, waits until
the message is acknowledged (reliable QoS), then prints the node's verdict on each goal from
``goal_status``: started (accepted and planned), or rejected with its full reason
(``--wait-landed``: until its hop lands). It exits 1 on a rejection or a timeout. Stamps are
zero ("apply at the next tick"). Examples::

    bcr-hop goal --x 0.05 --y 0 --yaw 0
    bcr-hop goal --sequence "0.05,0,0;0.10,0,0"
"""

from __future__ import annotations

import argparse
import math

from bcr_hop_planner.exceptions import ConfigError

HELP = 'send hop goals (one, or a sequence) to a running planner_node'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the ``goal`` options."""
    parser.add_argument('--x', type=float, help='landing midpoint x in the world frame [m]')
    parser.add_argument('--y', type=float, default=0.0, help='landing midpoint y [m]')
    parser.add_argument('--yaw', type=float, default=0.0, help='landing yaw [rad]')
    parser.add_argument('--z', type=float, default=0.0, help='landing ground height [m]')
    parser.add_argument('--sequence', help='"x,y,yaw;x,y,yaw;..." [m, m, rad]: a whole '
                        'sequence, sent as one PoseArray on hop_goals')
    parser.add_argument('--frame', default='world', help='world frame id (default: world)')
    parser.add_argument('--namespace', default='', help="namespace of the node's topics")
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='how long to wait for the node, and for each verdict [s]')
    parser.add_argument('--wait-landed', action='store_true',
                        help="wait until each goal's hop has landed")
    parser.add_argument('--no-wait', action='store_true',
                        help='only send (exit once the node has acknowledged the message)')


def parse_sequence(text: str) -> list[tuple[float, float, float]]:
    """Parse ``"x,y,yaw;x,y,yaw"`` into triples [m, m, rad].

    Raises:
        ConfigError: Not three finite numbers per goal, or no goal at all.
    """
    goals = []
    for index, item in enumerate(part for part in text.split(';') if part.strip()):
        fields = item.split(',')
        try:
            values = tuple(float(value) for value in fields)
        except ValueError as exn:
            raise ConfigError(f'goal {index} of --sequence is not numbers: {item!r}') from exn
        if len(values) != 3 or not all(math.isfinite(value) for value in values):
            raise ConfigError(f'goal {index} of --sequence must be 3 finite numbers x,y,yaw, '
                              f'got {item!r}')
        goals.append(values)
    if not goals:
        raise ConfigError(f'--sequence has no goal: {text!r}')
    return goals


def run(args: argparse.Namespace) -> int:
    """Send the goal(s); 0 when each started (or landed), 1 on a rejection or a timeout."""
    if args.sequence is not None and args.x is not None:
        raise ConfigError('give either --x/--y/--yaw or --sequence, not both')
    if args.sequence is None and args.x is None:
        raise ConfigError('give --x (and optionally --y, --yaw) or --sequence')
    goals = (parse_sequence(args.sequence) if args.sequence is not None
             else [(args.x, args.y, args.yaw)])
    from bcr_hop_planner.ros.goal_client import send_goals
    return send_goals(goals, ground_z_m=args.z, frame_id=args.frame, namespace=args.namespace,
                      timeout_s=args.timeout, as_sequence=args.sequence is not None,
                      wait=not args.no_wait, wait_landed=args.wait_landed)
