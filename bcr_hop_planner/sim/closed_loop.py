"""Closed loop in one process: planner -> IK -> MuJoCo, each hop planned from the measurement.

Per hop: the start state is *measured* in the simulator (whole-body COM position and velocity
from MuJoCo's subtree COM of the root, the two soles from their boxes), the hop is planned from
it with :func:`bcr_hop_planner.planning.planner.plan_hop`, and at every control tick the weighted
IK turns the plan sample into a reference configuration that the actuators track (PD plus the
inverse-dynamics feed-forward of :mod:`bcr_hop_planner.sim.tracking`). The IK runs on its own
reference throughout, as the ROS node does (``resync=True`` re-seeds it with the measured
configuration at each hop start instead). Hops follow each other without stopping.

:class:`HopMonitor` measures each hop from the simulator alone (contacts, forces, poses), so it
also serves the ROS driver (:mod:`bcr_hop_planner.ros.sim_driver`), where the node plans:

- flight time: the longest interval without any sole contact, sampled at every physics
  step (shorter ones are counted as bounces);
- landing error: horizontal distance between the measured midpoint of the two soles and the
  goal's landing midpoint, at the end of the hop;
- max trunk tilt (angle of the trunk z axis from the vertical), non-sole floor contacts;
- min ZMP margin: signed distance of the centre of pressure of the sole normal forces to the
  edge of the support polygon (convex hull of the soles in contact), positive inside, over
  the support ticks whose total normal force exceeds ``force_fraction`` x weight, and the
  fraction of those ticks with the CoP within 1 mm of the edge (a sole rolling on an edge).

Nothing here reads a clock: simulated time is the only time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math
from typing import Callable, Optional, Sequence

import mujoco
import numpy as np

from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal, HopParams,
                                    StartState, standing_start)
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.sim.mujoco_model import SimConfig, SimModel, polygon_margin, \
    support_polygon
from bcr_hop_planner.sim.tracking import InverseDynamicsFeedForward

# Acceptance thresholds of issue 7.
MAX_TILT_DEG = 20.0
MAX_LANDING_ERROR = 0.010
MIN_FLIGHT_FRACTION = 0.5     # a "real" flight lasts at least half the planned one
FALL_TILT_DEG = 45.0
EDGE_MARGIN = 0.001           # a CoP closer than this to the support edge counts as "at the edge"
DEMO_STEP = 0.04              # hop length of the demo sequence in simulation [m]


def sim_ik_weights():
    """IK weights used in simulation: a slow trunk-attitude recovery, strong momentum task.

    With the IK's defaults the reference snaps the trunk back upright within a few ticks after
    landing, which asks the ground for a pitch moment of hundreds of N m; the robot then tips
    over a sole edge. These weights spread the recovery over the landing phase.
    """
    from bcr_hop_planner.robot.ik import IkWeights
    return IkWeights(trunk_attitude=0.01, angular_momentum=10.0)


@dataclass(frozen=True)
class HopMetrics:
    """What the simulator measured during one hop (SI units, angles in degrees where named).

    Attributes:
        index: Hop number in the sequence (0-based).
        name: Label of the hop (e.g. 'forward').
        goal_x / goal_y / goal_yaw: The goal's landing midpoint [m] and yaw [rad].
        t_start: Simulated time at the start of the hop [s].
        flight_time_planned: T2 - T1 of the hop's parameters [s].
        flight_time_measured: Longest interval without any sole contact in the hop [s]
            (contacts checked at every physics step); 0 if the robot never left the ground.
        liftoff_time / landing_time: Start and end of that interval, from the hop start [s];
            NaN if none.
        bounces: Other (shorter) intervals without sole contact: chatter or bounces.
        landing_error: Horizontal distance measured sole midpoint - goal at the hop end [m].
        landing_yaw_error: Measured mean sole yaw - goal yaw at the hop end [rad].
        max_tilt_deg: Largest trunk tilt from the vertical [deg].
        non_sole_contact: Whether anything but the soles touched the floor.
        non_sole_geoms: Names of the geoms that did.
        fell: Tilt beyond 45 deg or COM below half its start height.
        min_zmp_margin: Smallest CoP margin inside the support polygon [m] (negative: outside);
            NaN if no support tick had enough force.
        zmp_edge_fraction: Fraction of those support ticks with the CoP within 1 mm of the
            support polygon's edge (the sole starts to tip there) [-].
        com_end_error: Horizontal distance measured COM - planned COM at the hop end [m].
        max_joint_error: Largest joint tracking error target - measured [rad].
        max_torque_ratio: Largest |actuator torque| / URDF effort limit over the joints [-].
        start_com_velocity: Measured COM velocity the hop was planned from [m/s].
        plan_error: Why planning failed ('' when it did not).
    """

    index: int
    name: str
    goal_x: float
    goal_y: float
    goal_yaw: float
    t_start: float
    flight_time_planned: float
    flight_time_measured: float
    liftoff_time: float
    landing_time: float
    bounces: int
    landing_error: float
    landing_yaw_error: float
    max_tilt_deg: float
    non_sole_contact: bool
    non_sole_geoms: tuple[str, ...]
    fell: bool
    min_zmp_margin: float
    zmp_edge_fraction: float
    com_end_error: float
    max_joint_error: float
    max_torque_ratio: float
    start_com_velocity: tuple[float, float, float]
    plan_error: str = ''

    def failures(self, max_landing_error: float = MAX_LANDING_ERROR,
                 max_tilt_deg: float = MAX_TILT_DEG) -> list[str]:
        """Return the acceptance criteria this hop violates (empty list: it passes)."""
        reasons = []
        if self.plan_error:
            reasons.append(f'hop {self.index} ({self.name}) not planned: {self.plan_error}')
        if self.fell:
            reasons.append(f'hop {self.index} ({self.name}): fell')
        if not self.max_tilt_deg < max_tilt_deg:
            reasons.append(f'hop {self.index} ({self.name}): {self.max_tilt_deg=:.1f} >= '
                           f'{max_tilt_deg} deg')
        if self.non_sole_contact:
            reasons.append(f'hop {self.index} ({self.name}): non-sole contact '
                           f'{list(self.non_sole_geoms)}')
        if not self.flight_time_measured >= MIN_FLIGHT_FRACTION * self.flight_time_planned:
            reasons.append(
                f'hop {self.index} ({self.name}): no real flight, '
                f'{self.flight_time_measured=:.4f} s < {MIN_FLIGHT_FRACTION} x '
                f'{self.flight_time_planned:.4f} s')
        if not self.landing_error <= max_landing_error:
            reasons.append(f'hop {self.index} ({self.name}): {self.landing_error=:.4f} m > '
                           f'{max_landing_error} m')
        return reasons

    def as_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        out = asdict(self)
        out['non_sole_geoms'] = list(self.non_sole_geoms)
        out['start_com_velocity'] = list(self.start_com_velocity)
        return out


@dataclass(frozen=True)
class PushSpec:
    """A push on the trunk just before a hop: a force held for ``duration``.

    The force is ``mass x velocity_change / duration`` on the root body, so that the whole
    robot's COM velocity changes by about ``velocity_change`` if the feet held nothing.

    Attributes:
        hop_index: The push ends when this hop starts.
        velocity_change_in_world: (dvx, dvy, dvz) [m/s].
        duration: How long the force acts [s], > 0.
        hold_before: Standing time before the push starts [s], >= 0.
    """

    hop_index: int
    velocity_change_in_world: tuple[float, float, float] = (0.15, 0.0, 0.0)
    duration: float = 0.02
    hold_before: float = 0.1

    def __post_init__(self) -> None:
        """Validate."""
        if not self.duration > 0.0 or not math.isfinite(self.duration):
            raise ConfigError(f'push duration must be > 0 s, got {self.duration=}')
        if not self.hold_before >= 0.0:
            raise ConfigError(f'push hold_before must be >= 0 s, got {self.hold_before=}')
        velocity = np.asarray(self.velocity_change_in_world, dtype=float)
        if velocity.shape != (3,) or not np.all(np.isfinite(velocity)):
            raise ConfigError(
                f'push velocity_change_in_world must be 3 finite numbers, got '
                f'{self.velocity_change_in_world!r}')
        object.__setattr__(self, 'velocity_change_in_world', tuple(float(v) for v in velocity))


@dataclass(frozen=True)
class SimResult:
    """A whole simulated sequence.

    Attributes:
        hops: Per-hop metrics, in order.
        sim_time: Simulated time at the end [s].
        control_ticks: Control ticks simulated.
        failures: Acceptance violations of all hops (empty: everything passed).
        pushes: The pushes applied, with the measured COM velocity right after each (m/s).
        frames_qpos: MuJoCo qpos snapshots at ``frame_rate_hz`` (for rendering), (N, nq).
        frame_rate_hz: Rate of ``frames_qpos`` [Hz].
        timing: Wall-clock timing measured by a driver that may read a clock (the ROS one),
            e.g. ``lockstep_wall_s``; empty here.
    """

    hops: tuple[HopMetrics, ...]
    sim_time: float
    control_ticks: int
    failures: tuple[str, ...]
    pushes: tuple[dict, ...] = ()
    frames_qpos: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    frame_rate_hz: float = 0.0
    timing: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Whether every hop met every acceptance criterion."""
        return not self.failures

    def as_dict(self) -> dict:
        """JSON-ready summary (without the frames)."""
        return {
            'hops': [hop.as_dict() for hop in self.hops],
            'passed': self.passed,
            'failures': list(self.failures),
            'pushes': list(self.pushes),
            'sim_time': self.sim_time,
            'control_ticks': self.control_ticks,
            'timing': dict(self.timing),
        }


