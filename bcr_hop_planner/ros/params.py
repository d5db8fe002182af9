"""The node's ROS parameters: one spec per parameter, descriptors, validation, the node config.

The hop parameters are a view of :class:`~bcr_hop_planner.planning.config.HopParams`
(``hop.<field>``) and :class:`~bcr_hop_planner.planning.config.FootGeometry` (``feet.<field>``),
the IK weights of :class:`~bcr_hop_planner.robot.ik.IkWeights` (``ik.<field>``, read-only); the
node parameters (``control_rate_hz``, ``world_frame``, ...) complete them. Every parameter is
declared with a ``ParameterDescriptor`` (description with its unit, range where ROS supports one,
read-only where a change needs a restart). The on-set callback (:func:`validate_changes`) rebuilds
the whole configuration with the new values and rejects the change with the ``ConfigError`` message
as the reason, so cross-field rules (``T1 < T2 < T``) are enforced too.

Write floating-point values with a decimal point in YAML (``T1: 0.2``): ROS parameters are
typed and an integer literal does not set a double parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
import re
from typing import Any, Callable, Iterable, Mapping, Optional

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)

from bcr_hop_planner.planning.config import (FootGeometry, HopParams, SHIPPED_HOP_PARAMS,
                                            StartState, standing_start)
from bcr_hop_planner.control.controller import ControllerSettings
from bcr_hop_planner.exceptions import BcrError, ConfigError
from bcr_hop_planner.robot.ik import IK_METHODS, IkWeights
from bcr_hop_planner.ros.robot_params import (DERIVED_FROM_ROBOT, load_configured_robot,
                                              load_robot_from_frames, resolve_derived,
                                              resolve_urdf_path, robot_frames, RobotFrames,
                                              SCALED_HEIGHTS)

# re-exported: the robot.* parameters and the derived values live in ros/robot_params.py
__all__ = ['config_from_values', 'declare_parameters', 'DERIVED_FROM_ROBOT',
           'load_configured_robot', 'load_robot_from_frames', 'NodeConfig', 'PARAMETER_SPECS',
           'resolve_derived', 'resolve_urdf_path', 'robot_frames', 'RobotFrames',
           'SCALED_HEIGHTS', 'validate_changes']

HOP_PREFIX = 'hop.'
FEET_PREFIX = 'feet.'
IK_PREFIX = 'ik.'


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter.

    Attributes:
        name: Full parameter name (``hop.T1``).
        default: Default value (its Python type sets the ROS type).
        unit: Unit shown in the docs and the YAML comment ('-' if none).
        description: What it is.
        low: Inclusive lower bound (ROS range), None if unbounded.
        high: Inclusive upper bound, None if unbounded.
        read_only: Needs a restart to change.
        choices: Allowed strings (checked by the on-set callback).
    """

    name: str
    default: Any
    unit: str
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    read_only: bool = False
    choices: tuple[str, ...] = ()

    @property
    def ros_type(self) -> int:
        """The rcl_interfaces ParameterType of the default."""
        value = self.default
        if isinstance(value, bool):
            return ParameterType.PARAMETER_BOOL
        if isinstance(value, int):
            return ParameterType.PARAMETER_INTEGER
        if isinstance(value, float):
            return ParameterType.PARAMETER_DOUBLE
        if isinstance(value, str):
            return ParameterType.PARAMETER_STRING
        return ParameterType.PARAMETER_DOUBLE_ARRAY

    def descriptor(self) -> ParameterDescriptor:
        """Return the ROS descriptor (description, range, read-only)."""
        text = f'{self.description} [{self.unit}]'
        if self.choices:
            text += f'; one of {list(self.choices)}'
        descriptor = ParameterDescriptor(name=self.name, type=self.ros_type, description=text,
                                         read_only=self.read_only)
        if self.low is not None and self.high is not None:
            if self.ros_type == ParameterType.PARAMETER_INTEGER:
                descriptor.integer_range = [IntegerRange(
                    from_value=int(self.low), to_value=int(self.high), step=1)]
            elif self.ros_type == ParameterType.PARAMETER_DOUBLE:
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor


