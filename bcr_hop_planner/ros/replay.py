"""Replay a recorded bag into a fresh planner node, in process, in sim-time lockstep.

The recorded inputs (``/clock``, ``/hop_goals``, ``/hop_goal``, ``/com_state``) are published
again, as the recorded CDR bytes, in the bag's order (:mod:`bcr_hop_planner.bags.bag`): the clock
at ``t_k``, then (after the node ran tick ``k`` and its outputs were received) the inputs
logged at ``t_k``, each one only once the node has taken it in (``node.received_counts``).
The node's outputs are recorded into a new bag and compared with the recorded ones topic by
topic (:func:`bcr_hop_planner.bags.compare.compare_bags`).

The node gets the parameters stored in the bag (custom_data ``bcr_hop/parameters_yaml``, what
the demo's node was started with), plus ``use_sim_time`` and any override.

:class:`LockstepDriver` holds what the demo shares: the publishers of the node's inputs, a
:class:`~bcr_hop_planner.ros.recorder.Recorder` of its outputs, and the "publish the clock, spin
until the tick's outputs arrived" step.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import random
import tempfile
import time
from typing import Any, Callable, Mapping, Optional, Sequence

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from bcr_hop_planner.bags.bag import (
    Bag,
    BagWriter,
    CLOCK_TOPIC,
    CUSTOM_CONTROL_RATE,
    CUSTOM_PARAMETERS,
    CUSTOM_RECORDED_BY,
    flat_parameters,
    PLANNER_INPUTS,
    PLANNER_OUTPUTS,
    read_bag,
    ROLE_CLOCK,
    ROLE_INPUT,
    TopicSpec,
)
from bcr_hop_planner.bags.compare import compare_bags, Comparison, DEFAULT_UNCOMPARED
from bcr_hop_planner.exceptions import BagError
from bcr_hop_planner.ros.recorder import message_class, Recorder

NS_PER_S = 1_000_000_000
# Outputs the node publishes at every tick (the driver waits for all of them).
# /zmp_reference is not among them: it is published in support only (undefined in flight).
PER_TICK_OUTPUTS = ('/joint_states', '/com_reference', '/base_pose', '/zmp_markers')


def tick_stamp_ns(t0_ns: int, k: int, rate_hz: int) -> int:
    """Stamp of tick ``k`` exactly as the node computes it [ns]."""
    return t0_ns + (k * NS_PER_S) // int(rate_hz)


def ros_domain_id() -> int:
    """The ``ROS_DOMAIN_ID`` of the environment, else a random one in 5..95 (set in env)."""
    value = os.environ.get('ROS_DOMAIN_ID', '')
    if value.strip().isdigit():
        return int(value)
    domain = random.randint(5, 95)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    return domain


def input_qos(spec: TopicSpec) -> QoSProfile:
    """QoS of the driver's publisher for an input (reliable, keep last ``spec.depth``)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(spec.depth, 10),
                      reliability=ReliabilityPolicy.RELIABLE)


