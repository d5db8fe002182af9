"""The demo: the planner node as a subprocess, driven in sim-time lockstep, recorded to a bag.

:func:`run_demo` starts ``planner_node`` (the console script) with the shipped params file and
``use_sim_time:=true``, then steps ``/clock`` one control period at a time (faster than real
time: each step waits only for the tick's outputs), sends a sequence of hops, feeds back a COM
state, records every input and output topic into a rosbag2 MCAP bag, stops by itself when the
last hop has settled, and writes the per-hop table and the plots. The node is stopped in a
``finally`` (SIGINT, then SIGKILL), also on Ctrl-C.

Inputs, and why replay reproduces them exactly:

- Goals: the first three as one ``/hop_goals`` PoseArray after the first tick, the others one
  by one on ``/hop_goal`` while hopping, each when fewer than two goals are queued (read from
  a ``/diagnostics`` stamped after the previous goal took effect; diagnostics come at every
  tick in the demo). Hops chain without stopping.
- COM state (``/com_state``, Odometry): the node's own ``/com_reference`` of tick ``k`` (the
  last tick of a step), extrapolated to its stamp ``t_{k+N+1}`` with its finite-difference
  velocity.
- ``/clock`` advances ``N = clock_step_ticks`` control periods per message (default 5: the node
  runs five ticks per message, which keeps the lockstep faster than real time). Every input is
  sent after the outputs of the last tick ``k`` of a step arrived and before ``/clock``
  advances, stamped ``t_{k+N+1}`` (the node applies an input at the first tick at or after its
  stamp, so one whole step after the next). The node takes an input at the latest when it
  wakes for the next ``/clock``, a whole round trip before the tick that applies it, so the
  tick does not depend on when the message arrived, and an in-process replay that feeds the
  same bytes at the same points gives the same outputs (``test/test_demo.py`` replays a fresh
  demo bag). What this assumes: a local DDS delivery faster than one lockstep round trip (a
  lost best-effort ``/com_state`` or a reliable retransmission would break it; the replay
  then reports the deviation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import datetime as _dt
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any, Mapping, Optional, Sequence, TextIO

from bcr_hop_planner.bags.bag import (
    BagWriter,
    CUSTOM_CONTROL_RATE,
    CUSTOM_PARAMETERS,
    CUSTOM_RECORDED_BY,
    flat_parameters,
    PLANNER_OUTPUTS,
    PLANNER_TOPICS,
)
from bcr_hop_planner.exceptions import BagError, BcrError
from bcr_hop_planner.ros.demo_result import analyse_demo, DemoResult

NS_PER_S = 1_000_000_000
# Outputs the demo itself needs: the table's data and the goal pacing (/diagnostics).
REQUIRED_OUTPUTS = ('/joint_states', '/base_pose', '/com_reference', '/zmp_reference',
                    '/diagnostics')
T0_NS = NS_PER_S  # first sim time [ns]; never 0 (a zero stamp means "now")


@dataclass(frozen=True)
class HopTarget:
    """One hop of the demo sequence: the landing pose of the feet midpoint.

    Attributes:
        x: Landing midpoint x in the world [m].
        y: Landing midpoint y in the world [m].
        yaw: Landing yaw [rad].
    """

    x: float
    y: float
    yaw: float = 0.0


# forward, backward, lateral, diagonal, a turn, in place (absolute landing poses).
DEFAULT_SEQUENCE = (
    HopTarget(0.05, 0.0, 0.0),
    HopTarget(0.02, 0.0, 0.0),
    HopTarget(0.02, 0.04, 0.0),
    HopTarget(0.06, 0.08, 0.0),
    HopTarget(0.06, 0.08, 0.3),
    HopTarget(0.06, 0.08, 0.3),
)


def parse_sequence(text: str) -> tuple[HopTarget, ...]:
    """Parse ``'x,y,yaw;x,y,yaw'`` [m, m, rad] into hop targets.

    Raises:
        BcrError: A malformed or non-finite entry.
    """
    targets = []
    for index, item in enumerate(part for part in text.split(';') if part.strip()):
        try:
            values = [float(v) for v in item.split(',')]
        except ValueError as exn:
            raise BagError(f'hop {index}: expected x,y[,yaw] numbers, got {item!r}') from exn
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise BagError(f'hop {index}: expected 2 or 3 finite numbers, got {item!r}')
        targets.append(HopTarget(*values))
    if not targets:
        raise BagError(f'the hop sequence is empty: {text!r}')
    return tuple(targets)


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs.

    Attributes:
        sequence: Hops, in order (>= 1).
        params_file: The node's params file (default: the package's config/planner.yaml).
        overrides: Extra node parameters (``-p name:=value``), e.g. ``control_rate_hz``.
        diagnostics_every_tick: Set ``diagnostics_rate_hz`` to the control rate (per-tick IK
            timing for the table); otherwise the params file's rate.
        first_batch: Goals sent together on /hop_goals at the start (the rest on /hop_goal).
        settle_s: Sim time recorded after the last hop ended [s].
        timeout_s: Longest wall time for one tick's outputs [s].
        clock_step_ticks: Control periods per /clock message (the node runs that many ticks
            per message; the driver then sends its inputs), >= 1.
        plots: Write the PNG plots.
        com_feedback: Publish /com_state (the node's COM reference fed back); without it the
            node plans every hop from its own reference state (estimate 'none').
        topics_recorded: Output topics recorded (default: all); must include
            :data:`REQUIRED_OUTPUTS`.
    """

    sequence: tuple[HopTarget, ...] = DEFAULT_SEQUENCE
    params_file: Optional[Path] = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    diagnostics_every_tick: bool = True
    first_batch: int = 3
    settle_s: float = 0.2
    timeout_s: float = 20.0
    clock_step_ticks: int = 5
    plots: bool = True
    com_feedback: bool = True
    topics_recorded: Optional[tuple[str, ...]] = None

    def __post_init__(self) -> None:
        """Validate; raise BagError naming the bad value."""
        if not self.sequence or not all(isinstance(t, HopTarget) for t in self.sequence):
            raise BagError(f'sequence must be a non-empty tuple of HopTarget, got '
                           f'{self.sequence=}')
        for name in ('first_batch', 'clock_step_ticks'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise BagError(f'{name} must be an integer >= 1, got {name}={value!r}')
        if not self.settle_s >= 0.0:
            raise BagError(f'settle_s must be >= 0 s, got {self.settle_s=}')
        if not self.timeout_s > 0.0:
            raise BagError(f'timeout_s must be > 0 s, got {self.timeout_s=}')
        object.__setattr__(self, 'sequence', tuple(self.sequence))


def default_params_file() -> Path:
    """The package's ``config/planner.yaml`` (source tree, else the installed share folder).

    Raises:
        BagError: Not found.
    """
    here = Path(__file__).resolve().parents[2] / 'config' / 'planner.yaml'
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        shared = Path(get_package_share_directory('bcr_hop_planner')) / 'config' / 'planner.yaml'
    except Exception as exn:  # noqa: BLE001 - PackageNotFoundError or a missing ament index
        raise BagError(f'config/planner.yaml not found next to the package ({here}) nor in '
                       f'the ament index: {exn}') from exn
    if not shared.is_file():
        raise BagError(f'params file not found: {shared}')
    return shared


def planner_node_command() -> list[str]:
    """The ``planner_node`` console script next to this Python, else on PATH.

    Raises:
        BagError: Not installed.
    """
    import shutil
    beside = Path(sys.executable).parent / 'planner_node'
    if beside.is_file():
        return [str(beside)]
    found = shutil.which('planner_node')
    if found is None:
        raise BagError('the planner_node console script is not installed (pip install -e .)')
    return [found]


def default_out_dir(cwd: Optional[Path] = None) -> Path:
    """A new ``demo_out_YYYYmmdd_HHMMSS`` folder name under ``cwd`` (suffixed if it exists)."""
    base = (cwd or Path.cwd()) / _dt.datetime.now().strftime('demo_out_%Y%m%d_%H%M%S')
    path, index = base, 1
    while path.exists():
        path = base.with_name(f'{base.name}_{index}')
        index += 1
    return path


def _format_value(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_format_value(v) for v in value) + ']'
    return str(value)


class _Progress:
    def __init__(self, stream: TextIO, enabled: bool):
        self.stream = stream
        self.enabled = enabled
        self.tty = stream.isatty()
        self.last = 0.0

    def show(self, text: str, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if not force and now - self.last < (0.1 if self.tty else 1.0):
            return
        self.last = now
        if self.tty:
            self.stream.write('\r' + text.ljust(100)[:100])
        else:
            self.stream.write(text + '\n')
        self.stream.flush()

    def done(self) -> None:
        if self.enabled and self.tty:
            self.stream.write('\n')
            self.stream.flush()


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


def interrupt_on_signals() -> None:
    """Make SIGINT and SIGTERM raise KeyboardInterrupt, so ``finally`` blocks run.

    Also when the shell started the command in the background with SIGINT ignored. Call it from
    a command's main thread only.
    """
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _interrupt)


def stop_process(process: subprocess.Popen, timeout_s: float = 5.0) -> int:
    """Stop a child started in its own session: SIGINT, then SIGKILL; return its exit code."""
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGINT)
        except ProcessLookupError:
            pass
        try:
            process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.wait(timeout=timeout_s)
    return process.returncode


