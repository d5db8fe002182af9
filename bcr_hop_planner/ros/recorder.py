"""Record the planner's topics into a rosbag2 MCAP bag with raw (undecoded) rclpy subscriptions.

:class:`Recorder` attaches raw subscriptions to a node the caller owns and spins, and writes
every message's CDR bytes to a :class:`~bcr_hop_planner.bags.bag.BagWriter`. A message's log time
is its header stamp when it has one (the tick time in sim time), else the recorder node's clock
(sim time when ``use_sim_time`` is set). A driver that publishes inputs itself (demo, replay)
writes them with :meth:`Recorder.write_sent`, at the sim time it sent them.

QoS: each subscription takes the reliability of the topic's publishers when they are known
(all reliable -> reliable, else best effort), otherwise reliable for outputs and best effort for
``/com_state`` (sensor data); depth 1000, volatile.
"""

from __future__ import annotations

import importlib
import threading
from typing import Any, Callable, Optional, Sequence

from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import serialize_message

from bcr_hop_planner.bags.bag import BagWriter, stamp_ns, TopicSpec
from bcr_hop_planner.exceptions import BagError

SUBSCRIPTION_DEPTH = 1000


def message_class(msgtype: str) -> type:
    """Return the rclpy message class of a type name like ``'sensor_msgs/msg/JointState'``.

    Raises:
        BagError: The package or the type is not installed.
    """
    package, kind, name = msgtype.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError) as exn:
        raise BagError(f'message type {msgtype!r} is not available: {exn}') from exn


def publisher_reliability(node: Node, topic: str) -> Optional[bool]:
    """Return True if every known publisher of ``topic`` is reliable, False if one is not.

    Returns:
        ``None`` when no publisher is known yet.
    """
    infos = node.get_publishers_info_by_topic(topic)
    if not infos:
        return None
    return all(info.qos_profile.reliability == ReliabilityPolicy.RELIABLE for info in infos)


def subscription_qos(reliable: bool) -> QoSProfile:
    """Return the recorder's subscription QoS: keep last 1000, volatile."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE)


class Recorder:
    """Raw subscriptions of a node to a list of topics, written into a bag.

    Attributes:
        writer: The bag being written.
        counts: Topic -> messages recorded.
        subscriptions: Topic -> raw subscription.
        latest_stamp_ns: Topic -> header stamp of the last recorded message [ns] (-1: none).
    """

    def __init__(self, node: Node, writer: BagWriter, topics: Sequence[TopicSpec],
                 log_time: Optional[Callable[[TopicSpec, bytes], int]] = None):
        """Subscribe ``node`` to ``topics`` (raw) and write each message to ``writer``.

        Args:
            node: The node that owns the subscriptions (the caller spins it).
            writer: Open bag; every topic must be one of its topics.
            topics: Topics to subscribe to.
            log_time: ``(spec, raw) -> log time [ns]``; default: header stamp, else the node's
                clock.

        Raises:
            BagError: A topic is not in the bag or its type is not installed.
        """
        missing = [spec.name for spec in topics if spec.name not in writer.topics]
        if missing:
            raise BagError(f'topics {missing} are not in the bag {writer.path}')
        classes = {spec.name: message_class(spec.msgtype) for spec in topics}
        self.writer = writer
        self.counts = {spec.name: 0 for spec in topics}
        self.latest_stamp_ns = {spec.name: -1 for spec in topics}
        self._node = node
        self._log_time = log_time or self._default_log_time
        self._lock = threading.Lock()
        self._listeners: list[Callable[[TopicSpec, bytes], None]] = []
        self.subscriptions = {}
        for spec in topics:
            reliable = publisher_reliability(node, spec.name)
            if reliable is None:
                reliable = spec.reliable
            self.subscriptions[spec.name] = node.create_subscription(
                classes[spec.name], spec.name, self._callback(spec), subscription_qos(reliable),
                raw=True)

    def _default_log_time(self, spec: TopicSpec, raw: bytes) -> int:
        stamp = stamp_ns(raw, spec.msgtype)
        if stamp is not None:
            return stamp
        return self._node.get_clock().now().nanoseconds

    def _callback(self, spec: TopicSpec) -> Callable[[bytes], None]:
        def record_callback(raw: bytes) -> None:
            stamp = stamp_ns(raw, spec.msgtype)
            log_time = self._log_time(spec, raw)
            with self._lock:
                self.writer.write(spec.name, log_time, raw)
                self.counts[spec.name] += 1
                if stamp is not None:
                    self.latest_stamp_ns[spec.name] = stamp
            for listener in self._listeners:
                listener(spec, raw)
        return record_callback

    def add_listener(self, listener: Callable[[TopicSpec, bytes], None]) -> None:
        """Also call ``listener(spec, raw)`` after each recorded message."""
        self._listeners.append(listener)

    def write_sent(self, topic: str, log_time_ns: int, message: Any) -> None:
        """Write a message the driver itself published (rclpy message object)."""
        self.write_raw(topic, log_time_ns, serialize_message(message))

    def write_raw(self, topic: str, log_time_ns: int, raw: bytes) -> None:
        """Write CDR bytes the driver itself published."""
        with self._lock:
            self.writer.write(topic, log_time_ns, raw)

    def destroy(self) -> None:
        """Remove the subscriptions from the node (the bag stays open)."""
        for subscription in self.subscriptions.values():
            self._node.destroy_subscription(subscription)
        self.subscriptions = {}

