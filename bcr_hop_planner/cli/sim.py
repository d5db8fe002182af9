"""``bcr-hop sim``: the shipped robot hops in MuJoCo, every hop planned from the measured state.

By default the ROS planner node runs in this process (its own executor thread, sim-time
lockstep on ``/clock``): the simulator publishes ``/clock`` and its COM estimate on
``com_state``, sends the goals on ``hop_goal`` and tracks the node's ``joint_states``. With
``--no-ros`` the same physics runs with the planner and the IK called directly.

The hops: the demo's six (default), ``--sequence sim``, ``--sequence random --seed N`` (random
hops within reach, :func:`bcr_hop_planner.sim.goals.random_goals`) or ``--goals`` (explicit
landing poses); pushes with ``--push`` (before the last hop) and ``--push-every K``.

Prints the per-hop table (or, with ``--json``, an object with a ``hops`` list in SI units) and
exits 0 when every hop met the acceptance criteria of issue 7, 1 otherwise.

``--params-file`` runs another robot: the node's parameters from that file (e.g.
``config/g1.yaml``; its robot, sole frames and derived values, docs/robots.md), the MuJoCo
model from the same URDF with its meshes, sole boxes on its sole frames, its effort limits and
PD gains scaled to it (:func:`bcr_hop_planner.sim.mujoco_model.scaled_sim_config`);
``--sequence-scale`` multiplies the hops' landing positions.

Robustness (docs/sim.md): ``--servo-gain-scale S`` multiplies every joint's PD gains (kp and kd
together), ``--mujoco-default-contact`` leaves every sole contact parameter at MuJoCo's
default instead of the model's 5 ms contact. Bounces and torque
saturation are reported against their thresholds (``notes``) but do not fail a run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

RANDOM_DEFAULT_HOPS = 10   # hops of --sequence random without --hops
PUSH_SPEED = 0.1           # velocity change of a push [m/s] (world +y)

HELP = ('hop the shipped robot or that of --params-file in MuJoCo (closed loop; ROS node in the '
        'middle unless --no-ros)')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the command-line options."""
    parser.add_argument('--json', action='store_true', help='print the result as JSON')
    which = parser.add_mutually_exclusive_group()
    which.add_argument('--sequence', choices=('demo', 'sim', 'random'), default=None,
                       help="'demo': the six hops of bcr-hop demo (default); 'sim': seven "
                            'hops of --step length (forward, backward, lateral, diagonal, '
                            "turn, turn back, in place); 'random': --hops random hops "
                            '(in place, step, turn, step+turn) drawn from --seed, each '
                            'relative to the previous landing pose')
    which.add_argument('--goals', metavar='"x,y,yaw;..."', default=None,
                       help='explicit landing poses of the feet midpoint in the world '
                            '[m, m, rad] (yaw optional), as bcr-hop demo --sequence')
    parser.add_argument('--hops', type=int, default=0,
                        help='number of hops to run; more than the sequence repeats it from '
                             'where it ended (default: the sequence once; '
                             f'{RANDOM_DEFAULT_HOPS} for --sequence random)')
    parser.add_argument('--seed', type=int, default=None,
                        help='seed of --sequence random (default 0)')
    parser.add_argument('--step', type=float, default=None,
                        help='hop length of --sequence sim [m] (default 0.04); with '
                             '--sequence random the longest step (default 0.04)')
    parser.add_argument('--push', action='store_true',
                        help='push the trunk (--push-speed, world +y) before the last hop')
    parser.add_argument('--push-every', type=int, default=0, metavar='K',
                        help='push the trunk (--push-speed, world +y) before every K-th hop '
                             '(hops K, 2K, ... counted from 1)')
    parser.add_argument('--push-speed', type=float, default=PUSH_SPEED, metavar='V',
                        help='velocity change of a push [m/s], world +y (negative: -y; '
                             f'default {PUSH_SPEED})')
    parser.add_argument('--render', metavar='PATH', default=None,
                        help='write an animated GIF (MUJOCO_GL=egl offscreen) to PATH')
    parser.add_argument('--no-ros', action='store_true',
                        help='call the planner and the IK directly instead of the ROS node')
    parser.add_argument('--timeout', type=float, default=None,
                        help='ROS mode: wall-clock budget for the whole run [s] (default: '
                             '120 s plus 10 s per hop, so that long runs on a loaded machine '
                             'finish: --hops 100 took 2 min for 92 hops at load 4)')
    parser.add_argument('--clock-step', type=int, default=5,
                        help='ROS mode: control ticks per /clock step (1: per-tick lockstep)')
    parser.add_argument('--params-file', metavar='YAML', default=None,
                        help="the node's parameters (a ros2 --params-file, e.g. "
                             'config/g1.yaml): the robot, its frames and hop parameters; the '
                             'simulated robot is built from the same URDF')
    parser.add_argument('--sequence-scale', type=float, default=1.0, metavar='S',
                        help='multiply the landing positions of the hops by S (e.g. the ratio '
                             'of standing COM heights for a larger robot; default 1)')
    parser.add_argument('--no-contact', dest='contact', action='store_false',
                        help='ROS mode: publish no sole wrenches and run the node without '
                             'contact_sensing (the plan timing alone); by default the sim '
                             'publishes the wrenches of the MuJoCo contacts and the node lands '
                             'on the measured touchdown')
    parser.add_argument('--contact', dest='contact', action='store_true',
                        help='the default (kept for scripts): sole wrenches and contact_sensing')
    parser.add_argument('--servo-gain-scale', type=float, default=1.0, metavar='S',
                        help='multiply the PD gains of every joint (kp and kd together) by S, '
                             'in [0.1, 10] (default 1): a softer or stiffer servo than the '
                             "model's")
    parser.add_argument('--mujoco-default-contact', action='store_true',
                        help="MuJoCo's default contact parameters (solref 0.02 s, default "
                             'solimp, condim 3, pyramidal cone, impratio 1) instead of the '
                             "model's (solref 5 ms, condim 4, elliptic cone, impratio 10)")


