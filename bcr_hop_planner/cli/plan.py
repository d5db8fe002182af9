"""``bcr-hop plan``: plan the paper's example (or a given goal) in both modes, print the numbers.

Modes: ``paper`` (the literal quartic vertical profile and the closed-form relaxation of
eq. 20, as in Sec. IV) and ``default`` (the no-pull vertical profile and the QP that keeps the
ZMP inside the feet). Both get the landing correction; the table and the JSON report the end
error of the plan, after interference absorption (RKG) and after the correction.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Optional

import numpy as np

HELP = ("plan the paper's example hop (or --goal-x/--goal-y/--goal-yaw) in paper and default "
        'mode; print the table (or --json), optionally write the Fig. 6-style PNG')

MODES = ('paper', 'default')

# JSON key -> (PlanReport field, x-axis component?) ; x axis as the paper measures it
_KEYS = {
    'xZ0': ('xZ0', True), 'xZT': ('xZT', True), 'xT': ('xT', True), 'vT': ('vT', True),
    'x1': ('x1', True), 'v1': ('v1', True),
    'end_error_plan': ('end_error_plan', True), 'end_error_rkg': ('end_error_rkg', True),
    'end_error_corrected': ('end_error_corrected', True),
    'min_fz_margin': ('min_fz_margin', False), 'min_zmp_margin': ('min_zmp_margin', False),
    'min_fz_away': ('min_fz_away', False),
    'end_velocity_error_corrected': ('end_velocity_error_corrected', True),
    'xZ0_executed': ('xZ0_executed', True), 'xZT_executed': ('xZT_executed', True),
    'w0': ('w0', False), 'wT': ('wT', False),
}
_UNITS = {'vT': 'm/s', 'v1': 'm/s', 'min_fz_margin': 'm/s^2', 'min_fz_away': 'm/s^2',
          'end_velocity_error_corrected': 'm/s', 'w0': '1/s', 'wT': '1/s'}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the plan command's options."""
    parser.add_argument('--example', choices=('paper',), default='paper',
                        help='the scenario (Sec. IV of the paper; default)')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object {mode: {key: value}} (SI units)')
    parser.add_argument('--figure', metavar='PATH', default=None,
                        help='write a Fig. 6 (A)-(C)-style PNG of both modes')
    parser.add_argument('--wholebody', action='store_true',
                        help='also run the weighted IK on the shipped robot at every tick of '
                             'the default-mode plan and check it by whole-body inverse dynamics '
                             '(JSON: under a "wholebody" key)')
    parser.add_argument('--wholebody-figure', metavar='PATH', default='fig6_de.png',
                        help='with --wholebody: where to write the Fig. 6 (D)-(E)-style PNG '
                             '(default: %(default)s)')
    parser.add_argument('--dt', type=float, default=0.002,
                        help='with --wholebody: IK tick period [s] (default: %(default)s)')
    parser.add_argument('--goal-x', type=float, default=None,
                        help='landing midpoint x [m] (default: the example, 0.05)')
    parser.add_argument('--goal-y', type=float, default=None,
                        help='landing midpoint y [m] (default 0)')
    parser.add_argument('--goal-yaw', type=float, default=None,
                        help='landing yaw [rad] (default 0)')


def mode_params(mode: str):
    """Return the HopParams of a mode (the paper's Sec. IV numbers are the defaults)."""
    from bcr_hop_planner.planning.config import HopParams

    if mode == 'paper':
        return HopParams(vertical_mode='paper', zmp_mode='closed_form')
    return HopParams()


def example_inputs(goal_x: Optional[float] = None, goal_y: Optional[float] = None,
                   goal_yaw: Optional[float] = None):
    """Return (start, goal) of the example, with optional overrides of the goal."""
    from bcr_hop_planner.planning.config import HopGoal, standing_start

    x = 0.05 if goal_x is None else goal_x
    y = 0.0 if goal_y is None else goal_y
    yaw = 0.0 if goal_yaw is None else goal_yaw
    return standing_start(), HopGoal(np.array([x, y]), yaw=yaw)


def plan_example_report(goal_x: Optional[float] = None, goal_y: Optional[float] = None,
                        goal_yaw: Optional[float] = None, plans: Optional[dict] = None) -> dict:
    """Plan the example in both modes; return {mode: {key: value}} (the ``--json`` object).

    Args:
        goal_x: Landing midpoint x override [m].
        goal_y: Landing midpoint y override [m].
        goal_yaw: Landing yaw override [rad].
        plans: If given, filled with {mode: HopPlan} (for the figure, or --wholebody).

    Returns:
        One entry per mode; a mode that cannot be planned maps to
        ``{'error': message, 'condition': ..., 'amount': ...}``.
    """
    from bcr_hop_planner.exceptions import InfeasibleGoal
    from bcr_hop_planner.planning.planner import plan_hop

    start, goal = example_inputs(goal_x, goal_y, goal_yaw)
    out: dict = {}
    for mode in MODES:
        try:
            plan = plan_hop(start, goal, mode_params(mode))
        except InfeasibleGoal as exn:
            amount = exn.amount if math.isfinite(exn.amount) else None
            out[mode] = {'error': str(exn), 'condition': exn.condition, 'amount': amount}
            continue
        if plans is not None:
            plans[mode] = plan
        report = plan.report
        entry = {}
        for key, (name, x_axis) in _KEYS.items():
            value = getattr(report, name)
            entry[key] = float(value[0] if x_axis else value)
        entry['used_qp'] = bool(report.used_qp)
        out[mode] = entry
    return out