def run_demo(out_dir: Optional[Path | str] = None, settings: DemoSettings = DemoSettings(),
             stream: TextIO = sys.stderr, progress: bool = True) -> DemoResult:
    """Run the demo and write everything into ``out_dir`` (see the module docstring).

    Args:
        out_dir: Output folder (created; must not hold a bag yet). Default: a new timestamped
            folder under the current directory.
        settings: What to run.
        stream: Where progress goes.
        progress: Show progress.

    Returns:
        The result (paths, table, timing).

    Raises:
        BcrError: The node failed to start or to answer, or a hop plan failed to be recorded.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from bcr_hop_planner.ros.replay import LockstepDriver, PER_TICK_OUTPUTS, ros_domain_id

    out_dir = Path(out_dir) if out_dir is not None else default_out_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    bag_path = out_dir / 'bag'
    if bag_path.exists():
        raise BagError(f'{bag_path} exists already; choose a new --out folder')
    params_file = Path(settings.params_file or default_params_file())
    values = flat_parameters(params_file.read_text('utf8'))
    values.update(settings.overrides)
    rate = int(values.get('control_rate_hz', 500))
    if settings.diagnostics_every_tick:
        values['diagnostics_rate_hz'] = float(rate)
    extra = dict(settings.overrides)
    if settings.diagnostics_every_tick:
        extra['diagnostics_rate_hz'] = float(rate)
    frame = str(values.get('world_frame', 'world'))
    hop_T = float(values.get('hop.T', 0.5))

    domain = ros_domain_id()
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    command = [*planner_node_command(), '--ros-args', '--params-file', str(params_file),
               '-p', 'use_sim_time:=true']
    for name, value in extra.items():
        command += ['-p', f'{name}:={_format_value(value)}']
    outputs = [spec for spec in PLANNER_OUTPUTS
               if settings.topics_recorded is None or spec.name in settings.topics_recorded]
    missing = sorted(set(REQUIRED_OUTPUTS) - {spec.name for spec in outputs})
    if missing:
        raise BagError(f'the demo needs the outputs {missing} (table, goal pacing); got '
                       f'{settings.topics_recorded=}')
    topics = [spec for spec in PLANNER_TOPICS if spec.role != 'output'] + outputs
    show = _Progress(stream, progress)
    show.show(f'[demo] ROS_DOMAIN_ID={domain}; starting: {" ".join(command)}', force=True)
    if show.tty:
        show.stream.write('\n')

    log = (out_dir / 'node.log').open('w')
    process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL, start_new_session=True)
    show.show(f'[demo] planner_node started (pid {process.pid}); log: {out_dir / "node.log"}',
              force=True)
    if show.tty:
        show.stream.write('\n')
    context = rclpy.Context()
    writer = None
    driver = driver_node = executor = None
    state: dict[str, Any] = {}
    began = time.perf_counter()
    try:
        # Ctrl-C stays a KeyboardInterrupt (handled by the finally below), not a context shutdown
        rclpy.init(args=[], context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        writer = BagWriter(bag_path, topics, {
            CUSTOM_PARAMETERS: _yaml_dump(values), CUSTOM_CONTROL_RATE: str(rate),
            CUSTOM_RECORDED_BY: 'bcr-hop demo'})
        driver_node = Node('bcr_hop_demo', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(driver_node)
        listener = _Listener()
        driver = LockstepDriver(driver_node, executor, writer, outputs, listener)
        deadline = time.monotonic() + 60.0
        while True:
            if process.poll() is not None:
                raise BagError(f'planner_node exited with code {process.returncode} before '
                               f'answering; see {out_dir / "node.log"}')
            try:
                driver.wait_for_discovery(
                    [spec.name for spec in outputs if spec.name != '/diagnostics'], 2,
                    ['/hop_goals', '/hop_goal', '/com_state'], timeout_s=1.0)
                break
            except BagError as exn:
                if 'another node' in str(exn) or time.monotonic() > deadline:
                    raise
        wait_for = [name for name in PER_TICK_OUTPUTS if name in {s.name for s in outputs}]
        if settings.diagnostics_every_tick and any(s.name == '/diagnostics' for s in outputs):
            wait_for.append('/diagnostics')
        state = _lockstep_loop(driver, listener, settings, rate, frame, hop_T, wait_for, show,
                               process)
    finally:
        show.done()
        code = stop_process(process)
        log.close()
        if driver is not None:
            driver.destroy()
        if writer is not None:
            writer.close()
        if driver_node is not None:
            driver_node.destroy_node()
        if executor is not None:
            executor.shutdown()
        rclpy.try_shutdown(context=context)
    wall = time.perf_counter() - began
    stream.write(f'[demo] node stopped (exit code {code}); {state["ticks"]} ticks, '
                 f'{state["sim_s"]:.3f} s sim time in {wall:.1f} s wall\n')
    return analyse_demo(out_dir, bag_path, settings.clock_step_ticks, settings.plots, state,
                        wall, driver.tick_wall_s, stream, process.pid, code)


class _Listener:
    """Decodes the outputs the driver needs (COM reference, diagnostics) as they arrive."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        self._types = {'/com_reference': PointStamped, '/diagnostics': DiagnosticArray}
        self.com: dict[int, tuple[float, float, float]] = {}
        self.diagnostics: dict[str, str] = {}
        self.diagnostics_stamp_ns = -1

    def __call__(self, spec: Any, raw: bytes) -> None:
        from rclpy.serialization import deserialize_message
        kind = self._types.get(spec.name)
        if kind is None:
            return
        msg = deserialize_message(raw, kind)
        stamp = int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec)
        if spec.name == '/com_reference':
            self.com[stamp] = (msg.point.x, msg.point.y, msg.point.z)
        elif msg.status:
            self.diagnostics = {kv.key: kv.value for kv in msg.status[0].values}
            self.diagnostics_stamp_ns = stamp


