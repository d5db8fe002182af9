"""Robot model layer: load any humanoid URDF with a floating base and name its key frames.

This is the only module that parses URDF. A :class:`RobotConfig` names the two sole frames, the
trunk frame and (optionally) the order in which actuated joints are published; the same code
serves the shipped UT-mu2-like robot and any other biped (e.g. Talos or Unitree G1 from
example-robot-data). A URDF without sole frames gets them from the config: a frame added to
the model on a parent frame at an offset (``RobotConfig.left_sole_parent``,
``sole_offset_xyz``). :mod:`bcr_hop_planner.robot.derived` derives the rest (sole size,
standing COM height) from the model.

Conventions: pinocchio's free-flyer, so ``q = [base position (3), base quaternion xyzw (4),
joint positions]`` and ``v = [base linear (3), base angular (3), joint velocities]`` in the
base (LOCAL) frame. Sole frames sit at the sole centre, on the ground plane when standing, with
z up and x forward. Placements ``oMf`` read "frame f in the world o".
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import ModelError
from bcr_hop_planner.robot.urdf_edit import _named_angles, lock_joints
from bcr_hop_planner.robot.urdf_edit import parse_named_angles  # noqa: F401  (re-exported)

#: Fraction of the way from the neutral joint position to the middle of the joint range used as
#: the posture reference when the config gives none (bends knees away from their singularity).
SEED_FRACTION_TO_MID_RANGE = 0.25


@dataclass(frozen=True)
class RobotConfig:
    """Names of the frames the IK needs, and the published joint order.

    Attributes:
        left_sole_frame: Frame at the centre of the left sole (z up, on the ground).
        right_sole_frame: Frame at the centre of the right sole.
        trunk_frame: Frame whose attitude the trunk task regulates (roll = pitch = 0).
        joint_names: Order of the actuated joints (every 1-DoF joint exactly once);
            ``None`` keeps the URDF (pinocchio) order.
        characteristic_length: l of eq. 25, e.g. the robot height [m], > 0.
        reference_posture: Weak posture target, one angle per entry of ``joint_names`` (or the
            URDF order) [rad]; ``None`` moves each joint a quarter of the way from 0 to the
            middle of its range, which bends knees off their stretched singularity.
        left_sole_parent: For a URDF without a left sole frame: the frame (e.g. the ankle
            link) on which ``left_sole_frame`` is added, at ``sole_offset_xyz``; '' = the
            URDF has the sole frame.
        right_sole_parent: The same for the right sole (offset mirrored: y negated).
        sole_offset_xyz: Position of the left sole frame in its parent frame (x forward,
            z up; same orientation as the parent) [m]; the right sole's is (x, -y, z).
        posture_by_name: ``((joint, angle [rad]), ...)``: the reference posture by joint
            name, every joint not named at 0 (clipped to its limits); used when
            ``reference_posture`` is None and this is not empty.
        locked_joints: ``((joint, angle [rad]), ...)``: joints made fixed at that angle in
            the URDF before it is parsed (:func:`lock_joints`): the IK, the node's outputs
            and the simulator then see the robot without them (e.g. a humanoid's arms and
            waist, held in place).
    """

    left_sole_frame: str = 'l_sole'
    right_sole_frame: str = 'r_sole'
    trunk_frame: str = 'torso'
    joint_names: tuple[str, ...] | None = None
    characteristic_length: float = 0.54
    reference_posture: tuple[float, ...] | None = None
    left_sole_parent: str = ''
    right_sole_parent: str = ''
    sole_offset_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    posture_by_name: tuple[tuple[str, float], ...] = ()
    locked_joints: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        """Validate types, the sole parents and offset, and the characteristic length."""
        for name in ('left_sole_frame', 'right_sole_frame', 'trunk_frame'):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ModelError(f'{name} must be a non-empty frame name, '
                                 f'got {getattr(self, name)!r}')
        for name in ('left_sole_parent', 'right_sole_parent'):
            if not isinstance(getattr(self, name), str):
                raise ModelError(f'{name} must be a frame name or empty, '
                                 f'got {getattr(self, name)!r}')
        if bool(self.left_sole_parent) != bool(self.right_sole_parent):
            raise ModelError('give both sole parents or neither, got '
                             f'left_sole_parent={self.left_sole_parent!r} '
                             f'right_sole_parent={self.right_sole_parent!r}')
        try:
            offset = tuple(float(v) for v in self.sole_offset_xyz)
        except (TypeError, ValueError) as exn:
            raise ModelError(f'sole_offset_xyz must be 3 numbers [m], got '
                             f'{self.sole_offset_xyz!r}') from exn
        if len(offset) != 3 or not all(math.isfinite(v) and abs(v) <= 1.0 for v in offset):
            raise ModelError(f'sole_offset_xyz must be 3 finite numbers within 1 m, got '
                             f'{self.sole_offset_xyz!r}')
        if any(offset) and not self.left_sole_parent:
            raise ModelError(f'sole_offset_xyz={offset} needs left_sole_parent and '
                             'right_sole_parent (the frames the soles are added on)')
        object.__setattr__(self, 'sole_offset_xyz', offset)
        for name in ('posture_by_name', 'locked_joints'):
            object.__setattr__(self, name, _named_angles(name, getattr(self, name)))
        if self.joint_names is not None:
            names = tuple(self.joint_names)
            if not all(isinstance(n, str) for n in names):
                raise ModelError(f'joint_names must be strings, got {names!r}')
            if len(set(names)) != len(names):
                raise ModelError(f'joint_names has duplicates: {names!r}')
            object.__setattr__(self, 'joint_names', names)
        length = float(self.characteristic_length)
        if not math.isfinite(length) or length <= 0.0:
            raise ModelError(f'characteristic_length must be > 0 m, got {length=}')
        object.__setattr__(self, 'characteristic_length', length)
        if self.reference_posture is not None:
            posture = tuple(float(v) for v in self.reference_posture)
            if not all(math.isfinite(v) for v in posture):
                raise ModelError(f'reference_posture must be finite, got {posture!r}')
            object.__setattr__(self, 'reference_posture', posture)


_SOLE_WORDS = ('sole', 'foot', 'ankle', 'toe')
_TRUNK_WORDS = ('torso', 'trunk', 'pelvis', 'chest', 'waist', 'base')
MAX_CANDIDATES = 16


def candidate_frames(model: pin.Model, key: str) -> list[str]:
    """Frames that could be meant by a missing ``key`` frame, for the error message.

    Sole frames: names with sole, foot, ankle or toe, and the frames of the leaf joints (the
    ends of the kinematic tree: feet, hands). Trunk frame: names with torso, trunk, pelvis,
    chest, waist or base, and the frames on the floating base. At most 16: the names with
    those words first (sorted), then the others (sorted).

    Args:
        model: The pinocchio model.
        key: ``'left_sole_frame'``, ``'right_sole_frame'`` or ``'trunk_frame'``.
    """
    if key == 'trunk_frame':
        words, joints = _TRUNK_WORDS, {1}
    else:
        words = _SOLE_WORDS
        parents = {int(model.parents[j]) for j in range(1, model.njoints)}
        joints = {j for j in range(2, model.njoints) if j not in parents}
    named = sorted({f.name for f in model.frames if any(w in f.name.lower() for w in words)})
    ends = sorted({f.name for f in model.frames if int(f.parentJoint) in joints
                   and f.type == pin.FrameType.BODY} - set(named))
    return (named + ends)[:MAX_CANDIDATES]


def _with_sole_frames(model: pin.Model, config: RobotConfig) -> pin.Model:
    """A copy of ``model`` with the two sole frames added on their parents (RobotConfig)."""
    model = pin.Model(model)
    x, y, z = config.sole_offset_xyz
    for key, parent_name, offset in (
            ('left_sole_frame', config.left_sole_parent, (x, y, z)),
            ('right_sole_frame', config.right_sole_parent, (x, -y, z))):
        name = getattr(config, key)
        side = key.split('_')[0]
        if model.existFrame(name):
            raise ModelError(f'{key}={name!r} is already a frame of model {model.name!r}: '
                             f'leave {side}_sole_parent empty to use it, or name the added '
                             'frame differently')
        if not model.existFrame(parent_name):
            raise ModelError(f'{side}_sole_parent={parent_name!r} is not a frame of model '
                             f'{model.name!r}; candidate frames: '
                             f'{candidate_frames(model, key)}')
        parent_id = model.getFrameId(parent_name)
        parent = model.frames[parent_id]
        placement = parent.placement * pin.SE3(np.eye(3), np.array(offset, dtype=float))
        model.addFrame(pin.Frame(name, parent.parentJoint, parent_id, placement,
                                 pin.FrameType.OP_FRAME))
    return model


def _read_only(array: np.ndarray) -> np.ndarray:
    array = np.array(array, dtype=float)
    array.setflags(write=False)
    return array


class RobotModel:
    """A floating-base humanoid: pinocchio model + data, frame ids and joint bookkeeping.

    Build it with :func:`load_robot` or :func:`default_robot`. Pinocchio ``data`` is owned by
    the model object and reused by the IK; it is not thread-safe.

    Attributes:
        model: The pinocchio model (free-flyer root).
        data: A pinocchio data for ``model`` (scratch space for the kinematics here).
        config: The :class:`RobotConfig` used to load it.
        joint_names: Published order of the actuated joints.
        joint_q_indices: Index in ``q`` of each joint of ``joint_names``.
        joint_v_indices: Index in ``v`` of each joint of ``joint_names``.
        mass: Total mass [kg].
        nq: Configuration size (7 + number of joints).
        nv: Tangent size (6 + number of joints).
        joint_position_lower: Lower position limits, ``joint_names`` order [rad or m].
        joint_position_upper: Upper position limits [rad or m].
        joint_velocity_limit: Velocity limits [rad/s or m/s].
        joint_effort_limit: Effort limits [N m or N].
        left_sole_frame_id / right_sole_frame_id / trunk_frame_id: pinocchio frame ids.
        reference_posture: Weak posture target in ``joint_names`` order [rad].
        characteristic_length: l of eq. 25 [m].
        urdf_xml: URDF text of the model as given (before ``config.locked_joints``), or None.
        model_urdf_xml: The URDF text the model was built from (joints locked), or None.
        urdf_path: The URDF file, if the model came from one (to find its meshes), or None.
    """

    model: pin.Model
    data: pin.Data
    config: RobotConfig
    joint_names: tuple[str, ...]
    joint_q_indices: np.ndarray
    joint_v_indices: np.ndarray
    mass: float
    nq: int
    nv: int
    joint_position_lower: np.ndarray
    joint_position_upper: np.ndarray
    joint_velocity_limit: np.ndarray
    joint_effort_limit: np.ndarray
    left_sole_frame_id: int
    right_sole_frame_id: int
    trunk_frame_id: int
    reference_posture: np.ndarray
    characteristic_length: float
    urdf_xml: str | None
    model_urdf_xml: str | None
    urdf_path: str | None

    def __init__(self, model: pin.Model, config: RobotConfig, urdf_xml: str | None = None,
                 model_urdf_xml: str | None = None, urdf_path: str | None = None) -> None:
        """Check the model against the config and index its joints.

        Args:
            model: A pinocchio model whose root joint is a free flyer.
            config: Frame names and joint order.
            urdf_xml: The URDF text the model came from (kept for geometry queries).
            model_urdf_xml: That text with ``config.locked_joints`` fixed (default:
                ``urdf_xml`` when nothing is locked).
            urdf_path: The URDF file, if any.

        Raises:
            ModelError: Missing frames, unsupported joints, bad joint order or posture size.
        """
        if model.njoints < 2 or model.joints[1].shortname() != 'JointModelFreeFlyer':
            raise ModelError('the model root joint must be a free flyer (floating base), got '
                             f'{model.joints[1].shortname() if model.njoints > 1 else None!r}')
        if config.left_sole_parent:
            model = _with_sole_frames(model, config)
        frame_ids = {}
        for key in ('left_sole_frame', 'right_sole_frame', 'trunk_frame'):
            name = getattr(config, key)
            if not model.existFrame(name):
                hint = '' if key == 'trunk_frame' or config.left_sole_parent else (
                    '; a URDF without sole frames: set left_sole_parent / right_sole_parent '
                    '(e.g. the ankle links) and sole_offset_xyz to add them')
                raise ModelError(f'{key}={name!r} is not a frame of model {model.name!r}; '
                                 f'candidate frames: {candidate_frames(model, key)}{hint}')
            frame_ids[key] = model.getFrameId(name)
        urdf_joints = []
        for joint_id in range(2, model.njoints):
            joint = model.joints[joint_id]
            if joint.nq != 1 or joint.nv != 1:
                raise ModelError(f'joint {model.names[joint_id]!r} has nq={joint.nq}, '
                                 f'nv={joint.nv}; only 1-DoF (revolute/prismatic) joints are '
                                 'supported besides the floating base')
            urdf_joints.append(model.names[joint_id])
        if config.joint_names is None:
            names = tuple(urdf_joints)
        else:
            names = config.joint_names
            missing = sorted(set(urdf_joints) - set(names))
            unknown = sorted(set(names) - set(urdf_joints))
            if missing or unknown:
                raise ModelError(f'joint_names must list every actuated joint once: '
                                 f'{missing=} {unknown=}')
        ids = [model.getJointId(n) for n in names]
        q_idx = np.array([model.joints[i].idx_q for i in ids], dtype=int)
        v_idx = np.array([model.joints[i].idx_v for i in ids], dtype=int)
        lower = np.array(model.lowerPositionLimit)[q_idx]
        upper = np.array(model.upperPositionLimit)[q_idx]
        if np.any(~np.isfinite(lower)) or np.any(~np.isfinite(upper)) or (lower > upper).any():
            raise ModelError(f'joint position limits must be finite with lower <= upper, got '
                             f'{lower.tolist()=} {upper.tolist()=}')
        if config.reference_posture is None and config.posture_by_name:
            unknown = sorted(set(n for n, _ in config.posture_by_name) - set(names))
            if unknown:
                raise ModelError(f'posture_by_name names {unknown}, not joints of model '
                                 f'{model.name!r}; joints: {list(names)}')
            by_name = dict(config.posture_by_name)
            posture = np.clip(np.array([by_name.get(n, 0.0) for n in names]), lower, upper)
        elif config.reference_posture is None:
            neutral = np.clip(np.zeros(len(names)), lower, upper)
            posture = neutral + SEED_FRACTION_TO_MID_RANGE * (0.5 * (lower + upper) - neutral)
        else:
            posture = np.array(config.reference_posture)
            if posture.shape != (len(names),):
                raise ModelError(f'reference_posture must have {len(names)} entries (one per '
                                 f'joint), got {posture.shape[0]}')
            posture = np.clip(posture, lower, upper)
        mass = float(sum(inertia.mass for inertia in model.inertias))
        if not mass > 0.0:
            raise ModelError(f'the model must have a positive mass, got {mass=}')
        # Instance attributes
        self.model = model
        self.data = model.createData()
        self.config = config
        self.joint_names = names
        self.joint_q_indices = _read_only(q_idx).astype(int)
        self.joint_v_indices = _read_only(v_idx).astype(int)
        self.joint_q_indices.setflags(write=False)
        self.joint_v_indices.setflags(write=False)
        self.mass = mass
        self.nq = int(model.nq)
        self.nv = int(model.nv)
        self.joint_position_lower = _read_only(lower)
        self.joint_position_upper = _read_only(upper)
        self.joint_velocity_limit = _read_only(np.array(model.velocityLimit)[v_idx])
        self.joint_effort_limit = _read_only(np.array(model.effortLimit)[v_idx])
        self.left_sole_frame_id = int(frame_ids['left_sole_frame'])
        self.right_sole_frame_id = int(frame_ids['right_sole_frame'])
        self.trunk_frame_id = int(frame_ids['trunk_frame'])
        self.reference_posture = _read_only(posture)
        self.characteristic_length = config.characteristic_length
        self.urdf_xml = urdf_xml
        self.model_urdf_xml = model_urdf_xml if model_urdf_xml is not None or \
            urdf_xml is None else lock_joints(urdf_xml, config.locked_joints)
        self.urdf_path = urdf_path

    # ---- configuration helpers -------------------------------------------------------------
    def check_configuration(self, q: np.ndarray, name: str = 'q') -> np.ndarray:
        """Return ``q`` as a float array after checking its size and finiteness.

        Raises:
            ModelError: Wrong size or non-finite entries.
        """
        array = np.asarray(q, dtype=float).reshape(-1)
        if array.shape != (self.nq,):
            raise ModelError(f'{name} must have nq={self.nq} entries, got {array.shape[0]}')
        if not np.isfinite(array).all():
            raise ModelError(f'{name} must be finite, got {name}={array.tolist()}')
        return array

    def joint_positions(self, q: np.ndarray) -> np.ndarray:
        """Actuated joint positions in ``joint_names`` order [rad or m]."""
        return self.check_configuration(q)[self.joint_q_indices].copy()

    def configuration_from_joints(self, base_transform_to_world: np.ndarray,
                                  joint_positions: np.ndarray) -> np.ndarray:
        """Build a full ``q`` from a 4x4 base pose and joint positions (``joint_names`` order)."""
        transform = np.asarray(base_transform_to_world, dtype=float)
        joints = np.asarray(joint_positions, dtype=float).reshape(-1)
        if transform.shape != (4, 4) or joints.shape != (len(self.joint_names),):
            raise ModelError(f'expected a 4x4 transform and {len(self.joint_names)} joints, got '
                             f'{transform.shape=} {joints.shape=}')
        q = np.zeros(self.nq)
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3(transform[:3, :3], transform[:3, 3]))
        q[self.joint_q_indices] = joints
        return q

    def reference_configuration(self) -> np.ndarray:
        """Base at the origin, joints at the reference posture (soles not yet on the ground)."""
        return self.configuration_from_joints(np.eye(4), self.reference_posture)

    # ---- kinematics (use the model's own data) ---------------------------------------------
    def _kinematics(self, q: np.ndarray) -> None:
        q = self.check_configuration(q)
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def com_position(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass in the world [m]."""
        q = self.check_configuration(q)
        return np.array(pin.centerOfMass(self.model, self.data, q, False))

    def frame_transform(self, q: np.ndarray, frame: str | int) -> np.ndarray:
        """4x4 pose of a frame (name or id) in the world."""
        self._kinematics(q)
        frame_id = frame if isinstance(frame, (int, np.integer)) else self._frame_id(frame)
        return np.array(self.data.oMf[int(frame_id)].homogeneous)

    def left_sole_transform(self, q: np.ndarray) -> np.ndarray:
        """4x4 pose of the left sole in the world."""
        return self.frame_transform(q, self.left_sole_frame_id)

    def right_sole_transform(self, q: np.ndarray) -> np.ndarray:
        """4x4 pose of the right sole in the world."""
        return self.frame_transform(q, self.right_sole_frame_id)

    def trunk_transform(self, q: np.ndarray) -> np.ndarray:
        """4x4 pose of the trunk frame in the world."""
        return self.frame_transform(q, self.trunk_frame_id)

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise ModelError(f'frame {name!r} is not in model {self.model.name!r}')
        return int(self.model.getFrameId(name))