def demo_goals(step: float = DEMO_STEP, turn: float = 0.3) -> list[tuple[str, HopGoal]]:
    """The demo sequence: forward, backward, lateral, diagonal, turn, turn back, in place.

    Goals are absolute landing midpoints in the world, starting from the origin.

    Args:
        step: Hop length of the translating hops [m] (the diagonal one moves step in x and
            -step in y).
        turn: Yaw change of the turning hop [rad].
    """
    moves = [
        ('forward', step, 0.0, 0.0),
        ('backward', 0.0, 0.0, 0.0),
        ('lateral', 0.0, step, 0.0),
        ('diagonal', step, 0.0, 0.0),
        ('turn', step, 0.0, turn),
        ('turn back', step, 0.0, 0.0),
        ('in place', step, 0.0, 0.0),
    ]
    return [(name, HopGoal(np.array([x, y]), yaw=yaw)) for name, x, y, yaw in moves]


class HopMonitor:
    """Measures hops from the simulator state; fed once per physics step and per control tick.

    Call :meth:`begin` at a hop start, :meth:`physics_step` after every ``mj_step``,
    :meth:`control_tick` after every control period and :meth:`end` at the hop end.
    """

    def __init__(self, sim: SimModel, force_fraction: float = 0.1):
        """Bind to a simulator model.

        Args:
            sim: The simulated robot.
            force_fraction: Support ticks count for the ZMP margin only when the total
                normal force exceeds this fraction of the robot's weight [-].
        """
        self.sim = sim
        self.min_force = force_fraction * sim.robot.mass * sim.config.gravity
        efforts = np.asarray(sim.robot.joint_effort_limit, dtype=float)
        self._effort = np.where(efforts > 0.0, efforts, np.inf)
        self._active = False

    def begin(self, data: mujoco.MjData, index: int, name: str, goal: HopGoal,
              params: HopParams, com_velocity: np.ndarray, planned_com_end: np.ndarray,
              plan_error: str = '') -> None:
        """Start measuring a hop at the current simulated time."""
        self._active = True
        self.index, self.name, self.goal, self.params = index, name, goal, params
        self.t_start = float(data.time)
        self.start_com_z = float(self.sim.com_state(data)[0][2])
        self.com_velocity = tuple(float(v) for v in com_velocity)
        self.planned_com_end = np.asarray(planned_com_end, dtype=float)
        self.plan_error = plan_error
        self.airborne = False
        self._airborne_since = math.nan
        self._flights: list[tuple[float, float]] = []
        self.max_tilt = 0.0
        self.non_sole: set[str] = set()
        self.min_margin = math.inf
        self.support_ticks = 0
        self.edge_ticks = 0
        self.max_joint_error = 0.0
        self.max_torque_ratio = 0.0
        self.min_com_z = math.inf

    def physics_step(self, data: mujoco.MjData) -> None:
        """Update the flight detection from the contacts after one physics step."""
        if not self._active:
            return
        left_id, right_id = self.sim.sole_geom_ids
        floor = self.sim.floor_geom_id
        sole_contact = False
        for index in range(data.ncon):
            contact = data.contact[index]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if floor in (g1, g2) and (g1 in (left_id, right_id) or g2 in (left_id, right_id)):
                sole_contact = True
                break
        t = float(data.time) - self.t_start
        if not sole_contact and not self.airborne:
            self.airborne = True
            self._airborne_since = t
        elif sole_contact and self.airborne:
            self.airborne = False
            self._flights.append((self._airborne_since, t))

    def control_tick(self, data: mujoco.MjData, joint_targets: np.ndarray) -> None:
        """Update tilt, contacts, ZMP margin and tracking after one control period."""
        if not self._active:
            return
        sim = self.sim
        self.max_tilt = max(self.max_tilt, sim.trunk_tilt(data))
        contacts = sim.contacts(data)
        self.non_sole.update(contacts.non_sole_geoms)
        total = contacts.left_force + contacts.right_force
        if contacts.cop_in_world is not None and total >= self.min_force:
            corners = []
            if contacts.left_in_contact:
                corners.append(sim.sole_corners(data, sim.sole_geom_ids[0]))
            if contacts.right_in_contact:
                corners.append(sim.sole_corners(data, sim.sole_geom_ids[1]))
            polygon = support_polygon(np.vstack(corners))
            if len(polygon) >= 3:
                margin = polygon_margin(contacts.cop_in_world, polygon)
                self.min_margin = min(self.min_margin, margin)
                self.support_ticks += 1
                self.edge_ticks += int(margin < EDGE_MARGIN)
        joints = sim.joint_positions(data)
        self.max_joint_error = max(self.max_joint_error,
                                   float(np.max(np.abs(joint_targets - joints))))
        torque = data.qfrc_actuator[sim.joint_dof_adr]
        self.max_torque_ratio = max(self.max_torque_ratio,
                                    float(np.max(np.abs(torque) / self._effort)))
        self.min_com_z = min(self.min_com_z, float(data.subtree_com[sim.root_body_id][2]))

    def end(self, data: mujoco.MjData) -> HopMetrics:
        """Finish the hop at the current simulated time and return its metrics."""
        sim = self.sim
        left, right = sim.sole_poses(data)
        midpoint = 0.5 * (left.position_in_world[:2] + right.position_in_world[:2])
        landing_error = float(np.linalg.norm(midpoint - self.goal.landing_midpoint_in_world))
        yaw = math.atan2(math.sin(left.yaw) + math.sin(right.yaw),
                         math.cos(left.yaw) + math.cos(right.yaw))
        yaw_error = math.remainder(yaw - self.goal.yaw, 2.0 * math.pi)
        com = sim.com_state(data)[0]
        com_end_error = float(np.linalg.norm(com[:2] - self.planned_com_end[:2])) \
            if self.planned_com_end.size >= 2 else math.nan
        flights = list(self._flights)
        if self.airborne:  # still in the air at the hop end
            flights.append((self._airborne_since, float(data.time) - self.t_start))
        if flights:
            liftoff, landing = max(flights, key=lambda span: span[1] - span[0])
            flight = landing - liftoff
        else:
            liftoff, landing, flight = math.nan, math.nan, 0.0
        bounces = max(0, len(flights) - 1)
        tilt_deg = math.degrees(self.max_tilt)
        fell = tilt_deg > FALL_TILT_DEG or self.min_com_z < 0.5 * self.start_com_z
        self._active = False
        return HopMetrics(
            index=self.index, name=self.name,
            goal_x=float(self.goal.landing_midpoint_in_world[0]),
            goal_y=float(self.goal.landing_midpoint_in_world[1]), goal_yaw=self.goal.yaw,
            t_start=self.t_start,
            flight_time_planned=self.params.T2 - self.params.T1,
            flight_time_measured=flight, liftoff_time=liftoff,
            landing_time=landing, bounces=bounces, landing_error=landing_error,
            landing_yaw_error=yaw_error, max_tilt_deg=tilt_deg,
            non_sole_contact=bool(self.non_sole), non_sole_geoms=tuple(sorted(self.non_sole)),
            fell=fell,
            min_zmp_margin=self.min_margin if math.isfinite(self.min_margin) else math.nan,
            zmp_edge_fraction=self.edge_ticks / self.support_ticks if self.support_ticks
            else math.nan,
            com_end_error=com_end_error, max_joint_error=self.max_joint_error,
            max_torque_ratio=self.max_torque_ratio, start_com_velocity=self.com_velocity,
            plan_error=self.plan_error)


