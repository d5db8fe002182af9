"""Time series, hop spans, per-hop metrics and the per-hop table from a bag (no ROS, no plots).

The node's outputs are read back from the bag (:mod:`bcr_hop_planner.bags.bag`) and turned into
aligned arrays on the tick times of ``/joint_states`` (:class:`Series`). With a robot model the
recorded configuration (``/base_pose`` + ``/joint_states``) is put through the forward
kinematics: sole poses, whole-body COM, trunk attitude and (with the velocity from finite
differences of consecutive configurations) the centroidal angular momentum.

Hops are found from the plan itself: the node publishes the planned ZMP (``/zmp_reference``)
in support only, so the ticks without one (NaN in :class:`Series`) are exactly the flight, and
each run of them is one flight; hop ``i`` spans
``[lift-off - T1, landing + (T - T2))`` with the timing of the recorded parameters.

The PNG figures of a :class:`Series` are :mod:`bcr_hop_planner.bags.figures`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from bcr_hop_planner.bags.bag import Bag, CUSTOM_PARAMETERS, flat_parameters
from bcr_hop_planner.planning.config import FootGeometry, HopParams
from bcr_hop_planner.planning.feet import convex_hull
from bcr_hop_planner.exceptions import BagError

NS_PER_S = 1_000_000_000


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * NS_PER_S + int(header.stamp.nanosec)


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Return the 3x3 rotation of a (normalised here) quaternion (x, y, z, w)."""
    q = np.array([x, y, z, w], dtype=float)
    norm = float(np.linalg.norm(q))
    if not norm > 0.0:
        return np.eye(3)
    x, y, z, w = q / norm
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def roll_pitch_yaw(rotation: np.ndarray) -> tuple[float, float, float]:
    """Return (roll, pitch, yaw) [rad] of a rotation, Z-Y-X convention."""
    pitch = math.asin(max(-1.0, min(1.0, -float(rotation[2, 0]))))
    roll = math.atan2(float(rotation[2, 1]), float(rotation[2, 2]))
    yaw = math.atan2(float(rotation[1, 0]), float(rotation[0, 0]))
    return roll, pitch, yaw


@dataclass(frozen=True)
class Goal:
    """A hop goal as sent on /hop_goal or /hop_goals.

    Attributes:
        x: Landing midpoint x in the world [m].
        y: Landing midpoint y in the world [m].
        yaw: Landing yaw [rad].
        ground_z: Landing ground height [m].
        sent_ns: Log time at which it was sent [ns].
    """

    x: float
    y: float
    yaw: float
    ground_z: float
    sent_ns: int


@dataclass(frozen=True)
class Series:
    """The node's outputs on its tick times (N ticks), plus forward kinematics when available.

    Attributes:
        t: Tick times relative to the first tick [s], (N,).
        stamps_ns: Tick stamps [ns], (N,).
        com_reference: Planned COM [m], (N, 3).
        zmp_reference: Planned ZMP [m], (N, 3); NaN in flight, where the node publishes none.
        base_position: Floating-base position [m], (N, 3).
        base_rotation: Floating-base attitude, (N, 3, 3).
        joint_positions: Joint positions in ``joint_names`` order [rad], (N, J).
        joint_names: Joint names as published.
        left_sole: Left sole centre from the FK [m], (N, 3), or None without a robot.
        right_sole: Right sole centre from the FK [m], (N, 3), or None.
        left_sole_yaw: Left sole yaw [rad], (N,), or None.
        right_sole_yaw: Right sole yaw [rad], (N,), or None.
        com_fk: Whole-body COM of the recorded configuration [m], (N, 3), or None.
        trunk_pitch: Trunk pitch [rad], (N,) (trunk frame with a robot, else the base).
        angular_momentum: Centroidal angular momentum [kg m^2/s], (N, 3), or None.
        goals: The goals sent, in order.
        params: Hop parameters of the recording (defaults when not recorded).
        feet: Foot geometry of the recording (defaults when not recorded).
    """

    t: np.ndarray
    stamps_ns: np.ndarray
    com_reference: np.ndarray
    zmp_reference: np.ndarray
    base_position: np.ndarray
    base_rotation: np.ndarray
    joint_positions: np.ndarray
    joint_names: tuple[str, ...]
    left_sole: Optional[np.ndarray]
    right_sole: Optional[np.ndarray]
    left_sole_yaw: Optional[np.ndarray]
    right_sole_yaw: Optional[np.ndarray]
    com_fk: Optional[np.ndarray]
    trunk_pitch: np.ndarray
    angular_momentum: Optional[np.ndarray]
    goals: tuple[Goal, ...]
    params: HopParams
    feet: FootGeometry

    @property
    def dt(self) -> float:
        """Median tick period [s]."""
        if self.t.size < 2:
            return float('nan')
        return float(np.median(np.diff(self.t)))

    @property
    def in_flight(self) -> np.ndarray:
        """Boolean (N,): the plan says flight (planned ZMP undefined)."""
        return ~np.all(np.isfinite(self.zmp_reference), axis=1)


