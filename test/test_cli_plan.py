"""``bcr-hop plan``: the table, the JSON contract, the figure and goal overrides."""

from __future__ import annotations

import json
import math

from fixtures import assert_wholebody_documented
import pytest

from bcr_hop_planner.cli.main import main
from bcr_hop_planner.cli.plan import plan_example_report

REQUIRED = ('xZ0', 'xZT', 'xT', 'vT', 'x1', 'v1', 'end_error_plan', 'end_error_rkg',
            'end_error_corrected', 'min_fz_margin', 'min_zmp_margin')


def test_json_maps_each_mode_to_the_required_finite_numbers(capsys):
    assert main(['plan', '--example', 'paper', '--json']) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {'paper', 'default'}
    for mode, entry in report.items():
        for key in REQUIRED:
            assert isinstance(entry[key], float), (mode, key)
            assert math.isfinite(entry[key]), (mode, key)
    assert report['paper']['min_fz_margin'] < 0.0  # the quartic pulls
    assert report['default']['min_fz_margin'] >= 0.0
    assert abs(report['default']['end_error_corrected']) < 0.002
    assert report['default']['min_zmp_margin'] > 0.0
    assert report['paper']['xZ0'] < 0.0 < report['paper']['xZT']


def test_table_lists_both_modes_and_every_quantity(capsys):
    assert main(['plan', '--example', 'paper']) == 0
    out = capsys.readouterr().out
    assert 'paper' in out and 'default' in out
    for key in REQUIRED:
        assert key in out


def test_figure_is_written(tmp_path, capsys):
    path = tmp_path / 'fig.png'
    assert main(['plan', '--example', 'paper', '--figure', str(path)]) == 0
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    assert str(path) in capsys.readouterr().out


def test_goal_overrides_and_an_unreachable_goal(capsys):
    report = plan_example_report(goal_x=-0.03, goal_y=0.02, goal_yaw=0.2)
    assert report['default']['xT'] == pytest.approx(-0.03, abs=0.02)
    capsys.readouterr()
    assert main(['plan', '--goal-x', '0.12', '--json']) == 0  # auto timing reaches it
    assert 'error' not in json.loads(capsys.readouterr().out)['default']
    assert main(['plan', '--goal-x', '0.5', '--json']) == 1
    report = json.loads(capsys.readouterr().out)
    assert 'error' in report['default']
    assert report['default']['condition'] == 'max_hop_distance'
    assert 'nearest reachable landing point' in report['default']['error']


WHOLEBODY_KEYS = ('zmp_error_max', 'zmp_outside_support_s', 'flight_angular_momentum_max',
                  'com_tracking_error_max', 'stance_foot_drift_max', 'ik_tick_ms_median',
                  'ik_tick_ms_p99')


def test_wholebody_json_adds_the_inverse_dynamics_check_and_writes_its_figure(tmp_path, capsys):
    figure = tmp_path / 'fig6_de.png'
    assert main(['plan', '--example', 'paper', '--json', '--wholebody',
                 '--wholebody-figure', str(figure)]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report) == {'paper', 'default', 'wholebody'}
    wholebody = report['wholebody']
    for key in WHOLEBODY_KEYS:
        assert isinstance(wholebody[key], float) and math.isfinite(wholebody[key]), key
    assert wholebody['mode'] == 'default'
    assert wholebody['com_tracking_error_max'] < 1e-3  # issue 3: COM within 1 mm
    assert wholebody['stance_foot_drift_max'] < 1e-4  # supporting feet within 0.1 mm
    assert wholebody['zmp_outside_support_s'] == pytest.approx(0.014, abs=1e-9)  # docs/ik.md
    for key in ('zmp_error_max', 'zmp_error_rms', 'flight_angular_momentum_max'):
        assert_wholebody_documented(wholebody, key)   # the README's figures
    assert figure.stat().st_size > 10_000


def test_wholebody_table_is_printed_after_the_plan_table(tmp_path, capsys):
    figure = tmp_path / 'fig.png'
    assert main(['plan', '--wholebody', '--wholebody-figure', str(figure)]) == 0
    out = capsys.readouterr().out
    assert out.index('end_error_corrected') < out.index('whole-body check')
    for key in WHOLEBODY_KEYS:
        assert key in out