def describe(robot: RobotModel) -> dict:
    """Measured specifications of a robot (for the README table): size, mass, COM, limits.

    Upright means every joint at 0 (clipped to its limits) with the soles on z = 0; the
    height is the top of the collision boxes and cylinders (the highest joint when there is no
    URDF text or its meshes cannot be found).
    """
    joints = np.clip(np.zeros(len(robot.joint_names)), robot.joint_position_lower,
                     robot.joint_position_upper)
    q = robot.configuration_from_joints(np.eye(4), joints)
    q[2] -= 0.5 * (robot.left_sole_transform(q)[2, 3] + robot.right_sole_transform(q)[2, 3])
    left = robot.left_sole_transform(q)[:3, 3]
    right = robot.right_sole_transform(q)[:3, 3]
    pin.forwardKinematics(robot.model, robot.data, q)
    top = max(float(robot.data.oMi[i].translation[2]) for i in range(1, robot.model.njoints))
    geometry = None
    if robot.model_urdf_xml is not None:  # top of the collision boxes and cylinders
        try:
            geometry = pin.buildGeomFromUrdfString(robot.model, robot.model_urdf_xml,
                                                   pin.GeometryType.COLLISION)
        except ValueError:  # meshes that cannot be found (package:// URIs): joints only
            geometry = None
    if geometry is not None:
        geometry_data = geometry.createData()
        pin.updateGeometryPlacements(robot.model, robot.data, geometry, geometry_data)
        corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
        for index, obj in enumerate(geometry.geometryObjects):
            shape = obj.geometry
            if hasattr(shape, 'halfSide'):
                half = np.array(shape.halfSide)
            elif hasattr(shape, 'halfLength'):
                half = np.array([shape.radius, shape.radius, shape.halfLength])
            else:
                continue
            placement = geometry_data.oMg[index]
            top = max(top, float((placement.rotation @ (corners * half).T)[2].max()
                                 + placement.translation[2]))
    bodies = {robot.model.names[i]: float(robot.model.inertias[i].mass)
              for i in range(1, robot.model.njoints)}
    return {
        'name': robot.model.name,
        'joints': len(robot.joint_names),
        'nq': robot.nq,
        'nv': robot.nv,
        'mass_kg': robot.mass,
        'com_upright_m': robot.com_position(q).tolist(),
        'height_upright_m': top,
        'left_sole_upright_m': left.tolist(),
        'right_sole_upright_m': right.tolist(),
        'mass_per_joint_body_kg': bodies,
        'position_limits_rad': dict(zip(robot.joint_names, zip(
            robot.joint_position_lower.tolist(), robot.joint_position_upper.tolist()))),
        'velocity_limits_rad_s': dict(zip(robot.joint_names,
                                          robot.joint_velocity_limit.tolist())),
        'effort_limits_nm': dict(zip(robot.joint_names, robot.joint_effort_limit.tolist())),
        'characteristic_length_m': robot.characteristic_length,
    }


