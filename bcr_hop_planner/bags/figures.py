"""PNG figures of a bag's time series (:class:`bcr_hop_planner.bags.analysis.Series`).

Plots use matplotlib's Agg canvas through :class:`matplotlib.figure.Figure` (no pyplot state,
no display needed).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from bcr_hop_planner.bags.analysis import hop_spans, Series, sole_corners


def _figure(rows: int, cols: int = 1, height: float = 3.0):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    figure = Figure(figsize=(9.0, height * rows), dpi=100, layout='constrained')
    FigureCanvasAgg(figure)
    axes = figure.subplots(rows, cols, squeeze=False)
    return figure, axes


def _shade_flight(axis, series: Series) -> None:
    flight = series.in_flight
    k, n = 0, flight.size
    first = True
    while k < n:
        if flight[k]:
            start = k
            while k < n and flight[k]:
                k += 1
            axis.axvspan(series.t[start], series.t[k - 1], color='0.9',
                         label='flight' if first else None)
            first = False
        else:
            k += 1


def plot_horizontal(series: Series, path: Path) -> Path:
    """COM, ZMP and feet along x and y against time."""
    figure, axes = _figure(2, height=3.2)
    for row, (axis_index, label) in enumerate(((0, 'x'), (1, 'y'))):
        axis = axes[row, 0]
        _shade_flight(axis, series)
        axis.plot(series.t, series.com_reference[:, axis_index], label='COM (plan)', lw=1.6)
        if series.com_fk is not None:
            axis.plot(series.t, series.com_fk[:, axis_index], '--', label='COM (IK)', lw=1.0)
        axis.plot(series.t, series.zmp_reference[:, axis_index], label='ZMP (plan)', lw=1.2)
        if series.left_sole is not None:
            axis.plot(series.t, series.left_sole[:, axis_index], label='left sole', lw=1.0)
            axis.plot(series.t, series.right_sole[:, axis_index], label='right sole', lw=1.0)
        axis.set_ylabel(f'{label} [m]')
        axis.grid(True, alpha=0.3)
    axes[0, 0].legend(loc='best', fontsize=8, ncol=3)
    axes[1, 0].set_xlabel('time [s]')
    axes[0, 0].set_title('COM, ZMP and feet along x and y')
    figure.savefig(path)
    return path


def plot_com_height(series: Series, path: Path) -> Path:
    """COM height (and sole heights) against time."""
    figure, axes = _figure(1, height=3.5)
    axis = axes[0, 0]
    _shade_flight(axis, series)
    axis.plot(series.t, series.com_reference[:, 2], label='COM z (plan)', lw=1.6)
    if series.com_fk is not None:
        axis.plot(series.t, series.com_fk[:, 2], '--', label='COM z (IK)', lw=1.0)
    axis.set_ylabel('COM height [m]')
    if series.left_sole is not None:
        twin = axis.twinx()
        twin.plot(series.t, series.left_sole[:, 2] * 1e3, color='tab:green', lw=0.8,
                  label='left sole z')
        twin.plot(series.t, series.right_sole[:, 2] * 1e3, color='tab:red', lw=0.8, ls=':',
                  label='right sole z')
        twin.set_ylabel('sole height [mm]')
        twin.legend(loc='upper right', fontsize=8)
    axis.legend(loc='upper left', fontsize=8)
    axis.set_xlabel('time [s]')
    axis.grid(True, alpha=0.3)
    axis.set_title('COM height')
    figure.savefig(path)
    return path


def vertical_acceleration(series: Series) -> np.ndarray:
    """Second central difference of the planned COM height [m/s^2] (NaN at the ends)."""
    z = series.com_reference[:, 2]
    acc = np.full(z.shape, np.nan)
    if z.size >= 3:
        dt = np.diff(series.t)
        acc[1:-1] = 2.0 * ((z[2:] - z[1:-1]) / dt[1:] - (z[1:-1] - z[:-2]) / dt[:-1]) / (
            dt[1:] + dt[:-1])
    return acc


def _time_plot(series: Series, path: Path, draw, ylabel: str, title: str) -> Path:
    """One axis against time, flight shaded: ``draw(axis)`` adds the curves."""
    figure, axes = _figure(1, height=3.5)
    axis = axes[0, 0]
    _shade_flight(axis, series)
    draw(axis)
    axis.set_ylabel(ylabel)
    axis.set_xlabel('time [s]')
    axis.grid(True, alpha=0.3)
    axis.legend(loc='best', fontsize=8)
    axis.set_title(title)
    figure.savefig(path)
    return path


def plot_vertical_acceleration(series: Series, path: Path) -> Path:
    """Vertical COM acceleration (finite differences of the plan) against time, with -g."""
    def draw(axis) -> None:
        axis.plot(series.t, vertical_acceleration(series), label="z'' (plan, finite diff.)",
                  lw=1.2)
        axis.axhline(-series.params.gravity, color='k', ls='--', lw=0.8, label='-g')
    return _time_plot(series, path, draw, "z'' [m/s^2]",
                      "Vertical COM acceleration (z'' + g >= 0: the feet never pull)")


def plot_trunk_pitch(series: Series, path: Path) -> Path:
    """Trunk pitch against time."""
    def draw(axis) -> None:
        axis.plot(series.t, np.degrees(series.trunk_pitch), lw=1.2, label='trunk pitch')
    return _time_plot(series, path, draw, 'pitch [deg]', 'Trunk pitch (IK)')


def _top_view_paths(axis, series: Series, title: str) -> None:
    """The planned ZMP and COM paths in the x-y plane, equal axes, labels and title."""
    axis.plot(series.zmp_reference[:, 0], series.zmp_reference[:, 1], '.', ms=1.5,
              color='tab:orange', label='ZMP (plan)')
    axis.plot(series.com_reference[:, 0], series.com_reference[:, 1], lw=1.2,
              color='tab:blue', label='COM (plan)')
    axis.set_aspect('equal', adjustable='datalim')
    axis.autoscale_view()
    axis.set_xlabel('x [m]')
    axis.set_ylabel('y [m]')
    axis.grid(True, alpha=0.3)
    axis.legend(loc='best', fontsize=8)
    axis.set_title(title)


def plot_top_view(series: Series, path: Path) -> Path:
    """Top view: footprints at each landing (FK), goal footprints, ZMP and COM paths."""
    from matplotlib.patches import Polygon
    figure, axes = _figure(1, height=6.0)
    axis = axes[0, 0]
    first = True
    for goal in series.goals:
        c, s = math.cos(goal.yaw), math.sin(goal.yaw)
        for side in (1.0, -1.0):
            centre = np.array([goal.x - s * side * series.feet.half_separation,
                               goal.y + c * side * series.feet.half_separation])
            axis.add_patch(Polygon(sole_corners(centre, goal.yaw, series.feet), closed=True,
                                   fill=False, ls='--', ec='0.5',
                                   label='goal footprint' if first else None))
            first = False
    if series.left_sole is not None:
        ticks = [0] + [span.landing for span in hop_spans(series)]
        first = True
        for k in ticks:
            if k >= series.t.size:
                continue
            for sole, yaw, colour in ((series.left_sole, series.left_sole_yaw, 'tab:green'),
                                      (series.right_sole, series.right_sole_yaw, 'tab:red')):
                axis.add_patch(Polygon(sole_corners(sole[k], yaw[k], series.feet), closed=True,
                                       alpha=0.25, fc=colour, ec=colour,
                                       label='sole (IK) at landing' if first else None))
                first = False
    _top_view_paths(axis, series, 'Top view: footprints and ZMP path')
    figure.savefig(path)
    return path


def plot_overview(series: Series, path: Path) -> Path:
    """One figure for a README: x and y against time, COM height, and the top view."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon
    figure = Figure(figsize=(13.0, 7.5), dpi=100, layout='constrained')
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(3, 2, width_ratios=(1.6, 1.0))
    for row, (index, label) in enumerate(((0, 'x'), (1, 'y'))):
        axis = figure.add_subplot(grid[row, 0])
        _shade_flight(axis, series)
        axis.plot(series.t, series.com_reference[:, index], label='COM (plan)', lw=1.6)
        axis.plot(series.t, series.zmp_reference[:, index], label='ZMP (plan)', lw=1.1)
        if series.left_sole is not None:
            axis.plot(series.t, series.left_sole[:, index], label='left sole (IK)', lw=1.0)
            axis.plot(series.t, series.right_sole[:, index], label='right sole (IK)', lw=1.0)
        axis.set_ylabel(f'{label} [m]')
        axis.grid(True, alpha=0.3)
        if row == 0:
            axis.legend(loc='best', fontsize=7, ncol=5)
            axis.set_title('COM, ZMP and soles')
    axis = figure.add_subplot(grid[2, 0])
    _shade_flight(axis, series)
    axis.plot(series.t, series.com_reference[:, 2], lw=1.6, label='COM z (plan)')
    if series.com_fk is not None:
        axis.plot(series.t, series.com_fk[:, 2], '--', lw=1.0, label='COM z (IK)')
    axis.set_ylabel('COM z [m]')
    axis.set_xlabel('time [s]')
    axis.grid(True, alpha=0.3)
    axis.legend(loc='best', fontsize=7)
    top = figure.add_subplot(grid[:, 1])
    if series.left_sole is not None:
        for k in [0] + [span.landing for span in hop_spans(series)]:
            if k >= series.t.size:
                continue
            for sole, yaw, colour in ((series.left_sole, series.left_sole_yaw, 'tab:green'),
                                      (series.right_sole, series.right_sole_yaw, 'tab:red')):
                top.add_patch(Polygon(sole_corners(sole[k], yaw[k], series.feet), closed=True,
                                      alpha=0.2, fc=colour, ec=colour))
    _top_view_paths(top, series, 'Top view: footprints at each landing, ZMP path')
    figure.savefig(path)
    return path