def recorded_parameters(bag: Bag) -> dict[str, Any]:
    """Return the node parameters stored in the bag's custom_data (empty when absent)."""
    text = bag.custom_data.get(CUSTOM_PARAMETERS, '')
    return flat_parameters(text) if text else {}


def _params_from(values: Mapping[str, Any]) -> tuple[HopParams, FootGeometry]:
    def pick(cls, prefixes):
        out = {}
        for f in fields(cls):
            for prefix in prefixes:
                if prefix + f.name in values:
                    out[f.name] = values[prefix + f.name]
                    break
        if 'q' in out:
            out['q'] = tuple(out['q'])
        return cls(**out)
    return (pick(HopParams, ('', 'hop.', 'hop_')),
            pick(FootGeometry, ('foot_', 'feet.', 'foot.', 'sole_')))


def goals_from_bag(bag: Bag) -> tuple[Goal, ...]:
    """Return every goal sent (/hop_goals poses and /hop_goal), in the order sent."""
    goals = []
    for message in bag.messages:
        if message.topic not in ('/hop_goal', '/hop_goals'):
            continue
        decoded = bag.decode(message)
        poses = decoded.poses if message.topic == '/hop_goals' else [decoded.pose]
        for pose in poses:
            o = pose.orientation
            yaw = roll_pitch_yaw(quaternion_to_matrix(o.x, o.y, o.z, o.w))[2]
            goals.append(Goal(float(pose.position.x), float(pose.position.y), yaw,
                              float(pose.position.z), message.log_time_ns))
    return tuple(goals)