# Ranges of the dataclass fields (ROS checks them before the on-set callback); fields not
# listed get no ROS range and are checked by the dataclass only.
_RANGES: dict[str, tuple[float, float]] = {
    'T1': (0.01, 5.0), 'T2': (0.02, 5.0), 'T': (0.03, 10.0),
    'z1': (0.0, 3.0), 'z2': (0.0, 3.0), 'zT': (0.0, 3.0), 'beta': (0.01, 50.0),
    'lift_height': (0.0, 1.0), 'gravity': (0.1, 50.0), 'zmp_margin': (0.0, 0.2),
    'fz_margin': (0.0, 50.0), 'rkg_steps_per_phase': (2, 100000), 'fz_window': (0.0, 1.0),
    'max_hop_distance': (0.0, 10.0), 'max_yaw_change': (0.0, 2.0 * math.pi),
    'max_ground_change': (0.0, 2.0), 'max_takeoff_duration': (0.0, 5.0),
    'max_landing_duration': (0.0, 5.0), 'max_flight_apex': (0.0, 1.0),
    'min_com_height': (0.0, 3.0), 'max_com_height': (0.0, 3.0), 'max_com_offset': (0.0, 1.0),
    'length': (0.0, 1.0), 'width': (0.0, 1.0), 'half_separation': (0.0, 1.0),
}
# Ranges of the IkWeights fields (ik.<field>).
_IK_RANGES: dict[str, tuple[float, float]] = {
    'com': (0.0, 1000.0), 'feet': (0.0, 1000.0), 'trunk_attitude': (0.0, 1000.0),
    'angular_momentum': (0.0, 1000.0), 'posture': (0.0, 1.0), 'damping': (1e-12, 1.0),
    'max_iterations': (1, 100), 'com_tolerance': (1e-12, 1.0), 'sole_tolerance': (1e-12, 1.0),
    'soft_tolerance': (1e-12, 1.0), 'step_tolerance': (1e-12, 1.0),
    'soft_progress': (1e-6, 1.0), 'limit_passes': (0, 100),
    'acceleration_limit': (1e-3, 1e9), 'braking_fraction': (1e-3, 1.0),
    'active_set_passes': (1, 100),
}
_CHOICES = {'vertical_mode': ('default', 'paper'), 'zmp_mode': ('constrained', 'closed_form'),
            'timing': ('auto', 'fixed'),
            'method': IK_METHODS}
_ATTRIBUTE = re.compile(r'^        (\w+): (.*)$')
_UNIT = re.compile(r'\s*\[(?!\s*-?[\d.]+\s*,)([^\]]+)\]')


def _attribute_docs(cls: type) -> dict[str, tuple[str, str]]:
    """Return ``{field: (unit, description)}`` parsed from the class docstring's Attributes."""
    docs: dict[str, list[str]] = {}
    current = None
    in_attributes = False
    for raw in (cls.__doc__ or '').splitlines():
        if raw.strip() == 'Attributes:':
            in_attributes = True
            continue
        if not in_attributes:
            continue
        match = _ATTRIBUTE.match(raw)
        if match:
            current = match.group(1)
            docs[current] = [match.group(2).strip()]
        elif current is not None and raw.startswith('            '):
            docs[current].append(raw.strip())
        elif raw.strip():
            current = None
    out = {}
    for name, parts in docs.items():
        text = ' '.join(parts)
        # units are in brackets; an interval like [0, 1] is not a unit
        unit_match = _UNIT.search(text)
        unit = unit_match.group(1) if unit_match else '-'
        text = _UNIT.sub('', text).rstrip('.')
        text = text.replace('``', '')
        out[name] = (unit, text)
    return out


#: Where the node's default differs from the dataclass's (the paper's numbers):
#: ``planning.config.SHIPPED_HOP_PARAMS``, measured in MuJoCo.
NODE_DEFAULTS = {'hop.' + name: value for name, value in SHIPPED_HOP_PARAMS.items()}


