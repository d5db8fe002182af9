"""Read the state of running ``planner_node`` s from ``/diagnostics`` (``bcr-hop status``).

Each planner publishes one ``DiagnosticStatus`` named after its fully qualified node name
(``msg_docs/diagnostics.md``). A status is a planner's when it carries the planner's keys
(:data:`PLANNER_KEYS`), so other publishers on ``/diagnostics`` (an aggregator, a driver) are
left out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time
from typing import Any, Optional

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy

from diagnostic_msgs.msg import DiagnosticArray

from bcr_hop_planner.ros import messages as ros_messages

PLANNER_KEYS = ('mode', 'phase', 'hops_completed', 'queue_length', 'last_rejection')
# Without --node: listen until no new planner was heard for this long [s], and while the ROS
# graph shows more /diagnostics publishers than planners heard (up to the timeout; discovery
# is asynchronous, so neither alone is enough on a loaded machine).
GATHER_S = 1.0
# Without --node: listen at least this long [s]. A fresh process discovers the others one by
# one; on a loaded 2-core machine a second planner was not yet discovered when the first had
# been quiet for GATHER_S (a CI run heard one of two robots).
DISCOVERY_S = 2.5
LEVEL_NAMES = {value: name for name, value in ros_messages.DIAGNOSTIC_LEVELS.items()}


@dataclass(frozen=True)
class PlannerStatus:
    """One planner's latest ``/diagnostics`` status.

    Attributes:
        name: The node's fully qualified name (``/robot_a/planner_node``).
        level: ``'ok'``, ``'warn'``, ``'error'`` or ``'stale'``.
        message: The status summary.
        stamp_ns: Stamp of the message, on the node's clock [ns].
        values: Every key-value of the status (strings, as published).
    """

    name: str
    level: str
    message: str
    stamp_ns: int
    values: dict[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class StatusReading:
    """What :func:`read_statuses` heard.

    Attributes:
        statuses: The planners asked for, by name, in name order (empty: none answered).
        heard: Every planner heard, the ones not asked for included (for the error message).
    """

    statuses: list[PlannerStatus]
    heard: list[str]


def planner_status(status: Any, stamp_ns: int = 0) -> Optional[PlannerStatus]:
    """A ``DiagnosticStatus`` (of a message stamped ``stamp_ns``) as a :class:`PlannerStatus`.

    None if it is not a planner's (it lacks one of :data:`PLANNER_KEYS`).
    """
    values = {kv.key: kv.value for kv in status.values}
    if not all(key in values for key in PLANNER_KEYS):
        return None
    return PlannerStatus(name=status.name, level=LEVEL_NAMES.get(status.level,
                                                                 repr(status.level)),
                         message=status.message, stamp_ns=stamp_ns, values=values)


def read_statuses(node_name: Optional[str] = None, timeout_s: float = 5.0,
                  gather_s: float = GATHER_S) -> StatusReading:
    """Listen to ``/diagnostics`` for the planners' statuses.

    Args:
        node_name: Fully qualified name of the planner to read (the call returns as soon as
            it is heard); None: every planner heard, listening at least ``DISCOVERY_S`` and
            until none new came for ``gather_s`` and
            no more ``/diagnostics`` publishers are in the graph than planners heard (or the
            timeout).
        timeout_s: Give up when no planner (or not ``node_name``) is heard within this [s].
        gather_s: See ``node_name`` [s].

    Returns:
        The newest status of each planner asked for (none on a timeout) and the names heard.
    """
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bcr_hop_status', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latest: dict[str, PlannerStatus] = {}

    def take(msg: DiagnosticArray) -> None:
        stamp_ns = ros_messages.ns_from_time(msg.header.stamp)
        for status in msg.status:
            planner = planner_status(status, stamp_ns)
            if planner is not None:
                latest[planner.name] = planner

    try:
        node.create_subscription(DiagnosticArray, '/diagnostics', take, QoSProfile(
            depth=100, reliability=ReliabilityPolicy.RELIABLE))
        began = time.monotonic()
        deadline = began + timeout_s
        heard = 0
        quiet_since = math.inf
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if node_name is not None:
                if node_name in latest:
                    break
                continue
            now = time.monotonic()
            if len(latest) != heard:
                heard, quiet_since = len(latest), now
            if heard and now - quiet_since >= gather_s and now - began >= DISCOVERY_S \
                    and node.count_publishers('/diagnostics') <= heard:
                break
        wanted = sorted(latest) if node_name is None else [n for n in latest if n == node_name]
        return StatusReading([latest[name] for name in wanted], sorted(latest))
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)

