"""Record the planner's topics of a running system into a bag (``bcr-hop record``)."""

from __future__ import annotations

import os
from pathlib import Path
import sys
import time
from typing import Optional

from bcr_hop_planner.ros.recorder import Recorder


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


def record_running_system(out: Path, duration_s: Optional[float] = None,
                          node_name: str = 'planner_node',
                          parameters: Optional[dict] = None, discovery_s: float = 2.0) -> int:
    """Record the planner's topics of a running system into a bag; return an exit code.

    Records until ``duration_s`` wall-clock seconds elapsed (or Ctrl-C). The node's parameters
    (asked from ``node_name`` unless ``parameters`` is given) are stored in the bag.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    import yaml

    from bcr_hop_planner.bags.bag import (BagWriter, CUSTOM_PARAMETERS, CUSTOM_RECORDED_BY,
                                          PLANNER_TOPICS)
    from bcr_hop_planner.ros.replay import ros_domain_id
    from bcr_hop_planner.ros.demo import interrupt_on_signals
    interrupt_on_signals()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = ros_domain_id()
    values = parameters
    context = rclpy.Context()
    # Ctrl-C stays a KeyboardInterrupt: the bag is closed in the finally below
    rclpy.init(args=[], context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    node = Node('bcr_hop_record', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    writer = recorder = None
    try:
        end = time.monotonic() + max(0.0, discovery_s)
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        if values is None:
            values = _node_parameters(node, executor, node_name)
        custom = {CUSTOM_RECORDED_BY: 'bcr-hop record'}
        if values:
            custom[CUSTOM_PARAMETERS] = yaml.safe_dump(values, default_flow_style=None)
        writer = BagWriter(out, PLANNER_TOPICS, custom)
        recorder = Recorder(node, writer, PLANNER_TOPICS)
        print(f'recording {len(PLANNER_TOPICS)} topics on ROS_DOMAIN_ID={domain} into '
              f'{out}' + ('' if values else ' (node parameters not found: replay will use '
                          'the defaults)'), file=sys.stderr, flush=True)
        stop = None if duration_s is None else time.monotonic() + duration_s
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
    print(f'wrote {out}: {counts or "no message"}')
    if writer.counts.get('/joint_states') and writer.counts.get('/base_pose'):
        from bcr_hop_planner.bags.viewer import add_viewer_topics
        added = add_viewer_topics(out)
        print('added ' + ', '.join(f'{topic} {count}' for topic, count in added.items()))
    return 0
