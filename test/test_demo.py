"""The demo end to end: node subprocess, sim-time lockstep, bag, table, plots; no node left."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import pytest
from rosbags.highlevel import AnyReader

from bcr_hop_planner.bags.bag import PLANNER_TOPICS, read_bag
from bcr_hop_planner.cli.main import main as cli_main
from bcr_hop_planner.ros.demo import DemoSettings, HopTarget, parse_sequence, run_demo
from bcr_hop_planner.exceptions import BagError

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / 'test' / 'data' / 'golden' / 'demo_bag'
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'

# What the docs claim for the demo (docs/demo.md, the README's measured table):
#: COM error at the end of each hop, planned and whole-body (IK), "<= 0.033 mm" [m]. The
#: table prints it in mm to 3 decimals; the golden run prints 0.001/0.001 and 0.000/0.000.
DEMO_COM_END_ERROR_M = 0.033e-3
#: Planned ZMP inside the soles: "19.6-49.9 mm" [m] (the smallest margin over a hop's support).
DEMO_MIN_ZMP_MARGIN_M = 19.6e-3
#: Flight |L| of the demo hops with the default 'qp' IK (joint limits inside the solve, the
#: upper-body motion cost, the shipped hop parameters): the turning hop's "0.0296" in
#: test/data/golden/table.txt, to the 4 decimals the table prints [kg m^2/s]. (Without the
#: motion cost: 0.0115, with the arms at 2x their efforts; 'sr' through the output limiter
#: gave 0.0035, outside the URDF limits.)
DEMO_MAX_FLIGHT_L = 0.02965
CONTROL_PERIOD_S = 1.0 / 500.0    # the demo's control rate; the flight is counted in ticks


def _assert_demo_claims(metrics, table: str) -> None:
    """One hop of a demo run meets the README's demo numbers."""
    label = f'hop {metrics.index + 1}\n{table}'
    assert metrics.goal is not None, label
    assert 0.0 <= metrics.landing_com_error_ref <= DEMO_COM_END_ERROR_M, label
    assert 0.0 <= metrics.landing_com_error_fk <= DEMO_COM_END_ERROR_M, label
    assert metrics.min_zmp_margin >= DEMO_MIN_ZMP_MARGIN_M, label
    assert 0.0 <= metrics.max_angular_momentum <= DEMO_MAX_FLIGHT_L, label
    # T2 - T1 = 0.1 s, seen as the ticks without a planned ZMP: within one tick
    assert abs(metrics.flight_time - 0.1) <= CONTROL_PERIOD_S + 1e-9, label


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is dead for our purpose
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().split()[2] != 'Z'
    except OSError:
        return False


@pytest.fixture(scope='module')
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp('demo') / 'out'
    stream = io.StringIO()
    settings = DemoSettings(sequence=(HopTarget(0.03, 0.0, 0.0), HopTarget(0.03, 0.02, 0.2)),
                            first_batch=1, settle_s=0.1)
    result = run_demo(out, settings, stream=stream, progress=True)
    return result, stream.getvalue()


def test_the_demo_records_every_topic_and_writes_table_and_plots(demo):
    result, text = demo
    assert (result.hops_completed, result.goals_rejected) == (2, 0), text
    assert result.out_dir.is_dir() and str(result.out_dir.resolve()) in text
    bag = read_bag(result.bag)
    for spec in PLANNER_TOPICS:
        assert bag.count(spec.name) > 0, spec.name
    ticks = bag.count('/joint_states')
    # the first /clock runs tick 0, each later one DemoSettings.clock_step_ticks (5) more
    assert ticks == result.ticks == 1 + 5 * (bag.count('/clock') - 1)
    # diagnostics at every tick in the demo (IK time per tick for the table)
    assert bag.count('/diagnostics') == ticks
    with AnyReader([result.bag]) as reader:
        assert reader.message_count == len(bag.messages)
    table = (result.out_dir / 'table.txt').read_text()
    rows = [line for line in table.splitlines() if re.match(r'\s+\d+ [a-z]', line)]
    assert len(rows) == result.hops_completed, table
    assert 'IK p50/p99 [ms]' in table and 'min ZMP margin' in table
    assert table.splitlines()[0] in text
    assert len(result.plots) == 7 and result.plots[-1].name == 'demo_check.png'
    for path in result.plots:
        assert path.parent == result.out_dir and path.name.startswith('demo_')
        assert path.read_bytes()[:8] == PNG_MAGIC and path.stat().st_size > 10_000
    assert (result.out_dir / 'node.log').stat().st_size > 0
    assert '[demo] t=' in text  # progress was shown
    # every hop meets the README's demo numbers, at the precision the README states
    assert len(result.rows) == 2
    for row, target in zip(result.rows, ((0.03, 0.0, 0.0), (0.03, 0.02, 0.2))):
        m = row.metrics
        _assert_demo_claims(m, table)
        assert (m.goal.x, m.goal.y, m.goal.yaw) == pytest.approx(target, abs=1e-12), table
        assert 0.0 < row.ik_ms_p50 <= row.ik_ms_p99, table
        assert row.timed_ticks > 100 and 0 <= row.ticks_late <= row.timed_ticks