#: What a 0 means for the node's parameters derived from the robot (:func:`resolve_derived`).
_DERIVED_NOTES = {
    **{f'hop.{name}': "; 0 = the shipped robot's times start.com_height / 0.26 m"
       for name in ('z1', 'z2', 'zT')},
    **{f'hop.{name}': '; 0 = derived from the legs (robot/hop_bounds.py)'
       for name in ('max_takeoff_duration', 'max_landing_duration', 'max_flight_apex',
                    'min_com_height', 'max_com_height', 'max_com_offset')},
    'feet.length': '; 0 = from the collision primitives on the sole plane',
    'feet.width': '; 0 = from the collision primitives on the sole plane',
    'feet.half_separation': '; 0 = from the sole frames at robot.reference_posture',
}


def _dataclass_specs(cls: type, prefix: str,
                     ranges: Mapping[str, tuple[float, float]] = _RANGES,
                     read_only: bool = False) -> list[ParamSpec]:
    specs = []
    defaults = cls()
    docs = _attribute_docs(cls)
    for item in fields(cls):
        unit, description = docs.get(item.name, ('-', item.name.replace('_', ' ')))
        low, high = ranges.get(item.name, (None, None))
        description += _DERIVED_NOTES.get(prefix + item.name, '')
        default = NODE_DEFAULTS.get(prefix + item.name, getattr(defaults, item.name))
        if isinstance(default, tuple):
            default = [float(value) for value in default]
        specs.append(ParamSpec(prefix + item.name, default, unit, description, low, high,
                               read_only, _CHOICES.get(item.name, ())))
    return specs


