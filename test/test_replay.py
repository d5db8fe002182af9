"""Replay of the golden bag into a fresh in-process node (real rclpy, sim-time lockstep)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bcr_hop_planner.bags.bag import BagMessage, copy_bag, decode, read_bag
from bcr_hop_planner.cli.main import main as cli_main
from bcr_hop_planner.exceptions import BagError
from bcr_hop_planner.ros.replay import parse_overrides, replay_bag, tick_stamp_ns

pytestmark = pytest.mark.ros

GOLDEN = Path(__file__).resolve().parent / 'data' / 'golden' / 'demo_bag'


@pytest.fixture(scope='module')
def golden_replay(tmp_path_factory):
    out = tmp_path_factory.mktemp('replay') / 'replayed'
    return replay_bag(GOLDEN, out=out, tolerance=1e-6)


def test_replaying_the_golden_bag_gives_the_recorded_outputs(golden_replay):
    result = golden_replay
    table = result.comparison.format_table()
    assert result.comparison.ok, table
    recorded = read_bag(GOLDEN)
    rows = {row.topic: row for row in result.comparison.topics}
    assert set(rows) == {'/joint_states', '/com_reference', '/zmp_reference', '/base_pose',
                         '/zmp_markers'}
    for topic, row in rows.items():
        assert row.expected_count == row.actual_count == recorded.count(topic) > 0, table
        assert row.max_deviation <= 1e-6, table
    # the replay ran every tick of the recorded clock steps
    assert result.ticks == recorded.count('/joint_states') > recorded.count('/clock')


def test_the_replayed_bag_holds_the_inputs_exactly_as_recorded(golden_replay):
    recorded = read_bag(GOLDEN)
    replayed = read_bag(golden_replay.replayed_bag)
    for topic in ('/clock', '/hop_goals', '/hop_goal', '/com_state'):
        assert [(m.log_time_ns, m.raw) for m in replayed.on(topic)] == [
            (m.log_time_ns, m.raw) for m in recorded.on(topic)]
    # outputs are stamped with the tick times t0 + k * dt of the recorded clock
    rate = int(recorded.custom_data['bcr_hop/control_rate_hz'])
    stamps = [m.log_time_ns for m in replayed.on('/joint_states')]
    t0 = recorded.on('/clock')[0].log_time_ns
    assert stamps == [tick_stamp_ns(t0, k, rate) for k in range(len(stamps))]


def _tampered(tmp_path: Path, index: int, delta: float) -> Path:
    recorded = read_bag(GOLDEN)
    target = recorded.on('/joint_states')[index]

    def edit(message: BagMessage) -> BagMessage:
        if message is not target:
            return message
        from rosbags.typesys import get_typestore, Stores
        msg = decode(message.raw, message.msgtype)
        msg.position = np.array(msg.position, dtype=float)
        msg.position[3] += delta
        raw = bytes(get_typestore(Stores.ROS2_JAZZY).serialize_cdr(msg, message.msgtype))
        return BagMessage(message.topic, message.msgtype, message.log_time_ns, raw)
    return copy_bag(recorded, tmp_path / 'tampered', edit)


def test_replay_exits_non_zero_on_a_tampered_output(tmp_path, capsys):
    rng = np.random.default_rng(7)
    count = read_bag(GOLDEN).count('/joint_states')
    index = int(rng.integers(1, count - 1))
    tampered = _tampered(tmp_path, index, 1e-4)
    code = cli_main(['replay', str(tampered), '--tolerance', '1e-6', '--quiet',
                     '--out', str(tmp_path / 'replayed')])
    out = capsys.readouterr().out
    assert code == 1, out
    line = next(line for line in out.splitlines() if line.startswith('/joint_states'))
    assert f'#{index} position[3]' in line and 'FAIL' in line
    assert '0.0001' in line or '1e-04' in line
    # the other topics still match
    for topic in ('/com_reference', '/zmp_reference', '/base_pose'):
        assert next(line for line in out.splitlines() if line.startswith(topic)).endswith('ok')
    # and a tolerance above the change passes
    assert cli_main(['replay', str(tampered), '--tolerance', '1e-3', '--quiet',
                     '--out', str(tmp_path / 'replayed2')]) == 0


def test_replay_exits_non_zero_with_a_different_parameter(tmp_path, capsys):
    code = cli_main(['replay', str(GOLDEN), '-p', 'hop.T2:=0.32', '--quiet',
                     '--out', str(tmp_path / 'replayed')])
    out = capsys.readouterr().out
    assert code == 1, out
    assert 'FAIL' in out


def test_replay_refuses_a_bag_without_clock_and_bad_overrides(tmp_path):
    recorded = read_bag(GOLDEN)
    no_clock = copy_bag(recorded, tmp_path / 'no_clock',
                        lambda m: None if m.topic == '/clock' else m)
    with pytest.raises(BagError, match='no /clock'):
        replay_bag(no_clock)
    with pytest.raises(BagError, match='name:=value'):
        parse_overrides(['hop.T2=0.3'])
    assert parse_overrides(['hop.T2:=0.32', 'hop.q:=[1.0, 2.0]', 'world_frame:=map',
                            'ik.damping:=1e-5']) == {
        'hop.T2': 0.32, 'hop.q': [1.0, 2.0], 'world_frame': 'map', 'ik.damping': 1e-5}


def test_record_writes_a_standard_bag_with_the_given_parameters(tmp_path):
    import subprocess
    import sys
    from rosbags.highlevel import AnyReader
    root = Path(__file__).resolve().parents[1]
    out = tmp_path / 'recorded'
    result = subprocess.run(
        [sys.executable, '-m', 'bcr_hop_planner.cli.main', 'record', '--out', str(out),
         '--duration', '0.5', '--discovery', '0.2', '--params-file',
         str(root / 'config' / 'planner.yaml')],
        cwd=root, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'wrote {out}' in result.stdout
    bag = read_bag(out)
    assert 'hop.T2' in bag.custom_data['bcr_hop/parameters_yaml']
    with AnyReader([out]) as reader:
        assert {c.topic for c in reader.connections} == {
            '/clock', '/hop_goals', '/hop_goal', '/com_state', '/joint_states', '/com_reference',
            '/zmp_reference', '/base_pose', '/zmp_markers', '/diagnostics'}