def test_the_demo_table_has_the_whole_body_check_of_its_bag(demo):
    result, text = demo
    table = (result.out_dir / 'table.txt').read_text()
    assert 'whole-body check of the published motion (bcr-hop check):' in table
    assert 'ZMP out [ms]' in table and 'tau/effort' in table
    report = json.loads((result.out_dir / 'check.json').read_text())
    assert report == result.check.to_dict()
    assert len(report['hops']) == result.hops_completed == 2
    check_rows = [line for line in table.splitlines()
                  if re.match(r'\s+(\d+|all) +\d+ +\d+ +\d', line)]
    assert len(check_rows) == 3, table  # two hops and the overall row
    assert ('check: PASS' in table) == report['passed']


def test_the_demo_bag_meets_the_support_and_tracking_thresholds(demo):
    """Issue 12's thresholds that the published demo motion meets (bcr-hop check)."""
    overall = demo[0].check.overall
    assert overall.pulling_time_s == 0.0          # no pulling, also at the hop boundary
    assert overall.velocity_limit_ticks == 0      # no joint over its URDF velocity limit
    assert overall.com_error_max_m <= 1e-3        # published COM within 1 mm of the plan
    assert overall.flight_force_ratio_max <= 0.05  # ballistic flight: residual <= 5 % m g
    assert overall.effort_ratio_max <= 1.0        # inverse-dynamics torques within the efforts


@pytest.mark.xfail(strict=True, reason='not met yet: the ZMP leaves the soles for up to '
                   '24 ms of a hop, and flight needs joint accelerations of ~1,100 rad/s^2 '
                   '(p99) to 1,800 rad/s^2 (docs/check.md)')
def test_the_demo_bag_meets_the_acceleration_and_torque_thresholds(demo):
    failures = demo[0].check.failures
    assert not failures, failures


def test_the_node_is_stopped_after_the_demo_cleanly(demo):
    """The demo stops the sim-time node with SIGINT: exit code 0, no traceback in its log."""
    result, output = demo
    assert not _alive(result.node_pid)
    log = (result.out_dir / 'node.log').read_text('utf8')
    assert result.node_exit_code == 0 and 'node stopped (exit code 0)' in output, log
    assert 'Traceback' not in log, log


def test_the_demo_bag_replays_to_the_same_outputs(demo, tmp_path):
    result, _ = demo
    code = cli_main(['replay', str(result.bag), '--quiet', '--out', str(tmp_path / 'replayed')])
    assert code == 0


