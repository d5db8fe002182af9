"""rosbag2 bags (metadata.yaml + MCAP) of the planner's topics: write and read.

Pure Python on top of ``rosbags`` (no rclpy): a bag written here is a standard rosbag2 folder
that ``ros2 bag play``, ``rosbags``' AnyReader and the ``mcap`` reader all read. Messages are
stored as the CDR bytes rclpy's ``serialize_message`` produces (or rosbags' ``serialize_cdr``).

Ordering convention (what replay relies on). The log time of a message is:

- ``/clock``: the clock value it carries;
- an output of the node: its ``header.stamp`` (the tick time ``t_k`` in sim time);
- an input sent by a driver: the sim time of the last tick the driver had seen when it sent it.

Within one log time the messages are ordered clock, then outputs, then inputs, each in the order
they were written (:data:`ROLE_RANK`). So a replay driver publishes the clock at ``t_k``, waits
for the tick's outputs, then publishes the inputs logged at ``t_k``, exactly as they were sent.

Comparing two bags is :mod:`bcr_hop_planner.bags.compare`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence


from bcr_hop_planner.exceptions import BagError

# Storage: rosbag2 metadata version 9 (Jazzy) with MCAP, zstd-compressed chunks.
BAG_VERSION = 9

# Keys of the bag's metadata custom_data written by the demo and read by replay.
CUSTOM_PARAMETERS = 'bcr_hop/parameters_yaml'   # the node's ros__parameters, as YAML text
CUSTOM_CONTROL_RATE = 'bcr_hop/control_rate_hz'
CUSTOM_RECORDED_BY = 'bcr_hop/recorded_by'

ROLE_CLOCK = 'clock'
ROLE_OUTPUT = 'output'
ROLE_INPUT = 'input'
ROLE_VIEWER = 'viewer'  # derived from the outputs for viewers (/tf, ...); never compared
ROLE_RANK = {ROLE_CLOCK: 0, ROLE_OUTPUT: 1, ROLE_INPUT: 2, ROLE_VIEWER: 3}

# Message types whose CDR payload starts with a std_msgs/Header or a builtin Time.
_STAMP_FIRST_TYPES = frozenset({
    'rosgraph_msgs/msg/Clock',
    'sensor_msgs/msg/JointState',
    'geometry_msgs/msg/PointStamped',
    'geometry_msgs/msg/PoseStamped',
    'geometry_msgs/msg/PoseArray',
    'nav_msgs/msg/Odometry',
    'diagnostic_msgs/msg/DiagnosticArray',
})
_MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'


@dataclass(frozen=True)
class TopicSpec:
    """One topic of a bag.

    Attributes:
        name: Fully qualified topic name, e.g. ``'/joint_states'``.
        msgtype: ROS 2 type name, e.g. ``'sensor_msgs/msg/JointState'``.
        role: :data:`ROLE_CLOCK`, :data:`ROLE_INPUT` (fed to the node) or :data:`ROLE_OUTPUT`.
        reliable: Offered QoS reliability (True: reliable, False: best effort).
        depth: Offered QoS history depth [messages].
        transient_local: Offered QoS durability (True: transient local, as /tf_static and
            /robot_description are published; False: volatile).
    """

    name: str
    msgtype: str
    role: str
    reliable: bool = True
    depth: int = 10
    transient_local: bool = False

    def __post_init__(self) -> None:
        """Validate the name, the type and the role."""
        if not self.name.startswith('/'):
            raise BagError(f'topic name must be fully qualified (start with /), got {self.name=}')
        if self.msgtype.count('/') != 2:
            raise BagError(f'msgtype must look like pkg/msg/Type, got {self.msgtype=}')
        if self.role not in ROLE_RANK:
            raise BagError(f'role must be one of {sorted(ROLE_RANK)}, got {self.role=}')
        if self.depth < 1:
            raise BagError(f'QoS depth must be >= 1, got {self.depth=}')


# The planner node's interface (msg_docs/): inputs first in the order a driver sends them.
CLOCK_TOPIC = TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', ROLE_CLOCK, reliable=True, depth=10)
PLANNER_INPUTS = (
    TopicSpec('/hop_goals', 'geometry_msgs/msg/PoseArray', ROLE_INPUT, depth=10),
    TopicSpec('/hop_goal', 'geometry_msgs/msg/PoseStamped', ROLE_INPUT, depth=32),
    TopicSpec('/com_state', 'nav_msgs/msg/Odometry', ROLE_INPUT, reliable=False, depth=5),
)
PLANNER_OUTPUTS = (
    TopicSpec('/joint_states', 'sensor_msgs/msg/JointState', ROLE_OUTPUT),
    TopicSpec('/com_reference', 'geometry_msgs/msg/PointStamped', ROLE_OUTPUT),
    TopicSpec('/zmp_reference', 'geometry_msgs/msg/PointStamped', ROLE_OUTPUT),
    TopicSpec('/base_pose', 'geometry_msgs/msg/PoseStamped', ROLE_OUTPUT),
    TopicSpec('/zmp_markers', _MARKER_ARRAY, ROLE_OUTPUT),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', ROLE_OUTPUT),
)
PLANNER_TOPICS = (CLOCK_TOPIC, *PLANNER_INPUTS, *PLANNER_OUTPUTS)
# What viewers (Foxglove, RViz) need to show the robot, derived from the outputs
# (bcr_hop_planner.bags.viewer): the TF tree of every tick, the fixed joints, the URDF.
VIEWER_TOPICS = (
    TopicSpec('/tf', 'tf2_msgs/msg/TFMessage', ROLE_VIEWER, depth=100),
    TopicSpec('/tf_static', 'tf2_msgs/msg/TFMessage', ROLE_VIEWER, depth=1,
              transient_local=True),
    TopicSpec('/robot_description', 'std_msgs/msg/String', ROLE_VIEWER, depth=1,
              transient_local=True),
)



def _typestore():
    from rosbags.typesys import get_typestore, Stores
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


_TYPESTORE = None


def _qos(spec: TopicSpec):
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, spec.depth,
               QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if spec.transient_local else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def stamp_ns(raw: bytes, msgtype: str) -> Optional[int]:
    """Return the header stamp of a CDR-serialized message without decoding it.

    Args:
        raw: CDR bytes (4-byte encapsulation header, then the payload).
        msgtype: ROS 2 type name.

    Returns:
        ``sec * 1e9 + nanosec`` [ns] of the leading Header/Time (for a MarkerArray, of its first
        marker), or ``None`` when the type has none or the payload is too short.
    """
    raw = bytes(raw)
    if len(raw) < 4:
        return None
    endian = '<' if raw[1] & 1 else '>'
    offset = 4
    if msgtype == _MARKER_ARRAY:
        if len(raw) < 8 or struct.unpack_from(endian + 'I', raw, 4)[0] == 0:
            return None
        offset = 8
    elif msgtype not in _STAMP_FIRST_TYPES:
        return None
    if len(raw) < offset + 8:
        return None
    sec, nanosec = struct.unpack_from(endian + 'iI', raw, offset)
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class BagMessage:
    """One stored message.

    Attributes:
        topic: Topic name.
        msgtype: ROS 2 type name.
        log_time_ns: Log time [ns] (see the module docstring).
        raw: CDR bytes.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    raw: bytes