class ClosedLoopSim:
    """The simulated robot driven by the planner and the IK in this process.

    Attributes:
        sim: The MuJoCo model and state maps.
        data: The MuJoCo state.
        robot: The pinocchio robot.
        params: Hop parameters used for every hop.
        feet: Sole geometry (planner and sole boxes).
        monitor: The per-hop measurement.
        external_force_in_world: Force applied to the trunk (root body) during the next
            control periods [N] (a push); zeros normally.
    """

    def __init__(self, params: HopParams = HopParams(), feet: FootGeometry = FootGeometry(),
                 sim_config: SimConfig = SimConfig(), robot=None, ik_weights=None,
                 frame_rate_hz: float = 0.0,
                 on_frame: Optional[Callable[[mujoco.MjData], None]] = None,
                 resync: bool = False):
        """Build the robot, stand it on the floor at the origin and settle it.

        Args:
            params: Hop parameters (the planner's).
            feet: Sole geometry.
            sim_config: Physics and actuator settings.
            robot: A RobotModel; default: the shipped robot.
            ik_weights: IkWeights; default: :func:`sim_ik_weights`.
            frame_rate_hz: Keep a qpos snapshot at this rate (0: none) [Hz].
            on_frame: Called with the data at each snapshot (e.g. a renderer).
            resync: Re-seed the IK with the measured configuration at each hop start; by
                default the IK runs on its own reference throughout (as the ROS node does)
                and only the plan starts from the measured COM state and soles.
        """
        from bcr_hop_planner.robot.ik import standing_configuration, WeightedIk
        from bcr_hop_planner.robot.model import default_robot

        if sim_config.gravity != params.gravity:
            raise ConfigError(
                f'SimConfig.gravity={sim_config.gravity} differs from '
                f'HopParams.gravity={params.gravity}')
        robot = default_robot() if robot is None else robot
        sim = SimModel(robot, sim_config, feet)
        start = standing_start(feet)
        q = standing_configuration(robot, start)
        # Instance attributes
        self.robot = robot
        self.sim = sim
        self.params = params
        self.feet = feet
        self.ik = WeightedIk(robot, sim_ik_weights() if ik_weights is None else ik_weights)
        self.data = sim.make_data(q)
        self.monitor = HopMonitor(sim)
        self.feedforward = InverseDynamicsFeedForward(
            robot, sim_config.control_dt, armature=sim_config.armature,
            damping=sim_config.joint_damping)
        self.q_reference = np.array(q)
        self.ticks = 0
        self.frame_rate_hz = float(frame_rate_hz)
        self.resync = bool(resync)
        self.on_frame = on_frame
        self.frames: list[np.ndarray] = []
        self._next_frame_time = 0.0
        self.external_force_in_world = np.zeros(3)
        self._start_state = start

    # ---- low level -------------------------------------------------------------------------
    def _step(self, joint_targets: np.ndarray, joint_velocities: np.ndarray,
              joint_torques: Optional[np.ndarray]) -> None:
        sim, data = self.sim, self.data
        sim.set_targets(data, joint_targets, joint_velocities, joint_torques)
        data.xfrc_applied[sim.root_body_id, :3] = self.external_force_in_world
        for _ in range(int(sim.config.substeps)):
            mujoco.mj_step(sim.model, data)
            self.monitor.physics_step(data)
        self.ticks += 1
        self.monitor.control_tick(data, joint_targets)
        if self.frame_rate_hz > 0.0 and data.time >= self._next_frame_time - 1e-9:
            self.frames.append(data.qpos.copy())
            if self.on_frame is not None:
                self.on_frame(data)
            self._next_frame_time += 1.0 / self.frame_rate_hz

    def _track(self, sample) -> None:
        result = self.ik.solve(self.q_reference, sample, self.sim.config.control_dt)
        self.track_configuration(result.q)

    def track_configuration(self, q_reference: np.ndarray) -> None:
        """Track one reference configuration for one control period."""
        self.q_reference = np.array(q_reference, dtype=float)
        targets = self.robot.joint_positions(self.q_reference)
        velocities, torques = self.feedforward.update(self.q_reference)
        self._step(targets, velocities, torques if self.sim.config.feedforward else None)

    def measured_start(self) -> StartState:
        """The start state measured in the simulator: COM state and both soles.

        The soles' horizontal positions and yaws are measured; their height is the floor's
        (z = 0: the contact penetration, ~0.1 mm, is not a change of ground level).
        """
        com, com_velocity = self.sim.com_state(self.data)
        left, right = self.sim.sole_poses(self.data)
        left = FootPose([*left.position_in_world[:2], 0.0], left.yaw)
        right = FootPose([*right.position_in_world[:2], 0.0], right.yaw)
        return StartState(ComState(com, com_velocity), left, right)

    def resync_reference(self) -> None:
        """Seed the IK and the feed-forward with the measured configuration and velocity."""
        self.q_reference = self.sim.pin_from_qpos(self.data.qpos)
        self.feedforward.reset(self.q_reference,
                               self.sim.pin_v_from_qvel(self.data.qpos, self.data.qvel))

    # ---- high level ------------------------------------------------------------------------
    def hold(self, duration: float, force_in_world: Optional[np.ndarray] = None) -> None:
        """Stand still (IK on the standing sample of the measured start) for ``duration``."""
        from bcr_hop_planner.planning.planner import standing_sample

        start = self.measured_start()
        if self.resync:
            self.resync_reference()
        self.external_force_in_world = np.zeros(3) if force_in_world is None \
            else np.asarray(force_in_world, dtype=float)
        ticks = int(round(duration / self.sim.config.control_dt))
        for k in range(ticks):
            self._track(standing_sample(start, (k + 1) * self.sim.config.control_dt))
        self.external_force_in_world = np.zeros(3)

    def push(self, spec: PushSpec) -> dict:
        """Hold, then push the trunk; return the push and the measured COM velocity after it."""
        self.hold(spec.hold_before)
        force = self.robot.mass * np.asarray(spec.velocity_change_in_world) / spec.duration
        before = self.sim.com_state(self.data)[1]
        self.hold(spec.duration, force_in_world=force)
        after = self.sim.com_state(self.data)[1]
        return {'hop_index': spec.hop_index,
                'velocity_change_in_world': list(spec.velocity_change_in_world),
                'force_in_world': force.tolist(), 'duration': spec.duration,
                'com_velocity_before': before.tolist(), 'com_velocity_after': after.tolist()}

    def hop(self, index: int, name: str, goal: HopGoal,
            params: Optional[HopParams] = None) -> HopMetrics:
        """Plan one hop from the measured state and execute it; return its metrics."""
        from bcr_hop_planner.exceptions import BcrError
        from bcr_hop_planner.planning.planner import plan_hop, standing_sample

        params = self.params if params is None else params
        dt = self.sim.config.control_dt
        try:
            start = self.measured_start()
        except BcrError as exn:   # the robot is down: nothing to plan from
            self.monitor.begin(self.data, index, name, goal, params, np.zeros(3), np.zeros(0),
                               plan_error=f'no start state: {exn}')
            self.monitor.min_com_z = 0.0
            return self.monitor.end(self.data)
        try:
            plan = plan_hop(start, goal, params, self.feet)
        except BcrError as exn:
            self.monitor.begin(self.data, index, name, goal, params,
                               start.com.velocity_in_world, np.zeros(0), plan_error=str(exn))
            if self.resync:
                self.resync_reference()
            for k in range(int(round(params.T / dt))):
                self._track(standing_sample(start, (k + 1) * dt))
            return self.monitor.end(self.data)
        if self.resync:
            self.resync_reference()
        self.monitor.begin(self.data, index, name, goal, params, start.com.velocity_in_world,
                           plan.end_state.position_in_world)
        ticks = int(round(plan.duration / dt))
        for k in range(ticks):
            self._track(plan.sample(k * dt))
        return self.monitor.end(self.data)