def series_from_bag(bag: Bag, robot: Any = None) -> Series:
    """Align the node's outputs on the ``/joint_states`` ticks.

    Args:
        bag: A bag with /joint_states, /base_pose, /com_reference and /zmp_reference.
        robot: A :class:`~bcr_hop_planner.robot.model.RobotModel` for the forward kinematics,
            or None (no soles, COM or angular momentum from the configuration).

    Raises:
        BagError: A required topic is missing or empty, or joint names do not match the robot.
    """
    required = ('/joint_states', '/base_pose', '/com_reference')
    missing = [name for name in (*required, '/zmp_reference') if not bag.count(name)]
    if missing:
        raise BagError(f'bag {bag.path} has no messages on {missing}')
    by_stamp = {}
    for name in required[1:]:
        by_stamp[name] = {_stamp(m.header): m for m in bag.decoded(name)}
    # The planned ZMP is published in support only: a tick without one is a flight tick.
    zmp_by_stamp = {_stamp(m.header): (m.point.x, m.point.y, m.point.z)
                    for m in bag.decoded('/zmp_reference')}
    no_zmp = (float('nan'),) * 3
    rows = []
    names: tuple[str, ...] = ()
    for js in bag.decoded('/joint_states'):
        stamp = _stamp(js.header)
        if all(stamp in by_stamp[name] for name in required[1:]):
            names = tuple(js.name)
            rows.append((stamp, np.asarray(js.position, dtype=float),
                         by_stamp['/base_pose'][stamp], by_stamp['/com_reference'][stamp],
                         zmp_by_stamp.get(stamp, no_zmp)))
    if not rows:
        raise BagError(f'bag {bag.path}: no tick has all of {list(required)} with one stamp')
    stamps = np.array([row[0] for row in rows], dtype=np.int64)
    joints = np.array([row[1] for row in rows])
    base_position = np.array([[r[2].pose.position.x, r[2].pose.position.y,
                               r[2].pose.position.z] for r in rows])
    base_rotation = np.array([quaternion_to_matrix(
        r[2].pose.orientation.x, r[2].pose.orientation.y, r[2].pose.orientation.z,
        r[2].pose.orientation.w) for r in rows])
    com = np.array([[r[3].point.x, r[3].point.y, r[3].point.z] for r in rows])
    zmp = np.array([r[4] for r in rows], dtype=float)
    params, feet = _params_from(recorded_parameters(bag))
    kinematics = _kinematics(robot, names, base_position, base_rotation, joints, stamps)
    if kinematics is None:
        trunk_pitch = np.array([roll_pitch_yaw(r)[1] for r in base_rotation])
        left = right = left_yaw = right_yaw = com_fk = momentum = None
    else:
        left, right, left_yaw, right_yaw, com_fk, trunk_pitch, momentum = kinematics
    return Series(
        t=(stamps - stamps[0]) / NS_PER_S, stamps_ns=stamps, com_reference=com,
        zmp_reference=zmp, base_position=base_position, base_rotation=base_rotation,
        joint_positions=joints, joint_names=names, left_sole=left, right_sole=right,
        left_sole_yaw=left_yaw, right_sole_yaw=right_yaw, com_fk=com_fk,
        trunk_pitch=trunk_pitch, angular_momentum=momentum, goals=goals_from_bag(bag),
        params=params, feet=feet)


def _kinematics(robot: Any, names: Sequence[str], base_position: np.ndarray,
                base_rotation: np.ndarray, joints: np.ndarray, stamps: np.ndarray):
    if robot is None:
        return None
    import pinocchio as pin
    if tuple(names) != tuple(robot.joint_names):
        index = {name: i for i, name in enumerate(names)}
        missing = [name for name in robot.joint_names if name not in index]
        if missing:
            raise BagError(f'joint_states lack the robot joints {missing}')
        joints = joints[:, [index[name] for name in robot.joint_names]]
    model, data = robot.model, robot.model.createData()
    qs = []
    for position, rotation, q_joints in zip(base_position, base_rotation, joints):
        transform = np.eye(4)
        transform[:3, :3] = rotation
        transform[:3, 3] = position
        qs.append(robot.configuration_from_joints(transform, q_joints))
    n = len(qs)
    left, right = np.zeros((n, 3)), np.zeros((n, 3))
    left_yaw, right_yaw = np.zeros(n), np.zeros(n)
    com, pitch, momentum = np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3))
    left_id, right_id = robot.left_sole_frame_id, robot.right_sole_frame_id
    trunk_id = robot.trunk_frame_id
    for k, q in enumerate(qs):
        if n == 1:
            v = np.zeros(model.nv)
        else:
            a, b = (k - 1, k) if k > 0 else (0, 1)
            dt = (stamps[b] - stamps[a]) / NS_PER_S
            v = pin.difference(model, qs[a], qs[b]) / dt
        pin.forwardKinematics(model, data, q, v)
        pin.updateFramePlacements(model, data)
        left[k] = data.oMf[left_id].translation
        right[k] = data.oMf[right_id].translation
        left_yaw[k] = roll_pitch_yaw(data.oMf[left_id].rotation)[2]
        right_yaw[k] = roll_pitch_yaw(data.oMf[right_id].rotation)[2]
        pitch[k] = roll_pitch_yaw(data.oMf[trunk_id].rotation)[1]
        hg = pin.computeCentroidalMomentum(model, data, q, v)
        com[k] = data.com[0]
        momentum[k] = np.asarray(hg.angular)
    return left, right, left_yaw, right_yaw, com, pitch, momentum


