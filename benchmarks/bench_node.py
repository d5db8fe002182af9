"""Benchmark the running planner_node: tick rate, period jitter, on-time ticks, compute time.

Starts ``planner_node`` as a subprocess (its console script, ``config/planner.yaml``) at each
rate, keeps it hopping (a queue of goals alternating between x = 0.05 m and 0, plus a COM
estimate at 100 Hz echoing ``com_reference``), and after a warm-up measures for ``--seconds``.
The node writes every tick's timing (``timing_log_path``): lateness on its absolute schedule
and compute time (controller step + publishing). A tick is *on time* when its outputs are out
before the next tick is due (lateness + compute <= 1 / rate); ``started_in_period_fraction``
is the weaker criterion lateness <= 1 / rate. Jitter is |actual tick period - 1 / rate|.
The receive side (this process) also reports the joint_states inter-arrival jitter, which adds
DDS and subscriber latency.

Usage::

    .venv/bin/python benchmarks/bench_node.py [--rates 500 1000] [--seconds 10]
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NODE = os.path.join(ROOT, '.venv', 'bin', 'planner_node')


def _environment(domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['AMENT_PREFIX_PATH'] = os.path.join(ROOT, '.venv')
    return env


def _pct(values: np.ndarray, p: float) -> float:
    return float(np.percentile(values, p)) if values.size else float('nan')


def run_rate(rate: int, seconds: float, warmup: float, domain: int,
             realtime_priority: int = 0, params: tuple[str, ...] = (),
             keep_log: str = '') -> dict[str, float]:
    """Run the node at ``rate`` Hz while hopping; return the measured numbers."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message
    from geometry_msgs.msg import PointStamped, PoseArray
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState
    from diagnostic_msgs.msg import DiagnosticArray

    from bcr_hop_planner.ros import messages as ros_messages

    log = tempfile.NamedTemporaryFile(prefix=f'bench_node_{rate}_', suffix='.csv',
                                      delete=False)
    log.close()
    hop_s = 0.5
    hops = int((warmup + seconds) / hop_s) + 6
    command = [NODE, '--ros-args', '--params-file', os.path.join(ROOT, 'config', 'planner.yaml'),
               '-p', f'control_rate_hz:={rate}', '-p', f'timing_log_path:={log.name}',
               '-p', f'goal_queue_size:={hops + 4}', '-p', 'com_state_timeout_s:=0.1',
               '-p', f'realtime_priority:={realtime_priority}']
    for param in params:
        command += ['-p', param]
    process = subprocess.Popen(command, env=_environment(domain), stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(args=[], context=context)  # not sys.argv (our --param would look like a remap)
    node = rclpy.create_node('bench_node_driver', context=context)
    arrivals: list[float] = []
    diagnostics: list[dict[str, str]] = []
    latest_com: list = []
    try:
        # raw subscriptions: this process must not steal the node's CPU deserialising 2 kHz
        node.create_subscription(JointState, 'joint_states',
                                 lambda msg: arrivals.append(time.monotonic()), 1000, raw=True)
        node.create_subscription(PointStamped, 'com_reference',
                                 lambda msg: latest_com.__setitem__(slice(None), [msg]), 10,
                                 raw=True)
        node.create_subscription(
            DiagnosticArray, '/diagnostics',
            lambda msg: diagnostics.append({kv.key: kv.value for kv in msg.status[0].values}),
            100)
        goals_pub = node.create_publisher(PoseArray, 'hop_goals', 10)
        com_pub = node.create_publisher(Odometry, 'com_state', 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30.0
        while (goals_pub.get_subscription_count() == 0 or not arrivals) and \
                time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if not arrivals:
            raise RuntimeError(f'planner_node at {rate} Hz did not publish within 30 s')
        goals = [(0.05 if i % 2 == 0 else 0.0, 0.0, 0.0) for i in range(hops)]
        goals_pub.publish(PoseArray(header=ros_messages.header(0, 'world'),
                                    poses=ros_messages.goal_poses(goals)))
        start = time.monotonic()
        next_com = start
        arrivals.clear()
        measured_from = start + warmup
        while time.monotonic() < measured_from + seconds:
            executor.spin_once(timeout_sec=0.002)
            now = time.monotonic()
            if now >= next_com and latest_com:
                point = deserialize_message(latest_com[-1], PointStamped).point
                odometry = Odometry()
                odometry.header = ros_messages.header(0, 'world')
                odometry.pose.pose.position = point
                com_pub.publish(odometry)
                next_com = now + 0.01
        last_diagnostics = diagnostics[-1] if diagnostics else {}
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
    data = np.loadtxt(log.name, delimiter=',', skiprows=2).reshape(-1, 6)
    if keep_log:
        kept = os.path.join(keep_log, f'ticks_{rate}hz_rt{realtime_priority}.csv')
        os.replace(log.name, kept)
    else:
        os.unlink(log.name)
    dt = 1.0 / rate
    # the measurement window, on CLOCK_MONOTONIC (shared by both processes)
    window = (data[:, 1] >= measured_from) & (data[:, 1] < measured_from + seconds)
    k, start_times, lateness, compute, ahead, _ = data[window].T
    periods = np.diff(start_times)
    jitter = np.abs(periods - dt)
    receive = np.array([t for t in arrivals if t >= measured_from])
    receive_jitter = np.abs(np.diff(receive) - dt)
    on_time = (lateness + compute) <= dt
    span = start_times[-1] - start_times[0] if start_times.size > 1 else float('nan')
    return {
        'rate_hz': rate, 'realtime_priority': realtime_priority, 'ticks': int(k.size),
        'achieved_rate_hz': (k.size - 1) / span if span > 0 else float('nan'),
        'jitter_p50_us': 1e6 * _pct(jitter, 50), 'jitter_p99_us': 1e6 * _pct(jitter, 99),
        'jitter_max_us': 1e6 * float(jitter.max()) if jitter.size else float('nan'),
        'on_time_fraction': float(on_time.mean()) if on_time.size else float('nan'),
        'started_in_period_fraction': float((lateness <= dt).mean()) if lateness.size
        else float('nan'),
        'compute_mean_us': 1e6 * float(compute.mean()),
        'compute_p99_us': 1e6 * _pct(compute, 99),
        'compute_max_us': 1e6 * float(compute.max()),
        'receive_rate_hz': (receive.size - 1) / (receive[-1] - receive[0])
        if receive.size > 1 else float('nan'),
        'receive_jitter_p50_us': 1e6 * _pct(receive_jitter, 50),
        'receive_jitter_p99_us': 1e6 * _pct(receive_jitter, 99),
        'receive_jitter_max_us': 1e6 * float(receive_jitter.max()) if receive_jitter.size
        else float('nan'),
        'hops_completed': int(last_diagnostics.get('hops_completed', -1)),
        'ticks_skipped': int(last_diagnostics.get('ticks_skipped', -1)),
        'last_plan_compute_ms': float(last_diagnostics.get('plan_compute_ms', 'nan')),
        'lookahead_fraction': float(ahead.mean()) if ahead.size else float('nan'),
        'late_with_lookahead_fraction': float(((~on_time) & (ahead > 0)).mean())
        if ahead.size else float('nan'),
    }


def main() -> int:
    """Run the benchmark and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rates', type=int, nargs='+', default=[500, 1000])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--warmup', type=float, default=2.0)
    parser.add_argument('--markdown', action='store_true', help='also print a markdown table')
    parser.add_argument('--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='extra node parameter (repeatable), e.g. plan_ahead_s:=0.0')
    parser.add_argument('--realtime-priority', type=int, nargs='+', default=[0],
                        help='SCHED_FIFO priorities of the control thread to run (0 = off)')
    parser.add_argument('--domain-id', type=int, default=None, metavar='ID',
                        help='ROS_DOMAIN_ID to run in (default: a random one in 5-95)')
    parser.add_argument('--keep-log', default='', metavar='DIR',
                        help="keep each run's per-tick CSV (timing_log_path) in DIR")
    args = parser.parse_args()
    domain = random.randint(5, 95) if args.domain_id is None else args.domain_id
    os.environ.update({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                       'ROS_DOMAIN_ID': str(domain)})
    print(f'planner_node benchmark: {os.cpu_count()} CPUs, ROS_DOMAIN_ID={domain}, '
          f'{args.seconds} s measured after {args.warmup} s warm-up, hopping continuously; '
          f'load average before: {os.getloadavg()[0]:.2f}')
    results = [run_rate(rate, args.seconds, args.warmup, domain, priority, tuple(args.param),
                        args.keep_log)
               for priority in args.realtime_priority for rate in args.rates]
    keys = list(results[0])
    width = max(len(key) for key in keys)
    for key in keys:
        cells = []
        for result in results:
            value = result[key]
            cells.append(f'{value:>12.4f}' if isinstance(value, float) and key.endswith(
                'fraction') else f'{value:>12.1f}' if isinstance(value, float)
                else f'{value!s:>12}')
        print(f'{key:<{width}} ' + ' '.join(cells))
    print(f'load average after: {os.getloadavg()[0]:.2f} (other processes share these CPUs)')
    if args.markdown:
        print()
        print('| ' + ' | '.join(keys) + ' |')
        print('|' + '---|' * len(keys))
        for result in results:
            print('| ' + ' | '.join(
                f'{result[key]:.4f}' if key.endswith('fraction') else
                f'{result[key]:.1f}' if isinstance(result[key], float) else str(result[key])
                for key in keys) + ' |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