def _parse(urdf_path: str | None, urdf_xml: str | None,
           locked: tuple[tuple[str, float], ...] = ()) -> tuple[pin.Model, str, str]:
    if (urdf_path is None) == (urdf_xml is None):
        raise ModelError(f'give exactly one of urdf_path or urdf_xml, got {urdf_path=} and '
                         f'urdf_xml={"<text>" if urdf_xml is not None else None}')
    if urdf_path is not None:
        if not os.path.isfile(urdf_path):
            raise ModelError(f'URDF file not found: {urdf_path=}')
        with open(urdf_path, encoding='utf-8') as stream:
            urdf_xml = stream.read()
    if not isinstance(urdf_xml, str) or '<robot' not in urdf_xml:
        raise ModelError('urdf_xml is not URDF text (no <robot> element): '
                         f'{str(urdf_xml)[:80]!r}')
    try:
        import xml.etree.ElementTree as ElementTree
        ElementTree.fromstring(urdf_xml.encode('utf-8') if urdf_xml.lstrip().startswith('<?xml')
                               else urdf_xml)
    except ElementTree.ParseError as exn:
        raise ModelError(f'malformed URDF XML ({urdf_path or "robot_description"}): {exn}') \
            from exn
    model_xml = lock_joints(urdf_xml, locked)
    try:
        return pin.buildModelFromXML(model_xml, pin.JointModelFreeFlyer()), urdf_xml, model_xml
    except (RuntimeError, ValueError) as exn:
        raise ModelError(f'pinocchio cannot build a model from the URDF '
                         f'({urdf_path or "robot_description"}): {exn}') from exn


