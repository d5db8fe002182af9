"""`bcr-hop --help` lists every subcommand without importing any; `--ros-args` are dropped."""

from __future__ import annotations

import importlib
import json
from pathlib import Path
import re
import subprocess
import sys

import pytest

from bcr_hop_planner.cli.main import main, strip_ros_args, SUBCOMMANDS

CLI = Path(__file__).resolve().parents[1] / 'bcr_hop_planner' / 'cli'


def test_help_lists_every_subcommand_with_its_summary(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(['--help'])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for name, summary in SUBCOMMANDS.items():
        assert re.search(rf'^\s+{name}\s+{re.escape(summary)}$', out, re.MULTILINE), name


def test_every_command_module_is_registered_and_has_the_command_interface():
    modules = sorted(path.stem for path in CLI.glob('*.py')
                     if path.stem not in ('__init__', 'main'))
    registered = sorted(SUBCOMMANDS)
    helpers = [name for name in modules if name not in registered]
    for name in helpers:  # a helper module of the CLI is not a command: it has no HELP
        assert not hasattr(importlib.import_module(f'bcr_hop_planner.cli.{name}'), 'HELP'), name
    for module_name in registered:
        module = importlib.import_module(f'bcr_hop_planner.cli.{module_name}')
        assert module.HELP and callable(module.add_arguments) and callable(module.run)


def test_listing_the_commands_imports_none_of_them():
    script = ('import contextlib, io, json, sys\n'
              'from bcr_hop_planner.cli.main import main\n'
              'with contextlib.redirect_stdout(io.StringIO()):\n'
              '    try:\n'
              '        main(["--help"])\n'
              '    except SystemExit:\n'
              '        pass\n'
              'print(json.dumps(sorted(m for m in sys.modules\n'
              '                        if m.startswith("bcr_hop_planner.cli."))))\n')
    out = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert json.loads(out) == ['bcr_hop_planner.cli.main']


def test_ros_arguments_are_dropped_like_rclpy_does():
    argv = ['plan', '--json', '--ros-args', '-r', '__node:=x', '-p', 'a:=1', '--', '--dt', '0.01']
    assert strip_ros_args(argv) == ['plan', '--json', '--dt', '0.01']
    assert strip_ros_args(['plan', '--ros-args', '-r', 'a:=b']) == ['plan']
    from rclpy.utilities import remove_ros_args
    assert strip_ros_args(argv) == remove_ros_args(['bcr-hop', *argv])[1:]
