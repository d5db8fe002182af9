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


def _node_parameters(node, executor, name: str, timeout_s: float = 3.0) -> dict:
    """Ask a running node for all its parameters; {} when it does not answer."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    client = AsyncParameterClient(node, name)
    if not client.wait_for_services(timeout_sec=timeout_s):
        return {}
    future = client.list_parameters(depth=0)
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    if not future.done() or future.result() is None:
        return {}
    names = list(future.result().result.names)
    future = client.get_parameters(names)
    executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    if not future.done() or future.result() is None:
        return {}
    values = [parameter_value_to_python(v) for v in future.result().values]
    skip = ('use_sim_time', 'start_type_description_service')
    return {n: v for n, v in zip(names, values) if n not in skip}


def run(args: argparse.Namespace) -> int:
    """Record until the duration elapsed or Ctrl-C; print the message counts."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    import yaml

    from bcr_hop_planner.bag import (BagWriter, CUSTOM_PARAMETERS, CUSTOM_RECORDED_BY,
                                     flat_parameters, PLANNER_TOPICS)
    from bcr_hop_planner.recorder import Recorder
    from bcr_hop_planner.replay import ros_domain_id
    from bcr_hop_planner.demo import interrupt_on_signals
    interrupt_on_signals()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = ros_domain_id()
    values = (flat_parameters(args.params_file.read_text('utf8'))
              if args.params_file is not None else None)
    context = rclpy.Context()
    # Ctrl-C stays a KeyboardInterrupt: the bag is closed in the finally below
    rclpy.init(args=[], context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    node = Node('bcr_hop_record', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    writer = recorder = None
    try:
        end = time.monotonic() + max(0.0, args.discovery)
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if values is None:
            values = _node_parameters(node, executor, args.node)
        custom = {CUSTOM_RECORDED_BY: 'bcr-hop record'}
        if values:
            custom[CUSTOM_PARAMETERS] = yaml.safe_dump(values, default_flow_style=None)
        writer = BagWriter(args.out, PLANNER_TOPICS, custom)
        recorder = Recorder(node, writer, PLANNER_TOPICS)
        print(f'recording {len(PLANNER_TOPICS)} topics on ROS_DOMAIN_ID={domain} into '
              f'{args.out}' + ('' if values else ' (node parameters not found: replay will use '
                               'the defaults)'), file=sys.stderr, flush=True)
        stop = None if args.duration is None else time.monotonic() + args.duration
        while stop is None or time.monotonic() < stop:
            executor.spin_once(timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        if recorder is not None:
            recorder.destroy()
        if writer is not None:
            writer.close()
        node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown(context=context)
    if writer is None:
        print('interrupted before recording started: no bag written', file=sys.stderr)
        return 130
    counts = ', '.join(f'{name} {count}' for name, count in writer.counts.items() if count)
    print(f'wrote {args.out}: {counts or "no message"}')
    return 0