def write_plots(series: Series, out_dir: Path | str, prefix: str = 'demo_') -> list[Path]:
    """Write every plot as PNG into ``out_dir`` (created) and return the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [
        plot_horizontal(series, out_dir / f'{prefix}com_zmp_feet_xy.png'),
        plot_com_height(series, out_dir / f'{prefix}com_height.png'),
        plot_vertical_acceleration(series, out_dir / f'{prefix}vertical_acceleration.png'),
        plot_trunk_pitch(series, out_dir / f'{prefix}trunk_pitch.png'),
        plot_top_view(series, out_dir / f'{prefix}top_view.png'),
        plot_overview(series, out_dir / f'{prefix}overview.png'),
    ]


def plot_check(ticks, motion, robot, thresholds, path: Path) -> Path:
    """The whole-body check of a published motion against time (see :mod:`bags.check`).

    Four panels: the inverse-dynamics ZMP's signed margin inside the soles' polygon; the
    required vertical force over m g (support) and the residual |F| / m g (flight); the
    largest |joint acceleration|; the largest |torque| / URDF effort. Each with its threshold.

    Args:
        ticks: :class:`bcr_hop_planner.bags.check.TickQuantities` of the motion.
        motion: The :class:`bcr_hop_planner.bags.check.RecordedMotion`.
        robot: The robot (mass, effort limits).
        thresholds: The :class:`bcr_hop_planner.bags.check.CheckThresholds` drawn.
        path: PNG to write.
    """
    figure, axes = _figure(4, height=2.4)
    t = ticks.t
    inside = ticks.evaluated & ticks.support & ~ticks.exempt
    margin = np.where(inside & np.isfinite(ticks.zmp_margin), ticks.zmp_margin * 1e3, np.nan)
    weight = robot.mass * motion.gravity
    axis = axes[0, 0]
    axis.plot(t, margin, lw=1.0, label='ZMP margin in the soles (support)')
    axis.axhline(-thresholds.zmp_polygon_tolerance_m * 1e3, color='r', lw=0.8,
                 label='tolerance')
    axis.set_ylabel('[mm]')
    axis = axes[1, 0]
    fz = np.where(ticks.support, ticks.force_in_world[:, 2] / weight, np.nan)
    residual = np.where(~ticks.support, np.linalg.norm(ticks.force_in_world, axis=1) / weight,
                        np.nan)
    axis.plot(t, fz, lw=1.0, label='Fz / m g (support)')
    axis.plot(t, residual, lw=1.0, label='|F| / m g (flight)')
    axis.axhline(0.0, color='k', lw=0.6)
    axis.axhline(thresholds.flight_force_ratio_max, color='r', lw=0.8, label='flight limit')
    axis.set_ylabel('[-]')
    axis = axes[2, 0]
    axis.semilogy(t, np.maximum(np.abs(ticks.joint_acceleration).max(axis=1), 1e-3), lw=1.0,
                  label='max |joint acceleration|')
    axis.axhline(thresholds.joint_acceleration_p99_max, color='orange', lw=0.8,
                 label='p99 limit')
    axis.axhline(thresholds.joint_acceleration_max, color='r', lw=0.8, label='max limit')
    axis.set_ylabel('[rad/s^2]')
    axis = axes[3, 0]
    ratio = np.abs(ticks.joint_torque) / np.asarray(robot.joint_effort_limit)
    axis.plot(t[1:-1], ratio[1:-1].max(axis=1), lw=1.0, label='max |torque| / effort')
    axis.axhline(thresholds.effort_ratio_max, color='r', lw=0.8, label='limit')
    axis.set_ylabel('[-]')
    axis.set_xlabel('time [s]')
    for row in range(4):
        axes[row, 0].grid(True, alpha=0.3)
        axes[row, 0].legend(loc='best', fontsize=7)
    axes[0, 0].set_title('Whole-body check of the published motion (bcr-hop check)')
    figure.savefig(path)
    return path
