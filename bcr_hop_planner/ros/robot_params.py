"""The node's robot parameters (``robot.*``) and the values derived from the robot.

:class:`RobotFrames` holds the ``robot.*`` parameters; :func:`load_configured_robot` loads the
robot they describe (sole frames added on a parent frame, joints locked, posture by name);
:func:`resolve_derived` fills in the parameters given as 0 (:data:`DERIVED_FROM_ROBOT`,
:data:`SCALED_HEIGHTS`) from that robot. :mod:`bcr_hop_planner.ros.params` declares the
parameters and re-exports these names. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Optional

from bcr_hop_planner.exceptions import BcrError, ConfigError


#: Parameters whose value 0 means "derived from the robot" (robot/derived.py, hop_bounds):
#: resolved by :func:`resolve_derived` before the dataclasses see them.
DERIVED_FROM_ROBOT = ('start.com_height', 'feet.length', 'feet.width', 'feet.half_separation',
                      'hop.max_takeoff_duration', 'hop.max_landing_duration',
                      'hop.max_flight_apex', 'hop.min_com_height', 'hop.max_com_height',
                      'hop.max_com_offset')
#: Hop heights whose value 0 means "the shipped robot's, scaled by start.com_height / 0.26".
SCALED_HEIGHTS = ('hop.z1', 'hop.z2', 'hop.zT')


@dataclass(frozen=True)
class RobotFrames:
    """The ``robot.*`` parameters.

    Attributes:
        left_sole_frame: Frame at the centre of the left sole.
        right_sole_frame: Frame at the centre of the right sole.
        trunk_frame: Frame whose attitude the trunk task regulates.
        characteristic_length: l of eq. 25 [m]; 0 = derived from the URDF.
        left_sole_parent: Frame the left sole frame is added on ('' = in the URDF).
        right_sole_parent: Frame the right sole frame is added on.
        sole_offset_xyz: Left sole frame in its parent [m] (right: y negated).
        reference_posture: ``'joint: angle, ...'`` [rad]; '' = derived from the ranges.
        locked_joints: ``'joint: angle, ...'`` [rad] held fixed.
    """

    left_sole_frame: str = 'l_sole'
    right_sole_frame: str = 'r_sole'
    trunk_frame: str = 'torso'
    characteristic_length: float = 0.0
    left_sole_parent: str = ''
    right_sole_parent: str = ''
    sole_offset_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    reference_posture: str = ''
    locked_joints: str = ''

    def __post_init__(self) -> None:
        """Check the names are not empty, the length >= 0, the posture strings parse."""
        for name in ('left_sole_frame', 'right_sole_frame', 'trunk_frame'):
            if not getattr(self, name):
                raise ConfigError(f'robot.{name} must name a frame of the URDF, got an empty '
                                  'string')
        if not (math.isfinite(self.characteristic_length) and self.characteristic_length >= 0):
            raise ConfigError(f'robot.characteristic_length must be >= 0 m (0 = from the '
                              f'URDF), got {self.characteristic_length}')
        offset = tuple(float(v) for v in self.sole_offset_xyz)
        if len(offset) != 3:
            raise ConfigError(f'robot.sole_offset_xyz must be [x, y, z] [m], got {offset}')
        object.__setattr__(self, 'sole_offset_xyz', offset)
        try:
            self.robot_config(1.0)
        except BcrError as exn:
            raise ConfigError(f'robot.*: {exn}') from exn

    def robot_config(self, characteristic_length: float) -> Any:
        """The :class:`~bcr_hop_planner.robot.model.RobotConfig` of these parameters."""
        from bcr_hop_planner.robot.model import parse_named_angles, RobotConfig
        return RobotConfig(
            self.left_sole_frame, self.right_sole_frame, self.trunk_frame,
            characteristic_length=characteristic_length,
            left_sole_parent=self.left_sole_parent, right_sole_parent=self.right_sole_parent,
            sole_offset_xyz=self.sole_offset_xyz,
            posture_by_name=parse_named_angles(self.reference_posture,
                                               'robot.reference_posture'),
            locked_joints=parse_named_angles(self.locked_joints, 'robot.locked_joints'))


def robot_frames(merged: Mapping[str, Any]) -> RobotFrames:
    """The ``robot.*`` parameters of ``{name: value}`` (every parameter present)."""
    return RobotFrames(str(merged['robot.left_sole_frame']),
                       str(merged['robot.right_sole_frame']), str(merged['robot.trunk_frame']),
                       float(merged['robot.characteristic_length']),
                       str(merged['robot.left_sole_parent']),
                       str(merged['robot.right_sole_parent']),
                       tuple(merged['robot.sole_offset_xyz']),
                       str(merged['robot.reference_posture']),
                       str(merged['robot.locked_joints']))


def resolve_urdf_path(urdf_path: str) -> str:
    """The URDF file ``urdf_path`` names: as given if it exists, else under a ``share/`` folder.

    A relative path that does not exist from the working directory is looked up under
    ``share/`` of each ``AMENT_PREFIX_PATH`` entry, of ``sys.prefix`` and of the Python
    environment's ``cmeel.prefix`` (where the example-robot-data wheel installs), so a params
    file can name ``example-robot-data/robots/...`` without an absolute path.

    Raises:
        ModelError: No such file (the message lists where it looked).
    """
    import os
    import sys
    import sysconfig

    from bcr_hop_planner.exceptions import ModelError
    if os.path.isfile(urdf_path) or os.path.isabs(urdf_path):
        return urdf_path
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, os.path.join(sysconfig.get_paths()['purelib'], 'cmeel.prefix')]
    tried = [os.path.join(prefix, 'share', urdf_path) for prefix in prefixes]
    for candidate in tried:
        if os.path.isfile(candidate):
            return candidate
    raise ModelError(f'urdf_path={urdf_path!r} not found, neither from the working directory '
                     f'nor at {tried}')


def load_robot_from_frames(frames: RobotFrames, urdf_path: str = '',
                           urdf_xml: Optional[str] = None) -> Any:
    """Load a robot with the ``robot.*`` parameters (see :func:`load_configured_robot`)."""
    from dataclasses import replace

    from bcr_hop_planner.robot.model import default_urdf_path, describe, load_robot, RobotModel
    source = ({'urdf_xml': urdf_xml} if urdf_xml is not None
              else {'urdf_path': resolve_urdf_path(urdf_path) if urdf_path
                    else default_urdf_path()})
    robot_config = frames.robot_config(frames.characteristic_length or 1.0)
    robot = load_robot(**source, config=robot_config)
    if frames.characteristic_length == 0.0:  # the same parsed model, with l from its height
        robot = RobotModel(robot.model, replace(
            robot_config, characteristic_length=float(describe(robot)['height_upright_m'])),
            robot.urdf_xml, robot.model_urdf_xml, robot.urdf_path)
    return robot


def load_configured_robot(config: Any, urdf_xml: Optional[str] = None) -> Any:
    """Load the node's robot with the ``robot.*`` parameters.

    The URDF is ``urdf_xml`` (a robot_description message) if given, else ``urdf_path``, else
    the shipped robot's. Sole frames are added when ``robot.left_sole_parent`` is set, the
    ``robot.locked_joints`` made fixed, the posture taken from ``robot.reference_posture``.

    Raises:
        ModelError: Unreadable URDF, or a frame that is not in it (the message lists candidate
            frames).
    """
    return load_robot_from_frames(config.robot, config.urdf_path, urdf_xml)


def resolve_derived(merged: Mapping[str, Any], robot: Any = None,
                    frames: Optional[RobotFrames] = None) -> tuple[dict[str, Any],
                                                                   dict[str, float]]:
    """Replace the parameters given as 0 that are derived from the robot by their values.

    * ``start.com_height``: :func:`~bcr_hop_planner.robot.derived.standing_com_height`;
    * ``feet.length`` / ``feet.width``: :func:`~bcr_hop_planner.robot.derived.sole_size`
      (the collision primitives on the sole plane); ``feet.half_separation``:
      :func:`~bcr_hop_planner.robot.derived.half_separation`;
    * ``hop.z1``, ``hop.z2``, ``hop.zT``: the shipped robot's times ``start.com_height /
      0.26`` (:func:`~bcr_hop_planner.robot.derived.scaled_heights`);
    * the auto-timing bounds ``hop.max_takeoff_duration`` ... ``hop.max_com_offset``:
      :func:`~bcr_hop_planner.robot.hop_bounds.hop_bounds` at the COM height ``hop.z1``.

    Args:
        merged: Every parameter's value.
        robot: The robot; None: loaded from ``urdf_path`` and ``robot.*`` if needed.
        frames: The ``robot.*`` parameters of ``merged`` (built from it if None).

    Returns:
        (the values with the derived ones filled in, ``{name: derived value}``).
    """
    out = dict(merged)
    derived: dict[str, float] = {}
    needs_robot = [name for name in DERIVED_FROM_ROBOT if out[name] == 0.0]
    if not needs_robot and not any(out[name] == 0.0 for name in SCALED_HEIGHTS):
        return out, derived
    if needs_robot and robot is None:
        robot = load_robot_from_frames(frames or robot_frames(out), str(out['urdf_path']))
    from bcr_hop_planner.robot import derived as robot_derived
    from bcr_hop_planner.robot.hop_bounds import hop_bounds

    def fill(name: str, value: float) -> None:
        out[name] = derived[name] = float(value)

    if out['start.com_height'] == 0.0:
        fill('start.com_height', robot_derived.standing_com_height(robot))
    if out['feet.length'] == 0.0 or out['feet.width'] == 0.0:
        length, width = robot_derived.sole_size(robot)
        for name, value in (('feet.length', length), ('feet.width', width)):
            if out[name] == 0.0:
                fill(name, value)
    if out['feet.half_separation'] == 0.0:
        fill('feet.half_separation', robot_derived.half_separation(robot))
    scaled = robot_derived.scaled_heights(float(out['start.com_height']))
    for name in SCALED_HEIGHTS:
        if out[name] == 0.0:
            fill(name, scaled[name[len('hop.'):]])
    bounds = [name for name in DERIVED_FROM_ROBOT if name.startswith('hop.')
              and out[name] == 0.0]
    if bounds:
        values = hop_bounds(robot, com_height=float(out['hop.z1']),
                            gravity=float(out['hop.gravity']))
        for name in bounds:
            fill(name, values[name[len('hop.'):]])
    return out, derived