NODE_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('control_rate_hz', 500, 'Hz', 'control tick rate; every output topic is '
              'published at this rate (tick k at t0 + k * 1e9 // rate ns)', 1, 2000, True),
    ParamSpec('world_frame', 'world', '-', 'frame of com_state, hop_goal(s) and of every '
              'output', read_only=True),
    ParamSpec('com_state_timeout_s', 0.1, 's', 'age after which the COM estimate is stale and '
              'hops are planned from the reference state', 0.001, 60.0),
    ParamSpec('com_state_max_deviation_m', 0.15, 'm', 'a COM estimate farther than this from '
              'the COM reference is implausible and ignored (counted in diagnostics)',
              0.001, 10.0),
    ParamSpec('foot_pose_timeout_s', 0.1, 's', 'age after which a measured sole pose '
              '(left_foot_pose, right_foot_pose) is stale; each hop is planned from the '
              'measured take-off soles while both are fresh, else from the reference soles '
              "(the previous plan's landing)", 0.001, 60.0),
    ParamSpec('foot_pose_max_deviation_m', 0.05, 'm', 'a measured sole pose farther than this '
              '(horizontally) from the sole reference is implausible and ignored (counted in '
              'diagnostics)', 0.001, 10.0),
    ParamSpec('goal_queue_size', 16, '-', 'maximum queued goals; the newest is rejected when '
              'full', 1, 1000, True),
    ParamSpec('limit_output', True, '-', 'pass every IK output through the safety '
              'OutputLimiter (URDF velocity and position limits, NaN hold) before publishing; '
              'false only to see the raw IK output', read_only=True),
    ParamSpec('plan_ahead_s', 0.01, 's', 'the next hop is planned in a worker thread this long '
              'before the hop boundary, from the COM estimate of that tick carried forward '
              'along the plan in flight (from idle: the hop starts this long after its goal is '
              'taken in); 0 = plan at the boundary inside the tick', 0.0, 1.0),
    ParamSpec('urdf_path', '', '-', 'URDF of the robot; empty = the shipped robot (a '
              'robot_description message replaces it)', read_only=True),
    ParamSpec('diagnostics_rate_hz', 10.0, 'Hz', 'rate of /diagnostics (every '
              'round(control_rate_hz / diagnostics_rate_hz) ticks)', 0.1, 1000.0, True),
    ParamSpec('timing_log_path', '', '-', "benchmarks: write every tick's timing (k, lateness, "
              'compute time) as CSV to this file at shutdown; empty = off', read_only=True),
    ParamSpec('realtime_priority', 0, '-', 'wall clock: SCHED_FIFO priority of the control '
              'thread (1-99; needs CAP_SYS_NICE or an rtprio limit); 0 = default scheduler',
              0, 99, True),
    ParamSpec('lookahead', True, '-', 'wall clock: a helper process computes the IK of the '
              'coming ticks ahead (outputs bit-identical to computing them in the tick, which '
              'is then mostly publishing); false = every tick computes its IK itself',
              read_only=True),
    ParamSpec('contact_sensing', True, '-', 'subscribe to left_foot_wrench and '
              'right_foot_wrench (WrenchStamped in the sole frames): once sole forces arrive, '
              'the flight follows the measured COM and the hop lands on the measured '
              'touchdown, the landing support replanned from the measured COM; without wrench '
              'messages, or false, the plan timing alone', read_only=True),
    ParamSpec('start.x', 0.0, 'm', 'initial feet midpoint x in the world frame',
              -1000.0, 1000.0, True),
    ParamSpec('start.y', 0.0, 'm', 'initial feet midpoint y in the world frame',
              -1000.0, 1000.0, True),
    ParamSpec('start.yaw', 0.0, 'rad', 'initial feet yaw', -math.pi, math.pi, True),
    ParamSpec('start.com_height', 0.26, 'm', 'initial standing COM height above the ground; '
              '0 = derived: the COM height at robot.reference_posture', 0.0, 3.0, True),
)
# The robot's frames (any URDF): validated when the robot is loaded, where a wrong name gets an
# error that lists candidate frames.
ROBOT_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec('robot.left_sole_frame', 'l_sole', '-', 'frame at the centre of the left sole, '
              'z up, on the ground', read_only=True),
    ParamSpec('robot.right_sole_frame', 'r_sole', '-', 'frame at the centre of the right sole',
              read_only=True),
    ParamSpec('robot.trunk_frame', 'torso', '-', 'frame whose attitude the trunk task keeps '
              'upright', read_only=True),
    ParamSpec('robot.characteristic_length', 0.0, 'm', 'l of the IK weights (eq. 25), e.g. '
              "the robot's height; 0 = derived from the URDF (height of the upright robot)",
              0.0, 100.0, True),
    ParamSpec('robot.left_sole_parent', '', '-', 'for a URDF without sole frames: the frame '
              '(e.g. the ankle link) on which robot.left_sole_frame is added at '
              "robot.sole_offset_xyz; '' = the URDF has the sole frames", read_only=True),
    ParamSpec('robot.right_sole_parent', '', '-', 'the same for robot.right_sole_frame',
              read_only=True),
    ParamSpec('robot.sole_offset_xyz', [0.0, 0.0, 0.0], 'm', 'position of the added left sole '
              'frame in its parent (the right one: y negated); the sole centre, on the sole '
              'plane', read_only=True),
    ParamSpec('robot.reference_posture', '', 'rad', "standing posture, 'joint: angle, ...' "
              "(joints not named: 0); '' = every joint a quarter of the way from 0 to the "
              'middle of its range', read_only=True),
    ParamSpec('robot.locked_joints', '', 'rad', "'joint: angle, ...': joints held fixed at "
              'that angle (made fixed in the URDF: not planned, not published)',
              read_only=True),
)
HOP_SPECS: tuple[ParamSpec, ...] = tuple(_dataclass_specs(HopParams, HOP_PREFIX))
FEET_SPECS: tuple[ParamSpec, ...] = tuple(_dataclass_specs(FootGeometry, FEET_PREFIX))
IK_SPECS: tuple[ParamSpec, ...] = tuple(_dataclass_specs(IkWeights, IK_PREFIX, _IK_RANGES,
                                                         read_only=True))
PARAMETER_SPECS: tuple[ParamSpec, ...] = (NODE_SPECS + ROBOT_SPECS + HOP_SPECS + FEET_SPECS
                                           + IK_SPECS)