def test_plot_command_writes_the_plots_of_a_bag(tmp_path, capsys):
    assert cli_main(['plot', str(GOLDEN), '--out', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    names = sorted(path.name for path in tmp_path.glob('*.png'))
    assert names == ['demo_com_height.png', 'demo_com_zmp_feet_xy.png', 'demo_overview.png',
                     'demo_top_view.png', 'demo_trunk_pitch.png',
                     'demo_vertical_acceleration.png']
    assert len([line for line in out.splitlines() if re.match(r'\s+\d+ ', line)]) == 2


def test_the_golden_demo_bag_meets_the_documented_demo_numbers():
    from bcr_hop_planner.bags.analysis import format_hop_table, hop_metrics, HopRow, \
        series_from_bag
    from bcr_hop_planner.robot.model import default_robot
    metrics = hop_metrics(series_from_bag(read_bag(GOLDEN), default_robot()))
    table = (GOLDEN.parent / 'table.txt').read_text()
    assert len(metrics) == 2, table
    for m in metrics:
        _assert_demo_claims(m, table)
    # the golden table is what these metrics print (same COM, ZMP and |L| columns)
    printed = format_hop_table([HopRow(m, 0.0, 0.0, 0, 0) for m in metrics]).splitlines()
    for line, golden in zip(printed[2:], table.splitlines()[2:4]):
        assert line[:110] == golden[:110], (line, golden)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_sigterm_stops_the_demo_and_its_node(tmp_path, signum):
    env = dict(os.environ)
    process = subprocess.Popen(
        [sys.executable, '-m', 'bcr_hop_planner.cli.main', 'demo', '--out', str(tmp_path / 'out'),
         '--no-plots'], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True)
    pid = None
    lines = []
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            lines.append(line)
            match = re.search(r'planner_node started \(pid (\d+)\)', line)
            if match:
                pid = int(match.group(1))
            if pid is not None and '[demo] t=' in line:
                break
        assert pid is not None and _alive(pid), ''.join(lines)
        process.send_signal(signum)
        process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130
    deadline = time.monotonic() + 10
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _alive(pid)
    # what was recorded up to the interrupt is still a readable bag
    assert read_bag(tmp_path / 'out' / 'bag').count('/clock') > 0


def test_sequences_parse_and_bad_ones_are_rejected():
    assert parse_sequence('0.05,0,0; 0.1,0.02') == (HopTarget(0.05, 0.0, 0.0),
                                                    HopTarget(0.1, 0.02, 0.0))
    for bad in ('', '0.1', '0.1,x,0', '1,2,3,4', 'nan,0,0'):
        with pytest.raises(BagError):
            parse_sequence(bad)
    for bad in ({'sequence': ()}, {'first_batch': 0}, {'clock_step_ticks': 1.5},
                {'settle_s': -1.0}, {'timeout_s': 0.0}):
        with pytest.raises(BagError, match=next(iter(bad))):
            DemoSettings(**bad)


def test_polygon_margin_and_hull_properties():
    import numpy as np

    from bcr_hop_planner.planning.config import FootGeometry
    from bcr_hop_planner.bags.analysis import convex_hull, polygon_margin, sole_corners
    rng = np.random.default_rng(3)
    for _ in range(50):
        points = rng.normal(size=(12, 2))
        hull = convex_hull(points)
        # counter-clockwise and containing every point (margin >= 0, == 0 on the vertices)
        area = 0.5 * np.sum(hull[:, 0] * np.roll(hull[:, 1], -1)
                            - np.roll(hull[:, 0], -1) * hull[:, 1])
        assert area > 0
        assert all(polygon_margin(p, hull) >= -1e-12 for p in points)
        assert min(abs(polygon_margin(v, hull)) for v in hull) < 1e-12
    feet = FootGeometry()
    yaw = float(rng.uniform(-3, 3))
    corners = sole_corners(np.array([0.1, -0.2, 0.0]), yaw, feet)
    # the centre of a sole is half its width away from its long edges
    assert np.isclose(polygon_margin(np.array([0.1, -0.2]), corners), feet.width / 2)
    outside = np.array([0.1, -0.2]) + 0.2 * np.array([np.cos(yaw), np.sin(yaw)])
    assert np.isclose(polygon_margin(outside, corners), feet.length / 2 - 0.2)


def test_hops_are_named_from_their_displacement():
    from bcr_hop_planner.bags.analysis import describe_goal, Goal
    start = Goal(0.0, 0.0, 0.0, 0.0, 0)
    names = [describe_goal(Goal(x, y, yaw, 0.0, 0), start) for x, y, yaw in (
        (0.05, 0, 0), (-0.03, 0, 0), (0, 0.04, 0), (0.03, 0.03, 0), (0, 0, 0.3), (0, 0, 0),
        (0.05, 0, 0.2))]
    assert names == ['forward', 'backward', 'lateral', 'diagonal', 'turn', 'in place',
                     'forward + turn']
    # relative to the previous heading: facing +y, a step along +y is forward
    assert describe_goal(Goal(0.0, 0.05, 1.5708, 0.0, 0), Goal(0, 0, 1.5708, 0, 0)) == 'forward'
