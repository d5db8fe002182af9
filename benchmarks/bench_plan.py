"""Benchmark: plan one hop end to end (vertical, x, y, RKG, correction), and HopPlan.sample.

Run: ``.venv/bin/python benchmarks/bench_plan.py [--n 1000] [--margin-rounds 20]``. Prints
the median and p99 of 1000 plans per variant, side by side, with ratios to the default
variant, then the plan time of the demo sequence's hops with ``fz_margin`` 0.5, 3, 4 and 5
m/s^2, the vertical profile's bounded bump problem solved by the active set (now) and by OSQP
(before), then the cost of ``HopPlan.sample(t)`` (which the node calls at 1 kHz). Goal: default
plan median <= 1 ms, sample < 50 us, a far goal (auto timing) <= 10 ms, a rejection <= 50 ms.
"""

from __future__ import annotations

import argparse
import gc
import time
from unittest import mock

import numpy as np

from bcr_hop_planner.planning.config import (
    ComState, HopGoal, HopParams, shipped_hop_params, StartState, standing_start,
)
from bcr_hop_planner.exceptions import InfeasibleGoal
from bcr_hop_planner.planning import vertical
from bcr_hop_planner.planning.planner import plan_hop, plan_sequence
from bcr_hop_planner.ros.demo import DEFAULT_SEQUENCE

MARGINS = (0.5, 3.0, 4.0, 5.0)  # fz_margin of the demo-sequence table [m/s^2]


def _time_calls(fn, n: int) -> np.ndarray:
    fn()  # warm up (OSQP setup, caches)
    out = np.empty(n)
    gc.disable()
    try:
        for k in range(n):
            t0 = time.perf_counter_ns()
            fn()
            out[k] = time.perf_counter_ns() - t0
    finally:
        gc.enable()
    return out * 1e-6  # [ms]


def bench_margins(rounds: int) -> None:
    """Plan time of the demo sequence's hops per fz_margin, active set against OSQP.

    Each hop is planned from the state in which the previous one ended (``plan_sequence``), as
    the node chains them; every (margin, solver, hop) is timed ``rounds`` times, interleaved.
    """
    goals = [HopGoal(np.array([t.x, t.y]), yaw=t.yaw) for t in DEFAULT_SEQUENCE]
    solvers = (('active set', vertical._bump_solve), ('OSQP', vertical.bump_solve_osqp))
    cases = []
    for margin in MARGINS:
        params = HopParams(fz_margin=margin)
        plans = plan_sequence(standing_start(), goals, params)
        cases.append((margin, params, [(plan.start, goal) for plan, goal in zip(plans, goals)]))
    calls = {}
    solved = vertical._bump_solve

    def counted(*args):
        calls[key] = calls.get(key, 0) + 1
        return solved(*args)
    for margin, params, hops in cases:  # warm up, and count the bounded solves of one pass
        key = margin
        with mock.patch.object(vertical, '_bump_solve', counted):
            for start, goal in hops:
                plan_hop(start, goal, params)
    times = {(margin, name): [] for margin, _, _ in cases for name, _ in solvers}
    gc.disable()
    try:
        for _ in range(rounds):
            for margin, params, hops in cases:
                for name, solver in solvers:
                    with mock.patch.object(vertical, '_bump_solve', solver):
                        for start, goal in hops:
                            t0 = time.perf_counter_ns()
                            plan_hop(start, goal, params)
                            times[margin, name].append(time.perf_counter_ns() - t0)
    finally:
        gc.enable()
    print(f'\nthe demo sequence: {len(goals)} hops (plan_sequence from standing), {rounds} '
          f'rounds, times in ms; "QP solves" = bounded bump solves in one pass of the hops')
    print(f'{"fz_margin":>9s} {"QP solves":>9s} {"solver":>10s} {"median":>8s} {"p90":>8s} '
          f'{"max":>8s}')
    for margin, _, _ in cases:
        for name, _ in solvers:
            row = np.array(times[margin, name]) * 1e-6
            print(f'{margin:9.1f} {calls.get(margin, 0):9d} {name:>10s} '
                  f'{float(np.median(row)):8.3f} {float(np.percentile(row, 90)):8.3f} '
                  f'{float(np.max(row)):8.3f}')


