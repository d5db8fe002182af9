#!/usr/bin/env python3
"""Soak test (not in CI): planner_node hopping continuously for N minutes; RSS, ticks, hops.

Starts ``planner_node`` as a subprocess (the console script next to this Python, with
``config/planner.yaml``) at ``--rate`` Hz, keeps its goal queue fed with hops that go back and
forth (so the robot never drifts away), closes the loop with a COM estimate at 100 Hz taken from
``com_reference``, and every ``--sample-s`` seconds prints the node's RSS (``/proc/<pid>/status``)
and its own tick statistics from ``/diagnostics`` (ticks, late, skipped, hops, rejections).
At the end it prints a summary: RSS growth after the warm-up (total and per minute, with a
least-squares slope), the fraction of ticks on time, hops done and rejections.

Usage (from the repository root)::

    .venv/bin/python scripts/soak.py --minutes 10 --realtime-priority 50
    .venv/bin/python scripts/soak.py --minutes 1 --rate 500 --json /tmp/soak.json

Discovery stays on this host (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) on a random
ROS_DOMAIN_ID in 5..95 unless one is given with ``--domain``.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PARAMS_FILE = os.path.join(ROOT, 'config', 'planner.yaml')
WARMUP_S = 30.0


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0, help='soak duration [min]')
    parser.add_argument('--rate', type=int, default=1000, help='control_rate_hz [Hz]')
    parser.add_argument('--sample-s', type=float, default=30.0, help='report period [s]')
    parser.add_argument('--hop', type=float, default=0.03, help='hop length, back and forth [m]')
    parser.add_argument('--realtime-priority', type=int, default=0,
                        help='SCHED_FIFO priority of the control thread (0 = off)')
    parser.add_argument('--raw-output', action='store_true',
                        help='run the node with limit_output:=false (default: limiter on)')
    parser.add_argument('--domain', type=int, default=None, help='ROS_DOMAIN_ID (5..95)')
    parser.add_argument('--json', default='', help='write every sample and the summary here')
    return parser.parse_args(argv)


def rss_mb(pid: int) -> float:
    """Resident set size of a process [MiB]."""
    with open(f'/proc/{pid}/status', encoding='utf-8') as stream:
        for line in stream:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024.0
    return float('nan')


def slope_per_minute(times_s: list[float], values: list[float]) -> float:
    """Least-squares slope of values over time [unit/min] (0 for fewer than 2 points)."""
    if len(times_s) < 2:
        return 0.0
    mean_t = sum(times_s) / len(times_s)
    mean_v = sum(values) / len(values)
    num = sum((t - mean_t) * (v - mean_v) for t, v in zip(times_s, values))
    den = sum((t - mean_t) ** 2 for t in times_s)
    return 60.0 * num / den if den > 0 else 0.0


def main(argv=None) -> int:
    args = parse_args(argv)
    domain = args.domain if args.domain is not None else random.randint(5, 95)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ.setdefault('AMENT_PREFIX_PATH', os.path.dirname(os.path.dirname(sys.executable)))
    import rclpy  # after the environment is set
    from rclpy.executors import SingleThreadedExecutor
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PoseArray
    from nav_msgs.msg import Odometry

    from bcr_hop_planner.ros import messages as rm

    node_bin = os.path.join(os.path.dirname(sys.executable), 'planner_node')
    command = [node_bin, '--ros-args', '--params-file', PARAMS_FILE,
               '-p', f'control_rate_hz:={args.rate}', '-p', 'com_state_timeout_s:=0.2',
               '-p', f'realtime_priority:={args.realtime_priority}']
    if args.raw_output:
        command += ['-p', 'limit_output:=false']
    log = tempfile.NamedTemporaryFile('w+', prefix='soak_node_', suffix='.log', delete=False)
    print(f'soak: {args.minutes} min at {args.rate} Hz, ROS_DOMAIN_ID={domain}, '
          f'node log {log.name}\n  {" ".join(command)}', flush=True)
    process = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT)
    context = rclpy.Context()
    rclpy.init(context=context)
    probe = rclpy.create_node('soak_probe', context=context)
    state: dict = {'diag': None, 'com': None}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        state['diag'] = {kv.key: kv.value for kv in msg.status[0].values}

    def on_com(msg: PointStamped) -> None:
        state['com'] = msg.point

    probe.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, 10)
    probe.create_subscription(PointStamped, 'com_reference', on_com, 10)
    goals = probe.create_publisher(PoseArray, 'hop_goals', 10)
    com_state = probe.create_publisher(Odometry, 'com_state', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    samples: list[dict] = []
    forward = True
    code = 0
    try:
        deadline = time.monotonic() + 60.0
        while state['diag'] is None or goals.get_subscription_count() == 0:
            if process.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f'planner_node did not come up (exit {process.poll()})')
            executor.spin_once(timeout_sec=0.05)
        started = time.monotonic()
        end = started + 60.0 * args.minutes
        next_sample = started
        next_com = started
        first = dict(state['diag'])
        print(f'{"t [s]":>7} {"RSS [MiB]":>9} {"ticks":>9} {"late":>6} {"skipped":>7} '
              f'{"hops":>6} {"rejected":>8} {"queue":>5} {"max tick [us]":>13}', flush=True)
        while True:
            now = time.monotonic()
            if process.poll() is not None:
                raise RuntimeError(f'planner_node exited with {process.returncode}')
            executor.spin_once(timeout_sec=0.005)
            diag = state['diag']
            if diag is not None and int(diag['queue_length']) + int(
                    diag.get('pending_goals', 0)) < 2 and now < end:
                poses = []
                for _ in range(4):
                    poses.append((args.hop if forward else 0.0, 0.0, 0.0))
                    forward = not forward
                goals.publish(PoseArray(header=rm.header(0, 'world'),
                                        poses=rm.goal_poses(poses)))
                state['diag'] = dict(diag, queue_length='4')  # until the next diagnostics
            if state['com'] is not None and now >= next_com:
                odometry = Odometry()
                odometry.header = rm.header(0, 'world')
                odometry.pose.pose.position = state['com']
                com_state.publish(odometry)
                next_com = now + 0.01
            if now >= next_sample or now >= end:
                diag = state['diag']
                sample = {
                    't_s': round(now - started, 1), 'rss_mib': rss_mb(process.pid),
                    'ticks': int(diag['ticks']) - int(first['ticks']),
                    'ticks_late': int(diag['ticks_late']) - int(first['ticks_late']),
                    'ticks_skipped': int(diag['ticks_skipped']) - int(first['ticks_skipped']),
                    'hops': int(diag['hops_completed']) - int(first['hops_completed']),
                    'rejected': int(diag['rejected_total']) - int(first['rejected_total']),
                    'queue': int(diag['queue_length']),
                    'tick_max_us': float(diag.get('tick_compute_us_max', 'nan')),
                }
                samples.append(sample)
                print(f'{sample["t_s"]:7.1f} {sample["rss_mib"]:9.1f} {sample["ticks"]:9d} '
                      f'{sample["ticks_late"]:6d} {sample["ticks_skipped"]:7d} '
                      f'{sample["hops"]:6d} {sample["rejected"]:8d} {sample["queue"]:5d} '
                      f'{sample["tick_max_us"]:13.0f}', flush=True)
                next_sample = now + args.sample_s
                if now >= end:
                    break
    except (RuntimeError, KeyboardInterrupt) as exn:
        print(f'soak: stopped: {exn}', flush=True)
        code = 1
    finally:
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        log.close()
    if len(samples) >= 2:
        warm = [s for s in samples if s['t_s'] >= WARMUP_S] or samples
        last = samples[-1]
        summary = {
            'minutes': args.minutes, 'rate_hz': args.rate, 'limit_output': not args.raw_output,
            'realtime_priority': args.realtime_priority,
            'rss_start_mib': samples[0]['rss_mib'], 'rss_after_warmup_mib': warm[0]['rss_mib'],
            'rss_end_mib': last['rss_mib'],
            'rss_growth_after_warmup_mib': last['rss_mib'] - warm[0]['rss_mib'],
            'rss_slope_after_warmup_mib_per_min': slope_per_minute(
                [s['t_s'] for s in warm], [s['rss_mib'] for s in warm]),
            'ticks': last['ticks'], 'ticks_late': last['ticks_late'],
            'ticks_skipped': last['ticks_skipped'],
            'on_time_fraction': 1.0 - (last['ticks_late'] + last['ticks_skipped'])
            / max(1, last['ticks'] + last['ticks_skipped']),
            'hops': last['hops'], 'rejected': last['rejected'],
            'node_exit_code': process.returncode,
        }
        print('summary: ' + json.dumps(summary, indent=1), flush=True)
        if args.json:
            with open(args.json, 'w', encoding='utf-8') as stream:
                json.dump({'samples': samples, 'summary': summary}, stream, indent=1)
    return code


if __name__ == '__main__':
    sys.exit(main())
