"""Closed loop in one process: planner -> IK -> MuJoCo, each hop planned from the measurement.

Per hop: the start state is *measured* in the simulator (whole-body COM position and velocity
from MuJoCo's subtree COM of the root, the two soles from their boxes), the hop is planned from
it with :func:`bcr_hop_planner.planning.planner.plan_hop`, and at every control tick the weighted
IK turns the plan sample into a reference configuration that the actuators track (PD plus the
inverse-dynamics feed-forward of :mod:`bcr_hop_planner.sim.tracking`). The IK runs on its own
reference throughout, as the ROS node does (``resync=True`` re-seeds it with the measured
configuration at each hop start instead). Hops follow each other without stopping.

Each hop is measured by :class:`bcr_hop_planner.sim.monitor.HopMonitor` (its metrics,
the acceptance thresholds and the per-hop table are in :mod:`bcr_hop_planner.sim.monitor`).

Nothing here reads a clock: simulated time is the only time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Optional, Sequence

import mujoco
import numpy as np

from bcr_hop_planner.planning.config import (ComState, FootGeometry, FootPose, HopGoal, HopParams,
                                    StartState, shipped_hop_params, standing_start)
from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.sim.mujoco_model import SimConfig, SimModel
from bcr_hop_planner.sim.monitor import HopMetrics, HopMonitor
from bcr_hop_planner.sim.tracking import InverseDynamicsFeedForward

DEMO_STEP = 0.04              # hop length of the demo sequence in simulation [m]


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

    @property
    def notes(self) -> tuple[str, ...]:
        """The reported thresholds that hops exceed (bounces, torque saturation); not failures."""
        return tuple(note for hop in self.hops for note in hop.notes())

    def as_dict(self) -> dict:
        """JSON-ready summary (without the frames)."""
        return {
            'hops': [hop.as_dict() for hop in self.hops],
            'passed': self.passed,
            'failures': list(self.failures),
            'notes': list(self.notes),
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

    def __init__(self, params: Optional[HopParams] = None, feet: FootGeometry = FootGeometry(),
                 sim_config: SimConfig = SimConfig(), robot=None, ik_weights=None,
                 frame_rate_hz: float = 0.0,
                 on_frame: Optional[Callable[[mujoco.MjData], None]] = None,
                 resync: bool = False, start: Optional[StartState] = None):
        """Build the robot, stand it on the floor at the origin and settle it.

        Args:
            params: Hop parameters (the planner's); None: the node's shipped ones
                (``planning.config.shipped_hop_params``).
            feet: Sole geometry.
            sim_config: Physics and actuator settings.
            robot: A RobotModel; default: the shipped robot.
            ik_weights: IkWeights; default: the IK's (and the node's) shipped defaults.
            frame_rate_hz: Keep a qpos snapshot at this rate (0: none) [Hz].
            on_frame: Called with the data at each snapshot (e.g. a renderer).
            resync: Re-seed the IK with the measured configuration at each hop start; by
                default the IK runs on its own reference throughout (as the ROS node does)
                and only the plan starts from the measured COM state and soles.
            start: The standing state the robot starts in (the node's ``start.*``
                parameters); default ``standing_start(feet)`` (COM 0.26 m, the shipped
                robot's).
        """
        from bcr_hop_planner.robot.ik import IkWeights, standing_configuration, WeightedIk
        from bcr_hop_planner.robot.model import default_robot

        params = shipped_hop_params() if params is None else params
        if sim_config.gravity != params.gravity:
            raise ConfigError(
                f'SimConfig.gravity={sim_config.gravity} differs from '
                f'HopParams.gravity={params.gravity}')
        robot = default_robot() if robot is None else robot
        sim = SimModel(robot, sim_config, feet)
        start = standing_start(feet) if start is None else start
        q = standing_configuration(robot, start)
        # Instance attributes
        self.robot = robot
        self.sim = sim
        self.params = params
        self.feet = feet
        self.ik = WeightedIk(robot, IkWeights() if ik_weights is None else ik_weights)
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
        hold = sim.config.first_order_hold
        for i in range(int(sim.config.substeps)):
            if hold and i:  # the target moves on along the period's velocity
                data.ctrl[sim.position_actuator_ids] = (
                    joint_targets + joint_velocities * (i * sim.config.timestep))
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
        # the plan's own params: auto timing may have chosen other T1, T2, T
        self.monitor.begin(self.data, index, name, goal, plan.params,
                           start.com.velocity_in_world, plan.end_state.position_in_world)
        ticks = int(round(plan.duration / dt))
        for k in range(ticks):
            self._track(plan.sample(k * dt))
        return self.monitor.end(self.data)


def run_closed_loop(goals: Optional[Sequence[tuple[str, HopGoal]]] = None,
                    params: Optional[HopParams] = None, feet: FootGeometry = FootGeometry(),
                    sim_config: SimConfig = SimConfig(), pushes: Sequence[PushSpec] = (),
                    settle_time: float = 0.3, robot=None, ik_weights=None,
                    frame_rate_hz: float = 0.0,
                    on_frame: Optional[Callable[[mujoco.MjData], None]] = None,
                    start: Optional[StartState] = None) -> SimResult:
    """Hop the simulated robot through ``goals``, each hop planned from the measured state.

    Args:
        goals: (name, HopGoal) pairs; default: :func:`demo_goals`.
        params: Hop parameters of every hop; None: the node's shipped ones.
        feet: Sole geometry.
        sim_config: Physics and actuator settings.
        pushes: Trunk pushes, each just before the hop it names.
        settle_time: Standing time before the first hop [s].
        robot: RobotModel; default the shipped robot.
        ik_weights: IkWeights; default: the shipped defaults.
        frame_rate_hz: Keep qpos snapshots at this rate for rendering (0: none) [Hz].
        on_frame: Called with the MuJoCo data at each snapshot.
        start: The standing start state; default ``standing_start(feet)``.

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
    loop = ClosedLoopSim(params, feet, sim_config, robot, ik_weights, frame_rate_hz, on_frame,
                         start=start)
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
