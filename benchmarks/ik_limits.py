"""Joint limits of the IK motion on single hops from rest: the new method against 'sr'.

Run: ``.venv/bin/python benchmarks/ik_limits.py [--methods qp,sr] [--json]``

For each hop kind (5 cm forward, 5 cm backward, 4 cm lateral, 4+3 cm diagonal, 0.3 rad turn)
and each ``IkWeights.method``, :func:`~bcr_hop_planner.robot.wholebody.track_plan` runs the IK
at every 2 ms tick from the standing configuration (no output limiter). From the IK's ``q``
alone (never its internal residuals):

* ``v_ratio``: max over ticks and joints of |q_k - q_{k-1}| / dt / the URDF velocity limit;
* ``a p50/p99/max``: joint accelerations (second differences, at rest before the first tick)
  [rad/s^2], over all ticks and joints;
* ``pos_margin``: smallest distance of a joint to its position limit [rad] (< 0: outside);
* ``|L-dL|``: max flight centroidal angular momentum (pinocchio's centroidal map on the
  central-difference velocity, as ``wholebody_summary``; the plans carry dL = 0) [kg m^2/s];
  ``tick |L|``: the same with each tick's own velocity ``(q_k - q_{k-1}) / dt`` at ``q_k`` (what
  the IK's momentum rows bound; the two differ by O(dt) times the joint accelerations);
* ``com err`` / ``sole err``: max COM / sole-centre distance to the plan [m];
* ``tau ratio``: max over ticks and joints of |RNEA torque| / the URDF effort limit.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
import pinocchio as pin

from bcr_hop_planner.planning.config import HopGoal, standing_start
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.robot.ik import IkWeights, WeightedIk
from bcr_hop_planner.robot.model import default_robot
from bcr_hop_planner.robot.wholebody import track_plan

DT = 0.002
HOPS = (('forward 5 cm', (0.05, 0.0), 0.0), ('backward 5 cm', (-0.05, 0.0), 0.0),
        ('lateral 4 cm', (0.0, 0.04), 0.0), ('diagonal 4+3 cm', (0.04, 0.03), 0.0),
        ('turn 0.3 rad', (0.0, 0.0), 0.3))


def hop_plan(offset_xy, yaw):
    """A single hop from the standing start by ``offset_xy`` [m], turning by ``yaw`` [rad]."""
    start = standing_start()
    return plan_hop(start, HopGoal(np.asarray(offset_xy, dtype=float), yaw=yaw))


def hop_metrics(robot, trace) -> dict:
    """The limit, momentum, tracking and torque figures of one trace (see the module doc)."""
    model = pin.Model(robot.model)
    model.gravity.linear = np.array([0.0, 0.0, -trace.gravity])
    data = model.createData()
    joint_q, joint_v = np.asarray(robot.joint_q_indices), np.asarray(robot.joint_v_indices)
    qs = np.asarray(trace.q)
    steps = np.array([pin.difference(model, qs[k - 1], qs[k]) for k in range(1, len(qs))])
    v_tick = steps[:, joint_v] / trace.dt
    accel = np.abs(np.asarray(trace.a)[:, joint_v])
    joints = qs[:, joint_q]
    margin = np.minimum(joints - robot.joint_position_lower, robot.joint_position_upper - joints)
    torque = np.zeros(len(qs))
    tick_momentum = np.zeros(len(qs))
    for k in range(1, len(qs)):
        tick_momentum[k] = np.linalg.norm(pin.computeCentroidalMomentum(
            model, data, qs[k], steps[k - 1] / trace.dt).angular)
    for k in range(len(qs)):
        tau = pin.rnea(model, data, qs[k], trace.v[k], trace.a[k])[joint_v]
        torque[k] = float(np.max(np.abs(tau) / robot.joint_effort_limit))
    flight = ~(trace.left_in_contact | trace.right_in_contact)
    sole = max(float(np.linalg.norm(trace.left_sole_position - trace.left_sole_planned,
                                    axis=1).max()),
               float(np.linalg.norm(trace.right_sole_position - trace.right_sole_planned,
                                    axis=1).max()))
    return {
        'v_ratio': float(np.max(np.abs(v_tick) / robot.joint_velocity_limit)),
        'a_p50': float(np.percentile(accel, 50)),
        'a_p99': float(np.percentile(accel, 99)),
        'a_max': float(accel.max()),
        'pos_margin': float(margin.min()),
        'flight_L': (float(np.linalg.norm(trace.angular_momentum[flight], axis=1).max())
                     if flight.any() else 0.0),
        'tick_L': float(tick_momentum[flight].max()) if flight.any() else 0.0,
        'com_err': float(np.linalg.norm(trace.com_actual - trace.com_planned, axis=1).max()),
        'sole_err': sole,
        'tau_ratio': float(torque[1:-1].max()),
        'ik_ms_median': float(np.median(trace.ik_tick_ms)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--methods', default='qp,sr', help='comma-separated IkWeights.method')
    parser.add_argument('--hops', default=None, help='comma-separated indices into HOPS')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    args = parser.parse_args()
    robot = default_robot()
    hops = HOPS if args.hops is None else [HOPS[int(i)] for i in args.hops.split(',')]
    results: dict = {}
    for name, offset, yaw in hops:
        plan = hop_plan(offset, yaw)
        for method in args.methods.split(','):
            trace = track_plan(plan, dt=DT, ik=WeightedIk(robot, IkWeights(method=method)))
            results.setdefault(name, {})[method] = hop_metrics(robot, trace)
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    header = (f'{"hop":<16} {"method":<6} {"v/limit":>8} {"a p50":>8} {"a p99":>8} '
              f'{"a max":>9} {"pos margin":>10} {"|L-dL|":>9} {"tick |L|":>9} {"COM err":>9} '
              f'{"sole err":>9} {"tau/eff":>8} {"ik ms":>6}')
    print(f'dt = {DT} s, single hops from rest, no output limiter; a in rad/s^2, L in kg m^2/s')
    print(header)
    print('-' * len(header))
    for name, by_method in results.items():
        for method, m in by_method.items():
            print(f'{name:<16} {method:<6} {m["v_ratio"]:>8.3f} {m["a_p50"]:>8.1f} '
                  f'{m["a_p99"]:>8.1f} {m["a_max"]:>9.1f} {m["pos_margin"]:>10.4f} '
                  f'{m["flight_L"]:>9.2e} {m["tick_L"]:>9.2e} {m["com_err"]:>9.2e} '
                  f'{m["sole_err"]:>9.2e} {m["tau_ratio"]:>8.2f} {m["ik_ms_median"]:>6.3f}')
    return 0 if all(math.isfinite(m['v_ratio']) for r in results.values()
                    for m in r.values()) else 1


if __name__ == '__main__':
    raise SystemExit(main())