# --- hops and metrics ---------------------------------------------------------------------

@dataclass(frozen=True)
class HopSpan:
    """Tick indices of one hop (half-open ranges into a :class:`Series`).

    Attributes:
        start: First tick of the hop (take-off support).
        lift_off: First flight tick.
        landing: First tick after the flight.
        end: One past the last tick of the hop.
    """

    start: int
    lift_off: int
    landing: int
    end: int


def hop_spans(series: Series) -> list[HopSpan]:
    """Return one span per flight of the plan, using T1, T2 and T of the recording."""
    flight = series.in_flight
    dt = series.dt
    if not math.isfinite(dt) or dt <= 0.0:
        return []
    before = int(round(series.params.T1 / dt))
    after = int(round((series.params.T - series.params.T2) / dt))
    spans = []
    k, n = 0, flight.size
    while k < n:
        if flight[k]:
            lift = k
            while k < n and flight[k]:
                k += 1
            spans.append(HopSpan(max(0, lift - before), lift, k, min(n, k + after)))
        else:
            k += 1
    return spans


def polygon_margin(point_xy: np.ndarray, polygon_xy: np.ndarray) -> float:
    """Signed distance from a point to the edges of a convex CCW polygon [m] (> 0 inside)."""
    margin = math.inf
    count = polygon_xy.shape[0]
    for i in range(count):
        a, b = polygon_xy[i], polygon_xy[(i + 1) % count]
        edge = b - a
        length = float(np.hypot(edge[0], edge[1]))
        if length == 0.0:
            continue
        # left of a CCW edge is inside
        cross = edge[0] * (point_xy[1] - a[1]) - edge[1] * (point_xy[0] - a[0])
        margin = min(margin, cross / length)
    return margin


def sole_corners(center: np.ndarray, yaw: float, feet: FootGeometry) -> np.ndarray:
    """Return the 4 CCW corners (x, y) of a sole [m]."""
    c, s = math.cos(yaw), math.sin(yaw)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [feet.length / 2, feet.width / 2]
    return center[:2] + half @ np.array([[c, s], [-s, c]])


@dataclass(frozen=True)
class HopMetrics:
    """What the demo reports for one hop.

    Attributes:
        index: Hop number (0-based).
        goal: The goal of this hop (None if fewer goals than flights were recorded).
        landing_com_error_ref: |planned COM (x, y) - goal midpoint| at the hop end [m].
        landing_com_error_fk: Same with the whole-body COM of the IK configuration [m]
            (NaN without a robot).
        min_zmp_margin: Smallest signed distance of the planned ZMP to the edge of the convex
            hull of the two soles (from the FK) in support [m] (NaN without a robot).
        max_angular_momentum: Largest |centroidal angular momentum| in flight [kg m^2/s]
            (NaN without a robot).
        flight_time: Flight duration [s].
    """

    index: int
    goal: Optional[Goal]
    landing_com_error_ref: float
    landing_com_error_fk: float
    min_zmp_margin: float
    max_angular_momentum: float
    flight_time: float


GOAL_MATCH_DISTANCE_M = 0.01


