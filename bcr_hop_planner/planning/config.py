"""Frozen, validated inputs of the planner: hop parameters, foot geometry, start state, goal.

Every dataclass here validates itself in ``__post_init__`` and raises
:class:`~bcr_hop_planner.exceptions.ConfigError` naming the bad value. Vectors are stored as
read-only float64 numpy arrays (copies of what was passed in), so a caller can never alias or
mutate the planner's inputs.

Frames and units: the world frame is right-handed with z up; positions [m], velocities [m/s],
accelerations [m/s^2], angles [rad], times [s] measured from the start of the hop.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import math
from typing import Any, Mapping

import numpy as np

from bcr_hop_planner.exceptions import ConfigError

VERTICAL_MODES = ('default', 'paper')
ZMP_MODES = ('constrained', 'closed_form')
TIMING_MODES = ('auto', 'fixed')
MIN_PHASE_DURATION = 0.01  # [s] shortest support or flight phase accepted

# Plausible upper bounds of HopParams fields (the same as the ROS parameter ranges): beyond
# them the numerics (exp(w T), 1/h^9, ...) stop meaning anything.
_UPPER_BOUNDS = {
    'T1': 5.0, 'T2': 5.0, 'T': 10.0, 'z1': 3.0, 'z2': 3.0, 'zT': 3.0, 'beta': 50.0,
    'lift_height': 1.0, 'gravity': 50.0, 'zmp_margin': 0.2, 'fz_margin': 50.0,
    'liftoff_force': 50.0, 'touchdown_force': 50.0,
    'max_hop_distance': 10.0, 'max_yaw_change': 2.0 * math.pi, 'max_ground_change': 2.0,
    'end_tolerance': 1.0, 'end_velocity_tolerance': 10.0, 'reference_blend': 5.0,
    'reference_blend_max_offset': 1.0, 'reference_blend_max_velocity': 10.0,
    'max_takeoff_duration': 5.0, 'max_landing_duration': 5.0, 'max_flight_apex': 1.0,
    'min_com_height': 3.0, 'max_com_height': 3.0, 'max_com_offset': 1.0,
}
_LOWER_BOUNDS = {'beta': 0.01, 'gravity': 0.1, 'z1': 0.01, 'z2': 0.01, 'zT': 0.01}


def _finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exn:
        raise ConfigError(f'{name} must be a number, got {value!r}') from exn
    if not math.isfinite(value):
        raise ConfigError(f'{name} must be finite, got {name}={value}')
    return value


def as_vector(name: str, value: Any, size: int) -> np.ndarray:
    """Return a read-only finite float64 copy of ``value`` with ``size`` entries.

    Args:
        name: Name used in the error message.
        value: Anything ``np.asarray`` accepts.
        size: Required number of entries.

    Returns:
        A read-only 1-D array.

    Raises:
        ConfigError: Wrong shape, non-numeric, NaN or inf entries.
    """
    try:
        array = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exn:
        raise ConfigError(f'{name} must be {size} numbers, got {value!r}') from exn
    if array.shape != (size,):
        raise ConfigError(f'{name} must have {size} entries, got {array.shape[0]}: {value!r}')
    if not np.all(np.isfinite(array)):
        raise ConfigError(f'{name} must be finite, got {name}={array.tolist()}')
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class HopParams:
    """Timing, heights and BCR weights of one hop (Sec. II and IV of the paper).

    Heights are measured from the ground under the relevant support: ``z1`` from the take-off
    ground, ``z2`` and ``zT`` from the landing ground, so the same parameters work on a step.

    Attributes:
        T1: Lift-off time [s], >= MIN_PHASE_DURATION (0.01 s).
        T2: Landing time [s], >= T1 + MIN_PHASE_DURATION.
        T: End of the hop (end of the landing support phase) [s], >= T2 + MIN_PHASE_DURATION.
        z1: COM height above the take-off ground at lift-off [m].
        z2: COM height above the landing ground at landing [m].
        zT: COM height above the landing ground at the end of the hop [m].
        beta: ZMP convergence rate of eq. 13 relative to omega [-], > 0 and != 1.
        q: Diagonal of the relaxation weight Q of eq. 19 (xZ0, xZT, xT, vT/wT) [-], all > 0.
        lift_height: Foot lift height hK during flight, above the higher ground [m], >= 0.
        gravity: Gravity acceleration g [m/s^2], > 0.
        zmp_margin: Distance the planned ZMP keeps inside the support polygon [m], >= 0.
        fz_margin: Minimum of z'' + g away from lift-off and landing in the default vertical
            profile [m/s^2], >= 0.
        vertical_mode: ``'default'`` (never pulls on the ground) or ``'paper'`` (the quartic).
        zmp_mode: ``'constrained'`` (QP with the ZMP inside the support polygon, OSQP) or
            ``'closed_form'`` (eq. 20 as printed).
        landing_correction: Iterate the plan so that the re-integrated COM ends on the goal.
        rkg_steps_per_phase: Runge-Kutta-Gill steps in each support phase (eq. 4 re-integration).
        fz_window: Fraction of each support phase, next to lift-off/landing, over which the
            default profile's bound on z'' + g ramps linearly from 0 to ``fz_margin`` [-],
            in (0, 1).
        liftoff_force: Default vertical profile: z'' + g just before lift-off [m/s^2], >= 0.
            0 (the default) ramps the vertical ground force down to zero at T1 (z is C2 there);
            a positive value ends the take-off push with a force step (z stays C1).
        touchdown_force: Default vertical profile: z'' + g just after landing [m/s^2], >= 0.
            0 (the default) ramps the force up from zero after T2 (C2); a positive value
            starts the landing support with a force step, as an impact does (C1): the
            reference legs then retract as ``touchdown_force s^2 / 2`` after T2 instead of
            ``c s^3 / 6``, which closes a touchdown that comes late sooner.
        max_hop_distance: Largest horizontal distance between the take-off and landing feet
            midpoints [m], > 0. The default is the planner's reach for the shipped robot, its
            leg from hip to sole (``robot.hop_bounds.hop_bounds``). The node ships 0.06 m
            (``hop.max_hop_distance``): what the robot executes in MuJoCo (``bcr-hop sim
            --goals``, 2026-12-21: 0.06 m lands within the sim's criteria forward and sideways;
            with max_hop_distance 0.28 and fz_margin 5, 0.07 m forward tilted the trunk
            21 deg, 0.08 m 23.5 deg, 0.10 m 28 deg, and 0.15 m fell).
        max_yaw_change: Largest change of foot yaw in one hop [rad], > 0.
        max_ground_change: Largest height difference between take-off and landing ground [m],
            >= 0.
        end_tolerance: Constrained mode with landing correction: largest accepted distance
            of the executed COM end position from the goal [m], > 0; beyond it the goal is
            out of reach of a ZMP that stays inside the feet (``InfeasibleGoal``).
        end_velocity_tolerance: The same for the end velocity [m/s], > 0.
        reference_blend: A hop planned from a COM estimate that differs from the reference
            where the previous hop ended by at most ``reference_blend_max_offset`` and
            ``reference_blend_max_velocity``: its published COM starts on that reference and
            joins the plan within this time (position and velocity continuous;
            :mod:`bcr_hop_planner.planning.blend`) [s], >= 0 (0: the reference steps onto
            the estimate at the hop start). Lengthened, up to T1, until the blended ZMP stays
            inside the take-off soles.
        reference_blend_max_offset: Largest COM position difference (estimate - reference)
            that is blended [m], >= 0; beyond it the reference steps onto the estimate (a
            real deviation: the robot's feet or a push; the step resets the tracking error).
        reference_blend_max_velocity: The same for the COM velocity difference [m/s], >= 0.
        timing: ``'auto'`` (a goal the given T1, T2, T cannot reach gets the fastest timing
            within the bounds below, and ZMP targets anywhere in the feet) or ``'fixed'``
            (the given timing only, the paper's method).
        max_takeoff_duration: Auto timing: longest take-off support T1 [s], > 0.
        max_landing_duration: Auto timing: longest landing support T - T2 [s], > 0.
        max_flight_apex: Auto timing: highest rise of the COM above its lift-off height in
            flight [m], > 0; it bounds the flight time T2 - T1.
        min_com_height: Auto timing: squat depth, the lowest COM height above the ground
            in a support phase [m], > 0.
        max_com_height: Auto timing: leg extension, the highest COM height above the ground
            in a support phase [m], > min_com_height.
        max_com_offset: Auto timing: largest horizontal distance of the COM from the feet
            midpoint at lift-off and at landing (the legs' reach) [m], > 0.
    """

    T1: float = 0.2
    T2: float = 0.3
    T: float = 0.5
    z1: float = 0.27
    z2: float = 0.28
    zT: float = 0.27
    beta: float = 1.5
    q: tuple[float, float, float, float] = (1.0, 2.0, 0.2, 0.1)
    lift_height: float = 0.02
    gravity: float = 9.8
    zmp_margin: float = 0.005
    fz_margin: float = 0.5
    vertical_mode: str = 'default'
    zmp_mode: str = 'constrained'
    landing_correction: bool = True
    rkg_steps_per_phase: int = 100
    fz_window: float = 0.25
    liftoff_force: float = 0.0
    touchdown_force: float = 0.0
    max_hop_distance: float = 0.28
    max_yaw_change: float = 0.8
    max_ground_change: float = 0.05
    end_tolerance: float = 0.002
    end_velocity_tolerance: float = 0.05
    reference_blend: float = 0.1
    reference_blend_max_offset: float = 0.001
    reference_blend_max_velocity: float = 0.05
    timing: str = 'auto'
    max_takeoff_duration: float = 0.4
    max_landing_duration: float = 0.4
    max_flight_apex: float = 0.045
    min_com_height: float = 0.2
    max_com_height: float = 0.288
    max_com_offset: float = 0.089

    def __post_init__(self) -> None:
        """Validate every field; raise ConfigError naming the first bad one."""
        for name in ('T1', 'T2', 'T', 'z1', 'z2', 'zT', 'beta', 'lift_height', 'gravity',
                     'zmp_margin', 'fz_margin', 'fz_window', 'liftoff_force',
                     'touchdown_force', 'max_hop_distance',
                     'max_yaw_change', 'max_ground_change', 'end_tolerance',
                     'end_velocity_tolerance', 'reference_blend', 'reference_blend_max_offset',
                     'reference_blend_max_velocity', 'max_takeoff_duration',
                     'max_landing_duration',
                     'max_flight_apex', 'min_com_height', 'max_com_height', 'max_com_offset'):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        for name, high in _UPPER_BOUNDS.items():
            if getattr(self, name) > high:
                raise ConfigError(f'{name} must be <= {high}, got {name}={getattr(self, name)}')
        for name, low in _LOWER_BOUNDS.items():
            if getattr(self, name) < low:
                raise ConfigError(f'{name} must be >= {low}, got {name}={getattr(self, name)}')
        q = as_vector('q', self.q, 4)
        object.__setattr__(self, 'q', tuple(float(v) for v in q))
        if self.T1 <= 0.0:
            raise ConfigError(f'T1 (lift-off time) must be > 0 s, got T1={self.T1}')
        if self.T2 <= self.T1:
            raise ConfigError(
                f'T2 (landing) must be after T1 (lift-off): got T1={self.T1}, T2={self.T2}')
        if self.T <= self.T2:
            raise ConfigError(
                f'T (hop end) must be after T2 (landing): got T2={self.T2}, T={self.T}')
        for name, duration in (('T1', self.T1), ('T2 - T1', self.T2 - self.T1),
                               ('T - T2', self.T - self.T2)):
            if duration < MIN_PHASE_DURATION:
                raise ConfigError(
                    f'every phase must last at least {MIN_PHASE_DURATION} s, got {name}='
                    f'{duration} (T1={self.T1}, T2={self.T2}, T={self.T})')
        for name in ('z1', 'z2', 'zT'):
            if getattr(self, name) <= 0.0:
                raise ConfigError(
                    f'{name} is a COM height above the ground and must be > 0 m, '
                    f'got {name}={getattr(self, name)}')
        if self.beta <= 0.0:
            raise ConfigError(f'beta must be > 0, got beta={self.beta}')
        if abs(self.beta - 1.0) < 1e-6:
            raise ConfigError(
                f'beta must differ from 1 (gamma = 1/(beta^2 - 1) is singular), '
                f'got beta={self.beta}')
        if min(self.q) <= 0.0 or min(self.q) < 1e-9 * max(self.q) or max(self.q) > 1e9:
            raise ConfigError(
                f'every entry of q (diag of Q) must be > 0 (within 1e-9 of the largest, and '
                f'<= 1e9), got q={self.q}')
        if self.lift_height < 0.0:
            raise ConfigError(f'lift_height must be >= 0 m, got lift_height={self.lift_height}')
        for name in ('reference_blend', 'reference_blend_max_offset',
                     'reference_blend_max_velocity'):
            if getattr(self, name) < 0.0:
                raise ConfigError(f'{name} must be >= 0, got {name}={getattr(self, name)}')
        if self.gravity <= 0.0:
            raise ConfigError(f'gravity must be > 0 m/s^2, got gravity={self.gravity}')
        if self.zmp_margin < 0.0:
            raise ConfigError(f'zmp_margin must be >= 0 m, got zmp_margin={self.zmp_margin}')
        if self.fz_margin < 0.0:
            raise ConfigError(f'fz_margin must be >= 0 m/s^2, got fz_margin={self.fz_margin}')
        for name in ('liftoff_force', 'touchdown_force'):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"{name} (z'' + g at the phase end) must be >= 0 m/s^2 (the "
                                  f'ground cannot pull), got {name}={getattr(self, name)}')
        if not 0.0 < self.fz_window < 1.0:
            raise ConfigError(f'fz_window must be in (0, 1), got fz_window={self.fz_window}')
        if self.max_hop_distance <= 0.0:
            raise ConfigError(
                f'max_hop_distance must be > 0 m, got max_hop_distance={self.max_hop_distance}')
        if self.max_yaw_change <= 0.0:
            raise ConfigError(
                f'max_yaw_change must be > 0 rad, got max_yaw_change={self.max_yaw_change}')
        if self.max_ground_change < 0.0:
            raise ConfigError(
                f'max_ground_change must be >= 0 m, got max_ground_change='
                f'{self.max_ground_change}')
        for name in ('end_tolerance', 'end_velocity_tolerance'):
            if getattr(self, name) <= 0.0:
                raise ConfigError(f'{name} must be > 0, got {name}={getattr(self, name)}')
        for name in ('max_takeoff_duration', 'max_landing_duration', 'max_flight_apex',
                     'min_com_height', 'max_com_offset'):
            if getattr(self, name) <= 0.0:
                raise ConfigError(f'{name} must be > 0, got {name}={getattr(self, name)}')
        if self.max_com_height <= self.min_com_height:
            raise ConfigError(
                f'max_com_height must be > min_com_height, got max_com_height='
                f'{self.max_com_height}, min_com_height={self.min_com_height}')
        if self.timing not in TIMING_MODES:
            raise ConfigError(f'timing must be one of {TIMING_MODES}, got {self.timing!r}')
        if self.vertical_mode not in VERTICAL_MODES:
            raise ConfigError(
                f'vertical_mode must be one of {VERTICAL_MODES}, got {self.vertical_mode!r}')
        if self.zmp_mode not in ZMP_MODES:
            raise ConfigError(f'zmp_mode must be one of {ZMP_MODES}, got {self.zmp_mode!r}')
        if not isinstance(self.landing_correction, (bool, np.bool_)):
            raise ConfigError(
                f'landing_correction must be a bool, got {self.landing_correction!r}')
        object.__setattr__(self, 'landing_correction', bool(self.landing_correction))
        steps = self.rkg_steps_per_phase
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 2:
            raise ConfigError(
                f'rkg_steps_per_phase must be an integer >= 2, got {steps!r}')
        object.__setattr__(self, 'rkg_steps_per_phase', int(steps))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'HopParams':
        """Build from a mapping (e.g. a YAML ``ros__parameters`` block); unknown keys raise."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(f'unknown hop parameter(s) {unknown}; known: {sorted(known)}')
        return cls(**dict(values))


@dataclass(frozen=True)
class FootGeometry:
    """Rectangular sole of each foot, in the sole frame (x forward, y left, origin at centre).

    Attributes:
        length: Sole length along the foot's x axis [m], > 0.
        width: Sole width along the foot's y axis [m], > 0.
        half_separation: Lateral distance from the feet's midpoint to each sole centre [m].
    """

    length: float = 0.10
    width: float = 0.055
    half_separation: float = 0.0485

    def __post_init__(self) -> None:
        """Validate dimensions; the two soles must not overlap."""
        for name in ('length', 'width', 'half_separation'):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
            if getattr(self, name) <= 0.0:
                raise ConfigError(f'{name} must be > 0 m, got {name}={getattr(self, name)}')
        if self.width >= 2.0 * self.half_separation:
            raise ConfigError(
                f'soles overlap: width={self.width} >= 2*half_separation='
                f'{2.0 * self.half_separation}')


@dataclass(frozen=True)
class FootPose:
    """Placement of one sole on the ground: centre position in the world and yaw.

    Attributes:
        position_in_world: Sole centre (x, y, z) [m]; z is the ground height under it.
        yaw: Rotation of the sole about the world z axis [rad].
    """

    position_in_world: np.ndarray
    yaw: float = 0.0

    def __post_init__(self) -> None:
        """Validate and freeze."""
        object.__setattr__(self, 'position_in_world',
                           as_vector('foot position_in_world', self.position_in_world, 3))
        object.__setattr__(self, 'yaw', _finite('foot yaw', self.yaw))


@dataclass(frozen=True)
class ComState:
    """Centre-of-mass state in the world frame.

    Attributes:
        position_in_world: COM position (x, y, z) [m].
        velocity_in_world: COM velocity [m/s].
        acceleration_in_world: COM acceleration [m/s^2]; zeros when unknown.
    """

    position_in_world: np.ndarray
    velocity_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acceleration_in_world: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        """Validate and freeze."""
        for name in ('position_in_world', 'velocity_in_world', 'acceleration_in_world'):
            object.__setattr__(self, name, as_vector(f'COM {name}', getattr(self, name), 3))


@dataclass(frozen=True)
class StartState:
    """Where the robot is when a hop is planned: the measured COM and the current footholds.

    Attributes:
        com: Measured (or reference) COM state, arbitrary (not necessarily at rest).
        left_foot: Current left sole placement.
        right_foot: Current right sole placement.
    """

    com: ComState
    left_foot: FootPose
    right_foot: FootPose

    def __post_init__(self) -> None:
        """Check types and that the COM is above the ground under the feet."""
        if not isinstance(self.com, ComState):
            raise ConfigError(f'com must be a ComState, got {type(self.com).__name__}')
        for name in ('left_foot', 'right_foot'):
            if not isinstance(getattr(self, name), FootPose):
                raise ConfigError(
                    f'{name} must be a FootPose, got {type(getattr(self, name)).__name__}')
        ground = max(self.left_foot.position_in_world[2], self.right_foot.position_in_world[2])
        height = self.com.position_in_world[2] - ground
        if height <= 0.0:
            raise ConfigError(
                f'COM must be above the ground: COM z={self.com.position_in_world[2]} but the '
                f'ground under the feet is at z={ground} (height {height} m)')

    @property
    def ground_height(self) -> float:
        """Height of the take-off ground (mean of the two soles) [m]."""
        return 0.5 * float(self.left_foot.position_in_world[2]
                           + self.right_foot.position_in_world[2])


@dataclass(frozen=True)
class HopGoal:
    """One hop: where both feet land and the desired COM end state.

    The feet land side by side, ``FootGeometry.half_separation`` to the left and right of the
    landing midpoint, rotated by ``yaw``.

    Attributes:
        landing_midpoint_in_world: Midpoint of the two landing soles (x, y) [m].
        yaw: Landing yaw of both feet [rad].
        ground_height: Ground height under the landing feet [m] (may differ from take-off).
        com_end_offset: Desired COM (x, y) at T relative to the landing midpoint [m].
        com_end_velocity: Desired COM (vx, vy) at T [m/s].
    """

    landing_midpoint_in_world: np.ndarray
    yaw: float = 0.0
    ground_height: float = 0.0
    com_end_offset: np.ndarray = field(default_factory=lambda: np.zeros(2))
    com_end_velocity: np.ndarray = field(default_factory=lambda: np.zeros(2))

    def __post_init__(self) -> None:
        """Validate and freeze."""
        object.__setattr__(self, 'landing_midpoint_in_world',
                           as_vector('goal landing_midpoint_in_world',
                                     self.landing_midpoint_in_world, 2))
        object.__setattr__(self, 'yaw', _finite('goal yaw', self.yaw))
        object.__setattr__(self, 'ground_height', _finite('goal ground_height',
                                                          self.ground_height))
        object.__setattr__(self, 'com_end_offset',
                           as_vector('goal com_end_offset', self.com_end_offset, 2))
        object.__setattr__(self, 'com_end_velocity',
                           as_vector('goal com_end_velocity', self.com_end_velocity, 2))

    def foot_poses(self, feet: FootGeometry) -> tuple[FootPose, FootPose]:
        """Return the (left, right) landing sole placements of this goal."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        lateral = np.array([-s, c]) * feet.half_separation
        mid = self.landing_midpoint_in_world
        left = FootPose(np.array([*(mid + lateral), self.ground_height]), self.yaw)
        right = FootPose(np.array([*(mid - lateral), self.ground_height]), self.yaw)
        return left, right


def standing_start(feet: FootGeometry = FootGeometry(), com_height: float = 0.26,
                   midpoint_in_world: tuple[float, float] = (0.0, 0.0), yaw: float = 0.0,
                   ground_height: float = 0.0) -> StartState:
    """Return a start state at rest over the midpoint of two side-by-side feet.

    The paper's example is ``standing_start()``: feet at y = +-0.0485 m, COM at 0.26 m, at rest.
    """
    goal = HopGoal(np.array(midpoint_in_world), yaw=yaw, ground_height=ground_height)
    left, right = goal.foot_poses(feet)
    com = ComState(np.array([*midpoint_in_world, ground_height + com_height]))
    return StartState(com, left, right)


#: The hop parameters the node ships (and ``bcr-hop sim`` runs in-process), where they differ
#: from :class:`HopParams`, whose defaults are the paper's Sec. IV numbers. Measured on the
#: shipped robot in MuJoCo (``bcr-hop sim --no-ros``, the demo's six hops, docs/sim.md):
#: lower heights keep the knees bent at lift-off (less joint speed for the same push, so less
#: leg momentum for the trunk to take: largest tilt 16.4 -> 11.4 deg), a 1 cm foot lift
#: instead of 2 cm spares the legs an extension-retraction-extension in 0.1 s (whole-body
#: check of the demo: joint acceleration p99 1,898 -> 1,101 rad/s^2), and a force step at
#: touchdown shortens the measured flight (+19..24 % -> +14..16.5 % of the plan). The planner
#: reaches 0.28 m, the shipped robot executes 0.06 m: the node must not accept a goal that
#: makes the robot fall.
SHIPPED_HOP_PARAMS: Mapping[str, float] = {
    'z1': 0.25, 'z2': 0.255, 'zT': 0.25, 'lift_height': 0.01, 'touchdown_force': 30.0,
    'max_hop_distance': 0.06}


def shipped_hop_params() -> HopParams:
    """Return ``HopParams`` with the node's shipped values (:data:`SHIPPED_HOP_PARAMS`)."""
    return replace(HopParams(), **SHIPPED_HOP_PARAMS)