DEMO_NAMES = ('forward', 'backward', 'lateral', 'diagonal', 'turn', 'in place')


def _pattern(args):
    """The hop pattern: the demo's own sequence, the 7-hop one, random hops or --goals."""
    from bcr_hop_planner.planning.config import HopGoal
    from bcr_hop_planner.exceptions import BcrError, ConfigError
    from bcr_hop_planner.sim.closed_loop import DEMO_STEP, demo_goals

    if args.seed is not None and args.sequence != 'random':
        raise ConfigError('--seed applies to --sequence random only')
    if args.goals is not None:
        if args.step is not None:
            raise ConfigError('--step does not apply to --goals')
        from bcr_hop_planner.ros.demo import parse_sequence
        try:
            targets = parse_sequence(args.goals)
        except BcrError as exn:
            raise ConfigError(f'--goals: {exn}') from exn
        return [(f'goal {i}', HopGoal(np.array([target.x, target.y]), yaw=target.yaw))
                for i, target in enumerate(targets)]
    if args.sequence == 'random':
        from bcr_hop_planner.sim.goals import random_goals, RandomGoalLimits
        if args.step is not None and not 0.0 < args.step <= 0.1:
            raise ConfigError(f'--step of --sequence random must be in (0, 0.1] m, got '
                              f'{args.step}')
        limits = RandomGoalLimits() if args.step is None else RandomGoalLimits(
            max_distance=args.step, min_distance=min(RandomGoalLimits.min_distance, args.step))
        seed = 0 if args.seed is None else args.seed
        if seed < 0:
            raise ConfigError(f'--seed must be >= 0, got {seed}')
        return random_goals(args.hops or RANDOM_DEFAULT_HOPS, seed, limits)
    if args.sequence in (None, 'demo'):
        if args.step is not None:
            raise ConfigError('--step applies to --sequence sim only')
        from bcr_hop_planner.ros.demo import DEFAULT_SEQUENCE
        names = DEMO_NAMES if len(DEFAULT_SEQUENCE) == len(DEMO_NAMES) else \
            tuple(f'hop {i}' for i in range(len(DEFAULT_SEQUENCE)))
        return [(name, HopGoal(np.array([target.x, target.y]), yaw=target.yaw))
                for name, target in zip(names, DEFAULT_SEQUENCE)]
    step = DEMO_STEP if args.step is None else args.step
    if not math.isfinite(step) or abs(step) > 0.1:
        raise ConfigError(f'--step must be a length in [-0.1, 0.1] m, got {step=}')
    return demo_goals(step)


def _goals(args):
    from bcr_hop_planner.planning.config import HopGoal
    from bcr_hop_planner.exceptions import ConfigError

    if args.hops < 0:
        raise ConfigError(f'--hops must be >= 0, got {args.hops=}')
    scale = args.sequence_scale
    if not math.isfinite(scale) or not 0.0 < scale <= 10.0:
        raise ConfigError(f'--sequence-scale must be in (0, 10], got {scale}')
    pattern = [(name, HopGoal(goal.landing_midpoint_in_world * scale, yaw=goal.yaw))
               for name, goal in _pattern(args)] if scale != 1.0 else _pattern(args)
    goals = list(pattern)
    while len(goals) < args.hops:  # longer runs: repeat the pattern from where it ended
        offset = goals[-1][1].landing_midpoint_in_world
        goals += [(name, HopGoal(goal.landing_midpoint_in_world + offset, yaw=goal.yaw))
                  for name, goal in pattern]
    return goals[:args.hops] if args.hops else goals