SPECS_BY_NAME: dict[str, ParamSpec] = {spec.name: spec for spec in PARAMETER_SPECS}


@dataclass(frozen=True)
class NodeConfig:
    """Everything the node is configured with, validated.

    Attributes:
        params: Hop parameters.
        feet: Sole geometry.
        settings: Controller settings (rate, COM timeout, queue size).
        control_rate_hz: Tick rate [Hz] (integer).
        world_frame: World frame id.
        urdf_path: URDF path, '' for the shipped robot.
        diagnostics_rate_hz: /diagnostics rate [Hz].
        start: Initial standing state.
        timing_log_path: Per-tick timing CSV written at shutdown ('' = off).
        realtime_priority: SCHED_FIFO priority of the control thread (0 = off).
        lookahead: Wall clock: compute the IK of the coming ticks in a helper process.
        contact_sensing: Take the sole wrenches and land on the measured touchdown.
        ik_weights: Weights and iteration settings of the IK.
        robot: Frame names of the robot; ``characteristic_length`` 0 means derived from the
            URDF (:func:`load_configured_robot`).
        derived: ``{parameter: value}`` of the parameters given as 0 and derived from the
            robot (:func:`resolve_derived`), e.g. ``{'start.com_height': 0.637}``.
    """

    params: HopParams
    feet: FootGeometry
    settings: ControllerSettings
    control_rate_hz: int
    world_frame: str
    urdf_path: str
    diagnostics_rate_hz: float
    start: StartState
    timing_log_path: str = ''
    realtime_priority: int = 0
    ik_weights: IkWeights = IkWeights()
    lookahead: bool = True
    contact_sensing: bool = True
    robot: RobotFrames = None  # type: ignore[assignment]  # set in __post_init__
    derived: Mapping[str, float] = None  # type: ignore[assignment]  # set in __post_init__

    def __post_init__(self) -> None:
        """Default the robot frames to the shipped robot's, ``derived`` to none."""
        if self.robot is None:
            object.__setattr__(self, 'robot', RobotFrames())
        object.__setattr__(self, 'derived', dict(self.derived or {}))

    @property
    def diagnostics_every_ticks(self) -> int:
        """Ticks between two /diagnostics messages (>= 1)."""
        return max(1, round(self.control_rate_hz / self.diagnostics_rate_hz))


def default_values() -> dict[str, Any]:
    """Return ``{name: default}`` for every parameter."""
    return {spec.name: spec.default for spec in PARAMETER_SPECS}