class BagWriter:
    """Write a rosbag2 folder (metadata.yaml + one .mcap file) of CDR messages.

    Use as a context manager; the folder must not exist yet. Example::

        with BagWriter(path, PLANNER_TOPICS) as bag:
            bag.write('/clock', t_ns, raw)
    """

    def __init__(self, path: Path | str, topics: Sequence[TopicSpec],
                 custom_data: Optional[Mapping[str, str]] = None, compress: bool = True):
        """Open the bag.

        Args:
            path: Bag folder to create (must not exist).
            topics: Topics the bag will hold (names unique).
            custom_data: String key/values stored in metadata.yaml (custom_data).
            compress: zstd-compress the MCAP chunks (both readers decompress them).

        Raises:
            BagError: The folder exists, a topic is duplicated or a type is unknown.
        """
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
        from rosbags.rosbag2 import WriterError
        path = Path(path)
        names = [spec.name for spec in topics]
        if len(set(names)) != len(names):
            raise BagError(f'topic names must be unique, got {names=}')
        store = _typestore()
        unknown = [spec.msgtype for spec in topics if spec.msgtype not in store.types]
        if unknown:
            raise BagError(f'message types unknown to the ROS2_JAZZY typestore: {unknown}')
        if path.exists():
            raise BagError(f'bag folder exists already, not overwriting: {path=}')
        writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in (custom_data or {}).items():
            writer.set_custom_data(str(key), str(value))
        try:
            writer.open()
            connections = {
                spec.name: writer.add_connection(spec.name, spec.msgtype, typestore=store,
                                                 offered_qos_profiles=[_qos(spec)])
                for spec in topics}
        except WriterError as exn:
            raise BagError(f'cannot create bag {path}: {exn}') from exn
        self.path = path
        self.topics = {spec.name: spec for spec in topics}
        self.counts = {spec.name: 0 for spec in topics}
        self._writer = writer
        self._connections = connections
        self._closed = False

    def write(self, topic: str, log_time_ns: int, raw: bytes) -> None:
        """Append one CDR message.

        Args:
            topic: One of the bag's topic names.
            log_time_ns: Log time [ns], >= 0.
            raw: CDR bytes of a message of the topic's type.

        Raises:
            BagError: Unknown topic, negative time or closed bag.
        """
        if self._closed:
            raise BagError(f'bag {self.path} is closed; cannot write {topic=}')
        if topic not in self._connections:
            raise BagError(f'{topic=} is not in this bag: {sorted(self._connections)}')
        log_time_ns = int(log_time_ns)
        if log_time_ns < 0:
            raise BagError(f'log time must be >= 0 ns, got {log_time_ns=} on {topic=}')
        self._writer.write(self._connections[topic], log_time_ns, bytes(raw))
        self.counts[topic] += 1

    def close(self) -> None:
        """Write the MCAP summary and metadata.yaml; idempotent."""
        if not self._closed:
            self._closed = True
            self._writer.close()

    def __enter__(self) -> 'BagWriter':
        """Return the open writer."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Close (also on error: what was written stays readable)."""
        self.close()


