"""Helpers of the tests that start ``planner_node``, or another process, as a subprocess."""

from __future__ import annotations

import os
import signal
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def node_environment(ament_prefix: str = os.path.join(ROOT, '.venv')) -> dict[str, str]:
    """This process's environment for a ROS subprocess: discovery on this host (conftest set
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and this run's ROS_DOMAIN_ID) and the ament index
    of ``ament_prefix``."""
    env = dict(os.environ)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and env['ROS_DOMAIN_ID']
    env['AMENT_PREFIX_PATH'] = ament_prefix
    return env


def stop_process(process: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """SIGINT (as Ctrl-C or ``ros2 run`` do), kill if it has not ended after ``timeout_s``;
    return the exit code."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    return process.returncode


def wait_for_lookahead(process, timeout_s: float = 60.0) -> None:
    """Wait until a ``LookaheadProcess`` is running (the child imports numpy and pinocchio and
    loads the robot first); assert it is."""
    deadline = time.monotonic() + timeout_s
    while process.state == 'starting' and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.state == 'running', process.state


def lookahead_feeder(process, dt: float):
    """Return ``feed(controller, k)``: after tick ``k``, hand the controller what the
    ``LookaheadProcess`` answered (waiting up to 0.5 s, a hop is re-planned first) and, when the
    process is idle, submit the next 20 ticks past the controller's lookahead depth."""
    def feed(controller, k: int) -> None:
        for _ in range(50):
            entries = process.poll()
            if entries is not None or not process.busy:
                break
            time.sleep(0.01)
        if entries:
            controller.add_lookahead(entries)
        if not process.busy:
            request = controller.lookahead_request(
                [(k + 1 + controller.lookahead_depth + i) * dt for i in range(20)])
            if request is not None:
                process.submit(request, controller.robot)
    return feed