def config_from_values(values: Mapping[str, Any], robot: Any = None) -> NodeConfig:
    """Build and validate the node configuration from parameter values.

    Parameters of :data:`DERIVED_FROM_ROBOT` and :data:`SCALED_HEIGHTS` given as 0 are
    derived (:func:`resolve_derived`); the values used are in ``NodeConfig.derived``.

    Args:
        values: ``{name: value}`` for every parameter (missing ones take their default).
        robot: The robot the derived values come from; None: the robot the values name
            (:func:`load_configured_robot`), loaded only if a value needs it.

    Returns:
        The validated configuration.

    Raises:
        ConfigError: An unknown name, a wrong choice or any value the dataclasses reject.
        ModelError: A value derived from a robot that cannot be loaded or lacks what the
            derivation needs (the message names the parameter to set instead).
    """
    unknown = sorted(set(values) - set(SPECS_BY_NAME))
    if unknown:
        raise ConfigError(f'unknown parameter(s) {unknown}')
    merged = default_values()
    merged.update(values)
    for spec in PARAMETER_SPECS:
        value = merged[spec.name]
        if spec.choices and value not in spec.choices:
            raise ConfigError(f'{spec.name} must be one of {list(spec.choices)}, got {value!r}')
        if (spec.low is not None and isinstance(value, (int, float))
                and not isinstance(value, bool)
                and not (spec.low <= value <= spec.high)):
            raise ConfigError(f'{spec.name} must be in [{spec.low}, {spec.high}] '
                              f'{spec.unit}, got {spec.name}={value}')
    frames = robot_frames(merged)
    merged, derived = resolve_derived(merged, robot, frames)
    hop = {spec.name[len(HOP_PREFIX):]: merged[spec.name] for spec in HOP_SPECS}
    hop['q'] = tuple(float(value) for value in hop['q'])
    params = HopParams(**hop)
    feet = FootGeometry(**{spec.name[len(FEET_PREFIX):]: merged[spec.name]
                           for spec in FEET_SPECS})
    rate = merged['control_rate_hz']
    if isinstance(rate, bool) or not isinstance(rate, int):
        raise ConfigError(f'control_rate_hz must be an integer [Hz], got {rate!r}')
    settings = ControllerSettings(float(rate), float(merged['com_state_timeout_s']),
                                  int(merged['goal_queue_size']),
                                  limit_output=bool(merged['limit_output']),
                                  com_state_max_deviation_m=float(
                                      merged['com_state_max_deviation_m']),
                                  plan_ahead_s=float(merged['plan_ahead_s']),
                                  foot_pose_timeout_s=float(merged['foot_pose_timeout_s']),
                                  foot_pose_max_deviation_m=float(
                                      merged['foot_pose_max_deviation_m']))
    ik_weights = IkWeights(**{spec.name[len(IK_PREFIX):]: merged[spec.name]
                              for spec in IK_SPECS})
    world_frame = str(merged['world_frame'])
    if not world_frame:
        raise ConfigError("world_frame must not be empty, got world_frame=''")
    start = standing_start(feet, float(merged['start.com_height']),
                           (float(merged['start.x']), float(merged['start.y'])),
                           float(merged['start.yaw']))
    return NodeConfig(params, feet, settings, int(rate), world_frame,
                      str(merged['urdf_path']), float(merged['diagnostics_rate_hz']), start,
                      str(merged['timing_log_path']), int(merged['realtime_priority']),
                      ik_weights, bool(merged['lookahead']), robot=frames,
                      contact_sensing=bool(merged['contact_sensing']), derived=derived)


def declare_parameters(node: Any) -> NodeConfig:
    """Declare every parameter on ``node`` (with descriptors) and return the validated config.

    Raises:
        ConfigError: The declared values (overrides or params file) do not make a valid config.
    """
    for spec in PARAMETER_SPECS:
        node.declare_parameter(spec.name, spec.default, spec.descriptor())
    return config_from_values(current_values(node.get_parameter))


def current_values(get_parameter: Callable[[str], Any]) -> dict[str, Any]:
    """Return ``{name: value}`` read through ``node.get_parameter``."""
    values = {}
    for spec in PARAMETER_SPECS:
        value = get_parameter(spec.name).value
        if spec.ros_type == ParameterType.PARAMETER_DOUBLE_ARRAY:
            value = [float(item) for item in value]
        values[spec.name] = value
    return values


def validate_changes(get_parameter: Callable[[str], Any],
                     parameters: Iterable[Any]) -> tuple[SetParametersResult,
                                                         Optional[NodeConfig]]:
    """Check a parameter change as a whole (the on-set callback's body).

    Args:
        get_parameter: ``node.get_parameter``.
        parameters: The ``rclpy.parameter.Parameter`` objects being set.

    Returns:
        (result with ``successful`` and a ``reason`` naming the bad value, the new config or
        None when rejected).
    """
    values = current_values(get_parameter)
    for parameter in parameters:
        if parameter.name not in SPECS_BY_NAME:
            continue  # e.g. use_sim_time: rclpy's own
        value = parameter.value
        if SPECS_BY_NAME[parameter.name].ros_type == ParameterType.PARAMETER_DOUBLE_ARRAY:
            value = [float(item) for item in value]
        values[parameter.name] = value
    try:
        config = config_from_values(values)
    except (BcrError, TypeError, ValueError) as exn:
        return SetParametersResult(successful=False, reason=str(exn)), None
    return SetParametersResult(successful=True, reason=''), config


