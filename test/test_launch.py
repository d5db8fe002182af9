"""launch/planner.launch.py: declares its arguments and starts a namespaced planner_node.

The launch run needs ``launch`` and ``launch_ros`` (ros2/launch, not on PyPI): it runs where
they can be imported (a real Jazzy install) and says so where they cannot.
"""

from __future__ import annotations

import ast
import importlib.util
import os
from pathlib import Path
import subprocess
import sys
import textwrap

import pytest

from nodeproc import node_environment

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'launch' / 'planner.launch.py'
ARGUMENTS = {'params_file', 'urdf_path', 'use_sim_time', 'namespace', 'node_name'}


def declared_arguments(path: Path) -> set[str]:
    tree = ast.parse(path.read_text('utf8'))
    return {node.args[0].value for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, 'id', '') ==
            'DeclareLaunchArgument' and node.args and isinstance(node.args[0], ast.Constant)}


def test_the_launch_file_declares_the_params_file_urdf_and_sim_time_arguments():
    assert declared_arguments(LAUNCH_FILE) == ARGUMENTS
    text = LAUNCH_FILE.read_text('utf8')
    assert "executable='planner_node'" in text and "package='bcr_hop_planner'" in text


def test_the_launch_file_is_installed_to_share():
    setup = (LAUNCH_FILE.parents[1] / 'setup.py').read_text('utf8')
    assert "('share/' + package_name + '/launch', _files('launch/*.launch.py'))" in setup


LAUNCH_AVAILABLE = all(importlib.util.find_spec(name) is not None
                       for name in ('launch', 'launch_ros'))


@pytest.mark.ros
@pytest.mark.skipif(not LAUNCH_AVAILABLE, reason='launch and launch_ros are not importable here '
                    '(ros2/launch is not on PyPI); this test runs on a ROS 2 Jazzy install')
def test_the_launch_file_starts_a_namespaced_node():  # pragma: no cover - needs ros2/launch
    script = textwrap.dedent(f"""
        import sys, threading, time
        import rclpy
        from launch import LaunchDescription, LaunchService
        from launch.actions import IncludeLaunchDescription
        from launch.launch_description_sources import PythonLaunchDescriptionSource
        service = LaunchService(argv=[])
        service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
            PythonLaunchDescriptionSource({str(LAUNCH_FILE)!r}),
            launch_arguments={{'namespace': 'robot1', 'use_sim_time': 'false'}}.items())]))
        found = []
        def probe():
            rclpy.init()
            node = rclpy.create_node('launch_probe')
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and not found:
                if ('planner_node', '/robot1') in node.get_node_names_and_namespaces():
                    found.append(True)
                time.sleep(0.2)
            rclpy.shutdown()
            service.shutdown()
        threading.Thread(target=probe, daemon=True).start()
        code = service.run()
        print('FOUND' if found else 'MISSING', code)
    """)
    env = node_environment(os.environ.get('AMENT_PREFIX_PATH', ''))
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=90, env=env)
    assert 'FOUND 0' in result.stdout, result.stdout + result.stderr