def _pushes(args, goals) -> list:
    """The pushes of --push (before the last hop) and --push-every K (hops K, 2K, ...)."""
    from bcr_hop_planner.exceptions import ConfigError
    from bcr_hop_planner.sim.closed_loop import PushSpec

    if args.push_every < 0:
        raise ConfigError(f'--push-every must be >= 0 hops, got {args.push_every}')
    if not math.isfinite(args.push_speed) or abs(args.push_speed) > 1.0:
        raise ConfigError(f'--push-speed must be in [-1, 1] m/s, got {args.push_speed}')
    indices = set(range(args.push_every - 1, len(goals), args.push_every)) \
        if args.push_every else set()
    if args.push:
        indices.add(len(goals) - 1)
    return [PushSpec(index, (0.0, args.push_speed, 0.0)) for index in sorted(indices)]


def _robot_setup(args) -> dict:
    """The robot of ``--params-file``: its node parameters, config, model, sim settings."""
    if args.params_file is None:
        return {}
    from pathlib import Path

    from bcr_hop_planner.bags.bag import flat_parameters
    from bcr_hop_planner.exceptions import ConfigError
    from bcr_hop_planner.ros import params as ros_params
    from bcr_hop_planner.sim.mujoco_model import scaled_sim_config, SimConfig

    path = Path(args.params_file)
    if not path.is_file():
        raise ConfigError(f'--params-file {args.params_file!r}: no such file')
    values = flat_parameters(path.read_text(encoding='utf-8'))
    values.pop('use_sim_time', None)
    config = ros_params.config_from_values(values)
    robot = ros_params.load_configured_robot(config)
    sim_config = scaled_sim_config(robot) if config.urdf_path else SimConfig()
    return {'values': values, 'config': config, 'robot': robot, 'sim_config': sim_config}


def _sim_config(args, setup: dict):
    """The physics and servo settings: the robot's, then --servo-gain-scale and the contact."""
    from dataclasses import replace

    from bcr_hop_planner.exceptions import ConfigError
    from bcr_hop_planner.sim.sim_config import MAX_GAIN_SCALE, MIN_GAIN_SCALE, SimConfig

    scale = args.servo_gain_scale
    if not math.isfinite(scale) or not MIN_GAIN_SCALE <= scale <= MAX_GAIN_SCALE:
        raise ConfigError(f'--servo-gain-scale must be in [{MIN_GAIN_SCALE}, '
                          f'{MAX_GAIN_SCALE}], got {scale}')
    config = setup.get('sim_config', SimConfig())
    return replace(config, gain_scale=float(scale),
                   mujoco_default_contact=bool(args.mujoco_default_contact))


