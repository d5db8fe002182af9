"""IK time per tick: WeightedIk vs Pink vs the pinocchio-only floor, on two humanoids.

Run: ``.venv/bin/python benchmarks/bench_ik.py [--repeats 5] [--json]``

Targets:
* ut_mu2 (shipped robot): the paper example (``plan_hop(standing_start(), HopGoal([0.05, 0]))``
  with default HopParams), sampled every 2 ms, take-off, flight with the feet lifted, landing.
* talos (example-robot-data ``talos_reduced``): a 1 s squat-and-sway of the COM (8 cm down,
  +-3 cm forward, +-2 cm sideways) on fixed feet, every 2 ms.

Methods (same COM + both soles (6D) + posture targets, same robot, same warm start):
* ``ours (COM+feet+posture)``: WeightedIk (default 'qp' method: joint position, velocity and
  acceleration bounds in every step) with the trunk and angular-momentum weights at 0.
* ``ours (full Sec. III)``: the same with the plan's trunk and angular-momentum weights.
* ``ours sr (...)``: the same two with ``method='sr'`` (the paper's SR-inverse).
* ``pink (osqp)`` / ``pink (daqp)``: pink.solve_ik with ComTask, two FrameTasks, PostureTask
  and the configuration limit, iterated within the tick until it reaches the accuracy of ours
  (COM and soles within the same tolerances, at most 10 QP solves per tick), with the OSQP or
  the DAQP backend (the ratio targets use daqp, the fastest). The posture cost is 1e-5:
  with 1e-3 its bias keeps Pink above 1e-5 m of COM error after 10 solves (so not equal
  accuracy); 1e-5 and 1e-7 both reach it (``--pink-posture-cost`` to check).
* ``floor``: only the pinocchio calls one IK iteration needs (centroidal map = kinematics,
  Jacobians and COM; frame placements; three frame Jacobians), twice per tick (the evaluation
  after the step included), with no Python task code.

Prints per-tick median and p99 [ms], mean iterations, worst COM / sole errors and the ratios;
``--json`` prints ``{"<robot>": {"ours_median_ms", "ours_sr_median_ms", "floor_median_ms",
"pink_daqp_median_ms", "pink_osqp_median_ms", "ours_over_floor", "pink_daqp_over_ours", ...}}``
instead (the full-Sec. III rows).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import json
import math
import os
import sys
import time
import warnings

import numpy as np
import pinocchio as pin

from bcr_hop_planner.planning.config import FootGeometry, HopGoal, HopParams, standing_start
from bcr_hop_planner.robot.ik import IkWeights, standing_configuration, WeightedIk
from bcr_hop_planner.planning.planner import plan_hop, standing_sample
from bcr_hop_planner.robot.model import default_robot, load_robot

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'test'))
from fixtures import TALOS_CONFIG, talos_urdf_path  # noqa: E402 (the tests' named robots)

DT = 0.002


def paper_samples():
    plan = plan_hop(standing_start(), HopGoal(np.array([0.05, 0.0])), HopParams())
    n = int(round(plan.duration / DT))
    return plan.start, [plan.sample(k * DT) for k in range(n + 1)]


def talos_samples():
    start = standing_start(FootGeometry(length=0.2, width=0.1, half_separation=0.085),
                           com_height=0.87)
    hold = standing_sample(start)
    samples = []
    for k in range(501):
        t = k * DT
        com = start.com.position_in_world + [0.03 * math.sin(2 * math.pi * t),
                                             0.02 * math.sin(4 * math.pi * t),
                                             -0.04 * (1 - math.cos(2 * math.pi * t))]
        ramp = 0.5 * (1 - math.cos(2 * math.pi * t))
        samples.append(dataclasses.replace(hold, t=t, com_position_in_world=com,
                                           weight_trunk_attitude=1.0 - ramp,
                                           weight_angular_momentum=ramp))
    return start, samples


def errors(robot, q, sample) -> tuple[float, float]:
    com = np.linalg.norm(robot.com_position(q) - sample.com_position_in_world)
    sole = 0.0
    for frame, target in ((robot.left_sole_frame_id, sample.transform_left_sole_to_world),
                          (robot.right_sole_frame_id, sample.transform_right_sole_to_world)):
        actual = pin.SE3(robot.frame_transform(q, frame))
        sole = max(sole, float(np.linalg.norm(
            pin.log6(actual.actInv(pin.SE3(target[:3, :3], target[:3, 3]))).vector)))
    return float(com), sole


def run_ours(robot, q0, samples, repeats, full, method='qp'):
    ik = WeightedIk(robot, IkWeights(method=method))
    if not full:
        samples = [dataclasses.replace(s, weight_trunk_attitude=0.0,
                                       weight_angular_momentum=0.0) for s in samples]
    times, iterations, worst = [], [], [0.0, 0.0]
    for repeat in range(repeats):
        q = q0
        rest = np.zeros(len(robot.joint_v_indices))
        for k, sample in enumerate(samples):
            start = time.perf_counter()
            result = ik.solve(q, sample, DT, joint_velocity_prev=rest if k == 0 else None)
            times.append(time.perf_counter() - start)
            q = result.q
            iterations.append(result.iterations)
            if repeat == 0:
                com, sole = errors(robot, q, sample)
                worst = [max(worst[0], com), max(worst[1], sole)]
    return np.array(times), float(np.mean(iterations)), worst


#: Backend options of pink.solve_ik: tight OSQP tolerances (its defaults stop at 1e-3); DAQP
#: is an exact active-set solver and needs none.
PINK_SOLVER_OPTIONS = {
    'osqp': {'eps_abs': 1e-9, 'eps_rel': 1e-9, 'max_iter': 20000, 'polish': False,
             'verbose': False},
    'daqp': {},
}


def run_pink(robot, q0, samples, repeats, com_tolerance, sole_tolerance, posture_cost,
             solver='osqp'):
    import pink
    from pink.exceptions import NoSolutionFound
    from pink.limits import ConfigurationLimit
    from pink.tasks import ComTask, FrameTask, PostureTask

    model = robot.model
    left = model.frames[robot.left_sole_frame_id].name
    right = model.frames[robot.right_sole_frame_id].name
    times, iterations, worst = [], [], [0.0, 0.0]
    failures = 0
    for repeat in range(repeats):
        configuration = pink.Configuration(model, model.createData(), np.array(q0))
        com_task = ComTask(cost=1.0)
        left_task = FrameTask(left, position_cost=1.0, orientation_cost=1.0)
        right_task = FrameTask(right, position_cost=1.0, orientation_cost=1.0)
        posture_task = PostureTask(cost=posture_cost)
        posture_task.set_target(robot.configuration_from_joints(
            np.eye(4), robot.reference_posture))
        tasks = [com_task, left_task, right_task, posture_task]
        limits = [ConfigurationLimit(model)]
        for sample in samples:
            start = time.perf_counter()
            com_task.set_target(np.array(sample.com_position_in_world))
            target = sample.transform_left_sole_to_world
            left_task.set_target(pin.SE3(target[:3, :3], target[:3, 3]))
            target = sample.transform_right_sole_to_world
            right_task.set_target(pin.SE3(target[:3, :3], target[:3, 3]))
            count = 0
            while count < 10:
                count += 1
                try:
                    velocity = pink.solve_ik(configuration, tasks, DT, solver=solver,
                                             limits=limits, **PINK_SOLVER_OPTIONS[solver])
                except NoSolutionFound:
                    failures += 1
                    break
                configuration.integrate_inplace(velocity, DT)
                com_error = np.linalg.norm(com_task.compute_error(configuration))
                sole_error = max(np.abs(left_task.compute_error(configuration)).max(),
                                 np.abs(right_task.compute_error(configuration)).max())
                if com_error <= com_tolerance and sole_error <= sole_tolerance:
                    break
            times.append(time.perf_counter() - start)
            iterations.append(count)
            if repeat == 0:
                com, sole = errors(robot, configuration.q, sample)
                worst = [max(worst[0], com), max(worst[1], sole)]
    if failures:
        print(f'pink ({solver}): {failures} QP solves failed (NoSolutionFound) out of '
              f'{len(times)} ticks')
    return np.array(times), float(np.mean(iterations)), worst


def run_floor(robot, q0, samples, repeats):
    model, data = robot.model, robot.model.createData()
    ids = (robot.left_sole_frame_id, robot.right_sole_frame_id, robot.trunk_frame_id)
    times = []
    for _ in range(repeats):
        for _sample in samples:
            start = time.perf_counter()
            for _pass in range(2):
                pin.computeCentroidalMap(model, data, q0)
                pin.updateFramePlacements(model, data)
                for frame in ids:
                    pin.getFrameJacobian(model, data, frame, pin.LOCAL)
            times.append(time.perf_counter() - start)
    return np.array(times), 2.0, [math.nan, math.nan]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=5, help='passes over each trajectory')
    parser.add_argument('--pink-posture-cost', type=float, default=1e-5,
                        help='cost of pink PostureTask (lower: more accurate, less regular)')
    parser.add_argument('--robots', default='ut_mu2,talos', help='comma-separated subset')
    parser.add_argument('--json', action='store_true', help='print the medians as JSON')
    args = parser.parse_args()
    warnings.filterwarnings('ignore', module='qpsolvers')
    weights = IkWeights()
    robots = [('ut_mu2', default_robot, paper_samples),
              ('talos', lambda: load_robot(talos_urdf_path(), config=TALOS_CONFIG),
               talos_samples)]
    out = {}
    if not args.json:
        print(f'pinocchio {pin.__version__}, pink {importlib.metadata.version("pin-pink")}, '
              f'numpy {np.__version__}; dt = {DT} s; {args.repeats} passes per trajectory')
        header = (f'{"robot":<8} {"method":<26} {"median ms":>10} {"p99 ms":>8} {"iter":>5} '
                  f'{"max COM err":>12} {"max sole err":>13} {"x ours":>7}')
        print(header)
        print('-' * len(header))
    for name, make_robot, make_samples in robots:
        if name not in args.robots.split(','):
            continue
        robot = make_robot()
        start, samples = make_samples()
        q0 = standing_configuration(robot, start)
        pink_args = (weights.com_tolerance, weights.sole_tolerance, args.pink_posture_cost)
        rows = {
            'ours (COM+feet+posture)': run_ours(robot, q0, samples, args.repeats, False),
            'ours (full Sec. III)': run_ours(robot, q0, samples, args.repeats, True),
            'ours sr (COM+feet+posture)': run_ours(robot, q0, samples, args.repeats, False,
                                                   'sr'),
            'ours sr (full Sec. III)': run_ours(robot, q0, samples, args.repeats, True, 'sr'),
            'pink (osqp)': run_pink(robot, q0, samples, args.repeats, *pink_args, 'osqp'),
            'pink (daqp)': run_pink(robot, q0, samples, args.repeats, *pink_args, 'daqp'),
            'floor (pinocchio only)': run_floor(robot, q0, samples, args.repeats),
        }
        medians = {method: float(np.median(row[0])) for method, row in rows.items()}
        ours = medians['ours (full Sec. III)']
        out[name] = {
            'ours_median_ms': 1e3 * ours,
            'ours_com_feet_posture_median_ms': 1e3 * medians['ours (COM+feet+posture)'],
            'ours_sr_median_ms': 1e3 * medians['ours sr (full Sec. III)'],
            'floor_median_ms': 1e3 * medians['floor (pinocchio only)'],
            'pink_daqp_median_ms': 1e3 * medians['pink (daqp)'],
            'pink_osqp_median_ms': 1e3 * medians['pink (osqp)'],
            'ours_over_floor': ours / medians['floor (pinocchio only)'],
            'pink_daqp_over_ours': medians['pink (daqp)'] / ours,
            'ours_max_com_error_m': rows['ours (full Sec. III)'][2][0],
            'pink_daqp_max_com_error_m': rows['pink (daqp)'][2][0],
            'dof': int(robot.nv), 'ticks': len(samples),
        }
        if args.json:
            continue
        for method, (times, iterations, worst) in rows.items():
            median = medians[method]
            print(f'{name:<8} {method:<26} {1e3 * median:>10.3f} '
                  f'{1e3 * np.percentile(times, 99):>8.3f} {iterations:>5.2f} '
                  f'{worst[0]:>12.2e} {worst[1]:>13.2e} {median / ours:>7.2f}')
        print(f'{name}: pink daqp / ours = {out[name]["pink_daqp_over_ours"]:.1f}x, '
              f'ours / floor = {out[name]["ours_over_floor"]:.1f}x '
              f'({robot.nv} DoF, {len(samples)} ticks)')
    if args.json:
        print(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
