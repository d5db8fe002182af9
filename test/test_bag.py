"""rosbag2 MCAP bags: write -> read, both standard readers, ordering, comparison (no ROS)."""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from bcr_hop_planner.bags.bag import (
    VIEWER_TOPICS,
    Bag,
    BAG_VERSION,
    BagMessage,
    BagWriter,
    CLOCK_TOPIC,
    copy_bag,
    decode,
    flat_parameters,
    PLANNER_INPUTS,
    PLANNER_OUTPUTS,
    PLANNER_TOPICS,
    read_bag,
    stamp_ns,
    TopicSpec,
)
from bcr_hop_planner.bags.compare import compare_bags, message_deviation
from bcr_hop_planner.exceptions import BagError

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / 'test' / 'data' / 'golden' / 'demo_bag'
NS = 1_000_000_000


def _store():
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _msgs(store, stamp: int, rng: np.random.Generator):
    T = store.types
    time = T['builtin_interfaces/msg/Time'](stamp // NS, stamp % NS)
    header = T['std_msgs/msg/Header'](time, 'world')
    point = T['geometry_msgs/msg/Point'](*rng.normal(size=3))
    quat = T['geometry_msgs/msg/Quaternion'](0.0, 0.0, 0.0, 1.0)
    pose = T['geometry_msgs/msg/Pose'](point, quat)
    return {
        '/clock': T['rosgraph_msgs/msg/Clock'](time),
        '/joint_states': T['sensor_msgs/msg/JointState'](
            header, ['a', 'b', 'c'], rng.normal(size=3), rng.normal(size=3),
            np.zeros(0)),
        '/com_reference': T['geometry_msgs/msg/PointStamped'](header, point),
        '/base_pose': T['geometry_msgs/msg/PoseStamped'](header, pose),
        '/com_state': _odometry(T, header, pose),
    }


def _odometry(T, header, pose):
    cov = np.zeros(36)
    twist = T['geometry_msgs/msg/Twist'](T['geometry_msgs/msg/Vector3'](0.1, 0.0, 0.0),
                                         T['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.0))
    return T['nav_msgs/msg/Odometry'](
        header, '', T['geometry_msgs/msg/PoseWithCovariance'](pose, cov),
        T['geometry_msgs/msg/TwistWithCovariance'](twist, cov))


def _write_random_bag(path: Path, ticks: int = 20, seed: int = 0) -> dict[str, list[bytes]]:
    """A bag in the demo's layout: per tick clock, outputs, then the input sent after it."""
    store = _store()
    rng = np.random.default_rng(seed)
    written: dict[str, list[bytes]] = {}
    with BagWriter(path, PLANNER_TOPICS, {'bcr_hop/parameters_yaml': 'hop.T: 0.5\n'}) as bag:
        for k in range(ticks):
            stamp = NS + k * 2_000_000
            msgs = _msgs(store, stamp, rng)
            # written inputs first on purpose: the reader orders clock < outputs < inputs
            for topic in ('/com_state', '/clock', '/joint_states', '/com_reference',
                          '/base_pose'):
                raw = bytes(store.serialize_cdr(msgs[topic], bag.topics[topic].msgtype))
                bag.write(topic, stamp, raw)
                written.setdefault(topic, []).append(raw)
    return written


def test_a_written_bag_reads_back_in_clock_output_input_order(tmp_path):
    written = _write_random_bag(tmp_path / 'bag')
    bag = read_bag(tmp_path / 'bag')
    assert bag.custom_data == {'bcr_hop/parameters_yaml': 'hop.T: 0.5\n'}
    for topic, raws in written.items():
        assert [m.raw for m in bag.on(topic)] == raws
    roles = {'/clock': 0, '/com_state': 2}
    for a, b in zip(bag.messages, bag.messages[1:]):
        assert a.log_time_ns <= b.log_time_ns
        if a.log_time_ns == b.log_time_ns:
            assert roles.get(a.topic, 1) <= roles.get(b.topic, 1)
    assert bag.duration_ns == 19 * 2_000_000
    assert {spec.name for spec in PLANNER_TOPICS} == set(bag.topics)


def test_stamp_of_the_raw_bytes_is_the_header_stamp(tmp_path):
    _write_random_bag(tmp_path / 'bag', ticks=5, seed=3)
    bag = read_bag(tmp_path / 'bag')
    for message in bag.messages:
        decoded = decode(message.raw, message.msgtype)
        stamp = decoded.clock if message.topic == '/clock' else decoded.header.stamp
        assert stamp_ns(message.raw, message.msgtype) == stamp.sec * NS + stamp.nanosec
        assert stamp_ns(message.raw, message.msgtype) == message.log_time_ns
    assert stamp_ns(b'\x00\x01\x00\x00\x05\x00\x00\x00abcd\x00', 'std_msgs/msg/String') is None
    # an empty MarkerArray has no stamp
    assert stamp_ns(b'\x00\x01\x00\x00\x00\x00\x00\x00', 'visualization_msgs/msg/MarkerArray') \
        is None


def _check_standard_readers(path: Path, expected_counts: dict[str, int]) -> None:
    with AnyReader([path]) as reader:
        counts: dict[str, int] = {}
        for connection, _, raw in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
            reader.deserialize(raw, connection.msgtype)
        assert {c.topic: c.msgtype for c in reader.connections} == {
            spec.name: spec.msgtype for spec in (*PLANNER_TOPICS, *VIEWER_TOPICS)
            if spec.name in expected_counts or spec in PLANNER_TOPICS}
    assert {k: v for k, v in counts.items()} == expected_counts
    mcap_files = list(path.glob('*.mcap'))
    assert len(mcap_files) == 1
    with mcap_files[0].open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        assert {ch.topic for ch in summary.channels.values()} >= set(expected_counts)
        assert all(schema.encoding == 'ros2msg' for schema in summary.schemas.values())
        counts = {}
        data: dict[str, list[bytes]] = {}
        for _, channel, message in reader.iter_messages(log_time_order=False):
            assert channel.message_encoding == 'cdr'
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            data.setdefault(channel.topic, []).append(bytes(message.data))
    assert {k: v for k, v in counts.items() if v} == expected_counts
    ours = read_bag(path)
    for topic, raws in data.items():  # same bytes, in the same order within a topic
        assert raws == [m.raw for m in ours.on(topic)]


def test_the_bag_reads_back_with_anyreader_and_the_mcap_reader(tmp_path):
    _write_random_bag(tmp_path / 'bag', ticks=7)
    expected = {'/clock': 7, '/joint_states': 7, '/com_reference': 7, '/base_pose': 7,
                '/com_state': 7}
    _check_standard_readers(tmp_path / 'bag', expected)
    metadata = (tmp_path / 'bag' / 'metadata.yaml').read_text()
    assert f'version: {BAG_VERSION}' in metadata and 'storage_identifier: mcap' in metadata


def test_the_golden_bag_is_small_complete_and_standard():
    size = sum(p.stat().st_size for p in GOLDEN.iterdir())
    assert size < 2 * 1024 * 1024
    bag = read_bag(GOLDEN)
    counts = {spec.name: bag.count(spec.name) for spec in PLANNER_TOPICS}
    for spec in (CLOCK_TOPIC, *PLANNER_OUTPUTS):
        assert counts[spec.name] > 0, spec.name
    assert counts['/hop_goals'] >= 1 and counts['/hop_goal'] >= 1
    assert counts['/com_state'] > 0
    assert 'bcr_hop/parameters_yaml' in bag.custom_data
    # a demo bag shows the robot in Foxglove / RViz: /tf every tick, the static parts once
    viewer = {spec.name: bag.count(spec.name) for spec in VIEWER_TOPICS}
    assert viewer == {'/tf': counts['/joint_states'], '/tf_static': 1, '/robot_description': 1}
    counts.update(viewer)
    _check_standard_readers(GOLDEN, {name: n for name, n in counts.items() if n})


def test_identical_bags_compare_equal_and_a_change_is_found_where_it_is(tmp_path):
    _write_random_bag(tmp_path / 'a', ticks=12, seed=5)
    a = read_bag(tmp_path / 'a')
    same = compare_bags(a, a)
    assert same.ok and same.max_deviation == 0.0
    assert [row.topic for row in same.topics] == ['/joint_states', '/com_reference',
                                                  '/base_pose']
    rng = np.random.default_rng(11)
    for trial in range(5):
        index = int(rng.integers(0, 12))
        joint = int(rng.integers(0, 3))
        delta = float(rng.uniform(1e-5, 1e-2))

        def edit(message: BagMessage, index=index, joint=joint, delta=delta):
            if message.topic != '/joint_states' or message.log_time_ns != NS + index * 2e6:
                return message
            msg = decode(message.raw, message.msgtype)
            msg.position = msg.position.copy()
            msg.position[joint] += delta
            raw = bytes(_store().serialize_cdr(msg, message.msgtype))
            return BagMessage(message.topic, message.msgtype, message.log_time_ns, raw)
        copy_bag(a, tmp_path / f'b{trial}', edit)
        result = compare_bags(a, read_bag(tmp_path / f'b{trial}'), tolerance=delta / 2)
        row = result.topics[0]
        assert not result.ok and result.failing() == [row]
        assert math.isclose(row.max_deviation, delta, rel_tol=1e-6)
        assert (row.index, row.field, row.identical) == (index, f'position[{joint}]', 11)
        assert compare_bags(a, read_bag(tmp_path / f'b{trial}'), tolerance=2 * delta).ok


def test_a_missing_message_or_a_changed_string_is_an_infinite_deviation(tmp_path):
    _write_random_bag(tmp_path / 'a', ticks=6)
    a = read_bag(tmp_path / 'a')
    dropped = copy_bag(a, tmp_path / 'dropped', lambda m: None if (
        m.topic == '/base_pose' and m.log_time_ns == NS) else m)
    result = compare_bags(a, read_bag(dropped))
    row = next(r for r in result.topics if r.topic == '/base_pose')
    assert row.max_deviation == math.inf and row.field == '<message count>'
    assert (row.expected_count, row.actual_count) == (6, 5)

    def rename(message):
        if message.topic != '/joint_states':
            return message
        msg = decode(message.raw, message.msgtype)
        msg.name = ['a', 'b', 'x']
        return BagMessage(message.topic, message.msgtype, message.log_time_ns,
                          bytes(_store().serialize_cdr(msg, message.msgtype)))
    result = compare_bags(a, read_bag(copy_bag(a, tmp_path / 'renamed', rename)))
    assert result.topics[0].max_deviation == math.inf and result.topics[0].field == 'name[2]'
    assert 'FAIL' in result.format_table()


def test_nan_equals_nan_but_not_a_number(tmp_path):
    T = _store().types
    header = T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](1, 0), 'world')

    def point(x):
        return T['geometry_msgs/msg/PointStamped'](header, T['geometry_msgs/msg/Point'](x, 0, 0))
    assert message_deviation(point(math.nan), point(math.nan)) == (0.0, '')
    assert message_deviation(point(math.nan), point(1.0)) == (math.inf, 'point.x')
    assert message_deviation(point(1.0), point(1.5)) == (0.5, 'point.x')


def test_bad_uses_raise_bag_errors_naming_the_value(tmp_path):
    with pytest.raises(BagError, match='fully qualified'):
        TopicSpec('joint_states', 'sensor_msgs/msg/JointState', 'output')
    with pytest.raises(BagError, match='role'):
        TopicSpec('/x', 'sensor_msgs/msg/JointState', 'sideways')
    with pytest.raises(BagError, match='unique'):
        BagWriter(tmp_path / 'dup', [CLOCK_TOPIC, CLOCK_TOPIC])
    with pytest.raises(BagError, match='unknown'):
        BagWriter(tmp_path / 'unk', [TopicSpec('/x', 'nope_msgs/msg/Nope', 'output')])
    (tmp_path / 'exists').mkdir()
    with pytest.raises(BagError, match='exists'):
        BagWriter(tmp_path / 'exists', PLANNER_INPUTS)
    with BagWriter(tmp_path / 'ok', [CLOCK_TOPIC]) as writer:
        with pytest.raises(BagError, match="topic='/nope'"):
            writer.write('/nope', 0, b'')
        with pytest.raises(BagError, match='log_time_ns=-1'):
            writer.write('/clock', -1, b'')
    with pytest.raises(BagError, match='closed'):
        writer.write('/clock', 0, b'')
    with pytest.raises(BagError, match='no metadata.yaml'):
        read_bag(tmp_path / 'exists')
    empty = Bag(tmp_path, {}, ())
    with pytest.raises(BagError, match='no topic to compare'):
        compare_bags(empty, empty)
    with pytest.raises(BagError, match='tolerance'):
        compare_bags(empty, empty, tolerance=-1.0)
    with pytest.raises(BagError, match='cannot decode'):
        decode(b'\x00\x01\x00\x00\x01', 'sensor_msgs/msg/JointState')


def test_flat_parameters_reads_the_shipped_params_file():
    values = flat_parameters((ROOT / 'config' / 'planner.yaml').read_text())
    assert values['control_rate_hz'] == 500
    assert values['hop.T'] == 0.5 and values['feet.length'] == 0.1
    assert flat_parameters('a: {b: 1, c: [1.0, 2.0]}') == {'a.b': 1, 'a.c': [1.0, 2.0]}
    # unquoted exponents are doubles, as for ROS; quoted ones stay strings
    assert flat_parameters("a: 1e-06\nb: '1e-06'\nc: -2E+3\nd: 1.5e-3") == {
        'a': 1e-06, 'b': '1e-06', 'c': -2000.0, 'd': 1.5e-3}
    with pytest.raises(BagError, match='mapping'):
        flat_parameters('- 1\n- 2\n')


def test_bag_and_plots_import_no_ros():
    script = textwrap.dedent("""
        import importlib, json, sys
        class Blocker:
            def find_spec(self, name, path=None, target=None):
                top = name.split('.')[0]
                if top == 'rclpy' or top.endswith('_msgs'):
                    raise ImportError(name)
        sys.meta_path.insert(0, Blocker())
        import bcr_hop_planner.bags.bag, bcr_hop_planner.bags.analysis
        import bcr_hop_planner.bags.compare, bcr_hop_planner.bags.figures
        bag = bcr_hop_planner.bags.bag.read_bag(sys.argv[1])
        print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy')))
    """)
    out = subprocess.run([sys.executable, '-c', script, str(GOLDEN)], capture_output=True,
                         text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == []
