"""``bcr-hop record --out BAG``: record the planner's topics of a running system into a bag."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import sys
import time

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


def _node_parameters(node, name: str, timeout_s: float = 3.0) -> dict:
    """Ask a running node for all its parameters; {} when it does not answer."""
    import rclpy
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, name)
    if not client.wait_for_services(timeout_sec=timeout_s):
        return {}
    future = client.list_parameters(depth=0)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done() or future.result() is None:
        return {}
    names = list(future.result().result.names)
    future = client.get_parameters(names)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
    if not future.done() or future.result() is None:
        return {}
    values = [parameter_value_to_python(v) for v in future.result().values]
    skip = ('use_sim_time', 'start_type_description_service')
    return {n: v for n, v in zip(names, values) if n not in skip}


def run(args: argparse.Namespace) -> int:
    """Record until the duration elapsed or Ctrl-C; print the message counts."""
    import yaml
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from bcr_hop_planner.bag import (BagWriter, CUSTOM_PARAMETERS, CUSTOM_RECORDED_BY,
                                     flat_parameters, PLANNER_TOPICS)
    from bcr_hop_planner.recorder import Recorder
    from bcr_hop_planner.replay import ros_domain_id
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = ros_domain_id()
    rclpy.init(args=[])
    node = Node('bcr_hop_record')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    writer = None
    try:
        end = time.monotonic() + max(0.0, args.discovery)
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if args.params_file is not None:
            values = flat_parameters(args.params_file.read_text('utf8'))
        else:
            values = _node_parameters(node, args.node)
        custom = {CUSTOM_RECORDED_BY: 'bcr-hop record'}
        if values:
            custom[CUSTOM_PARAMETERS] = yaml.safe_dump(values, default_flow_style=None)
        writer = BagWriter(args.out, PLANNER_TOPICS, custom)
        recorder = Recorder(node, writer, PLANNER_TOPICS)
        print(f'recording {len(PLANNER_TOPICS)} topics on ROS_DOMAIN_ID={domain} into '
              f'{args.out}' + ('' if values else ' (node parameters not found: replay will use '
                               'the defaults)'), file=sys.stderr)
        stop = None if args.duration is None else time.monotonic() + args.duration
        try:
            while stop is None or time.monotonic() < stop:
                executor.spin_once(timeout_sec=0.05)
        except KeyboardInterrupt:
            pass
        recorder.destroy()
    finally:
        if writer is not None:
            writer.close()
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
    counts = ', '.join(f'{name} {count}' for name, count in writer.counts.items() if count)
    print(f'wrote {args.out}: {counts or "no message"}')
    return 0