def load_robot(urdf_path: str | None = None, urdf_xml: str | None = None,
               config: RobotConfig | None = None) -> RobotModel:
    """Load a humanoid from a URDF file or a ``robot_description`` string.

    Args:
        urdf_path: Path to a URDF file (no meshes are loaded).
        urdf_xml: URDF text, e.g. the ``robot_description`` parameter.
        config: Frame names and joint order; ``RobotConfig()`` (the shipped robot's names)
            when None.

    Returns:
        The robot model, with a free-flyer root.

    Raises:
        ModelError: Both or neither source given, missing file, malformed XML, missing frames.
    """
    config = RobotConfig() if config is None else config
    if not isinstance(config, RobotConfig):
        raise ModelError(f'config must be a RobotConfig, got {type(config).__name__}')
    model, text, model_text = _parse(urdf_path, urdf_xml, config.locked_joints)
    return RobotModel(model, config, text, model_text,
                      None if urdf_path is None else os.path.abspath(urdf_path))


def default_urdf_path() -> str:
    """Path of the shipped UT-mu2-like URDF."""
    return os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'data',
                        'ut_mu2.urdf')


def default_robot() -> RobotModel:
    """The shipped UT-mu2-like robot (20 joints, 0.54 m, 7.5 kg)."""
    return load_robot(default_urdf_path(), config=RobotConfig())


if __name__ == '__main__':
    import json
    print(json.dumps(describe(default_robot()), indent=1))