@dataclass(frozen=True)
class Bag:
    """A bag read into memory.

    Attributes:
        path: The bag folder.
        topics: Topic name -> :class:`TopicSpec` (role guessed from the planner's topics,
            else ``'output'``).
        messages: Every message, ordered by (log time, role rank, write order).
        custom_data: metadata.yaml's custom_data.
    """

    path: Path
    topics: Mapping[str, TopicSpec]
    messages: tuple[BagMessage, ...]
    custom_data: Mapping[str, str] = field(default_factory=dict)

    def on(self, topic: str) -> list[BagMessage]:
        """Return the messages of one topic, in order (empty if the topic is absent)."""
        return [m for m in self.messages if m.topic == topic]

    def count(self, topic: str) -> int:
        """Return the number of messages on ``topic``."""
        return sum(1 for m in self.messages if m.topic == topic)

    def decode(self, message: BagMessage) -> Any:
        """Decode one message into a rosbags message object."""
        return decode(message.raw, message.msgtype)

    def decoded(self, topic: str) -> list[Any]:
        """Return the decoded messages of one topic, in order."""
        return [decode(m.raw, m.msgtype) for m in self.messages if m.topic == topic]

    @property
    def duration_ns(self) -> int:
        """Last log time minus first [ns] (0 for an empty bag)."""
        if not self.messages:
            return 0
        times = [m.log_time_ns for m in self.messages]
        return max(times) - min(times)


def decode(raw: bytes, msgtype: str) -> Any:
    """Decode CDR bytes into a rosbags message object.

    Raises:
        BagError: The bytes are not a valid message of that type.
    """
    try:
        return _typestore().deserialize_cdr(bytes(raw), msgtype)
    except Exception as exn:  # rosbags raises several types for corrupt data
        raise BagError(f'cannot decode a {msgtype} message ({len(raw)} bytes): {exn}') from exn


def _spec_of(name: str, msgtype: str) -> TopicSpec:
    """The known spec of a topic (its role and QoS), else an output with the default QoS."""
    for spec in (*PLANNER_TOPICS, *VIEWER_TOPICS):
        if spec.name == name and spec.msgtype == msgtype:
            return spec
    return TopicSpec(name, msgtype, ROLE_OUTPUT)