def main() -> None:
    """Run every variant and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--n', type=int, default=1000, help='plans per variant (default 1000)')
    parser.add_argument('--margin-rounds', type=int, default=20,
                        help='rounds of the fz_margin table (default 20)')
    args = parser.parse_args()
    start = standing_start()
    goal = HopGoal(np.array([0.05, 0.0]))
    base = standing_start()
    moving = StartState(ComState(base.com.position_in_world + [0.005, -0.003, 0.0],
                                 np.array([0.05, -0.03, 0.02])), base.left_foot,
                        base.right_foot)
    qp_goal = HopGoal(np.array([0.075, 0.04]))  # the exact correction leaves the feet
    far_goal = HopGoal(np.array([0.15, 0.0]))  # auto timing: free ZMP targets, given timing
    farther_goal = HopGoal(np.array([0.25, 0.0]))  # auto timing: a longer timing (bisection)
    shipped = shipped_hop_params()  # the node's own defaults (max_hop_distance 0.06 m)
    backward = StartState(ComState(base.com.position_in_world, np.array([-0.2, 0.0, 0.0])),
                          base.left_foot, base.right_foot)
    variants = [
        ('default (constrained, correction)', lambda: plan_hop(start, goal)),
        ('closed form, correction', lambda: plan_hop(start, goal,
                                                     HopParams(zmp_mode='closed_form'))),
        ('constrained, no correction', lambda: plan_hop(start, goal,
                                                        HopParams(landing_correction=False))),
        ('closed form, no correction', lambda: plan_hop(
            start, goal, HopParams(zmp_mode='closed_form', landing_correction=False))),
        ('constrained, OSQP forced', lambda: plan_hop(start, goal, force_qp=True)),
        ('constrained, correction QP active', lambda: plan_hop(start, qp_goal)),
        ('moving start (default)', lambda: plan_hop(moving, goal)),
        ('paper mode', lambda: plan_hop(start, goal, HopParams(vertical_mode='paper',
                                                               zmp_mode='closed_form'))),
        ('far goal 15 cm (auto timing)', lambda: plan_hop(start, far_goal)),
        ('far goal 25 cm (auto, longer T)', lambda: plan_hop(start, farther_goal)),
        ('0.2 m/s backward, 5 cm ahead (auto)',
         lambda: plan_hop(backward, HopGoal(np.array([0.05, 0.0])))),
        ('0.2 m/s backward, 10 cm ahead (auto)',
         lambda: plan_hop(backward, HopGoal(np.array([0.10, 0.0])))),
        ('node default (SHIPPED_HOP_PARAMS)', lambda: plan_hop(start, goal, shipped)),
        ('node default, moving start', lambda: plan_hop(moving, goal, shipped)),
    ]
    print(f'plan_hop, {args.n} plans per variant (variants interleaved, so that machine load '
          f'hits all alike), times in ms')
    print(f'{"variant":38s} {"median":>8s} {"p99":>8s} {"ratio":>7s}')
    for _, fn in variants:
        fn()  # warm up
    times = np.empty((len(variants), args.n))
    gc.disable()
    try:
        for k in range(args.n):
            for j, (_, fn) in enumerate(variants):
                t0 = time.perf_counter_ns()
                fn()
                times[j, k] = time.perf_counter_ns() - t0
    finally:
        gc.enable()
    times *= 1e-6
    reference = float(np.median(times[0]))
    for (name, _), row in zip(variants, times):
        median = float(np.median(row))
        print(f'{name:38s} {median:8.3f} {float(np.percentile(row, 99)):8.3f} '
              f'{median / reference:7.2f}')
    bench_margins(args.margin_rounds)
    rejected = HopGoal(np.array([0.27, 0.0]))  # beyond the reach from 0.2 m/s backward

    def reject():
        try:
            plan_hop(backward, rejected)
        except InfeasibleGoal:
            return
        raise AssertionError('the goal was expected to be out of reach')
    times = _time_calls(reject, max(20, args.n // 20))
    print(f'\nrejection of a goal out of reach, with the nearest reachable landing point '
          f'(0.27 m ahead from 0.2 m/s backward), {times.size} runs: median '
          f'{float(np.median(times)):.1f} ms, max {float(np.max(times)):.1f} ms')
    plan = plan_hop(start, goal)
    t_grid = np.random.default_rng(0).uniform(0.0, 0.55, 20000)
    index = iter(range(10 ** 9))

    def one_sample():
        plan.sample(float(t_grid[next(index) % t_grid.size]))
    times = _time_calls(one_sample, 20000) * 1e3
    print(f'\nHopPlan.sample(t), 20000 random t in [0, 0.55] s: median '
          f'{float(np.median(times)):.1f} us, p99 {float(np.percentile(times, 99)):.1f} us')


if __name__ == '__main__':
    main()
