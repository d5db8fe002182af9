"""The ROS install layout: colcon build, and a plain (non-editable) pip install.

Both must give what ``ros2 run bcr_hop_planner planner_node`` needs: the package in the ament
index and an executable ``<prefix>/lib/bcr_hop_planner/planner_node`` that starts the node.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time

from nodeproc import stop_process
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV_BIN = os.path.join(ROOT, '.venv', 'bin')
PACKAGE = 'bcr_hop_planner'
PYTHON_DIR = f'python{sys.version_info.major}.{sys.version_info.minor}'


def environment(prefix: str) -> dict[str, str]:
    env = dict(os.environ)  # conftest: LOCALHOST discovery, this run's ROS_DOMAIN_ID
    env['AMENT_PREFIX_PATH'] = prefix
    env['PYTHONPATH'] = os.path.join(prefix, 'lib', PYTHON_DIR, 'site-packages')
    return env


def ros2_run_lookup(prefix: str) -> str:
    """What ``ros2 run`` does: the package prefix from the ament index, then lib/<pkg>/<exe>."""
    script = ('from ament_index_python.packages import get_package_prefix; '
              f'print(get_package_prefix({PACKAGE!r}))')
    found = subprocess.run([os.path.join(VENV_BIN, 'python'), '-c', script],
                           env=environment(prefix), capture_output=True, text=True, timeout=60)
    assert found.returncode == 0, found.stderr
    assert os.path.realpath(found.stdout.strip()) == os.path.realpath(prefix)
    return os.path.join(found.stdout.strip(), 'lib', PACKAGE, 'planner_node')


def check_layout(prefix: str) -> None:
    executable = os.path.join(prefix, 'lib', PACKAGE, 'planner_node')
    assert os.path.isfile(executable) and os.access(executable, os.X_OK)
    assert os.path.isfile(os.path.join(prefix, 'share', 'ament_index', 'resource_index',
                                       'packages', PACKAGE))
    assert os.path.isfile(os.path.join(prefix, 'share', PACKAGE, 'package.xml'))
    assert os.path.isfile(os.path.join(prefix, 'share', PACKAGE, 'config', 'planner.yaml'))
    assert os.path.isfile(os.path.join(prefix, 'share', PACKAGE, 'launch', 'planner.launch.py'))


def check_node_starts(executable: str, prefix: str) -> None:
    """Start the node from the looked-up executable, wait for its banner and for its
    lookahead process (``python -m bcr_hop_planner.control.lookahead`` from this layout), stop it
    with SIGINT."""
    params = os.path.join(prefix, 'share', PACKAGE, 'config', 'planner.yaml')
    process = subprocess.Popen([executable, '--ros-args', '--params-file', params],
                               env=environment(prefix), stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60.0
        lines = []
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line and process.poll() is not None:
                break
            lines.append(line)
            if 'lookahead process' in line:
                break
        assert any('planner_node: 20 joints' in line for line in lines), ''.join(lines)
        assert any('lookahead process' in line and line.rstrip().endswith('running')
                   for line in lines), ''.join(lines)
    finally:
        stop_process(process)
    assert process.returncode == 0


def source_copy(tmp_path) -> str:
    """The working tree's files (tracked and new), so builds never write into the checkout."""
    listed = subprocess.run(['git', 'ls-files', '-co', '--exclude-standard'], cwd=ROOT,
                            capture_output=True, text=True, check=True).stdout.split()
    destination = tmp_path / 'src' / PACKAGE
    for relative in listed:
        source = os.path.join(ROOT, relative)
        if os.path.isfile(source):
            target = destination / relative
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    return str(destination)


@pytest.mark.slow
def test_colcon_build_installs_the_ros_layout(tmp_path):
    build = subprocess.run(
        [os.path.join(VENV_BIN, 'colcon'), 'build', '--base-paths', source_copy(tmp_path),
         '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
         '--packages-select', PACKAGE],
        cwd=tmp_path, env=dict(os.environ), capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout + build.stderr
    prefix = str(tmp_path / 'install' / PACKAGE)
    check_layout(prefix)
    executable = ros2_run_lookup(prefix)
    check_node_starts(executable, prefix)


@pytest.mark.slow
def test_a_pip_install_registers_the_package_and_provides_the_scripts(tmp_path):
    prefix = str(tmp_path / 'prefix')
    install = subprocess.run(
        # --ignore-installed: without it pip first UNINSTALLS the venv's (editable) copy
        [os.path.join(VENV_BIN, 'python'), '-m', 'pip', 'install', '--quiet', '--no-deps',
         '--no-build-isolation', '--ignore-installed', '--prefix', prefix,
         source_copy(tmp_path)],
        env=dict(os.environ), capture_output=True, text=True, timeout=300)
    assert install.returncode == 0, install.stdout + install.stderr
    assert 'uninstall' not in (install.stdout + install.stderr).lower()
    check_layout(prefix)
    for script in ('planner_node', 'bcr-hop'):
        path = os.path.join(prefix, 'bin', script)
        assert os.path.isfile(path) and os.access(path, os.X_OK)
    helped = subprocess.run([os.path.join(prefix, 'bin', 'bcr-hop'), 'goal', '--help'],
                            env=environment(prefix), capture_output=True, text=True, timeout=60)
    assert helped.returncode == 0 and '--sequence' in helped.stdout
    executable = ros2_run_lookup(prefix)
    check_node_starts(executable, prefix)
