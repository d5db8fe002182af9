"""Per-hop measurement of a simulated hop sequence, its acceptance thresholds and its table.

:class:`HopMonitor` measures each hop from the simulator alone (contacts, forces, poses), so it
serves both the in-process loop (:mod:`bcr_hop_planner.sim.closed_loop`) and the ROS driver
(:mod:`bcr_hop_planner.ros.sim_driver`), where the node plans:

- flight time: the longest interval without any sole contact, sampled at every physics
  step;
- bounces: extra touchdowns of a sole in the landing support (:func:`count_bounces`);
- landing error: horizontal distance between the measured midpoint of the two soles and the
  goal's landing midpoint, at the end of the hop;
- max trunk tilt (angle of the trunk z axis from the vertical), non-sole floor contacts;
- min ZMP margin: signed distance of the centre of pressure of the sole normal forces to the
  edge of the support polygon (convex hull of the soles in contact), positive inside, over
  the support ticks whose total normal force exceeds ``force_fraction`` x weight, and the
  fraction of those ticks with the CoP within 1 mm of the edge (a sole rolling on an edge);
- torque saturation: the fraction of control steps with an actuator at its URDF effort limit
  (:func:`torque_saturated_fraction`).

Bounces and torque saturation are *reported* against :data:`MAX_BOUNCES` and
:data:`MAX_TORQUE_SATURATED_FRACTION` (:meth:`HopMetrics.notes`); they do not fail a hop.

Nothing here reads a clock: simulated time is the only time.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Sequence

import mujoco
import numpy as np

from bcr_hop_planner.exceptions import ConfigError
from bcr_hop_planner.planning.config import HopGoal, HopParams
from bcr_hop_planner.sim.mujoco_model import SimModel, polygon_margin, support_polygon

# Acceptance thresholds of issue 7.
MAX_TILT_DEG = 20.0
MAX_LANDING_ERROR = 0.010
MIN_FLIGHT_FRACTION = 0.5     # a "real" flight lasts at least half the planned one
FALL_TILT_DEG = 45.0
EDGE_MARGIN = 0.001           # a CoP closer than this to the support edge counts as "at the edge"

# Reported thresholds (not failing a run yet: the landing is being reworked).
MAX_BOUNCES = 0                      # a landing should put each sole down once
MAX_TORQUE_SATURATED_FRACTION = 0.1  # share of a hop's control steps at an effort limit [-]
BOUNCE_DEBOUNCE = 0.002   # a sole off the floor for less than this is still down [s]
SATURATION_RATIO = 1.0 - 1e-6   # |torque| / effort limit at or above this: at the limit [-]


def count_bounces(sole_contacts: np.ndarray, dt: float,
                  debounce: float = BOUNCE_DEBOUNCE) -> int:
    """Count the extra touchdowns of the soles in a landing support.

    ``sole_contacts[i, s]`` says whether sole ``s`` touched the floor (any MuJoCo contact
    between its box and the floor) at physics step ``i``; the series starts at the landing
    (the first step with a sole contact after the flight) and ends at the hop end. Per sole,
    an interval off the floor shorter than ``debounce`` is merged with the contact around it
    (contact flicker), then every touchdown after the sole's first one counts: a sole that
    leaves the floor for ``debounce`` or longer and touches it again is one bounce. The
    first touchdown of each sole is the landing itself, also when one sole lands later than
    the other; a sole that leaves and does not come back adds nothing.

    Args:
        sole_contacts: (N, S) booleans, one column per sole.
        dt: Time between two samples [s], > 0.
        debounce: Shortest time off the floor that separates two touchdowns [s], >= 0.

    Returns:
        The number of bounces, summed over the soles.

    Raises:
        ConfigError: Not one column per sole, or a bad ``dt`` or ``debounce``.
    """
    contacts = np.asarray(sole_contacts, dtype=bool)
    if contacts.ndim != 2:
        raise ConfigError(f'sole_contacts must be (N, S), got shape {contacts.shape}')
    if not dt > 0.0 or not debounce >= 0.0:
        raise ConfigError(f'need dt > 0 and debounce >= 0, got {dt=}, {debounce=}')
    bounces = 0
    for column in contacts.T:
        edges = np.flatnonzero(np.diff(np.concatenate(([0], column.astype(int), [0]))))
        starts, ends = edges[0::2], edges[1::2]   # contact runs [start, end) in steps
        gaps = (starts[1:] - ends[:-1]) * dt      # time off the floor between two runs
        bounces += int(np.count_nonzero(gaps >= debounce - 1e-12))
    return bounces


def torque_ratios(torques: np.ndarray, effort_limits: np.ndarray) -> np.ndarray:
    """Largest |torque| / effort limit over the joints, per sample.

    Args:
        torques: (N, J) joint torques [N m].
        effort_limits: (J,) effort limits [N m]; a limit <= 0 means none (ratio 0).

    Returns:
        (N,) ratios [-].
    """
    limits = np.asarray(effort_limits, dtype=float)
    limits = np.where(limits > 0.0, limits, np.inf)
    ratios = np.abs(np.atleast_2d(np.asarray(torques, dtype=float))) / limits
    return ratios.max(axis=1) if ratios.size else np.zeros(len(ratios))


def torque_saturated_fraction(step_ratios: np.ndarray,
                              saturation_ratio: float = SATURATION_RATIO) -> float:
    """Fraction of control steps with any actuator at its torque limit.

    Args:
        step_ratios: Per control step, the largest |torque| / effort limit over the joints
            and over the physics steps of that control step (:func:`torque_ratios`) [-].
        saturation_ratio: A ratio at or above this is at the limit (MuJoCo clamps the
            actuator force to the limit, so a saturated joint sits at ratio 1.0) [-].

    Returns:
        Saturated steps / steps [-]; NaN for no steps.
    """
    ratios = np.asarray(step_ratios, dtype=float)
    if ratios.size == 0:
        return math.nan
    return float(np.count_nonzero(ratios >= saturation_ratio)) / ratios.size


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
        bounces: Extra touchdowns of the soles in the landing support, from the end of that
            longest flight to the hop end (:func:`count_bounces`: per sole, a re-touch after
            at least 2 ms off the floor); 0 if the robot never left the ground.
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
        torque_saturated_fraction: Fraction of the hop's control steps in which an actuator
            was at its effort limit at any physics step (:func:`torque_saturated_fraction`)
            [-]; NaN for a hop without a control step.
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
    torque_saturated_fraction: float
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

    def notes(self, max_bounces: int = MAX_BOUNCES,
              max_saturated_fraction: float = MAX_TORQUE_SATURATED_FRACTION) -> list[str]:
        """Return the reported (not failing) thresholds this hop exceeds: bounces, saturation."""
        notes = []
        if self.bounces > max_bounces:
            notes.append(f'hop {self.index} ({self.name}): bounces={self.bounces} > {max_bounces}')
        if self.torque_saturated_fraction > max_saturated_fraction:
            notes.append(f'hop {self.index} ({self.name}): '
                         f'torque_saturated_fraction={self.torque_saturated_fraction:.3f} > '
                         f'{max_saturated_fraction}')
        return notes

    def as_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        out = asdict(self)
        out['non_sole_geoms'] = list(self.non_sole_geoms)
        out['start_com_velocity'] = list(self.start_com_velocity)
        return out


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
        self._flights: list[tuple[float, float, int]] = []   # (start, end, landing step)
        self._sole_contacts: list[tuple[bool, bool]] = []   # per physics step
        self._step_ratio = 0.0            # largest torque ratio of the current control step
        self._tick_ratios: list[float] = []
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
        left = right = False
        for index in range(data.ncon):
            contact = data.contact[index]
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if floor in (g1, g2):
                left = left or left_id in (g1, g2)
                right = right or right_id in (g1, g2)
        self._sole_contacts.append((left, right))
        sole_contact = left or right
        torque = data.qfrc_actuator[self.sim.joint_dof_adr]
        self._step_ratio = max(self._step_ratio, float(torque_ratios(torque, self._effort)[0]))
        t = float(data.time) - self.t_start
        if not sole_contact and not self.airborne:
            self.airborne = True
            self._airborne_since = t
        elif sole_contact and self.airborne:
            self.airborne = False
            self._flights.append((self._airborne_since, t, len(self._sole_contacts) - 1))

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
        self._tick_ratios.append(self._step_ratio)
        self._step_ratio = 0.0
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
            flights.append((self._airborne_since, float(data.time) - self.t_start,
                            len(self._sole_contacts)))
        bounces = 0
        if flights:
            liftoff, landing, landing_step = max(flights, key=lambda span: span[1] - span[0])
            flight = landing - liftoff
            # the landing support: from the step that ended the longest flight to the hop end
            bounces = count_bounces(np.array(self._sole_contacts[landing_step:], dtype=bool)
                                    .reshape(-1, 2), float(sim.model.opt.timestep))
        else:
            liftoff, landing, flight = math.nan, math.nan, 0.0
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
            max_torque_ratio=self.max_torque_ratio,
            torque_saturated_fraction=torque_saturated_fraction(self._tick_ratios),
            start_com_velocity=self.com_velocity,
            plan_error=self.plan_error)


def format_table(hops: Sequence[HopMetrics]) -> str:
    """The per-hop table printed by ``bcr-hop sim``."""
    header = (f'{"#":>2} {"hop":<10} {"goal x,y [m], yaw [rad]":<24} {"flight plan":>11} '
              f'{"flight sim":>10} {"landing err":>11} {"max tilt":>8} {"min ZMP":>8} '
              f'{"CoP@edge":>8} {"bounces":>7} {"tau@lim":>7} {"non-sole":>8} {"fell":>4}')
    units = (f'{"":>2} {"":<10} {"":<24} {"[s]":>11} {"[s]":>10} {"[mm]":>11} {"[deg]":>8} '
             f'{"[mm]":>8} {"[%]":>8} {"":>7} {"[%]":>7} {"":>8} {"":>4}')
    lines = [header, units]
    for hop in hops:
        goal = f'{hop.goal_x:+.3f},{hop.goal_y:+.3f},{hop.goal_yaw:+.2f}'
        margin = round(1000 * hop.min_zmp_margin, 1) + 0.0   # no '-0.0'
        lines.append(
            f'{hop.index:>2} {hop.name:<10} {goal:<24} {hop.flight_time_planned:>11.3f} '
            f'{hop.flight_time_measured:>10.3f} {1000 * hop.landing_error:>11.1f} '
            f'{hop.max_tilt_deg:>8.1f} {margin:>8.1f} {100 * hop.zmp_edge_fraction:>8.0f} '
            f'{hop.bounces:>7d} {100 * hop.torque_saturated_fraction:>7.0f} '
            f'{"yes" if hop.non_sole_contact else "no":>8} {"yes" if hop.fell else "no":>4}')
    return '\n'.join(lines)
