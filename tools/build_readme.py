"""Write the README's "Measured" table from the commands that measure it.

README.md is hand-written except for the rows between ``<!-- measured:begin -->`` and
``<!-- measured:end -->``: this script runs the commands each row names and writes their
numbers at the README's precision. Every source is required: a missing marker, file or key
is an error, never a skipped row.

    python tools/build_readme.py            # re-run the cheap commands, rewrite the rows
    python tools/build_readme.py --sim      # also re-run `bcr-hop sim --push --json` and
                                            # `bcr-hop sim --hops 100 --json` (ROS node in the
                                            # loop) into docs/data/sim_push.json and
                                            # docs/data/sim_hops100.json first
    python tools/build_readme.py --check    # exit 1 if README.md differs (test/test_readme.py)

The cheap commands (a few seconds together): ``bcr-hop plan --example paper --json``, the same
with ``--wholebody``, ``bcr-hop replay`` of the golden bag, the golden run's table (what
``bcr-hop plot test/data/golden/demo_bag`` prints) and ``bcr-hop sim --push --no-ros --json``.
The ROS-in-the-loop simulation is read from docs/data/sim_push.json; regenerate it with
``--sim`` after a change of the planner, the IK or the node.
"""

from __future__ import annotations

import argparse
import difflib
import json
import os
import re
import subprocess
import sys
import tempfile
from typing import Any

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
README = os.path.join(ROOT, 'README.md')
SIM_JSON = os.path.join(ROOT, 'docs', 'data', 'sim_push.json')
LONG_JSON = os.path.join(ROOT, 'docs', 'data', 'sim_hops100.json')
GOLDEN_BAG = os.path.join('test', 'data', 'golden', 'demo_bag')
BEGIN = '<!-- measured:begin -->'
END = '<!-- measured:end -->'
HEADER = ('| what | measured | goal or reference | command |\n'
          '|---|---|---|---|')


class BuildError(RuntimeError):
    """A source of the table is missing or a command failed."""


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # never leave this host
    env.setdefault('ROS_DOMAIN_ID', '42')
    env.setdefault('MUJOCO_GL', 'egl')
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return env


def run_command(args: list[str], allow_exit: tuple[int, ...] = (0,)) -> str:
    """Run ``bcr-hop ARGS`` (this interpreter, this repository) and return its stdout."""
    command = [sys.executable, '-c', 'import sys; from bcr_hop_planner.cli.main import main; '
               'sys.exit(main())', *args]
    result = subprocess.run(command, cwd=ROOT, env=_environment(), capture_output=True,
                            text=True, timeout=600)
    if result.returncode not in allow_exit:
        raise BuildError(f'bcr-hop {" ".join(args)} exited {result.returncode}: '
                         f'{result.stderr[-2000:]}')
    return result.stdout


def _key(mapping: dict[str, Any], key: str, where: str) -> Any:
    if key not in mapping:
        raise BuildError(f'{where} has no key {key!r} (keys: {sorted(mapping)})')
    return mapping[key]


def _mm(value: float, digits: int = 1) -> str:
    return f'{1e3 * value:.{digits}f} mm'


def plan_rows() -> list[str]:
    """Rows from ``bcr-hop plan --example paper --json`` and its ``--wholebody`` check."""
    report = json.loads(run_command(['plan', '--example', 'paper', '--json']))
    paper = _key(report, 'paper', 'plan --json')
    default = _key(report, 'default', 'plan --json')
    command = '`bcr-hop plan --example paper --json`'
    corrected = abs(_key(default, 'end_error_corrected', 'default'))
    corrected_text = '< 1e-9 m' if corrected < 1e-9 else f'{corrected:.1e} m'
    rows = [
        f'| paper example (Sec. IV), `paper` mode: COM x end error after Runge-Kutta-Gill '
        f'| {_mm(abs(_key(paper, "end_error_rkg", "paper")))} | the paper: "within 8 mm" '
        f'| {command} |',
        f'| same, `default` mode: end error after RKG / after the landing correction '
        f'| {_mm(abs(_key(default, "end_error_rkg", "default")), 2)} / {corrected_text} '
        f'| <= 2 mm (`hop.end_tolerance`) | {command} |',
        f"| min of z'' + g over both support phases, `paper` / `default` "
        f'| {_key(paper, "min_fz_margin", "paper"):.1f} / '
        f'{_key(default, "min_fz_margin", "default"):.1f} m/s^2 (default: '
        f'{_key(default, "min_fz_away", "default"):.1f} away from lift-off and landing) '
        f'| >= 0: the feet never pull | {command} |',
        f'| min distance of the planned ZMP inside the support polygon, `paper` / `default` '
        f'| {_mm(_key(paper, "min_zmp_margin", "paper"))} / '
        f'{_mm(_key(default, "min_zmp_margin", "default"))} '
        f'| >= 5 mm (`hop.zmp_margin`) | {command} |',
    ]
    with tempfile.TemporaryDirectory() as folder:
        report = json.loads(run_command(
            ['plan', '--example', 'paper', '--json', '--wholebody',
             '--wholebody-figure', os.path.join(folder, 'fig6_de.png')]))
    body = _key(report, 'wholebody', 'plan --wholebody --json')
    rows.append(
        f'| whole-body check of the `default` plan (weighted IK every 2 ms, inverse dynamics): '
        f'COM tracking / stance-sole drift / ZMP error max, rms / flight angular momentum '
        f'| {_key(body, "com_tracking_error_max", "wholebody"):.1e} m / '
        f'{_key(body, "stance_foot_drift_max", "wholebody"):.1e} m / '
        f'{_mm(_key(body, "zmp_error_max", "wholebody"))}, '
        f'{_mm(_key(body, "zmp_error_rms", "wholebody"))} / '
        f'{_key(body, "flight_angular_momentum_max", "wholebody"):.4f} kg m^2/s '
        f'| the paper: ZMP error near lift-off and landing | '
        f'`bcr-hop plan --example paper --json --wholebody` |')
    return rows