def _pose(target: HopTarget) -> Any:
    from geometry_msgs.msg import Pose
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = target.x, target.y, 0.0
    pose.orientation.z = math.sin(0.5 * target.yaw)
    pose.orientation.w = math.cos(0.5 * target.yaw)
    return pose


def _stamp(stamp_ns: int) -> Any:
    from builtin_interfaces.msg import Time
    return Time(sec=stamp_ns // NS_PER_S, nanosec=stamp_ns % NS_PER_S)


def _lockstep_loop(driver: Any, listener: _Listener, settings: DemoSettings, rate: int,
                   frame: str, hop_T: float, wait_for: Sequence[str], show: _Progress,
                   process: subprocess.Popen) -> dict[str, Any]:
    from geometry_msgs.msg import PoseArray, PoseStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    from bcr_hop_planner.ros.replay import tick_stamp_ns

    sequence = settings.sequence
    first = max(1, min(settings.first_batch, len(sequence)))
    n_goals = len(sequence)
    max_ticks = int(rate * (n_goals * (hop_T + 0.5) + 3.0))
    settle_ticks = int(round(settings.settle_s * rate))
    step = settings.clock_step_ticks
    dt_s = 1.0 / rate
    sent = 0
    last_sent_in = 0  # stamp of the last goal sent: wait for a later queue length
    finished_at: Optional[int] = None
    k = 0
    loop_began = time.perf_counter()
    while True:
        if process.poll() is not None:
            raise BagError(f'planner_node exited with code {process.returncode} at tick {k}')
        t_k = tick_stamp_ns(T0_NS, k, rate)
        clock = Clock(clock=_stamp(t_k))
        driver.step(t_k, clock, lambda t_k=t_k: driver.outputs_at(t_k, wait_for),
                    timeout_s=settings.timeout_s)
        stamp_in = tick_stamp_ns(T0_NS, k + step + 1, rate)
        diag = listener.diagnostics
        queued = int(diag.get('queue_length', '0'))
        if sent == 0:
            goals = PoseArray()
            goals.header.stamp = _stamp(stamp_in)
            goals.header.frame_id = frame
            goals.poses = [_pose(target) for target in sequence[:first]]
            driver.send('/hop_goals', goals, t_k)
            sent = first
            last_sent_in = stamp_in
        elif sent < n_goals and queued < 2 and listener.diagnostics_stamp_ns > last_sent_in:
            goal = PoseStamped()
            goal.header.stamp = _stamp(stamp_in)
            goal.header.frame_id = frame
            goal.pose = _pose(sequence[sent])
            driver.send('/hop_goal', goal, t_k)
            sent += 1
            last_sent_in = stamp_in
        com = listener.com.get(t_k) if settings.com_feedback else None
        if com is not None:
            previous = listener.com.get(tick_stamp_ns(T0_NS, k - 1, rate), com)
            velocity = [(a - b) / dt_s for a, b in zip(com, previous)]
            lead_s = (stamp_in - t_k) / NS_PER_S
            odometry = Odometry()
            odometry.header.stamp = _stamp(stamp_in)
            odometry.header.frame_id = frame
            position = odometry.pose.pose.position
            position.x, position.y, position.z = (c + v * lead_s for c, v in zip(com, velocity))
            odometry.pose.pose.orientation.w = 1.0
            linear = odometry.twist.twist.linear
            linear.x, linear.y, linear.z = velocity
            driver.send('/com_state', odometry, t_k)
            for old in [stamp for stamp in listener.com if stamp < t_k - NS_PER_S // 10]:
                del listener.com[old]
        hops_done = int(diag.get('hops_completed', '0'))
        rejected = int(diag.get('rejected_total', '0'))
        mode = diag.get('mode', '?')
        show.show(f'[demo] t={(t_k - T0_NS) / NS_PER_S:6.3f} s  hop {diag.get("hop_index", "0")}'
                  f'/{n_goals} ({diag.get("phase", "?")})  done {hops_done}  '
                  f'rejected {rejected}  goals sent {sent}')
        if finished_at is None and sent == n_goals and mode == 'idle' and (
                hops_done + rejected >= n_goals):
            finished_at = k
        if finished_at is not None and k >= finished_at + settle_ticks:
            break
        if k >= max_ticks:
            show.show(f'[demo] stopping at the tick cap ({max_ticks} ticks) with {hops_done} '
                      f'hops done', force=True)
            break
        k += step
    show.show(f'[demo] t={(t_k - T0_NS) / NS_PER_S:6.3f} s  all {n_goals} goals handled: '
              f'{hops_done} hops done, {rejected} rejected', force=True)
    return {'ticks': k + 1, 'sim_s': (t_k - T0_NS) / NS_PER_S, 'hops_done': hops_done,
            'loop_s': time.perf_counter() - loop_began,
            'rejected': rejected}


def _yaml_dump(values: Mapping[str, Any]) -> str:
    import yaml
    return yaml.safe_dump(dict(values), default_flow_style=None, sort_keys=True)


__all__ = ['DEFAULT_SEQUENCE', 'DemoResult', 'DemoSettings', 'HopTarget', 'parse_sequence',
           'run_demo', 'BcrError']