def _match_goal(series: Series, last: int, pointer: int) -> tuple[Optional[Goal], int]:
    """Return the goal of the hop ending at tick ``last`` and the next unused goal index.

    The goal is the next unused one (in the order sent) whose landing midpoint is within 1 cm
    of the planned ZMP there (the centre of the landing support), else the nearest unused one.
    Goals the node rejected are skipped that way.
    """
    candidates = series.goals[pointer:]
    if not candidates:
        return None, pointer
    point = series.zmp_reference[last]
    if not np.all(np.isfinite(point)):
        point = series.com_reference[last]
    distances = [math.hypot(goal.x - point[0], goal.y - point[1]) for goal in candidates]
    near = [i for i, d in enumerate(distances) if d < GOAL_MATCH_DISTANCE_M]
    best = near[0] if near else int(np.argmin(distances))
    return candidates[best], pointer + best + 1


def hop_metrics(series: Series) -> list[HopMetrics]:
    """Return the metrics of every hop found in ``series``."""
    metrics = []
    pointer = 0
    for index, span in enumerate(hop_spans(series)):
        last = span.end - 1
        goal, pointer = _match_goal(series, last, pointer)
        if goal is None:
            err_ref = err_fk = float('nan')
        else:
            target = np.array([goal.x, goal.y])
            err_ref = float(np.linalg.norm(series.com_reference[last, :2] - target))
            err_fk = (float(np.linalg.norm(series.com_fk[last, :2] - target))
                      if series.com_fk is not None else float('nan'))
        margin = float('nan')
        if series.left_sole is not None:
            margin = math.inf
            for k in [*range(span.start, span.lift_off), *range(span.landing, span.end)]:
                zmp = series.zmp_reference[k]
                if not np.all(np.isfinite(zmp)):
                    continue
                hull = convex_hull(np.vstack([
                    sole_corners(series.left_sole[k], series.left_sole_yaw[k], series.feet),
                    sole_corners(series.right_sole[k], series.right_sole_yaw[k], series.feet)]))
                margin = min(margin, polygon_margin(zmp[:2], hull))
            if margin == math.inf:
                margin = float('nan')
        momentum = float('nan')
        if series.angular_momentum is not None and span.landing > span.lift_off:
            momentum = float(np.max(np.linalg.norm(
                series.angular_momentum[span.lift_off:span.landing], axis=1)))
        flight_time = float(series.t[span.landing - 1] - series.t[span.lift_off]) + series.dt
        metrics.append(HopMetrics(index, goal, err_ref, err_fk, margin, momentum, flight_time))
    return metrics


# --- diagnostics and the per-hop table ----------------------------------------------------

def diagnostics_by_stamp(bag: Bag) -> dict[int, dict[str, str]]:
    """Return ``{stamp [ns]: {key: value}}`` of the first status of each /diagnostics message."""
    out: dict[int, dict[str, str]] = {}
    for message in bag.decoded('/diagnostics'):
        if message.status:
            out[_stamp(message.header)] = {kv.key: kv.value for kv in message.status[0].values}
    return out


def _float(values: Mapping[str, str], key: str) -> float:
    try:
        return float(values.get(key, 'nan'))
    except ValueError:
        return float('nan')


@dataclass(frozen=True)
class TickTiming:
    """Compute time of one tick as the node reported it in /diagnostics.

    Attributes:
        ik_ms: Wall time of the IK at this tick [ms].
        plan_ms: Wall time of the hop plan made at this tick [ms] (0 if none was made).
    """

    ik_ms: float
    plan_ms: float


def tick_timings(series: Series, diagnostics: Mapping[int, Mapping[str, str]]
                 ) -> list[Optional[TickTiming]]:
    """Per tick of ``series``: the node's IK (and plan) time, None without diagnostics."""
    out: list[Optional[TickTiming]] = []
    previous_plan_t = float('nan')
    for stamp in series.stamps_ns:
        values = diagnostics.get(int(stamp))
        if values is None:
            out.append(None)
            continue
        plan_t = _float(values, 'last_plan_time_s')
        planned = math.isfinite(plan_t) and plan_t != previous_plan_t
        if math.isfinite(plan_t):
            previous_plan_t = plan_t
        out.append(TickTiming(_float(values, 'ik_compute_ms'),
                              _float(values, 'plan_compute_ms') if planned else 0.0))
    return out