def run(args: argparse.Namespace) -> int:
    """Run the simulation; print the table or JSON; 0 if every hop passed."""
    if args.render:
        os.environ.setdefault('MUJOCO_GL', 'egl')
    from bcr_hop_planner.sim.monitor import format_table

    goals = _goals(args)
    pushes = _pushes(args, goals)
    setup = _robot_setup(args)
    sim_config = _sim_config(args, setup)
    frame_rate = 100.0 if args.render else 0.0
    wall_start = time.perf_counter()   # wall time only to report the real-time factor
    if args.no_ros:
        from bcr_hop_planner.sim.closed_loop import run_closed_loop
        weights = setup['config'].ik_weights if setup else None
        extra = {'sim_config': sim_config}
        if setup:
            config = setup['config']
            extra.update(params=config.params, feet=config.feet, start=config.start,
                         robot=setup['robot'])
        result = run_closed_loop(goals, pushes=pushes, frame_rate_hz=frame_rate,
                                 ik_weights=weights, **extra)
        mode = 'in-process planner + IK (--no-ros)'
    else:
        from bcr_hop_planner.ros.sim_driver import run_ros_sim
        weights = 'node'
        extra = {'sim_config': sim_config}
        if setup:
            weights = setup['config'].ik_weights  # the file's ik.* on the defaults
            extra['node_parameters'] = setup['values']
        result = run_ros_sim(goals, pushes=pushes, frame_rate_hz=frame_rate,
                             timeout=(args.timeout if args.timeout is not None
                                      else 120.0 + 10.0 * len(goals)),
                             clock_step_ticks=args.clock_step,
                             node_ik_weights=weights, contact_sensing=args.contact, **extra)
        mode = 'ROS planner node (sim-time lockstep on /clock)'
    wall = time.perf_counter() - wall_start
    out = result.as_dict()
    if setup:
        robot = setup['robot']
        out['robot'] = {'name': robot.model.name, 'params_file': args.params_file,
                        'joints': len(robot.joint_names), 'mass_kg': robot.mass,
                        'derived': dict(setup['config'].derived),
                        'sequence_scale': args.sequence_scale}
    out['mode'] = 'no-ros' if args.no_ros else 'ros'
    out['servo_gain_scale'] = sim_config.gain_scale
    out['contact_model'] = 'mujoco_default' if sim_config.mujoco_default_contact else 'model'
    out['wall_time'] = wall
    out['real_time_factor'] = result.sim_time / wall if wall > 0.0 else math.nan
    if args.render:
        out['render'] = _render(result, args.render, setup, sim_config)
    if args.json:
        print(json.dumps(_finite_or_null(out), indent=1, allow_nan=False))
    else:
        if sim_config.gain_scale != 1.0 or sim_config.mujoco_default_contact:
            mode += (f'; servo gains x{sim_config.gain_scale:g}, '
                     f'{out["contact_model"].replace("_", " ")} contact')
        print(f'bcr-hop sim: {mode}; {len(result.hops)} hops, {result.sim_time:.2f} s simulated '
              f'in {wall:.2f} s wall ({out["real_time_factor"]:.1f}x real time)')
        if result.timing:
            print(f'lockstep loop: {result.timing["lockstep_real_time_factor"]:.2f}x real time '
                  f'({result.timing["clock_step_ticks"]} ticks per /clock step, '
                  f'{result.timing["node_ticks"]} node ticks)')
        print(format_table(result.hops))
        for push in result.pushes:
            after = push['com_velocity_after']
            print(f'push before hop {push["hop_index"]}: '
                  f'dv={push["velocity_change_in_world"]} m/s -> measured COM velocity '
                  f'({after[0]:+.3f}, {after[1]:+.3f}, {after[2]:+.3f}) m/s')
        if args.render:
            print(f'render: {out["render"]}')
        print('PASS: every hop met the criteria' if result.passed else 'FAIL:')
        for reason in result.failures:
            print(f'  {reason}')
        for line in _reported(result.hops):
            print(f'reported, not failing: {line}')
    sys.stdout.flush()
    return 0 if result.passed else 1


def _reported(hops) -> list[str]:
    """One line per reported threshold (bounces, torque saturation) that some hops exceed."""
    from bcr_hop_planner.sim.monitor import MAX_BOUNCES, MAX_TORQUE_SATURATED_FRACTION

    lines = []
    bouncing = [f'{hop.index} ({hop.bounces})' for hop in hops if hop.bounces > MAX_BOUNCES]
    if bouncing:
        lines.append(f'bounces > {MAX_BOUNCES} on hop (bounces) {", ".join(bouncing)}')
    saturated = [100.0 * hop.torque_saturated_fraction for hop in hops
                 if hop.torque_saturated_fraction > MAX_TORQUE_SATURATED_FRACTION]
    if saturated:
        lines.append(f'an actuator at its torque limit in more than '
                     f'{100 * MAX_TORQUE_SATURATED_FRACTION:.0f} % of the control steps on '
                     f'{len(saturated)} of {len(hops)} hops ({min(saturated):.0f}-'
                     f'{max(saturated):.0f} %)')
    return lines


GIF_MAX_BYTES = 1_500_000


def _render(result, path: str, setup: dict, sim_config) -> dict:
    """Write the GIF (4x slow motion); fewer colours, then fewer frames, until it is small."""
    from bcr_hop_planner.robot.model import default_robot
    from bcr_hop_planner.sim.mujoco_model import SimModel
    from bcr_hop_planner.sim.render import render_frames, write_gif

    sim = SimModel(setup['robot'], sim_config, setup['config'].feet) if setup \
        else SimModel(default_robot(), sim_config)
    images = render_frames(sim, result.frames_qpos, width=240, height=180)
    snapshot_hz = result.frame_rate_hz
    for colors, stride in ((64, 1), (40, 1), (64, 2), (40, 2), (32, 3)):
        size = write_gif(images[::stride], path, fps=25.0 / stride, colors=colors)
        if size <= GIF_MAX_BYTES:
            break
    return {'path': path, 'frames': len(images[::stride]), 'bytes': size, 'colors': colors,
            'slow_motion': snapshot_hz / 25.0}


def _finite_or_null(value):
    """Strict JSON: NaN and inf become null, arrays and tuples lists."""
    if isinstance(value, dict):
        return {key: _finite_or_null(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_null(item) for item in value]
    if hasattr(value, 'tolist'):
        return _finite_or_null(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