def parameter_table_markdown() -> str:
    """Return the parameter table of the README (generated from the descriptors)."""
    lines = ['| parameter | type | default | unit | range | changeable | description |',
             '|---|---|---|---|---|---|---|']
    type_names = {ParameterType.PARAMETER_BOOL: 'bool', ParameterType.PARAMETER_INTEGER: 'int',
                  ParameterType.PARAMETER_DOUBLE: 'double',
                  ParameterType.PARAMETER_STRING: 'string',
                  ParameterType.PARAMETER_DOUBLE_ARRAY: 'double[]'}
    for spec in PARAMETER_SPECS:
        if spec.low is not None:
            bounds = f'[{spec.low}, {spec.high}]'
        elif spec.choices:
            bounds = ', '.join(spec.choices)
        else:
            bounds = ''
        changeable = 'restart' if spec.read_only else 'next hop' if spec.name.startswith(
            (HOP_PREFIX, FEET_PREFIX)) else 'yes'
        default = repr(spec.default) if isinstance(spec.default, str) else spec.default
        lines.append(f'| `{spec.name}` | {type_names[spec.ros_type]} | {default} | {spec.unit} '
                     f'| {bounds} | {changeable} | {spec.description} |')
    return '\n'.join(lines)


def params_yaml(node_name: str = 'planner_node') -> str:
    """Return a ``--params-file`` YAML with every parameter at its default and a unit comment."""
    out = [f'{node_name}:', '  ros__parameters:']
    groups: dict[str, list[ParamSpec]] = {}
    for spec in PARAMETER_SPECS:
        head, _, tail = spec.name.partition('.')
        groups.setdefault(head if tail else '', []).append(spec)

    def line(indent: str, key: str, spec: ParamSpec) -> str:
        value = spec.default
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = f"'{value}'"
        elif isinstance(value, list):
            text = '[' + ', '.join(repr(float(item)) for item in value) + ']'
        else:
            text = repr(value)
        comment = f'[{spec.unit}] {spec.description}'
        if spec.choices:
            comment += f' ({" | ".join(spec.choices)})'
        return f'{indent}{key}: {text}  # {comment}'

    for spec in groups.pop('', []):
        out.append(line('    ', spec.name, spec))
    for head, specs in groups.items():
        out.append(f'    {head}:')
        for spec in specs:
            out.append(line('      ', spec.name.partition('.')[2], spec))
    return '\n'.join(out) + '\n'


PARAMS_FILE_HEADER = """\
# Parameters of planner_node, every one with its unit. Load with:
#   ros2 run bcr_hop_planner planner_node --ros-args --params-file config/planner.yaml
# '/**' matches the node whatever its name or namespace. Write doubles with a decimal point.
# Generated by `python -m bcr_hop_planner.ros.params > config/planner.yaml`.
"""


if __name__ == '__main__':
    import sys
    if sys.argv[1:] == ['--table']:  # the parameter table alone
        print(parameter_table_markdown())
    elif sys.argv[1:] == ['--markdown']:  # docs/parameters.md (test/test_readme.py compares)
        print('# planner_node parameters\n\n'
              '<!-- Generated: python -m bcr_hop_planner.ros.params --markdown'
              ' > docs/parameters.md -->\n\n'
              'Every parameter the node declares, from the specs in'
              ' `bcr_hop_planner/ros/params.py`\n'
              '(the `hop.*` ones from `HopParams`, `feet.*` from `FootGeometry`, `ik.*` from'
              ' `IkWeights`).\n'
              '`config/planner.yaml` sets each one to its default'
              ' (`python -m bcr_hop_planner.ros.params` writes it).\n'
              '"changeable": `yes` at run time (`ros2 param set`), `next hop` at run time from'
              ' the next hop on,\n'
              '`restart` read-only (a change needs a restart).'
              ' A change is validated as a whole: one that\n'
              'breaks `T1 < T2 < T` is refused with the reason.\n')
        print(parameter_table_markdown())
    else:
        print(PARAMS_FILE_HEADER + params_yaml('/**'), end='')