def format_table(report: dict) -> str:
    """Return the human-readable table of :func:`plan_example_report` (one column per mode)."""
    lines = [f'{"quantity (x axis)":30s} {"unit":6s}' + ''.join(f'{m:>14s}' for m in report)]
    for key in _KEYS:
        row = f'{key:30s} {_UNITS.get(key, "m"):6s}'
        for mode in report:
            value = report[mode].get(key)
            if value is not None and abs(value) < 5e-7:
                value = 0.0  # no '-0.000000'
            row += f'{value:14.6f}' if value is not None else f'{"-":>14s}'
        lines.append(row)
    for mode, entry in report.items():
        if 'error' in entry:
            lines.append(f'{mode}: infeasible: {entry["error"]}')
    return '\n'.join(lines)


def write_figure(plans: dict, path: str) -> None:
    """Write the Fig. 6 (A)-(C)-style PNG: x of COM/ZMP/feet, z of COM/feet, z''."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.5, 9.0), sharex=True)
    styles = {'default': '-', 'paper': '--'}
    for mode, plan in plans.items():
        t = np.linspace(0.0, plan.duration, 501)
        samples = [plan.sample(float(v)) for v in t]
        com = np.array([s.com_position_in_world for s in samples])
        acc = np.array([s.com_acceleration_in_world for s in samples])
        zmp = np.array([s.zmp_in_world[0] if s.zmp_in_world is not None else np.nan
                        for s in samples])
        left = np.array([s.transform_left_sole_to_world[:3, 3] for s in samples])
        ls = styles.get(mode, '-')
        axes[0].plot(t, com[:, 0], 'C0' + ls, label=f'COM ({mode})')
        axes[0].plot(t, zmp, 'C3' + ls, label=f'ZMP ({mode})')
        axes[1].plot(t, com[:, 2], 'C0' + ls, label=f'COM ({mode})')
        axes[2].plot(t, acc[:, 2] + plan.params.gravity, 'C2' + ls, label=f"z'' + g ({mode})")
        if mode == 'default':
            axes[0].plot(t, left[:, 0], 'k:', label='feet')
            axes[1].plot(t, left[:, 2], 'k:', label='feet')
    plan = next(iter(plans.values()))
    for ax in axes:
        for edge in (plan.params.T1, plan.params.T2):
            ax.axvline(edge, color='0.7', lw=0.8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc='best')
    axes[2].axhline(0.0, color='r', lw=0.8)
    axes[0].set_ylabel('(A) x [m]')
    axes[1].set_ylabel('(B) z [m]')
    axes[2].set_ylabel("(C) z'' + g [m/s^2]")
    axes[2].set_xlabel('t [s]')
    fig.suptitle('BCR hop, paper example (solid: default mode, dashed: paper mode)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Plan, print; 0 if every mode could be planned, 1 otherwise."""
    plans: dict = {}
    report = plan_example_report(args.goal_x, args.goal_y, args.goal_yaw, plans=plans)
    wholebody = None
    if args.wholebody:
        wholebody = wholebody_report(plans, args.dt, args.wholebody_figure)
        report['wholebody'] = wholebody
    if args.json:
        print(json.dumps(report, indent=2, sort_keys=False))
    else:
        print(format_table({m: e for m, e in report.items() if m in MODES}))
        if wholebody is not None:
            from bcr_hop_planner.robot.wholebody import summaries_table

            print(f'\nwhole-body check of the {wholebody["mode"]} plan on the shipped robot '
                  f'(IK every {args.dt * 1e3:g} ms, inverse dynamics):')
            print(summaries_table({k: v for k, v in wholebody.items() if k != 'mode'}))
            print(f'figure written to {args.wholebody_figure}')
    if args.figure:
        write_figure(plans, args.figure)
        if not args.json:
            print(f'figure written to {args.figure}')
    return 0 if all('error' not in report[mode] for mode in MODES) else 1


def wholebody_report(plans: dict, dt: float, figure_path: Optional[str]) -> dict:
    """Track the default-mode plan with the IK and check it by whole-body inverse dynamics.

    Args:
        plans: {mode: HopPlan} from :func:`plan_example_report`.
        dt: IK tick period [s].
        figure_path: Where to write the Fig. 6 (D)-(E)-style PNG, or None.

    Returns:
        :func:`bcr_hop_planner.robot.wholebody.wholebody_summary` of the plan, plus ``mode``.

    Raises:
        InfeasibleGoal: The default mode could not be planned, so there is nothing to track.
    """
    from bcr_hop_planner.exceptions import InfeasibleGoal
    from bcr_hop_planner.robot.wholebody import (
        track_plan, wholebody_summary, write_wholebody_figure,
    )

    mode = 'default'
    if mode not in plans:
        raise InfeasibleGoal(f'--wholebody needs the {mode} plan, which is infeasible')
    trace = track_plan(plans[mode], dt=dt)
    summary = {'mode': mode, **wholebody_summary(trace)}
    if figure_path:
        write_wholebody_figure(trace, figure_path)
    return summary