@dataclass(frozen=True)
class HopRow:
    """One row of the demo's table: :class:`HopMetrics` plus the node's timing.

    Attributes:
        metrics: Kinematic metrics of the hop.
        ik_ms_p50: Median IK time per tick over the hop [ms] (NaN without diagnostics).
        ik_ms_p99: 99th percentile of the IK time per tick [ms].
        timed_ticks: Ticks of the hop with a timing in /diagnostics.
        ticks_late: Ticks whose IK + plan time exceeded the control period (they would miss
            their deadline in real time at this rate).
    """

    metrics: HopMetrics
    ik_ms_p50: float
    ik_ms_p99: float
    timed_ticks: int
    ticks_late: int


def hop_rows(series: Series, diagnostics: Mapping[int, Mapping[str, str]]) -> list[HopRow]:
    """Return the table rows: metrics and timing of every hop."""
    timings = tick_timings(series, diagnostics)
    period_ms = 1e3 * series.dt
    rows = []
    for metrics, span in zip(hop_metrics(series), hop_spans(series)):
        timed = [timings[k] for k in range(span.start, span.end) if timings[k] is not None]
        ik = np.array([t.ik_ms for t in timed if math.isfinite(t.ik_ms)])
        late = sum(1 for t in timed if t.ik_ms + t.plan_ms > period_ms)
        p50 = float(np.percentile(ik, 50)) if ik.size else float('nan')
        p99 = float(np.percentile(ik, 99)) if ik.size else float('nan')
        rows.append(HopRow(metrics, p50, p99, len(timed), late))
    return rows


def describe_goal(goal: Optional[Goal], previous: Optional[Goal]) -> str:
    """Name a hop from its displacement: forward/backward/lateral/diagonal/turn/in place."""
    if goal is None:
        return '?'
    px, py, pyaw = (0.0, 0.0, 0.0) if previous is None else (previous.x, previous.y,
                                                             previous.yaw)
    dx, dy, dyaw = goal.x - px, goal.y - py, goal.yaw - pyaw
    c, s = math.cos(pyaw), math.sin(pyaw)
    forward, left = c * dx + s * dy, -s * dx + c * dy
    moves = abs(forward) > 1e-3 or abs(left) > 1e-3
    if not moves:
        return 'turn' if abs(dyaw) > 1e-3 else 'in place'
    if abs(forward) > 1e-3 and abs(left) > 1e-3:
        kind = 'diagonal'
    elif abs(forward) > 1e-3:
        kind = 'forward' if forward > 0 else 'backward'
    else:
        kind = 'lateral'
    return kind + (' + turn' if abs(dyaw) > 1e-3 else '')


def format_hop_table(rows: Sequence[HopRow]) -> str:
    """Return the per-hop table as fixed-width text."""
    header = (f'{"hop":>3} {"kind":<16} {"goal x,y [m], yaw [rad]":<24} '
              f'{"COM err plan/IK [mm]":>20} {"min ZMP margin [mm]":>19} '
              f'{"max|L| flight [kg m2/s]":>23} {"IK p50/p99 [ms]":>15} {"late":>5}')
    lines = [header, '-' * len(header)]
    previous = None
    for row in rows:
        m = row.metrics
        goal = m.goal
        where = '-' if goal is None else f'{goal.x:+.3f},{goal.y:+.3f}, {goal.yaw:+.2f}'
        lines.append(
            f'{m.index + 1:>3} {describe_goal(goal, previous):<16} {where:<24} '
            f'{1e3 * m.landing_com_error_ref:>9.3f}/{1e3 * m.landing_com_error_fk:<10.3f} '
            f'{1e3 * m.min_zmp_margin:>19.2f} {m.max_angular_momentum:>23.4f} '
            f'{row.ik_ms_p50:>7.2f}/{row.ik_ms_p99:<7.2f} {row.ticks_late:>5}')
        previous = goal if goal is not None else previous
    return '\n'.join(lines)
