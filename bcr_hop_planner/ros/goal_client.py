"""Send hop goals to a running ``planner_node`` and wait for its verdicts (``bcr-hop goal``).

The node says what happened to each goal on ``goal_status`` (``std_msgs/String``, one JSON line
per event: ``rejected`` with the reason and the full message, ``started`` when its hop begins,
``landed`` when it ends; ``msg_docs/goal_status.md``). A goal is matched to its events by its
landing midpoint and yaw.
"""

from __future__ import annotations

import json
import math
import time
from typing import Optional, Sequence

import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from bcr_hop_planner.ros import messages as ros_messages

MATCH_TOLERANCE = 1e-6  # a goal and an event match within this [m, rad]


def _matches(event: dict, goal: tuple[float, float, float]) -> bool:
    if 'x' not in event:
        return False
    yaw = math.remainder(event['yaw'] - goal[2], 2.0 * math.pi)
    return (abs(event['x'] - goal[0]) <= MATCH_TOLERANCE
            and abs(event['y'] - goal[1]) <= MATCH_TOLERANCE and abs(yaw) <= MATCH_TOLERANCE)


def send_goals(goals: Sequence[tuple[float, float, float]], ground_z_m: float = 0.0,
               frame_id: str = 'world', namespace: str = '', timeout_s: float = 10.0,
               as_sequence: bool = False, wait: bool = True,
               wait_landed: bool = False) -> int:
    """Publish goals (x [m], y [m], yaw [rad]) and report what the node did with each.

    One goal goes to ``hop_goal`` (``PoseStamped``); with ``as_sequence`` all of them go as one
    ``PoseArray`` on ``hop_goals``. With ``wait``, the node's verdict on each goal is printed:
    started (accepted and planned) or rejected with its full reason; with ``wait_landed``, until
    each hop has landed.

    Returns:
        0 when every goal was delivered (and, waiting, started or landed); 1 when one was
        rejected, or no node subscribed, acknowledged or answered within ``timeout_s`` (for the
        verdicts: per goal, counted from the previous verdict).
    """
    poses = ros_messages.goal_poses(goals, ground_z_m)
    prefix = namespace.rstrip('/') + '/' if namespace else ''
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bcr_hop_goal', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    events: list[dict] = []

    def take(msg: String) -> None:
        try:
            events.append(json.loads(msg.data))
        except ValueError:
            pass

    try:
        node.create_subscription(String, prefix + 'goal_status', take, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        if as_sequence:
            publisher = node.create_publisher(PoseArray, prefix + 'hop_goals', 10)
            msg = PoseArray(header=ros_messages.header(0, frame_id), poses=poses)
        else:
            publisher = node.create_publisher(PoseStamped, prefix + 'hop_goal', 10)
            msg = PoseStamped(header=ros_messages.header(0, frame_id), pose=poses[0])
        deadline = time.monotonic() + timeout_s
        while publisher.get_subscription_count() == 0 or (
                wait and node.count_publishers(prefix + 'goal_status') == 0):
            if time.monotonic() > deadline:
                print(f'bcr-hop goal: no subscriber on {publisher.topic_name} after '
                      f'{timeout_s} s (is planner_node running, same ROS_DOMAIN_ID?)')
                return 1
            executor.spin_once(timeout_sec=0.05)
        if wait:  # let the goal_status subscription match before the verdicts come
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
        publisher.publish(msg)
        acked = publisher.wait_for_all_acked(Duration(seconds=max(1.0, timeout_s)))
        print(f'bcr-hop goal: sent {len(poses)} goal(s) on {publisher.topic_name}'
              f'{"" if acked else " (not acknowledged)"}')
        if not acked:
            return 1
        if not wait:
            return 0
        return _report(executor, events, list(goals), timeout_s, wait_landed)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def _report(executor, events: list[dict], goals: list[tuple[float, float, float]],
            timeout_s: float, wait_landed: bool) -> int:
    """Print each goal's verdict as its events arrive; the exit code."""
    code = 0
    for index, goal in enumerate(goals, start=1):
        label = f'goal {index} (x={goal[0]:+.3f} y={goal[1]:+.3f} yaw={goal[2]:+.2f})'
        wanted = ('rejected', 'landed') if wait_landed else ('rejected', 'started')
        event = _wait_for(executor, events, goal, wanted, timeout_s)
        if event is None:
            unmatched = [e for e in events if e['event'] == 'rejected' and 'x' not in e]
            more = (f'; the node rejected a goal it could not read: {unmatched[-1]["reason"]}: '
                    f'{unmatched[-1]["message"]}' if unmatched else '')
            print(f'{label}: no verdict within {timeout_s} s{more}')
            code = 1
        elif event['event'] == 'rejected':
            print(f'{label}: rejected ({event["reason"]}): {event["message"]}')
            code = 1
        else:
            print(f'{label}: {event["event"]} (hop {event["hop"]})')
    return code


def _wait_for(executor, events: list[dict], goal: tuple[float, float, float],
              wanted: tuple[str, ...], timeout_s: float) -> Optional[dict]:
    deadline = time.monotonic() + timeout_s
    while True:
        for position, event in enumerate(events):
            if event['event'] in wanted and _matches(event, goal):
                del events[position]
                return event
        if time.monotonic() > deadline:
            return None
        executor.spin_once(timeout_sec=0.05)