def read_bag(path: Path | str, topics: Optional[Iterable[str]] = None) -> Bag:
    """Read a rosbag2 folder (any storage rosbags reads) into a :class:`Bag`.

    Args:
        path: Bag folder (with metadata.yaml).
        topics: Only these topics (default: all).

    Returns:
        The bag, messages ordered as described in the module docstring.

    Raises:
        BagError: Missing folder, unreadable metadata or storage.
    """
    from rosbags.rosbag2 import Reader, ReaderError
    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise BagError(f'not a rosbag2 folder (no metadata.yaml): {path=}')
    wanted = None if topics is None else set(topics)
    try:
        with Reader(path) as reader:
            specs: dict[str, TopicSpec] = {}
            for connection in reader.connections:
                if wanted is None or connection.topic in wanted:
                    specs[connection.topic] = _spec_of(connection.topic, connection.msgtype)
            connections = [c for c in reader.connections if c.topic in specs]
            rows = []
            for order, (connection, log_time, raw) in enumerate(reader.messages(connections)):
                rows.append((log_time, ROLE_RANK[specs[connection.topic].role], order,
                             BagMessage(connection.topic, connection.msgtype, log_time,
                                        bytes(raw))))
    except (ReaderError, OSError, KeyError, ValueError) as exn:
        raise BagError(f'cannot read bag {path}: {exn}') from exn
    rows.sort(key=lambda row: row[:3])
    custom = _custom_data(path)
    return Bag(path, specs, tuple(row[3] for row in rows), custom)


def _custom_data(path: Path) -> dict[str, str]:
    import yaml
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text('utf8'))
        custom = info['rosbag2_bagfile_information'].get('custom_data') or {}
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exn:
        raise BagError(f'cannot read custom_data from {path}/metadata.yaml: {exn}') from exn
    return {str(key): str(value) for key, value in custom.items()}


def _ros_yaml_loader():
    """A SafeLoader that reads unquoted ``1e-06`` as a float, as ROS's params parser does."""
    import re

    import yaml

    class RosLoader(yaml.SafeLoader):
        pass
    RosLoader.add_implicit_resolver(
        'tag:yaml.org,2002:float',
        re.compile(r'^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$'),
        list('-+0123456789'))
    return RosLoader


def ros_yaml_load(text: str) -> Any:
    """Load YAML like ROS's params parser: unquoted ``1e-06`` is a float."""
    import yaml
    return yaml.load(text, Loader=_ros_yaml_loader())


def flat_parameters(yaml_text: str) -> dict[str, Any]:
    """Return ``{'hop.T1': 0.2, ...}`` from a ROS 2 params file or a flat/nested YAML mapping.

    A params file (``node_name: {ros__parameters: {...}}``) gives its first
    ``ros__parameters`` block; nested mappings are joined with dots, as ROS names them.
    Unquoted numbers like ``1e-06`` are floats (as for ROS; plain YAML 1.1 reads a string).

    Raises:
        BagError: The text is not a YAML mapping.
    """
    import yaml
    try:
        values = ros_yaml_load(yaml_text) or {}
    except yaml.YAMLError as exn:
        raise BagError(f'parameters are not valid YAML: {exn}') from exn
    if not isinstance(values, dict):
        raise BagError(f'parameters must be a YAML mapping, got {type(values).__name__}')
    for block in values.values():
        if isinstance(block, dict) and 'ros__parameters' in block:
            values = block['ros__parameters'] or {}
            break
    flat: dict[str, Any] = {}

    def walk(prefix: str, node: Mapping[str, Any]) -> None:
        for key, value in node.items():
            name = f'{prefix}.{key}' if prefix else str(key)
            if isinstance(value, dict):
                walk(name, value)
            else:
                flat[name] = value
    walk('', values)
    return flat


def copy_bag(source: Bag, path: Path | str,
             edit: Optional[Callable[[BagMessage], Optional[BagMessage]]] = None,
             custom_data: Optional[Mapping[str, str]] = None) -> Path:
    """Write ``source`` to a new folder, optionally editing or dropping messages.

    Args:
        source: A bag read with :func:`read_bag`.
        path: New bag folder (must not exist).
        edit: Called on each message; returns the message to write (possibly changed) or
            ``None`` to drop it.
        custom_data: Replaces the source's custom_data when given.

    Returns:
        ``path``.
    """
    specs = list(source.topics.values())
    with BagWriter(path, specs, custom_data if custom_data is not None
                   else source.custom_data) as writer:
        for message in source.messages:
            out = edit(message) if edit is not None else message
            if out is not None:
                writer.write(out.topic, out.log_time_ns, out.raw)
    return Path(path)
