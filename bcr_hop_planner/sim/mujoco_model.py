"""A robot in MuJoCo, compiled from the same URDF as its pinocchio model.

MuJoCo compiles the URDF itself (:meth:`mujoco.MjSpec.from_string`): the robot's
``model_urdf_xml`` (its locked joints fixed), its mesh files made absolute paths
(:func:`~bcr_hop_planner.sim.meshes.resolve_mesh_files`), so another robot's collision meshes
(e.g. G1's from example-robot-data) are loaded; this module then edits
the spec: a free joint on the root link (floating base), a floor plane, one box per sole
(``FootGeometry`` length x width, its bottom face on the sole frame of the pinocchio model,
with friction), and per actuated joint a position actuator (``kp``) plus a velocity actuator
(``kd``), both times ``SimConfig.gain_scale``, and a torque actuator (feed-forward), whose sum
can be clamped to the URDF effort limit (``SimConfig.effort_scale``). The sole contacts use the
model's stiffness (``SimConfig.contact_timeconst``), or every contact parameter at MuJoCo's
default (``SimConfig.mujoco_default_contact``). The controller runs at
``SimConfig.control_rate_hz`` with ``SimConfig.substeps`` physics steps per control period.

Collision filter: the robot's geoms collide with the floor only (no self-collision). Every
geom of the two feet except the sole boxes is visual only, so "only the soles touch the
ground" is the statement "every floor contact involves a sole box".

State conventions (pinocchio free-flyer vs MuJoCo free joint):

- pinocchio ``q = [p, (qx, qy, qz, qw), joints]``, ``v = [v_lin in base, omega in base, ...]``;
- MuJoCo ``qpos = [p, (qw, qx, qy, qz), joints]``, ``qvel = [v_lin in world, omega in base, ...]``.

Joints are matched by name, never by position. :meth:`SimModel.qpos_from_pin` and friends
convert; ``test_sim.py`` checks that both engines agree on the COM and the soles for the same q.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import mujoco
import numpy as np
import pinocchio as pin

from bcr_hop_planner.planning.config import FootGeometry, FootPose
from bcr_hop_planner.exceptions import ConfigError, ModelError
from bcr_hop_planner.sim.meshes import resolve_mesh_files
from bcr_hop_planner.sim.sim_config import (  # noqa: F401  (re-exported)
    KP_PER_EFFORT, scaled_sim_config, SimConfig)

FLOOR_NAME = 'floor'
SOLE_GEOM_NAMES = ('left_sole_box', 'right_sole_box')
# contype/conaffinity bits: robot geoms (2, 1) collide with the floor (1, 2), never each other.
_ROBOT_CONTYPE, _ROBOT_CONAFFINITY = 2, 1
_FLOOR_CONTYPE, _FLOOR_CONAFFINITY = 1, 2


@dataclass(frozen=True)
class ContactSummary:
    """Floor contacts at one instant.

    Attributes:
        left_force: Total normal force on the left sole [N].
        right_force: Total normal force on the right sole [N].
        cop_in_world: Centre of pressure of all sole normal forces (x, y) [m]; None if no force.
        non_sole_geoms: Names of robot geoms other than the soles touching the floor.
    """

    left_force: float
    right_force: float
    cop_in_world: Optional[np.ndarray]
    non_sole_geoms: tuple[str, ...]

    @property
    def left_in_contact(self) -> bool:
        """Whether the left sole touches the floor."""
        return self.left_force > 0.0

    @property
    def right_in_contact(self) -> bool:
        """Whether the right sole touches the floor."""
        return self.right_force > 0.0


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(rotation, dtype=float).reshape(9))
    return quat


class SimModel:
    """A compiled MuJoCo model of a pinocchio :class:`RobotModel`, with the state maps.

    Attributes:
        robot: The pinocchio robot model (same URDF).
        config: The :class:`SimConfig` used.
        feet: The sole geometry used for the sole boxes.
        model: The compiled ``mujoco.MjModel``.
        root_body_id: MuJoCo id of the floating-base body.
        sole_geom_ids: (left, right) MuJoCo ids of the sole boxes.
        floor_geom_id: MuJoCo id of the floor plane.
        joint_qpos_adr: qpos address of each joint of ``robot.joint_names``.
        joint_dof_adr: qvel address of each joint of ``robot.joint_names``.
        position_actuator_ids: Position actuator of each joint of ``robot.joint_names``.
        velocity_actuator_ids: Velocity actuator of each joint of ``robot.joint_names``.
        torque_actuator_ids: Feed-forward torque actuator of each joint.
    """

    def __init__(self, robot, config: SimConfig = SimConfig(),
                 feet: FootGeometry = FootGeometry(), urdf_xml: Optional[str] = None):
        """Compile the MuJoCo model.

        Args:
            robot: A ``bcr_hop_planner.robot.model.RobotModel``.
            config: Physics and actuator settings.
            feet: Sole size of the boxes added under the sole frames.
            urdf_xml: URDF text of ``robot``; default: ``robot.model_urdf_xml`` (its meshes
                resolved, :func:`resolve_mesh_files`), else the file ``default_urdf_path()``.

        Raises:
            ConfigError: Bad ``config``.
            ModelError: The URDF does not compile in MuJoCo, or joints/frames do not match.
        """
        if not isinstance(config, SimConfig):
            raise ConfigError(f'config must be a SimConfig, got {type(config).__name__}')
        if urdf_xml is None and getattr(robot, 'model_urdf_xml', None) is not None:
            urdf_xml = resolve_mesh_files(robot.model_urdf_xml, robot.urdf_path)
        if urdf_xml is None:
            from bcr_hop_planner.robot.model import default_urdf_path
            with open(default_urdf_path(), encoding='utf-8') as stream:
                urdf_xml = stream.read()
        pin_model = robot.model
        try:
            spec = mujoco.MjSpec.from_string(urdf_xml)
        except Exception as exn:  # mujoco raises ValueError with the parser's message
            raise ModelError(f'MuJoCo cannot compile the URDF: {exn}') from exn
        spec.compiler.discardvisual = False   # keep the floor's textures (the URDF's visual
        # elements are already dropped by the parser; the collision boxes are drawn instead)
        spec.option.timestep = config.timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        spec.option.gravity = [0.0, 0.0, -config.gravity]
        if not config.mujoco_default_contact:   # else MuJoCo's: pyramidal, impratio 1
            spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
            spec.option.impratio = 10.0
        root = spec.worldbody.first_body()
        if root is None:
            raise ModelError('the URDF has no link that MuJoCo turns into a body')
        root.add_freejoint(name='floating_base')
        spec.add_texture(name='grid', type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                         rgb1=[0.82, 0.84, 0.86], rgb2=[0.62, 0.66, 0.7])
        spec.add_texture(name='sky', type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=64, height=64,
                         rgb1=[0.75, 0.85, 0.95], rgb2=[0.95, 0.95, 0.95])
        material = spec.add_material(name='grid', texrepeat=[20.0, 20.0])
        material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = 'grid'
        floor = spec.worldbody.add_geom(
            name=FLOOR_NAME, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2.0, 2.0, 0.1],
            material='grid')
        floor.contype, floor.conaffinity = _FLOOR_CONTYPE, _FLOOR_CONAFFINITY
        floor.friction = [config.friction, config.torsional_friction, 1e-4]
        spec.worldbody.add_light(pos=[0.0, 0.0, 3.0], dir=[0.0, 0.0, -1.0],
                                  type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)

        # Soles: a box on the body of each sole frame's parent joint.
        sole_frames = (robot.config.left_sole_frame, robot.config.right_sole_frame)
        foot_bodies = []
        for sole_name, geom_name in zip(sole_frames, SOLE_GEOM_NAMES):
            if not pin_model.existFrame(sole_name):
                raise ModelError(f'sole frame {sole_name!r} is not in the pinocchio model')
            frame = pin_model.frames[pin_model.getFrameId(sole_name)]
            joint_name = pin_model.names[frame.parentJoint]
            mj_joint = spec.joint(joint_name)
            if mj_joint is None:
                raise ModelError(
                    f'joint {joint_name!r} (parent of {sole_name!r}) is missing in MuJoCo')
            body = mj_joint.parent
            foot_bodies.append(body.name)
            rotation = frame.placement.rotation
            centre = frame.placement.translation + rotation @ [
                0.0, 0.0, 0.5 * config.sole_thickness]
            box = body.add_geom(
                name=geom_name, type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.5 * feet.length, 0.5 * feet.width, 0.5 * config.sole_thickness],
                pos=centre, quat=_quat_wxyz(rotation), rgba=[0.9, 0.35, 0.2, 1.0],
                mass=0.0)
            box.friction = [config.friction, config.torsional_friction, 1e-4]
            if not config.mujoco_default_contact:   # else MuJoCo's solref, solimp, condim 3
                box.solref = [config.contact_timeconst, config.contact_dampratio]
                box.condim = 4
            box.priority = 1
        for geom in spec.geoms:
            if geom.name == FLOOR_NAME:
                continue
            geom.contype, geom.conaffinity = _ROBOT_CONTYPE, _ROBOT_CONAFFINITY
            geom.density = 0.0
            geom.mass = 0.0

        ankle_joints = set()
        for sole_name in sole_frames:
            joint_id = pin_model.frames[pin_model.getFrameId(sole_name)].parentJoint
            for _ in range(2):
                if joint_id <= 1:
                    break
                ankle_joints.add(pin_model.names[joint_id])
                joint_id = pin_model.parents[joint_id]
        efforts = np.asarray(robot.joint_effort_limit, dtype=float)
        for index, name in enumerate(robot.joint_names):
            kp, kd = config.kp, config.kd
            if config.kp_per_effort > 0.0 and efforts[index] > 0.0:
                kp = config.kp_per_effort * efforts[index]
                kd = config.kd_per_kp * kp
            elif name in ankle_joints:
                kp = config.ankle_kp or kp
                kd = config.ankle_kd or kd
            kp, kd = config.gain_scale * kp, config.gain_scale * kd
            joint = spec.joint(name)
            if joint is None:
                raise ModelError(f'joint {name!r} of the pinocchio model is missing in MuJoCo')
            joint.armature = config.armature
            joint.damping = [config.joint_damping, 0.0, 0.0]
            if config.effort_scale > 0.0 and efforts[index] > 0.0:
                limit = config.effort_scale * efforts[index]
                joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
                joint.actfrcrange = [-limit, limit]
            else:  # MuJoCo's URDF import sets the URDF effort as the range: lift it
                joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_FALSE
            act = spec.add_actuator(name=f'{name}_position', target=name,
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=kp)
            act = spec.add_actuator(name=f'{name}_velocity', target=name,
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_velocity(kv=max(kd, 1e-9))
            act = spec.add_actuator(name=f'{name}_torque', target=name,
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_motor()
        try:
            model = spec.compile()
        except Exception as exn:
            raise ModelError(f'MuJoCo cannot compile the edited robot: {exn}') from exn
        # After compiling (fixed links are fused then, and MuJoCo would discard geoms that
        # collide with nothing): every foot geom but the sole box is visual only.
        foot_body_ids = {int(model.body(name).id) for name in foot_bodies}
        sole_ids = {int(model.geom(name).id) for name in SOLE_GEOM_NAMES}
        for geom_id in range(model.ngeom):
            if int(model.geom_bodyid[geom_id]) in foot_body_ids and geom_id not in sole_ids:
                model.geom_contype[geom_id] = 0
                model.geom_conaffinity[geom_id] = 0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, 1280)
        model.vis.global_.offheight = max(model.vis.global_.offheight, 960)

        joint_qpos_adr = np.array([model.joint(n).qposadr[0] for n in robot.joint_names])
        joint_dof_adr = np.array([model.joint(n).dofadr[0] for n in robot.joint_names])
        pin_idx_q = np.array([pin_model.idx_qs[pin_model.getJointId(n)]
                              for n in robot.joint_names])
        pin_idx_v = np.array([pin_model.idx_vs[pin_model.getJointId(n)]
                              for n in robot.joint_names])
        if model.nq != pin_model.nq or model.nv != pin_model.nv:
            raise ModelError(
                f'MuJoCo and pinocchio disagree on the model size: mujoco nq={model.nq}, '
                f'nv={model.nv}; pinocchio nq={pin_model.nq}, nv={pin_model.nv}')
        trunk_id = pin_model.getFrameId(robot.config.trunk_frame)
        trunk_frame = pin_model.frames[trunk_id]
        if pin_model.names[trunk_frame.parentJoint] != 'root_joint' \
                and trunk_frame.parentJoint != 1:
            raise ModelError(
                f'trunk frame {robot.config.trunk_frame!r} must be on the floating base')

        # Instance attributes
        self.robot = robot
        self.config = config
        self.feet = feet
        self.model = model
        self.root_body_id = int(model.body(root.name).id)
        self.sole_geom_ids = tuple(int(model.geom(n).id) for n in SOLE_GEOM_NAMES)
        self.floor_geom_id = int(model.geom(FLOOR_NAME).id)
        self.joint_qpos_adr = joint_qpos_adr
        self.joint_dof_adr = joint_dof_adr
        self.position_actuator_ids = np.array(
            [model.actuator(f'{n}_position').id for n in robot.joint_names])
        self.velocity_actuator_ids = np.array(
            [model.actuator(f'{n}_velocity').id for n in robot.joint_names])
        self.torque_actuator_ids = np.array(
            [model.actuator(f'{n}_torque').id for n in robot.joint_names])
        self.ankle_joints = tuple(n for n in robot.joint_names if n in ankle_joints)
        self._pin_idx_q = pin_idx_q
        self._pin_idx_v = pin_idx_v
        self._rotation_trunk_in_base = np.array(trunk_frame.placement.rotation)
        self._geom_names = tuple(  # URDF collision geoms have no name: use their body's
            model.geom(i).name or f'{model.body(int(model.geom_bodyid[i])).name}/geom{i}'
            for i in range(model.ngeom))

    # ---- state maps ------------------------------------------------------------------------
    def qpos_from_pin(self, q: np.ndarray) -> np.ndarray:
        """MuJoCo qpos of the pinocchio configuration ``q``."""
        q = np.asarray(q, dtype=float)
        qpos = np.zeros(self.model.nq)
        qpos[0:3] = q[0:3]
        qpos[3:7] = [q[6], q[3], q[4], q[5]]
        qpos[self.joint_qpos_adr] = q[self._pin_idx_q]
        return qpos

    def pin_from_qpos(self, qpos: np.ndarray) -> np.ndarray:
        """Pinocchio configuration of the MuJoCo ``qpos`` (unit quaternion)."""
        qpos = np.asarray(qpos, dtype=float)
        q = np.zeros(self.robot.model.nq)
        q[0:3] = qpos[0:3]
        quat = qpos[3:7] / np.linalg.norm(qpos[3:7])
        q[3:7] = [quat[1], quat[2], quat[3], quat[0]]
        q[self._pin_idx_q] = qpos[self.joint_qpos_adr]
        return q

    def qvel_from_pin(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """MuJoCo qvel of the pinocchio velocity ``v`` at configuration ``q``."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        rotation = pin.Quaternion(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix()
        qvel = np.zeros(self.model.nv)
        qvel[0:3] = rotation @ v[0:3]
        qvel[3:6] = v[3:6]
        qvel[self.joint_dof_adr] = v[self._pin_idx_v]
        return qvel

    def pin_v_from_qvel(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Pinocchio velocity of the MuJoCo state (qpos, qvel)."""
        qpos = np.asarray(qpos, dtype=float)
        qvel = np.asarray(qvel, dtype=float)
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, qpos[3:7] / np.linalg.norm(qpos[3:7]))
        v = np.zeros(self.robot.model.nv)
        v[0:3] = rotation.reshape(3, 3).T @ qvel[0:3]
        v[3:6] = qvel[3:6]
        v[self._pin_idx_v] = qvel[self.joint_dof_adr]
        return v

    def joint_positions(self, data: mujoco.MjData) -> np.ndarray:
        """Actuated joint positions in ``robot.joint_names`` order [rad]."""
        return data.qpos[self.joint_qpos_adr].copy()

    def joint_velocities(self, data: mujoco.MjData) -> np.ndarray:
        """Actuated joint velocities in ``robot.joint_names`` order [rad/s]."""
        return data.qvel[self.joint_dof_adr].copy()

    # ---- data ------------------------------------------------------------------------------
    def make_data(self, q: np.ndarray, v: Optional[np.ndarray] = None) -> mujoco.MjData:
        """New MjData at pinocchio state (q, v), forward-computed, targets set to hold q."""
        data = mujoco.MjData(self.model)
        self.set_state(data, q, v)
        self.set_targets(data, self.robot.joint_positions(q),
                         np.zeros(len(self.robot.joint_names)))
        return data

    def set_state(self, data: mujoco.MjData, q: np.ndarray,
                  v: Optional[np.ndarray] = None) -> None:
        """Overwrite the simulated state with the pinocchio state (q, v) and run mj_forward."""
        data.qpos[:] = self.qpos_from_pin(q)
        data.qvel[:] = 0.0 if v is None else self.qvel_from_pin(q, v)
        mujoco.mj_forward(self.model, data)

    def set_targets(self, data: mujoco.MjData, joint_positions: np.ndarray,
                    joint_velocities: np.ndarray,
                    joint_torques: Optional[np.ndarray] = None) -> None:
        """Set the actuator targets, in ``robot.joint_names`` order.

        Args:
            data: The MuJoCo state.
            joint_positions: PD position targets [rad].
            joint_velocities: PD velocity targets [rad/s].
            joint_torques: Feed-forward torques [N m]; None: zero.
        """
        data.ctrl[self.position_actuator_ids] = joint_positions
        data.ctrl[self.velocity_actuator_ids] = joint_velocities
        data.ctrl[self.torque_actuator_ids] = 0.0 if joint_torques is None else joint_torques

    # ---- measurements ----------------------------------------------------------------------
    def com_state(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Measured whole-body COM position [m] and velocity [m/s] in the world."""
        mujoco.mj_subtreeVel(self.model, data)
        body = self.root_body_id
        return data.subtree_com[body].copy(), data.subtree_linvel[body].copy()

    def trunk_rotation(self, data: mujoco.MjData) -> np.ndarray:
        """Rotation trunk -> world (3x3)."""
        base = data.xmat[self.root_body_id].reshape(3, 3)
        return base @ self._rotation_trunk_in_base

    def trunk_tilt(self, data: mujoco.MjData) -> float:
        """Angle between the trunk z axis and the world z axis [rad]."""
        cos_tilt = float(np.clip(self.trunk_rotation(data)[2, 2], -1.0, 1.0))
        return math.acos(cos_tilt)

    def sole_poses(self, data: mujoco.MjData) -> tuple[FootPose, FootPose]:
        """Measured (left, right) sole placements: bottom-face centre and yaw."""
        poses = []
        for geom_id in self.sole_geom_ids:
            rotation = data.geom_xmat[geom_id].reshape(3, 3)
            bottom = data.geom_xpos[geom_id] - rotation[:, 2] * 0.5 * self.config.sole_thickness
            poses.append(FootPose(bottom, math.atan2(rotation[1, 0], rotation[0, 0])))
        return poses[0], poses[1]

    def sole_corners(self, data: mujoco.MjData, geom_id: int) -> np.ndarray:
        """(4, 2) horizontal corners of a sole box, counter-clockwise [m]."""
        rotation = data.geom_xmat[geom_id].reshape(3, 3)
        centre = data.geom_xpos[geom_id]
        half = self.model.geom_size[geom_id]
        corners = []
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            corners.append((centre + rotation @ [sx * half[0], sy * half[1], 0.0])[:2])
        return np.array(corners)

    def contacts(self, data: mujoco.MjData) -> ContactSummary:
        """Summarise the floor contacts: normal force per sole, CoP, other geoms touching."""
        left_id, right_id = self.sole_geom_ids
        forces = {left_id: 0.0, right_id: 0.0}
        moment = np.zeros(2)
        others = set()
        wrench = np.zeros(6)
        for index in range(data.ncon):
            contact = data.contact[index]
            geoms = (int(contact.geom1), int(contact.geom2))
            if self.floor_geom_id not in geoms:
                continue
            other = geoms[1] if geoms[0] == self.floor_geom_id else geoms[0]
            if other not in forces:
                others.add(self._geom_names[other])
                continue
            mujoco.mj_contactForce(self.model, data, index, wrench)
            normal = float(wrench[0])
            if normal <= 0.0:
                continue
            forces[other] += normal
            moment += normal * contact.pos[:2]
        total = forces[left_id] + forces[right_id]
        cop = moment / total if total > 0.0 else None
        return ContactSummary(forces[left_id], forces[right_id], cop, tuple(sorted(others)))

    def sole_wrenches(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """The floor's wrench on each sole, in its sole frame: what a sole F/T sensor measures.

        Sums every floor contact of the sole box: force (x, y, z) [N] and moment about the
        bottom-face centre (x, y, z) [N m], in the axes of the sole (z up, x forward). ``Fz`` is
        the normal force, positive when the floor pushes.

        Returns:
            (left, right) arrays of 6: force then moment.
        """
        out = {geom_id: np.zeros(6) for geom_id in self.sole_geom_ids}
        local = np.zeros(6)
        for index in range(data.ncon):
            contact = data.contact[index]
            geoms = (int(contact.geom1), int(contact.geom2))
            if self.floor_geom_id not in geoms:
                continue
            sole = geoms[1] if geoms[0] == self.floor_geom_id else geoms[0]
            if sole not in out:
                continue
            mujoco.mj_contactForce(self.model, data, index, local)
            frame = contact.frame.reshape(3, 3)  # rows: normal (geom1 -> geom2), tangents
            sign = 1.0 if geoms[1] == sole else -1.0  # on geom2 along the normal
            force = sign * frame.T @ local[:3]
            torque = sign * frame.T @ local[3:]
            rotation = data.geom_xmat[sole].reshape(3, 3)
            centre = data.geom_xpos[sole] - rotation[:, 2] * 0.5 * self.config.sole_thickness
            moment = np.cross(contact.pos - centre, force) + torque
            out[sole] += np.concatenate([rotation.T @ force, rotation.T @ moment])
        left_id, right_id = self.sole_geom_ids
        return out[left_id], out[right_id]


def support_polygon(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise) of 2-D points (monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in np.asarray(points)})
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def polygon_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """Signed distance from a point to the boundary of a CCW convex polygon [m] (> 0 inside)."""
    margin = math.inf
    count = len(polygon)
    for index in range(count):
        a = polygon[index]
        b = polygon[(index + 1) % count]
        edge = b - a
        length = math.hypot(edge[0], edge[1])
        if length == 0.0:
            continue
        # left normal of a CCW edge points inside
        inside = (edge[0] * (point[1] - a[1]) - edge[1] * (point[0] - a[0])) / length
        margin = min(margin, inside)
    return float(margin)
