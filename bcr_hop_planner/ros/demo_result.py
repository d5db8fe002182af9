"""The demo's result: the recorded bag read back into the per-hop table, the summary, plots.

:func:`analyse_demo` is the last step of :func:`bcr_hop_planner.ros.demo.run_demo`, after the
node has stopped; it reads only the bag (no ROS).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence, TextIO

from bcr_hop_planner.bags.bag import read_bag


@dataclass(frozen=True)
class DemoResult:
    """Where the demo wrote its results, and what it measured.

    Attributes:
        out_dir: The output folder.
        bag: The bag folder.
        table: The per-hop table (text).
        plots: PNG files written.
        ticks: Ticks recorded.
        sim_time_s: Sim time covered [s].
        wall_time_s: Wall time of the lockstep loop [s].
        tick_wall_ms_p50: Median wall time of one lockstep step (clock -> outputs) [ms].
        tick_wall_ms_p99: 99th percentile of it [ms].
        hops_completed: Hops the node reported completed.
        goals_rejected: Goals the node rejected.
        node_pid: Process id the node had (it has been stopped).
        node_exit_code: Exit code of the node.
        rows: The table's rows (:class:`bcr_hop_planner.bags.analysis.HopRow`).
        check: The whole-body check of the bag
            (:class:`bcr_hop_planner.bags.check.CheckReport`; also ``check.json``).
    """

    out_dir: Path
    bag: Path
    table: str
    plots: tuple[Path, ...]
    ticks: int
    sim_time_s: float
    wall_time_s: float
    tick_wall_ms_p50: float
    tick_wall_ms_p99: float
    hops_completed: int
    goals_rejected: int
    node_pid: int
    node_exit_code: int
    rows: tuple = ()
    check: Any = None



def analyse_demo(out_dir: Path, bag_path: Path, clock_step_ticks: int, plots: bool,
                 state: Mapping[str, Any], wall: float, tick_wall_s: Sequence[float],
                 stream: TextIO, pid: int, code: int) -> DemoResult:
    """Read the demo's bag back: write the per-hop table (and the plots) and print them.

    Args:
        out_dir: The output folder (``table.txt`` and the plots go there).
        bag_path: The recorded bag.
        clock_step_ticks: Ticks per ``/clock`` step of the lockstep (for the summary).
        plots: Also write the PNG plots.
        state: What the lockstep loop counted (``ticks``, ``sim_s``, ``loop_s``,
            ``hops_done``, ``rejected``).
        wall: Wall time of the run, node start included [s].
        tick_wall_s: Wall time of each lockstep step (clock -> outputs) [s].
        stream: Where the table and the summary are printed.
        pid: Process id the node had.
        code: Exit code of the node.

    Returns:
        The demo's result.
    """
    import numpy as np

    from bcr_hop_planner.bags import analysis, figures
    from bcr_hop_planner.bags.check_report import format_demo_check
    from bcr_hop_planner.robot.model import default_robot, load_robot

    bag = read_bag(bag_path)
    values = analysis.recorded_parameters(bag)
    urdf = str(values.get('urdf_path', '') or '')
    robot = load_robot(urdf_path=urdf) if urdf else default_robot()
    series = analysis.series_from_bag(bag, robot)
    diagnostics = analysis.diagnostics_by_stamp(bag)
    rows = analysis.hop_rows(series, diagnostics)
    table = analysis.format_hop_table(rows)
    rejections = []
    for stamp in sorted(diagnostics):
        text = diagnostics[stamp].get('last_rejection', '')
        if text and text not in rejections:
            rejections.append(text)
    if rejections:
        table += '\n' + '\n'.join(f'rejected goal: {text}' for text in rejections)
    walls = np.array(tick_wall_s) * 1e3
    p50 = float(np.percentile(walls, 50)) if walls.size else float('nan')
    p99 = float(np.percentile(walls, 99)) if walls.size else float('nan')
    loop_s = float(state['loop_s'])
    summary = (f'{state["ticks"]} ticks at {values.get("control_rate_hz")} Hz: '
               f'{state["sim_s"]:.3f} s of sim time in a {loop_s:.1f} s lockstep loop '
               f'({state["sim_s"] / loop_s:.2f}x real time; {wall:.1f} s with the node start; '
               f'step of {clock_step_ticks} ticks, clock->outputs p50 '
               f'{p50:.2f} ms, p99 {p99:.2f} ms); '
               f'{state["hops_done"]} hops completed, {state["rejected"]} goals rejected')
    check = _check(bag, robot, out_dir, plots)
    table += '\n\n' + format_demo_check(check.to_dict())
    written: list[Path] = []
    if plots:
        written = figures.write_plots(series, out_dir)
        written.append(out_dir / 'demo_check.png')
    (out_dir / 'table.txt').write_text(table + '\n\n' + summary + '\n', 'utf8')
    stream.write('\n' + table + '\n\n' + summary + '\n')
    stream.write(f'\n[demo] everything is in {out_dir.resolve()}:\n'
                 f'  bag      {bag_path.resolve()}  (rosbag2, MCAP)\n'
                 f'  table    {(out_dir / "table.txt").resolve()}\n'
                 f'  check    {(out_dir / "check.json").resolve()}  (bcr-hop check --json)\n'
                 f'  node log {(out_dir / "node.log").resolve()}\n')
    for path in written:
        stream.write(f'  plot     {path.resolve()}\n')
    stream.flush()
    return DemoResult(out_dir, bag_path, table, tuple(written), int(state['ticks']),
                      float(state['sim_s']), wall, p50, p99, int(state['hops_done']),
                      int(state['rejected']), pid, code, tuple(rows), check)


def _check(bag: Any, robot: Any, out_dir: Path, plot: bool) -> Any:
    """``bcr-hop check`` of the demo's bag: write check.json (and demo_check.png)."""
    import json

    from bcr_hop_planner.bags import figures
    from bcr_hop_planner.bags.check import check_motion, CheckThresholds, motion_from_bag
    from bcr_hop_planner.bags.check import tick_quantities

    motion = motion_from_bag(bag, robot)
    thresholds = CheckThresholds()
    ticks = tick_quantities(robot, motion, thresholds)
    report = check_motion(robot, motion, thresholds, ticks=ticks)
    (out_dir / 'check.json').write_text(json.dumps(report.to_dict(), indent=1) + '\n', 'utf8')
    if plot:
        figures.plot_check(ticks, motion, robot, thresholds, out_dir / 'demo_check.png')
    return report