def demo_row() -> str:
    """The golden run's table, as ``bcr-hop plot test/data/golden/demo_bag`` prints it."""
    from bcr_hop_planner.bags import analysis as plots
    from bcr_hop_planner.bags.bag import read_bag
    from bcr_hop_planner.robot.model import default_robot
    bag = read_bag(os.path.join(ROOT, GOLDEN_BAG))
    series = plots.series_from_bag(bag, default_robot())
    rows = plots.hop_rows(series, plots.diagnostics_by_stamp(bag))
    if not rows:
        raise BuildError(f'{GOLDEN_BAG} has no hops')
    com = max(max(row.metrics.landing_com_error_ref, row.metrics.landing_com_error_fk)
              for row in rows)
    zmp = min(row.metrics.min_zmp_margin for row in rows)
    return (f'| golden demo run: {len(rows)} chained hops through `planner_node` at 500 Hz: '
            f'COM error at each hop end (plan and whole-body), min ZMP margin '
            f'| <= {1e3 * com:.3f} mm, >= {_mm(zmp)} | <= 2 mm, >= 5 mm '
            f'| `bcr-hop plot {GOLDEN_BAG}` |')


_REPLAY_ROW = re.compile(r'^(/\S+)\s+(\d+)\s+(\d+)\s+\d+\s+(\S+)')


def replay_row() -> str:
    """Message counts of ``bcr-hop replay`` of the golden bag."""
    out = run_command(['replay', GOLDEN_BAG, '--quiet'], allow_exit=(0, 1))
    ticks = re.search(r': (\d+) ticks,', out)
    topics = [match.groups() for match in map(_REPLAY_ROW.match, out.splitlines()) if match]
    verdict = re.search(r'tolerance (\S+)\): (PASS|FAIL)', out)
    if ticks is None or not topics or verdict is None:
        raise BuildError(f'bcr-hop replay printed no comparison:\n{out}')
    counts = ', '.join(f'`{name}` {actual}/{expected}' for name, expected, actual, _ in topics)
    return (f'| replay of the golden bag into a fresh node: {ticks.group(1)} ticks; '
            f'messages replayed / recorded | {counts}; every field within {verdict.group(1)}: '
            f'{verdict.group(2)} | PASS | `bcr-hop replay {GOLDEN_BAG}` |')


def sim_row(report: dict[str, Any], what: str, command: str) -> str:
    """One row from a ``bcr-hop sim --json`` object."""
    hops = _key(report, 'hops', command)
    if not hops:
        raise BuildError(f'{command} has no hops')
    landing = max(_key(hop, 'landing_error', 'hop') for hop in hops)
    tilt = max(_key(hop, 'max_tilt_deg', 'hop') for hop in hops)
    flights = [_key(hop, 'flight_time_measured', 'hop') for hop in hops]
    planned = max(_key(hop, 'flight_time_planned', 'hop') for hop in hops)
    soles = not any(hop['non_sole_contact'] or hop['fell'] for hop in hops)
    verdict = 'PASS' if _key(report, 'passed', command) else 'FAIL'
    return (f'| MuJoCo, closed loop, {what}: {len(hops)} hops + a 0.1 m/s push '
            f'| {verdict}: landing error <= {_mm(landing)}, tilt <= {tilt:.1f} deg, '
            f'{"only the soles touch the ground" if soles else "FELL or non-sole contact"}, '
            f'measured flight {min(flights):.3f}-{max(flights):.3f} s (planned {planned:.3f}) '
            f'| landing <= 10 mm, tilt < 20 deg | {command} |')


