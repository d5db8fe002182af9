"""Send hop goals to a running ``planner_node`` (the rclpy half of ``bcr-hop goal``)."""

from __future__ import annotations

import time
from typing import Sequence

import rclpy
from rclpy.duration import Duration
from geometry_msgs.msg import PoseArray, PoseStamped

from bcr_hop_planner.ros import messages as ros_messages


def send_goals(goals: Sequence[tuple[float, float, float]], ground_z_m: float = 0.0,
               frame_id: str = 'world', namespace: str = '', timeout_s: float = 10.0,
               as_sequence: bool = False) -> int:
    """Publish goals (x [m], y [m], yaw [rad]) once the node subscribes; return an exit code.

    One goal goes to ``hop_goal`` (``PoseStamped``); with ``as_sequence`` all of them go as one
    ``PoseArray`` on ``hop_goals``. Returns 0 when acknowledged, 1 when no node subscribed or
    acknowledged within ``timeout_s``.
    """
    poses = ros_messages.goal_poses(goals, ground_z_m)
    prefix = namespace.rstrip('/') + '/' if namespace else ''
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bcr_hop_goal', context=context)
    try:
        if as_sequence:
            publisher = node.create_publisher(PoseArray, prefix + 'hop_goals', 10)
            msg = PoseArray(header=ros_messages.header(0, frame_id), poses=poses)
        else:
            publisher = node.create_publisher(PoseStamped, prefix + 'hop_goal', 10)
            msg = PoseStamped(header=ros_messages.header(0, frame_id), pose=poses[0])
        deadline = time.monotonic() + timeout_s
        while publisher.get_subscription_count() == 0:
            if time.monotonic() > deadline:
                print(f'bcr-hop goal: no subscriber on {publisher.topic_name} after '
                      f'{timeout_s} s (is planner_node running, same ROS_DOMAIN_ID?)')
                return 1
            time.sleep(0.05)
        publisher.publish(msg)
        acked = publisher.wait_for_all_acked(Duration(seconds=max(1.0, timeout_s)))
        print(f'bcr-hop goal: sent {len(poses)} goal(s) on {publisher.topic_name}'
              f'{"" if acked else " (not acknowledged)"}')
        return 0 if acked else 1
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