def run_closed_loop(goals: Optional[Sequence[tuple[str, HopGoal]]] = None,
                    params: HopParams = HopParams(), feet: FootGeometry = FootGeometry(),
                    sim_config: SimConfig = SimConfig(), pushes: Sequence[PushSpec] = (),
                    settle_time: float = 0.3, robot=None, ik_weights=None,
                    frame_rate_hz: float = 0.0,
                    on_frame: Optional[Callable[[mujoco.MjData], None]] = None) -> SimResult:
    """Hop the simulated robot through ``goals``, each hop planned from the measured state.

    Args:
        goals: (name, HopGoal) pairs; default: :func:`demo_goals`.
        params: Hop parameters of every hop.
        feet: Sole geometry.
        sim_config: Physics and actuator settings.
        pushes: Trunk pushes, each just before the hop it names.
        settle_time: Standing time before the first hop [s].
        robot: RobotModel; default the shipped robot.
        ik_weights: IkWeights; default :func:`sim_ik_weights`.
        frame_rate_hz: Keep qpos snapshots at this rate for rendering (0: none) [Hz].
        on_frame: Called with the MuJoCo data at each snapshot.

    Returns:
        The per-hop metrics and the acceptance verdict.
    """
    goals = demo_goals() if goals is None else list(goals)
    push_by_hop = {}
    for spec in pushes:
        if not 0 <= spec.hop_index < len(goals):
            raise ConfigError(f'push hop_index={spec.hop_index} is not a hop of the sequence '
                              f'(0..{len(goals) - 1})')
        push_by_hop[spec.hop_index] = spec
    loop = ClosedLoopSim(params, feet, sim_config, robot, ik_weights, frame_rate_hz, on_frame)
    loop.hold(settle_time)
    hops, applied = [], []
    for index, (name, goal) in enumerate(goals):
        if index in push_by_hop:
            applied.append(loop.push(push_by_hop[index]))
        hops.append(loop.hop(index, name, goal))
        if hops[-1].fell:
            break
    failures = [reason for hop in hops for reason in hop.failures()]
    if len(hops) < len(goals):
        failures.append(f'stopped after hop {len(hops) - 1}: {len(goals) - len(hops)} hop(s) '
                        f'not run')
    else:
        loop.hold(0.2)
    failures = tuple(failures)
    frames = np.array(loop.frames) if loop.frames else np.zeros((0, loop.sim.model.nq))
    return SimResult(tuple(hops), float(loop.data.time), loop.ticks, failures, tuple(applied),
                     frames, loop.frame_rate_hz)


