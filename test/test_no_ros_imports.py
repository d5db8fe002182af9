"""Every layer below ros/ imports with rclpy and *_msgs blocked (checked in a clean subprocess)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path
import subprocess
import sys
import textwrap

ROOT = Path(__file__).resolve().parents[1]
PURE_LAYERS = ['planning', 'robot', 'control', 'bags', 'sim']
CORE = ['exceptions', 'cli.main', 'cli.plan'] + sorted(
    '.'.join(path.relative_to(ROOT / 'bcr_hop_planner').with_suffix('').parts)
    for layer in PURE_LAYERS for path in (ROOT / 'bcr_hop_planner' / layer).glob('*.py'))
# the sim layer needs the optional `sim` extra (mujoco)
OPTIONAL_TOP_LEVEL = {'sim': 'mujoco'}


SCRIPT = textwrap.dedent("""
    import importlib, io, json, sys, contextlib

    class Blocker:
        def find_spec(self, name, path=None, target=None):
            top = name.split('.')[0]
            if top == 'rclpy' or top.endswith('_msgs') or top.startswith('rosidl'):
                raise ImportError(f'blocked ROS import: {name}')
            return None

    sys.meta_path.insert(0, Blocker())
    for name in json.loads(sys.argv[1]):
        importlib.import_module('bcr_hop_planner.' + name)
    from bcr_hop_planner.cli.main import main
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main(['plan', '--example', 'paper', '--json'])
    report = json.loads(out.getvalue())
    loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'rclpy'
                    or m.split('.')[0].endswith('_msgs'))
    print(json.dumps({'code': code, 'modes': sorted(report), 'loaded': loaded}))
""")


def test_core_modules_and_the_plan_command_run_with_ros_blocked():
    modules = [name for name in CORE
               if importlib.util.find_spec(OPTIONAL_TOP_LEVEL.get(name.split('.')[0], 'numpy'))]
    result = subprocess.run([sys.executable, '-c', SCRIPT, json.dumps(modules)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    outcome = json.loads(result.stdout.strip().splitlines()[-1])
    assert outcome == {'code': 0, 'modes': ['default', 'paper'], 'loaded': []}


def test_the_blocker_really_blocks():
    script = SCRIPT.split('for name in')[0] + 'import rclpy\n'
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode != 0
    assert 'blocked ROS import: rclpy' in result.stderr
