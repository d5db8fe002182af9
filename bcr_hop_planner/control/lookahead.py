"""The lookahead in a process of its own: the IK of the coming ticks computed on another core.

:meth:`HopController.lookahead_request` names the ticks whose tracking (IK and output
limiter) is already determined; :func:`~bcr_hop_planner.control.lookahead_chain.compute_lookahead`
computes it. In one Python process that computation would compete with the ticks for the GIL, so
:class:`LookaheadProcess` runs it in a child Python process (``python -m
bcr_hop_planner.control.lookahead``, talking over a socket pair): the child rebuilds the robot from
its URDF text and re-plans each hop from the plan's own inputs (``plan_from_inputs`` of
:mod:`~bcr_hop_planner.control.footholds` is a pure function), so only small messages cross.
With a real-time node the child runs at SCHED_FIFO below the control thread, else at
SCHED_BATCH, so that waking it up never preempts the control thread (see ``_set_scheduler``;
when it falls behind, the ticks compute their IK themselves). The controller uses an entry
only when its inputs are exactly the tick's (see ``HopController.lookahead_request``); the
child computes with the same code and libraries, and a test checks that the outputs are
bit-identical with and without it.

No ROS here: the node owns one :class:`LookaheadProcess` in wall-clock mode.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import replace
from multiprocessing.connection import Connection
import os
from pathlib import Path
import pickle
import signal
import socket
import subprocess
import sys
import time
from typing import Any, Optional

import numpy as np

from bcr_hop_planner.control.footholds import plan_from_inputs, plan_inputs
from bcr_hop_planner.control.lookahead_chain import (compute_lookahead, LookaheadRequest,
                                                     LookaheadSegment)
from bcr_hop_planner.control.tracking import TrackedTick
from bcr_hop_planner.exceptions import BcrError

STALL_S = 1.0  # a request unanswered this long: the child is 'stalled' [s]
PLANS_KEPT = 8  # plans the child keeps (the hop in flight and the next one are enough)
RESIDUAL_NAMES = ('com', 'left_sole', 'right_sole', 'left_sole_position', 'left_sole_rotation',
                  'right_sole_position', 'right_sole_rotation', 'trunk', 'angular_momentum')
_SCALARS = 6 + len(RESIDUAL_NAMES)  # t, iterations, converged, residual, margin, ik_s


class PlanRef:
    """Stands for a plan in a request sent to the child (which re-plans it once)."""

    def __init__(self, serial: int) -> None:
        self.serial = serial


class LookaheadProcess:
    """Computes lookahead requests in a child process, one request at a time.

    Args:
        weights: The controller's ``IkWeights``.
        robot: The robot to load at once (so that the first request does not wait for it),
            with its ``HopController.robot_serial``; or None.
        realtime_priority: SCHED_FIFO priority of the child if >= 1 (below the control
            thread's: it never preempts it, and other processes do not starve it);
            SCHED_BATCH otherwise, or if refused.

    Raises:
        BcrError: The child process cannot be started.
    """

    def __init__(self, weights: Any, robot: Any = None, robot_serial: int = 0,
                 realtime_priority: int = 0) -> None:
        parent, child = socket.socketpair()
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(
            [str(Path(__file__).resolve().parents[2])]
            + ([env['PYTHONPATH']] if env.get('PYTHONPATH') else []))
        try:
            self._process = subprocess.Popen(
                [sys.executable, '-m', 'bcr_hop_planner.control.lookahead', str(child.fileno()),
                 str(int(realtime_priority))],
                pass_fds=(child.fileno(),), env=env, stdin=subprocess.DEVNULL)
        except OSError as exn:
            parent.close()
            child.close()
            raise BcrError(f'cannot start the lookahead process: {exn}') from exn
        child.close()
        self._socket = parent
        self._conn = Connection(os.dup(parent.fileno()))
        self._robot_serial: Optional[int] = None
        self._ready = False  # the child has imported everything (and loaded the robot)
        robot_message = None
        if robot is not None and getattr(robot, 'urdf_xml', None) is not None:
            robot_message = (robot_serial, robot.urdf_xml, robot.config)
            self._robot_serial = robot_serial
        self._conn.send(('init', weights, robot_message))
        self._plans: OrderedDict[int, bool] = OrderedDict()
        self._pending: Optional[tuple[LookaheadRequest, Any]] = None
        self.requests_sent = 0
        self._sent_at = 0.0
        self.last_error = ''  # what the child reported with its last answer

    @property
    def pid(self) -> int:
        """Process id of the child."""
        return self._process.pid

    @property
    def state(self) -> str:
        """The child's state.

        ``'starting'``, ``'running'``, ``'stalled (...)'`` (a request unanswered for more than
        ``STALL_S``: the ticks compute their IK meanwhile), or ``'stopped (exit code N)'`` (for
        good).
        """
        code = self._process.poll()
        if code is not None:
            return f'stopped (exit code {code})'
        if not self._ready:
            self._take_ready()
        if not self._ready:
            return 'starting'
        if self._pending is not None:
            waited = time.monotonic() - self._sent_at
            if waited > STALL_S:
                return f'stalled (no answer for {waited:.1f} s)'
        return 'running'

    def _take_ready(self) -> None:
        try:
            if self._conn.poll():
                reply = self._conn.recv_bytes()
                self._ready = reply in (b'ready', b'ready-norobot')
                if reply == b'ready-norobot':
                    self._robot_serial = None  # sent again with the first request
        except (OSError, EOFError):
            pass

    @property
    def busy(self) -> bool:
        """Whether a request is being computed (its result not yet taken by :meth:`poll`)."""
        return self._pending is not None

    def submit(self, request: LookaheadRequest, robot: Any) -> bool:
        """Send ``request`` (robot: the one of ``request.robot_serial``); False if not sent.

        Not sent while busy, while the child is starting, or for a robot without URDF text
        (the child cannot rebuild it).
        """
        if self._pending is not None or self._process.poll() is not None:
            return False
        if not self._ready:
            self._take_ready()
            if not self._ready:
                return False
        robot_message = None
        if request.robot_serial != self._robot_serial:
            if getattr(robot, 'urdf_xml', None) is None:
                return False
            robot_message = (request.robot_serial, robot.urdf_xml, robot.config)
            self._plans.clear()
        plans = []
        segments = []
        for segment in request.segments:
            if getattr(segment.plan, 'original', None) is not None:
                return False  # a hop replanned on contact: not a plan_hop the child can redo
            if segment.plan is not None or segment.inputs is not None:
                if segment.serial not in self._plans:
                    plan = segment.plan
                    inputs = segment.inputs if plan is None else plan_inputs(plan)
                    plans.append((segment.serial, *inputs))
                    self._plans[segment.serial] = True
                    while len(self._plans) > PLANS_KEPT:
                        self._plans.popitem(last=False)
                segment = LookaheadSegment(segment.serial, segment.t0, PlanRef(segment.serial))
            segments.append(segment)
        try:
            self._conn.send(('job', robot_message, plans, replace(request,
                                                                 segments=tuple(segments))))
        except (OSError, ValueError):
            return False
        if robot_message is not None:
            self._robot_serial = request.robot_serial
        self._pending = (request, robot)
        self._sent_at = time.monotonic()
        self.requests_sent += 1
        return True

    def poll(self) -> Optional[list]:
        """The entries of the request sent, if they are back (else None; never waits)."""
        if self._pending is None:
            return None
        try:
            if not self._conn.poll():
                return None
            data = self._conn.recv_bytes()
        except (OSError, EOFError):
            self._pending = None
            return []
        request, robot = self._pending
        self._pending = None
        packed = pickle.loads(data)
        self.last_error = packed[3]
        return unpack(packed, request, robot)

    def close(self) -> None:
        """Stop the child process."""
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        try:
            self._process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        self._conn.close()
        self._socket.close()


def pack(entries: list) -> tuple:
    """Entries as (one float array, their keys, their limiter messages) for the socket."""
    if not entries:
        return (np.zeros((0, 0)), [], [])
    first = entries[0]
    nq, nv, nj = first.q.shape[0], first.v.shape[0], first.ik_velocity.shape[0]
    rows = np.empty((len(entries), _SCALARS + 2 * nq + nv + nj))
    for row, entry in zip(rows, entries):
        row[0] = entry.t
        row[1] = entry.iterations
        row[2] = entry.converged
        row[3] = entry.residual
        row[4] = entry.margin
        row[5] = entry.ik_s
        row[6:_SCALARS] = [entry.residuals.get(name, np.nan) for name in RESIDUAL_NAMES]
        row[_SCALARS:_SCALARS + nq] = entry.q_ik
        row[_SCALARS + nq:_SCALARS + 2 * nq] = entry.q
        row[_SCALARS + 2 * nq:_SCALARS + 2 * nq + nv] = entry.v
        row[_SCALARS + 2 * nq + nv:] = entry.ik_velocity
    return (rows, [entry.key for entry in entries], [entry.limit_message for entry in entries])


def unpack(packed: tuple, request: LookaheadRequest, robot: Any) -> list:
    """The entries of :func:`pack` (``request``: what was asked; ``robot``: its model).

    Vectorised over the entries (a few us each): the node unpacks between its ticks.
    """
    rows, keys, messages = packed[:3]
    if not len(keys):
        return []
    nq, nv, nj = int(robot.nq), int(robot.nv), len(robot.joint_names)
    block = np.array(rows[:, _SCALARS:_SCALARS + 2 * nq + nv + nj])
    block.setflags(write=False)
    q_iks, qs = block[:, :nq], block[:, nq:2 * nq]
    vs = block[:, 2 * nq:2 * nq + nv]
    ik_vs = block[:, 2 * nq + nv:]
    positions = qs[:, np.asarray(robot.joint_q_indices)]
    velocities = vs[:, np.asarray(robot.joint_v_indices)]
    scalars = rows[:, :_SCALARS].tolist()
    entries = []
    q_ik_in, q_in, ik_v_in = request.q_ik, request.q, request.ik_velocity
    serial, dt, limited = request.robot_serial, request.dt, request.limited
    for index, (key, message) in enumerate(zip(keys, messages)):
        values = scalars[index]
        residuals = {name: value for name, value in zip(RESIDUAL_NAMES, values[6:])
                     if value == value}  # NaN: not reported
        q_ik, q = q_iks[index], qs[index]
        entries.append(TrackedTick(
            values[0], key, serial, dt, limited, q_ik_in, q_in, None, int(values[1]),
            bool(values[2]), q_ik, q, vs[index], positions[index], velocities[index], message,
            residuals, values[3], values[4], values[5], ik_v_in, ik_vs[index]))
        q_ik_in, q_in, ik_v_in = q_ik, q, ik_vs[index]
    return entries


def serve(conn: Connection) -> None:
    """The child's loop: answer each request with its packed entries until ``None`` or EOF."""
    import osqp  # noqa: F401 - imported by the planner on its first constrained hop
    from scipy import sparse  # noqa: F401

    from bcr_hop_planner.robot.ik import WeightedIk
    from bcr_hop_planner.robot.model import load_robot
    from bcr_hop_planner.robot.safety import OutputLimiter

    weights = None
    tools: Optional[tuple] = None  # (robot, solver, limiter)
    plans: OrderedDict[int, Any] = OrderedDict()

    def load(robot_message: tuple) -> tuple:
        _, urdf_xml, config = robot_message
        robot = load_robot(urdf_xml=urdf_xml, config=config)
        return (robot, WeightedIk(robot, weights), OutputLimiter(robot))

    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        if message[0] == 'init':
            _, weights, robot_message = message
            reply = b'ready'
            if robot_message is not None:
                try:
                    tools = load(robot_message)
                except Exception:  # noqa: BLE001 - sent again with the first request
                    tools, reply = None, b'ready-norobot'
            conn.send_bytes(reply)
            continue
        if message[0] != 'job':
            continue
        _, robot_message, new_plans, request = message
        entries: list = []
        try:
            if robot_message is not None:
                tools = load(robot_message)
                plans.clear()
            for serial, *inputs in new_plans:
                try:
                    plans[serial] = plan_from_inputs(*inputs)
                except Exception:  # noqa: BLE001 - its segment is not computed
                    plans[serial] = None
                while len(plans) > PLANS_KEPT:
                    plans.popitem(last=False)
            segments = []
            for segment in request.segments:
                if isinstance(segment.plan, PlanRef):
                    plan = plans.get(segment.plan.serial)
                    if plan is None:
                        break
                    segment = LookaheadSegment(segment.serial, segment.t0, plan)
                segments.append(segment)
            if tools is not None and segments:
                robot, solver, limiter = tools
                entries = compute_lookahead(replace(request, segments=tuple(segments)), robot,
                                            solver, limiter if request.limited else None)
            error = ''
        except Exception as exn:  # noqa: BLE001 - the ticks compute what is missing themselves
            entries, error = [], f'{type(exn).__name__}: {exn}'
        conn.send_bytes(pickle.dumps(pack(entries) + (error,), protocol=pickle.HIGHEST_PROTOCOL))


def _set_scheduler(priority: int) -> None:
    """Schedule this process: SCHED_FIFO ``priority`` if >= 1 and allowed, else SCHED_BATCH.

    SCHED_FIFO with a real-time node: below its control thread, so that it never preempts
    it, and other processes cannot starve it. Not SCHED_OTHER: woken by a request, a
    SCHED_OTHER child preempted the control thread on its core for ~1.6 ms (measured: 30 of
    30 slow sends in 4 s at 1 kHz, 0 with SCHED_BATCH, which has no wake-up preemption). Not
    SCHED_IDLE: it starves under load (9 % of the ticks served in bench_node, against ~95 %).
    """
    if priority >= 1:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            return
        except (AttributeError, OSError):  # refused: the node runs without it too
            pass
    try:
        os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux
        pass


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of the child: ``python -m bcr_hop_planner.control.lookahead FD [PRIO]``."""
    argv = sys.argv[1:] if argv is None else argv
    # Ctrl-C in a terminal reaches the whole process group: the node stops the child itself
    # (and the child stops at EOF if the node dies).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _set_scheduler(int(argv[1]) if len(argv) > 1 else 0)
    # not __main__: PlanRef must be the package's class
    from bcr_hop_planner.control import lookahead
    lookahead.serve(Connection(int(argv[0])))
    return 0


if __name__ == '__main__':
    sys.exit(main())
