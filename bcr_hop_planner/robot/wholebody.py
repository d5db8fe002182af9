"""Whole-body verification of a tracked hop: what the IK motion physically does.

:func:`track_plan` runs the weighted IK at every tick of one hop (or of a chain of hops) from
the robot's standing configuration and records ``q``. :func:`wholebody_summary` then checks the
motion with whole-body inverse dynamics, independently of the planner's simplified model:

* ``v`` and ``a`` by central finite differences of ``q`` (tangent space, floating base
  included; the robot is at rest before the first tick);
* the floating-base wrench of pinocchio's RNEA is the total contact wrench the motion needs;
  its centre of pressure on the ground is the ZMP the motion really produces, compared with the
  planned ZMP and the planned support polygon;
* the centroidal angular momentum (pinocchio's centroidal map) in flight, where the plan wants
  dL = 0; the trunk pitch over time; the soles' sliding speed and the friction they require.

Only the ``ik_tick_ms`` statistics use a clock (``time.perf_counter``), to measure the IK's
computing time; no result depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time
from typing import Sequence

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import BcrError, IkError
from bcr_hop_planner.robot.ik import standing_configuration, WeightedIk
from bcr_hop_planner.robot.model import RobotModel, default_robot

#: The ZMP is compared with the plan only while the ground pushes with at least this fraction
#: of the robot's weight; near lift-off and landing fz -> 0 and the ZMP is ill-conditioned.
MIN_NORMAL_FORCE_FRACTION = 0.05


@dataclass(frozen=True)
class WholebodyTrace:
    """Everything recorded while tracking a plan, one row per tick (all arrays read-only).

    Attributes:
        dt: Tick period [s].
        gravity: Gravity used by the plan and the inverse dynamics [m/s^2].
        mass: Robot mass [kg].
        t: Tick times since the start of the first hop [s], (N,).
        phase: Planned phase of each tick, (N,) strings.
        q: IK configurations, (N, nq).
        v: Central-difference velocities, (N, nv).
        a: Central-difference accelerations, (N, nv).
        com_planned: Planned COM [m], (N, 3).
        com_actual: COM of ``q`` [m], (N, 3).
        zmp_planned: Planned ZMP [m], (N, 3); NaN in flight.
        zmp_wholebody: ZMP of the RNEA contact wrench on the planned ground [m], (N, 3); NaN in
            flight and at the first and last ticks (one-sided differences).
        contact_wrench_in_world: RNEA floating-base wrench (force [N], moment about the world
            origin [N m]) in world axes, (N, 6).
        angular_momentum: Centroidal angular momentum [kg m^2/s], (N, 3).
        trunk_roll: Trunk roll [rad], (N,).
        trunk_pitch: Trunk pitch [rad], (N,).
        left_sole_position / right_sole_position: Sole centres [m], (N, 3).
        left_sole_planned / right_sole_planned: Planned sole centres [m], (N, 3).
        left_in_contact / right_in_contact: Planned contacts, (N,) bool.
        support_polygons: Planned support polygon of each tick, ((k, 2) arrays).
        ik_tick_ms: Wall-clock time of each IK solve [ms], (N,).
        ik_iterations: Newton-Raphson iterations of each tick, (N,).
        ik_converged: IK convergence flags, (N,).
    """

    dt: float
    gravity: float
    mass: float
    t: np.ndarray
    phase: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    com_planned: np.ndarray
    com_actual: np.ndarray
    zmp_planned: np.ndarray
    zmp_wholebody: np.ndarray
    contact_wrench_in_world: np.ndarray
    angular_momentum: np.ndarray
    trunk_roll: np.ndarray
    trunk_pitch: np.ndarray
    left_sole_position: np.ndarray
    right_sole_position: np.ndarray
    left_sole_planned: np.ndarray
    right_sole_planned: np.ndarray
    left_in_contact: np.ndarray
    right_in_contact: np.ndarray
    support_polygons: tuple[np.ndarray, ...]
    ik_tick_ms: np.ndarray
    ik_iterations: np.ndarray
    ik_converged: np.ndarray


def _frozen(values) -> np.ndarray:
    array = np.array(values)
    array.setflags(write=False)
    return array


def zmp_of_wrench(wrench_in_world: np.ndarray, ground_height: float) -> np.ndarray:
    """Centre of pressure on the plane z = ``ground_height`` of a contact wrench.

    Args:
        wrench_in_world: (fx, fy, fz, nx, ny, nz): force [N] and moment about the world origin
            [N m], world axes.
        ground_height: Height of the ground plane [m].

    Returns:
        (x, y, ground_height) [m]; NaN entries when fz <= 0.
    """
    fx, fy, fz, nx, ny, _ = (float(v) for v in wrench_in_world)
    if fz <= 0.0:
        return np.array([math.nan, math.nan, ground_height])
    h = ground_height
    return np.array([(h * fx - ny) / fz, (nx + h * fy) / fz, h])


def point_in_polygon(point_xy: np.ndarray, polygon: np.ndarray, tolerance: float = 1e-9) -> bool:
    """Whether a point lies in a counter-clockwise convex polygon (boundary included)."""
    polygon = np.asarray(polygon, dtype=float)
    if polygon.shape[0] < 3 or not np.all(np.isfinite(point_xy)):
        return False
    edges = np.roll(polygon, -1, axis=0) - polygon
    rel = np.asarray(point_xy)[None, :2] - polygon
    return bool(np.all(edges[:, 0] * rel[:, 1] - edges[:, 1] * rel[:, 0] >= -tolerance))


def _plans(plan_or_plans) -> list:
    plans = list(plan_or_plans) if isinstance(plan_or_plans, (list, tuple)) else [plan_or_plans]
    if not plans:
        raise IkError('track_plan needs at least one HopPlan, got an empty list')
    for plan in plans:
        if not (hasattr(plan, 'sample') and hasattr(plan, 'duration') and hasattr(plan, 'start')):
            raise IkError(f'track_plan expects HopPlan objects, got {type(plan).__name__}')
    return plans


def track_plan(plan_or_plans, robot: RobotModel | None = None, dt: float = 0.002,
               ik: WeightedIk | None = None) -> WholebodyTrace:
    """Run the IK at every tick of a hop (or of hops chained one after the other).

    The robot starts at rest in its standing configuration; each tick starts from the previous
    tick's output (so a ``'qp'`` IK bounds every tick's joint acceleration).

    Args:
        plan_or_plans: One ``HopPlan`` or a sequence of them (each starting where the previous
            one ended, as ``plan_sequence`` returns them).
        robot: Robot; ``ik.robot`` if an IK is given, else :func:`default_robot`.
        dt: Tick period [s], > 0.
        ik: The IK to use; ``WeightedIk(robot)`` when None.

    Returns:
        The trace, ticks at ``t = k dt`` from 0 to the total duration.

    Raises:
        IkError: Bad ``dt``, no plans, or an IK that belongs to another robot.
        ModelError: The first plan's start stance is out of the robot's reach.
    """
    plans = _plans(plan_or_plans)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) \
            or dt <= 0.0:
        raise IkError(f'dt must be a finite tick period > 0 s, got {dt=}')
    if ik is not None and robot is not None and ik.robot is not robot:
        raise IkError('ik.robot is not the given robot; pass one of them or matching ones')
    robot = ik.robot if ik is not None else (robot if robot is not None else default_robot())
    ik = ik if ik is not None else WeightedIk(robot)
    gravity = float(plans[0].params.gravity)
    offsets = np.concatenate([[0.0], np.cumsum([p.duration for p in plans])])
    n_ticks = int(math.floor(offsets[-1] / dt + 1e-9)) + 1
    q = standing_configuration(robot, plans[0].start)
    rows: dict[str, list] = {key: [] for key in (
        't', 'phase', 'q', 'com_planned', 'zmp_planned', 'left_planned', 'right_planned',
        'left_contact', 'right_contact', 'polygon', 'ms', 'iterations', 'converged')}
    index = 0
    rest = np.zeros(len(robot.joint_v_indices))
    for k in range(n_ticks):
        t = k * dt
        while index + 1 < len(plans) and t >= offsets[index + 1] - 1e-12:
            index += 1
        sample = plans[index].sample(min(max(t - offsets[index], 0.0), plans[index].duration))
        start = time.perf_counter()
        # From rest: the first tick's acceleration bound ('qp') is taken around v = 0.
        result = ik.solve(q, sample, dt, joint_velocity_prev=rest if k == 0 else None)
        elapsed = time.perf_counter() - start
        q = result.q
        rows['t'].append(t)
        rows['phase'].append(sample.phase)
        rows['q'].append(np.array(q))
        rows['com_planned'].append(sample.com_position_in_world)
        rows['zmp_planned'].append(sample.zmp_in_world if sample.zmp_in_world is not None
                                   else np.full(3, math.nan))
        rows['left_planned'].append(sample.transform_left_sole_to_world[:3, 3])
        rows['right_planned'].append(sample.transform_right_sole_to_world[:3, 3])
        rows['left_contact'].append(bool(sample.left_in_contact))
        rows['right_contact'].append(bool(sample.right_in_contact))
        rows['polygon'].append(np.array(sample.support_polygon_in_world))
        rows['ms'].append(1e3 * elapsed)
        rows['iterations'].append(result.iterations)
        rows['converged'].append(result.converged)
    return _analyse(robot, rows, dt, gravity)


def _analyse(robot: RobotModel, rows: dict, dt: float, gravity: float) -> WholebodyTrace:
    """Finite differences, inverse dynamics, momentum, soles and trunk for each tick."""
    model = pin.Model(robot.model)
    model.gravity.linear = np.array([0.0, 0.0, -gravity])
    data = model.createData()
    qs = np.array(rows['q'])
    n = qs.shape[0]
    # Tangent displacements between ticks; at rest before the first tick and (for the last
    # acceleration) keeping the last velocity.
    steps = np.array([pin.difference(model, qs[k], qs[k + 1]) for k in range(n - 1)])
    steps = steps.reshape(n - 1, model.nv)
    before = np.vstack([np.zeros((1, model.nv)), steps])  # q_k - q_{k-1}
    after = np.vstack([steps, steps[-1:] if n > 1 else np.zeros((1, model.nv))])
    velocities = 0.5 * (before + after) / dt
    accelerations = (after - before) / dt ** 2
    zmp_planned = np.array(rows['zmp_planned'])
    wrenches = np.zeros((n, 6))
    zmp_wb = np.full((n, 3), math.nan)
    momentum = np.zeros((n, 3))
    com_actual = np.zeros((n, 3))
    roll = np.zeros(n)
    pitch = np.zeros(n)
    left = np.zeros((n, 3))
    right = np.zeros((n, 3))
    for k in range(n):
        q, v, a = qs[k], velocities[k], accelerations[k]
        tau = pin.rnea(model, data, q, v, a)
        # the base placement of this q (pin.rnea leaves data.oMi as it was: the last tick's)
        base = pin.XYZQUATToSE3(np.asarray(q[:7]))
        wrench_world = base.act(pin.Force(tau[:6]))  # about the world origin, world axes
        wrenches[k, :3] = wrench_world.linear
        wrenches[k, 3:] = wrench_world.angular
        hg = pin.computeCentroidalMomentum(model, data, q, v)
        momentum[k] = hg.angular
        com_actual[k] = data.com[0]
        pin.updateFramePlacements(model, data)
        rpy = pin.rpy.matrixToRpy(data.oMf[robot.trunk_frame_id].rotation)
        roll[k], pitch[k] = rpy[0], rpy[1]
        left[k] = data.oMf[robot.left_sole_frame_id].translation
        right[k] = data.oMf[robot.right_sole_frame_id].translation
        # The first and last ticks have one-sided differences: no ZMP there.
        if (rows['left_contact'][k] or rows['right_contact'][k]) and 0 < k < n - 1:
            ground = zmp_planned[k, 2] if math.isfinite(zmp_planned[k, 2]) else 0.0
            zmp_wb[k] = zmp_of_wrench(wrenches[k], ground)
    return WholebodyTrace(
        dt=dt, gravity=gravity, mass=robot.mass, t=_frozen(rows['t']),
        phase=tuple(rows['phase']), q=_frozen(qs), v=_frozen(velocities),
        a=_frozen(accelerations), com_planned=_frozen(rows['com_planned']),
        com_actual=_frozen(com_actual), zmp_planned=_frozen(zmp_planned),
        zmp_wholebody=_frozen(zmp_wb), contact_wrench_in_world=_frozen(wrenches),
        angular_momentum=_frozen(momentum), trunk_roll=_frozen(roll),
        trunk_pitch=_frozen(pitch), left_sole_position=_frozen(left),
        right_sole_position=_frozen(right), left_sole_planned=_frozen(rows['left_planned']),
        right_sole_planned=_frozen(rows['right_planned']),
        left_in_contact=_frozen(rows['left_contact']),
        right_in_contact=_frozen(rows['right_contact']),
        support_polygons=tuple(_frozen(p) for p in rows['polygon']),
        ik_tick_ms=_frozen(rows['ms']), ik_iterations=_frozen(rows['iterations']),
        ik_converged=_frozen(rows['converged']))


def wholebody_summary(trace: WholebodyTrace) -> dict:
    """Scalar checks of a trace (SI units; milliseconds for the IK timings).

    Keys:
        zmp_error_max: Max distance between the inverse-dynamics ZMP and the planned ZMP over
            support ticks where the ground pushes with >= 5 % of the weight [m].
        zmp_error_rms: RMS of the same [m].
        zmp_outside_support_s: Time in support during which the inverse-dynamics ZMP is outside
            the planned support polygon, or the ground would have to pull (fz <= 0) [s].
        min_normal_force_ratio: Min over support ticks of fz / (m g) [-].

    Support statistics leave out the first and last ticks (one-sided differences).
        flight_angular_momentum_max: Max norm of the centroidal angular momentum in flight
            [kg m^2/s] (the plan wants 0).
        com_tracking_error_max: Max distance between the COM of ``q`` and the plan [m].
        stance_foot_drift_max: Max distance of a sole in contact from its planned place [m].
        foot_slip_max: Max horizontal speed of a sole in contact [m/s].
        required_friction_max: Max |f_xy| / f_z over support ticks with f_z >= 5 % of the
            weight [-] (the friction coefficient the motion needs).
        trunk_pitch_range_rad: max - min trunk pitch [rad]; ``trunk_pitch_min_rad`` and
            ``trunk_pitch_max_rad`` give the extremes.
        ik_tick_ms_median / ik_tick_ms_p99: IK computing time per tick [ms].
        ik_iterations_mean: Mean Newton-Raphson iterations per tick.
        ik_converged_fraction: Fraction of ticks whose COM and soles met the IK tolerances.
        duration_s / ticks: Length of the trace.

    Raises:
        BcrError: ``trace`` is not a WholebodyTrace.
    """
    if not isinstance(trace, WholebodyTrace):
        raise BcrError(f'wholebody_summary needs a WholebodyTrace, got {type(trace).__name__}')
    support = trace.left_in_contact | trace.right_in_contact
    flight = ~support
    evaluated = support.copy()
    evaluated[[0, -1]] = False  # one-sided differences at the ends
    weight = trace.mass * trace.gravity
    fz = trace.contact_wrench_in_world[:, 2]
    loaded = evaluated & (fz >= MIN_NORMAL_FORCE_FRACTION * weight)
    error = np.linalg.norm(trace.zmp_wholebody[:, :2] - trace.zmp_planned[:, :2], axis=1)
    outside = 0
    for k in np.flatnonzero(evaluated):
        if fz[k] <= 0.0 or not point_in_polygon(trace.zmp_wholebody[k, :2],
                                                trace.support_polygons[k]):
            outside += 1
    drift = 0.0
    slip = 0.0
    for contact, actual, planned in (
            (trace.left_in_contact, trace.left_sole_position, trace.left_sole_planned),
            (trace.right_in_contact, trace.right_sole_position, trace.right_sole_planned)):
        if contact.any():
            drift = max(drift, float(np.linalg.norm(actual - planned, axis=1)[contact].max()))
        both = contact[1:] & contact[:-1]
        if both.any():
            speed = np.linalg.norm(np.diff(actual[:, :2], axis=0), axis=1) / trace.dt
            slip = max(slip, float(speed[both].max()))
    tangential = np.linalg.norm(trace.contact_wrench_in_world[:, :2], axis=1)
    friction = float((tangential[loaded] / fz[loaded]).max()) if loaded.any() else 0.0
    flight_l = (float(np.linalg.norm(trace.angular_momentum[flight], axis=1).max())
                if flight.any() else 0.0)
    return {
        'zmp_error_max': float(error[loaded].max()) if loaded.any() else 0.0,
        'zmp_error_rms': float(np.sqrt(np.mean(error[loaded] ** 2))) if loaded.any() else 0.0,
        'zmp_outside_support_s': outside * trace.dt,
        'min_normal_force_ratio': (float(fz[evaluated].min() / weight) if evaluated.any()
                                   else 0.0),
        'flight_angular_momentum_max': flight_l,
        'com_tracking_error_max': float(np.linalg.norm(
            trace.com_actual - trace.com_planned, axis=1).max()),
        'stance_foot_drift_max': drift,
        'foot_slip_max': slip,
        'required_friction_max': friction,
        'trunk_pitch_range_rad': float(trace.trunk_pitch.max() - trace.trunk_pitch.min()),
        'trunk_pitch_min_rad': float(trace.trunk_pitch.min()),
        'trunk_pitch_max_rad': float(trace.trunk_pitch.max()),
        'ik_tick_ms_median': float(np.median(trace.ik_tick_ms)),
        'ik_tick_ms_p99': float(np.percentile(trace.ik_tick_ms, 99)),
        'ik_iterations_mean': float(np.mean(trace.ik_iterations)),
        'ik_converged_fraction': float(np.mean(trace.ik_converged)),
        'duration_s': float(trace.t[-1] - trace.t[0]),
        'ticks': int(trace.t.shape[0]),
    }


def write_wholebody_figure(trace: WholebodyTrace, path: str) -> None:
    """Write a Fig. 6 (D)-(E)-style PNG: ZMP (inverse dynamics vs plan) and trunk pitch.

    Panels: ZMP x and ZMP y over time, the planned support region shaded (its extent along
    the axis) and flight shaded grey; trunk pitch over time.

    Raises:
        BcrError: ``trace`` is not a WholebodyTrace or the file cannot be written.
    """
    if not isinstance(trace, WholebodyTrace):
        raise BcrError(f'write_wholebody_figure needs a WholebodyTrace, got '
                       f'{type(trace).__name__}')
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot

    support = trace.left_in_contact | trace.right_in_contact
    fz = trace.contact_wrench_in_world[:, 2]
    weight = trace.mass * trace.gravity
    loaded = (support & np.isfinite(trace.zmp_wholebody[:, 0])
              & (fz >= MIN_NORMAL_FORCE_FRACTION * weight))
    figure, axes = pyplot.subplots(3, 1, figsize=(7.0, 8.0), sharex=True)
    t = trace.t
    for axis_index, (axis, label) in enumerate(zip(axes[:2], ('x', 'y'))):
        low = np.array([p[:, axis_index].min() if p.shape[0] else math.nan
                        for p in trace.support_polygons])
        high = np.array([p[:, axis_index].max() if p.shape[0] else math.nan
                         for p in trace.support_polygons])
        axis.fill_between(t, low, high, color='tab:green', alpha=0.15, step='mid',
                          label='support region (planned)')
        zmp_wb = np.where(loaded, trace.zmp_wholebody[:, axis_index], math.nan)
        axis.plot(t, trace.zmp_planned[:, axis_index], 'k--', lw=1.2, label='planned ZMP')
        axis.plot(t, zmp_wb, 'tab:red', lw=1.2, label='inverse-dynamics ZMP')
        axis.plot(t, trace.com_actual[:, axis_index], 'tab:blue', lw=0.8, alpha=0.7,
                  label='COM (IK)')
        axis.set_ylabel(f'{label} [m]')
        _shade_flight(axis, t, ~support)
        axis.grid(alpha=0.3)
    axes[0].legend(loc='upper left', fontsize=7)
    axes[0].set_title('(D) ZMP from whole-body inverse dynamics vs plan')
    axes[2].plot(t, np.degrees(trace.trunk_pitch), 'tab:purple', lw=1.4, label='trunk pitch')
    axes[2].plot(t, np.degrees(trace.trunk_roll), 'tab:orange', lw=0.8, label='trunk roll')
    axes[2].axhline(0.0, color='k', lw=0.8, ls='--')
    _shade_flight(axes[2], t, ~support)
    axes[2].set_ylabel('angle [deg]')
    axes[2].set_xlabel('t [s]')
    axes[2].set_title('(E) trunk attitude (reference 0)')
    axes[2].legend(loc='upper left', fontsize=7)
    axes[2].grid(alpha=0.3)
    figure.tight_layout()
    try:
        figure.savefig(path, dpi=110)
    except OSError as exn:
        raise BcrError(f'cannot write the wholebody figure to {path=}: {exn}') from exn
    finally:
        pyplot.close(figure)


def _shade_flight(axis, t: np.ndarray, flight: np.ndarray) -> None:
    if flight.any():
        axis.axvspan(float(t[flight].min()), float(t[flight].max()), color='grey', alpha=0.15)


def summaries_table(summary: dict, keys: Sequence[str] | None = None) -> str:
    """Format a summary as aligned ``key  value`` lines (for the CLI)."""
    keys = list(summary) if keys is None else list(keys)
    width = max(len(k) for k in keys)
    return '\n'.join(f'{k:<{width}}  {summary[k]:.6g}' if isinstance(summary[k], float)
                     else f'{k:<{width}}  {summary[k]}' for k in keys)


def main(argv: Sequence[str] | None = None) -> int:
    """Track the paper example, print the summary as JSON and write the figure.

    ``python -m bcr_hop_planner.robot.wholebody [--out docs/img/fig6_de.png] [--dt 0.002]``
    """
    import argparse
    import json

    import numpy as np_

    from bcr_hop_planner.planning.config import HopGoal, HopParams, standing_start
    from bcr_hop_planner.planning.planner import plan_hop

    parser = argparse.ArgumentParser(description='Whole-body check of the paper example.')
    parser.add_argument('--out', default=None, help='PNG path for the Fig. 6 (D)-(E) figure')
    parser.add_argument('--dt', type=float, default=0.002, help='IK tick period [s]')
    args = parser.parse_args(argv)
    plan = plan_hop(standing_start(), HopGoal(np_.array([0.05, 0.0])), HopParams())
    trace = track_plan(plan, dt=args.dt)
    print(json.dumps({'wholebody': wholebody_summary(trace)}, indent=2))
    if args.out:
        write_wholebody_figure(trace, args.out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