class LockstepDriver:
    """Publishers of the planner's inputs plus a recorder of its outputs, stepped in lockstep.

    Attributes:
        node: The driver's node.
        executor: Executor spinning the driver's node (and, in process, the planner node).
        recorder: Recorder of the node's outputs (and of what the driver sends).
        publishers: Topic name -> publisher of each input and of ``/clock``.
        tick_wall_s: Wall time of each :meth:`step` (clock sent -> outputs received) [s].
    """

    def __init__(self, node: Node, executor: SingleThreadedExecutor, writer: BagWriter,
                 outputs: Sequence[TopicSpec] = PLANNER_OUTPUTS,
                 on_message: Optional[Callable[[TopicSpec, bytes], None]] = None):
        """Create the publishers and the output recorder on ``node``."""
        self.node = node
        self.executor = executor
        self.publishers = {
            spec.name: node.create_publisher(message_class(spec.msgtype), spec.name,
                                             input_qos(spec))
            for spec in (CLOCK_TOPIC, *PLANNER_INPUTS)}
        self.recorder = Recorder(node, writer, outputs)
        self.tick_wall_s: list[float] = []
        self._on_message = on_message
        if on_message is not None:
            self.recorder.add_listener(on_message)

    def spin_until(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin the executor until ``condition()`` holds.

        Raises:
            BagError: Not met within ``timeout_s`` (the message names ``what``).
        """
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise BagError(f'timed out after {timeout_s} s waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_discovery(self, node_publishes: Sequence[str], clock_subscribers: int,
                           input_subscribers: Sequence[str], timeout_s: float = 20.0,
                           stale_wait_s: float = 30.0) -> None:
        """Wait until the planner's publishers and subscriptions are matched with ours.

        Then make sure no other node is in the way: an output that arrives before the first
        ``/clock`` comes from another (running) node, an error at once; a second publisher of
        an output or of ``/clock`` may be a node that was killed and whose DDS lease has not
        expired yet, so it is given ``stale_wait_s`` to disappear.

        Raises:
            BagError: Not matched within ``timeout_s``, or another node publishes.
        """
        recorder_subs = dict(self.recorder.subscriptions)
        domain = os.environ.get('ROS_DOMAIN_ID', '')

        def matched() -> bool:
            if self.publishers['/clock'].get_subscription_count() < clock_subscribers:
                return False
            if any(self.publishers[name].get_subscription_count() < 1
                   for name in input_subscribers):
                return False
            return all(recorder_subs[name].get_publisher_count() >= 1 for name in node_publishes)
        self.spin_until(matched, timeout_s, 'the planner node to be discovered')
        settle = time.monotonic() + 0.3
        while time.monotonic() < settle:
            self.executor.spin_once(timeout_sec=0.02)
        early = {name: count for name, count in self.recorder.counts.items() if count}
        if early:
            raise BagError(f'another node publishes on ROS_DOMAIN_ID={domain} before any /clock '
                           f'was sent ({early}); stop it or use another ROS_DOMAIN_ID')

        def alone() -> bool:
            return (all(recorder_subs[name].get_publisher_count() == 1
                        for name in node_publishes)
                    and self.node.count_publishers('/clock') == 1)
        try:
            self.spin_until(alone, stale_wait_s, 'other publishers to go away')
        except BagError:
            crowded = {name: recorder_subs[name].get_publisher_count()
                       for name in node_publishes}
            raise BagError(f'another node publishes on ROS_DOMAIN_ID={domain}: publishers '
                           f'{crowded}, /clock x{self.node.count_publishers("/clock")}; stop it '
                           f'or use another ROS_DOMAIN_ID') from None

    def send(self, topic: str, message: Any, log_time_ns: int, record: bool = True,
             ack_timeout_s: Optional[float] = None) -> None:
        """Publish an input (message object or CDR bytes) and log it.

        With ``ack_timeout_s`` set, wait until every reliable subscriber acknowledged it. Not
        used by the demo: Fast DDS acknowledges on its periodic heartbeat, so this waits up to
        the timeout (measured: 2 s for 5 of 6 goals), while the data itself arrives in well
        under a millisecond.
        """
        publisher = self.publishers[topic]
        publisher.publish(message)
        if record:
            if isinstance(message, (bytes, bytearray, memoryview)):
                self.recorder.write_raw(topic, log_time_ns, bytes(message))
            else:
                self.recorder.write_sent(topic, log_time_ns, message)
        if ack_timeout_s is not None:
            publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=ack_timeout_s))

    def step(self, clock_ns: int, message: Any, expected: Callable[[], bool],
             timeout_s: float = 10.0, record: bool = True) -> None:
        """Publish ``/clock`` = ``clock_ns`` and spin until ``expected()`` (the tick's outputs).

        The clock is sent again (harmless: no tick is due twice) if nothing came back after a
        second, in case a best-effort clock message was lost.
        """
        began = time.perf_counter()
        publisher = self.publishers['/clock']
        publisher.publish(message)
        if record:
            if isinstance(message, (bytes, bytearray, memoryview)):
                self.recorder.write_raw('/clock', clock_ns, bytes(message))
            else:
                self.recorder.write_sent('/clock', clock_ns, message)
        deadline = time.monotonic() + timeout_s
        resend = time.monotonic() + 1.0
        while not expected():
            now = time.monotonic()
            if now > deadline:
                raise BagError(f'no outputs of the tick at {clock_ns} ns within {timeout_s} s')
            if now > resend:
                publisher.publish(message)
                resend = now + 1.0
            self.executor.spin_once(timeout_sec=0.005)
        self.tick_wall_s.append(time.perf_counter() - began)
        ahead = {name: stamp for name, stamp in self.recorder.latest_stamp_ns.items()
                 if stamp > clock_ns}
        if ahead:
            raise BagError(f'outputs stamped after the clock ({clock_ns} ns): {ahead}; another '
                           f'node publishes on ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID")}')

    def outputs_at(self, stamp_ns: int, topics: Sequence[str] = PER_TICK_OUTPUTS) -> bool:
        """Whether every topic in ``topics`` has been recorded up to ``stamp_ns``."""
        latest = self.recorder.latest_stamp_ns
        return all(latest[name] >= stamp_ns for name in topics)

    def destroy(self) -> None:
        """Remove the recorder's subscriptions and the publishers."""
        self.recorder.destroy()
        for publisher in self.publishers.values():
            self.node.destroy_publisher(publisher)


def parameter_overrides(values: Mapping[str, Any]) -> list[Parameter]:
    """Return rclpy parameters for ``{name: value}`` (types follow the values)."""
    out = []
    for name, value in values.items():
        if isinstance(value, (list, tuple)):
            value = [float(v) for v in value] if any(isinstance(v, float) for v in value) \
                else list(value)
        out.append(Parameter(name, value=value))
    return out


def parse_overrides(items: Sequence[str]) -> dict[str, Any]:
    """Parse ``['hop.T2:=0.32', ...]`` (ROS ``-p`` syntax, YAML values) into a dict.

    Raises:
        BagError: An item without ``:=``.
    """
    import yaml

    from bcr_hop_planner.bags.bag import ros_yaml_load
    out: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition(':=')
        if not sep or not name:
            raise BagError(f'a parameter override must look like name:=value, got {item!r}')
        try:
            out[name.strip()] = ros_yaml_load(text)
        except yaml.YAMLError as exn:
            raise BagError(f'the value of {item!r} is not YAML: {exn}') from exn
    return out


@dataclass(frozen=True)
class ReplayResult:
    """What a replay produced.

    Attributes:
        comparison: Topic-by-topic comparison of the recorded and replayed outputs.
        replayed_bag: Folder of the bag of the replayed outputs.
        ticks: Ticks the node ran.
        wall_time_s: Wall time of the replay loop [s].
        sim_time_s: Sim time replayed [s].
    """

    comparison: Comparison
    replayed_bag: Path
    ticks: int
    wall_time_s: float
    sim_time_s: float


def replay_bag(path: Path | str, out: Optional[Path | str] = None, tolerance: float = 1e-6,
               overrides: Optional[Mapping[str, Any]] = None,
               topics: Optional[Sequence[str]] = None,
               uncompared: Sequence[str] = DEFAULT_UNCOMPARED,
               progress: Optional[Callable[[int, int], None]] = None,
               domain_id: Optional[int] = None, timeout_s: float = 10.0) -> ReplayResult:
    """Feed a bag's recorded inputs to a fresh in-process node and compare its outputs.

    Args:
        path: Recorded bag (e.g. from ``bcr-hop demo``).
        out: Folder for the bag of the replayed outputs (default: a new temporary folder).
        tolerance: Largest accepted field deviation.
        overrides: Node parameters replacing the recorded ones (``{name: value}``).
        topics: Output topics to compare (default: every recorded output but ``uncompared``).
        uncompared: Outputs left out of the default comparison.
        progress: Called as ``progress(clock_index, clock_count)``.
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID`` or a random one in 5..95).
        timeout_s: Longest wait for one tick's outputs [s].

    Returns:
        The result; ``result.comparison.ok`` says whether the outputs match.

    Raises:
        BagError: The bag has no clock or no outputs, or the node does not answer.
    """
    from bcr_hop_planner.ros.node import HopPlannerNode
    recorded = read_bag(path)
    clocks = recorded.count('/clock')
    if clocks == 0:
        raise BagError(f'bag {recorded.path} has no /clock: it was not recorded in sim time')
    values = recorded_node_parameters(recorded)
    values.update(overrides or {})
    values['use_sim_time'] = True
    if out is None:
        out = Path(tempfile.mkdtemp(prefix='bcr_hop_replay_')) / 'replayed'
    out = Path(out)
    outputs = [spec for spec in PLANNER_OUTPUTS if spec.name in recorded.topics]
    if not outputs:
        raise BagError(f'bag {recorded.path} has no output topic of the planner')
    domain = ros_domain_id() if domain_id is None else int(domain_id)
    context = rclpy.Context()
    rclpy.init(args=[], context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    writer = BagWriter(out, [CLOCK_TOPIC, *PLANNER_INPUTS, *outputs], {
        CUSTOM_PARAMETERS: _yaml_dump(values), CUSTOM_RECORDED_BY: 'bcr-hop replay',
        CUSTOM_CONTROL_RATE: str(values.get('control_rate_hz', ''))})
    planner = driver_node = executor = driver = None
    began = time.perf_counter()
    try:
        planner = HopPlannerNode(context=context, parameter_overrides=parameter_overrides(
            values))
        driver_node = Node('bcr_hop_replay', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(planner)
        executor.add_node(driver_node)
        driver = LockstepDriver(driver_node, executor, writer, outputs)
        driver.wait_for_discovery([spec.name for spec in outputs if spec.name != '/diagnostics'],
                                  2, [spec.name for spec in PLANNER_INPUTS
                                      if recorded.count(spec.name)])
        _run_events(recorded, planner, driver, progress, clocks, timeout_s)
        ticks = planner.ticks
        sim_time_s = recorded.duration_ns / NS_PER_S
    finally:
        if driver is not None:
            driver.destroy()
        writer.close()
        for node in (driver_node, planner):
            if node is not None:
                node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown(context=context)
    wall = time.perf_counter() - began
    replayed = read_bag(out)
    comparison = compare_bags(recorded, replayed, topics=topics, tolerance=tolerance,
                              uncompared=uncompared)
    return ReplayResult(comparison, out, ticks, wall, sim_time_s)


def _run_events(recorded: Bag, planner: Any, driver: LockstepDriver,
                progress: Optional[Callable[[int, int], None]], clocks: int,
                timeout_s: float) -> None:
    topics = {name: spec.role for name, spec in recorded.topics.items()}
    counter_names = {'/hop_goal': 'hop_goal', '/hop_goals': 'hop_goals',
                     '/com_state': 'com_state'}
    wanted = [name for name in PER_TICK_OUTPUTS if name in recorded.topics]
    diag_topic = '/diagnostics' in recorded.topics
    every = planner.config.diagnostics_every_ticks
    clock_index = 0
    for message in recorded.messages:
        role = topics[message.topic]
        if role == ROLE_CLOCK:
            clock_ns = message.log_time_ns

            def done(clock_ns: int = clock_ns) -> bool:
                last = planner.last_tick_stamp_ns
                if last is None or last > clock_ns or (
                        last + NS_PER_S // planner.config.control_rate_hz <= clock_ns):
                    return False
                counts = driver.recorder.counts
                if any(counts[name] < planner.ticks for name in wanted):
                    return False
                return not diag_topic or counts['/diagnostics'] >= planner.ticks // every
            driver.step(clock_ns, message.raw, done, timeout_s=timeout_s)
            clock_index += 1
            if progress is not None:
                progress(clock_index, clocks)
        elif role == ROLE_INPUT and message.topic in counter_names:
            name = counter_names[message.topic]
            before = planner.received_counts[name]
            driver.send(message.topic, message.raw, message.log_time_ns, ack_timeout_s=None)
            driver.spin_until(lambda name=name, before=before:
                              planner.received_counts[name] > before,
                              timeout_s, f'the node to take in {message.topic}')


def recorded_node_parameters(bag: Bag) -> dict[str, Any]:
    """Return the node parameters stored in a bag's custom_data (empty when absent)."""
    text = bag.custom_data.get(CUSTOM_PARAMETERS, '')
    values = flat_parameters(text) if text else {}
    values.pop('use_sim_time', None)
    return values


def _yaml_dump(values: Mapping[str, Any]) -> str:
    import yaml
    return yaml.safe_dump(dict(values), default_flow_style=None, sort_keys=True)
