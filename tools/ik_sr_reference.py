"""Write test/data/ik_sr_reference.npz: the SR-inverse IK's configurations on two fixed hops.

Run with the solver to freeze on the path (the reference was made from commit f9aa153, the
IK before the 'qp' method, so that ``method='sr'`` is checked bit for bit against it):
``PYTHONPATH=<checkout> python tools/ik_sr_reference.py test/data/ik_sr_reference.npz``

Each hop (5 cm forward; 4+3 cm diagonal turning by 0.3 rad, where position limits clamp) is
tracked at 2 ms from the standing configuration, each tick from the previous output. The hops
are planned with the hop parameters of that commit (``PARAMS``), so that a change of the
planner's defaults does not move the IK's inputs.
"""

from __future__ import annotations

import sys

import numpy as np

from bcr_hop_planner.planning.config import HopGoal, HopParams, standing_start
from bcr_hop_planner.planning.planner import plan_hop
from bcr_hop_planner.robot import ik
from bcr_hop_planner.robot.model import default_robot

DT = 0.002
HOPS = {'forward': ((0.05, 0.0), 0.0), 'diagonal_turn': ((0.04, 0.03), 0.3)}
#: The defaults of commit f9aa153 where they differ from today's.
PARAMS = HopParams(fz_margin=0.5)


def reference_configurations(weights) -> dict[str, np.ndarray]:
    """``{hop: (ticks, nq) configurations}`` of ``WeightedIk(default_robot(), weights)``."""
    robot = default_robot()
    out = {}
    for name, (offset, yaw) in HOPS.items():
        plan = plan_hop(standing_start(), HopGoal(np.array(offset), yaw=yaw), PARAMS)
        solver = ik.WeightedIk(robot, weights)
        q = ik.standing_configuration(robot, plan.start)
        rows = [q]
        for k in range(int(round(plan.duration / DT)) + 1):
            q = solver.solve(q, plan.sample(k * DT), DT).q
            rows.append(np.array(q))
        out[name] = np.array(rows)
    return out


if __name__ == '__main__':
    np.savez_compressed(sys.argv[1], **reference_configurations(ik.IkWeights()))
