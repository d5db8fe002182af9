r"""Joint-level tracking of a whole-body reference: PD targets plus inverse-dynamics torques.

The reference is the stream of full configurations ``q`` (floating base included) that the
IK produces at the controller rate, in-process or received from the ROS node
(``joint_states`` + ``base_pose``). Velocities and accelerations are finite differences of that
stream; which soles support the robot is read from the reference itself (a sole whose frame is
within ``contact_height`` of the ground in ``q``). The feed-forward torque is

.. math:: \tau = \mathrm{rnea}(q, v, a) - J_c^T f_c + (I_a a + d\,v)_{joints},

where the contact wrenches ``f_c`` (6 per supporting sole, world-aligned at the sole) are the
least-squares solution of the floating-base rows (the wrench the ground must supply for the
planned motion), moments weighted by ``moment_weight``; ``I_a`` and ``d`` are the simulator's
joint armature and damping. In flight no wrench is assumed. Nothing here uses the simulator's
measured state: it is what a robot controller would compute from its reference.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import ConfigError


class InverseDynamicsFeedForward:
    """Feed-forward joint torques of a reference configuration stream.

    Attributes:
        robot: The pinocchio RobotModel.
        dt: Period of the reference stream [s].
    """

    def __init__(self, robot, dt: float, armature: float = 0.0, damping: float = 0.0,
                 contact_height: float = 1e-3, moment_weight: float = 0.1):
        """Set up pinocchio data for the robot.

        Args:
            robot: A ``RobotModel``.
            dt: Reference period [s], > 0.
            armature: Rotor inertia of each joint in the simulator [kg m^2].
            damping: Viscous damping of each joint in the simulator [N m s/rad].
            contact_height: A sole supports when its frame is this close to the ground [m].
            moment_weight: Relative cost of contact moments vs forces in the split [m].
        """
        if not dt > 0.0:
            raise ConfigError(f'dt must be > 0 s, got {dt=}')
        if not contact_height > 0.0:
            raise ConfigError(f'contact_height must be > 0 m, got {contact_height=}')
        if not moment_weight > 0.0:
            raise ConfigError(f'moment_weight must be > 0, got {moment_weight=}')
        # Instance attributes
        self.robot = robot
        self.dt = float(dt)
        self.armature = float(armature)
        self.damping = float(damping)
        self.contact_height = float(contact_height)
        self._data = robot.model.createData()
        self._sole_ids = (robot.left_sole_frame_id, robot.right_sole_frame_id)
        self._scale = np.array([1.0, 1.0, 1.0, moment_weight, moment_weight, moment_weight])
        self._q_prev: Optional[np.ndarray] = None
        self._v_prev: Optional[np.ndarray] = None
        self.ground_height = 0.0

    def reset(self, q: Optional[np.ndarray] = None, v: Optional[np.ndarray] = None,
              ground_height: float = 0.0) -> None:
        """Restart the finite differences from the state (q, v); None: no history."""
        self._q_prev = None if q is None else np.array(q, dtype=float)
        self._v_prev = None if v is None else np.array(v, dtype=float)
        self.ground_height = float(ground_height)

    def update(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Take the next reference configuration; return (joint velocities, joint torques).

        Returns:
            Joint velocity targets [rad/s] and feed-forward torques [N m], both in
            ``robot.joint_names`` order.
        """
        model, data = self.robot.model, self._data
        q = np.array(q, dtype=float)
        if self._q_prev is None:
            v = np.zeros(model.nv)
        else:
            v = pin.difference(model, self._q_prev, q) / self.dt
        a = np.zeros(model.nv) if self._v_prev is None else (v - self._v_prev) / self.dt
        self._q_prev, self._v_prev = q, v
        tau = pin.rnea(model, data, q, v, a).copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        jacobians = []
        for frame_id in self._sole_ids:
            height = data.oMf[frame_id].translation[2] - self.ground_height
            if height <= self.contact_height:
                jacobians.append(pin.getFrameJacobian(
                    model, data, frame_id, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED))
        if jacobians:
            contact_jacobian = np.vstack(jacobians)                # (6k, nv)
            scale = np.tile(self._scale, len(jacobians))
            base_rows = contact_jacobian[:, :6].T * scale          # (6, 6k) scaled columns
            wrench_scaled, *_ = np.linalg.lstsq(base_rows, tau[:6], rcond=None)
            tau -= contact_jacobian.T @ (wrench_scaled * scale)
        joints = self.robot.joint_v_indices
        torque = tau[joints] + self.armature * a[joints] + self.damping * v[joints]
        return v[joints].copy(), torque