def format_table(hops: Sequence[HopMetrics]) -> str:
    """The per-hop table printed by ``bcr-hop sim``."""
    header = (f'{"#":>2} {"hop":<10} {"goal x,y [m], yaw [rad]":<24} {"flight plan":>11} '
              f'{"flight sim":>10} {"landing err":>11} {"max tilt":>8} {"min ZMP":>8} '
              f'{"CoP@edge":>8} {"non-sole":>8} {"fell":>4}')
    units = (f'{"":>2} {"":<10} {"":<24} {"[s]":>11} {"[s]":>10} {"[mm]":>11} {"[deg]":>8} '
             f'{"[mm]":>8} {"[%]":>8} {"":>8} {"":>4}')
    lines = [header, units]
    for hop in hops:
        goal = f'{hop.goal_x:+.3f},{hop.goal_y:+.3f},{hop.goal_yaw:+.2f}'
        margin = round(1000 * hop.min_zmp_margin, 1) + 0.0   # no '-0.0'
        lines.append(
            f'{hop.index:>2} {hop.name:<10} {goal:<24} {hop.flight_time_planned:>11.3f} '
            f'{hop.flight_time_measured:>10.3f} {1000 * hop.landing_error:>11.1f} '
            f'{hop.max_tilt_deg:>8.1f} {margin:>8.1f} {100 * hop.zmp_edge_fraction:>8.0f} '
            f'{"yes" if hop.non_sole_contact else "no":>8} {"yes" if hop.fell else "no":>4}')
    return '\n'.join(lines)