def long_run_row(report: dict[str, Any], command: str) -> str:
    """The row of a long ``bcr-hop sim --hops N --json`` run (the issue-13 thresholds)."""
    hops = _key(report, 'hops', command)
    if not hops:
        raise BuildError(f'{command} has no hops')
    landing = max(_key(hop, 'landing_error', 'hop') for hop in hops)
    tilts = [_key(hop, 'max_tilt_deg', 'hop') for hop in hops]
    bounced = sum(1 for hop in hops if _key(hop, 'bounces', 'hop') > 0)
    saturated = sorted(_key(hop, 'torque_saturated_fraction', 'hop') for hop in hops)
    flights = [_key(hop, 'flight_time_measured', 'hop') / _key(hop, 'flight_time_planned', 'hop')
               - 1.0 for hop in hops]
    verdict = 'PASS' if _key(report, 'passed', command) else 'FAIL'
    return (f'| MuJoCo, the ROS node in the loop: {len(hops)} hops in a row (the demo sequence '
            f'repeated) | {verdict}: landing error <= {_mm(landing)}; tilt <= {max(tilts):.1f} '
            f'deg ({sum(1 for t in tilts if t > 10.0)} hops over 10 deg); {bounced} hops '
            f'bounce; an actuator at its limit in {100 * saturated[len(saturated) // 2]:.0f} % '
            f'(median) to {100 * saturated[-1]:.0f} % of the steps of a hop; measured flight '
            f'{100 * min(flights):+.0f} to {100 * max(flights):+.0f} % of the plan '
            f'| landing <= 5 mm, tilt <= 10 deg, 0 bounces, flight within 3 %, actuators at '
            f'their limit <= 2 % (the goals) | {command} |')


def table(regenerate_sim: bool = False) -> str:
    """Return the measured rows (header included)."""
    if regenerate_sim:
        os.makedirs(os.path.dirname(SIM_JSON), exist_ok=True)
        text = run_command(['sim', '--push', '--json'], allow_exit=(0, 1))
        with open(SIM_JSON, 'w', encoding='utf-8') as stream:
            stream.write(text)
        text = run_command(['sim', '--hops', '100', '--json'], allow_exit=(0, 1))
        with open(LONG_JSON, 'w', encoding='utf-8') as stream:
            stream.write(text)
    if not os.path.isfile(SIM_JSON):
        raise BuildError(f'{SIM_JSON} is missing: run python tools/build_readme.py --sim')
    with open(SIM_JSON, encoding='utf-8') as stream:
        through_node = json.load(stream)
    if not os.path.isfile(LONG_JSON):
        raise BuildError(f'{LONG_JSON} is missing: run python tools/build_readme.py --sim')
    with open(LONG_JSON, encoding='utf-8') as stream:
        long_run = json.load(stream)
    in_process = json.loads(run_command(['sim', '--push', '--no-ros', '--json'],
                                        allow_exit=(0, 1)))
    rows = [HEADER, *plan_rows(), demo_row(), replay_row(),
            sim_row(through_node, 'the ROS node in the loop',
                    '`bcr-hop sim --push --json` (stored: `docs/data/sim_push.json`)'),
            sim_row(in_process, 'planner and IK in-process', '`bcr-hop sim --push --no-ros`'),
            long_run_row(long_run, '`bcr-hop sim --hops 100 --json` (stored: '
                                   '`docs/data/sim_hops100.json`)')]
    return '\n'.join(rows) + '\n'


def splice(readme: str, rows: str) -> str:
    """Return ``readme`` with the text between the markers replaced by ``rows``."""
    if readme.count(BEGIN) != 1 or readme.count(END) != 1 or \
            readme.index(BEGIN) > readme.index(END):
        raise BuildError(f'README.md must hold {BEGIN} ... {END} exactly once')
    head, rest = readme.split(BEGIN)
    _, tail = rest.split(END)
    return f'{head}{BEGIN}\n{rows}{END}{tail}'


def main() -> int:
    """Rewrite the measured rows of README.md, or with --check compare them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true', help='exit 1 if README.md differs')
    parser.add_argument('--sim', action='store_true',
                        help='first re-run the ROS simulation into docs/data/sim_push.json')
    args = parser.parse_args()
    with open(README, encoding='utf-8') as stream:
        readme = stream.read()
    try:
        text = splice(readme, table(regenerate_sim=args.sim))
    except BuildError as error:
        print(f'build_readme: {error}', file=sys.stderr)
        return 2
    if args.check:
        if text == readme:
            return 0
        sys.stdout.writelines(difflib.unified_diff(readme.splitlines(True),
                                                   text.splitlines(True), 'README.md',
                                                   'measured now'))
        print('README.md is stale: run python tools/build_readme.py', file=sys.stderr)
        return 1
    with open(README, 'w', encoding='utf-8') as stream:
        stream.write(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
