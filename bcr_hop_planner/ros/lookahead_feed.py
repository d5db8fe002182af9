"""Wall clock: feeding the lookahead child process from the control thread's slack.

A child process (:class:`bcr_hop_planner.control.lookahead.LookaheadProcess`) computes the IK
and the limiter of the coming ticks, so that a tick mostly only publishes; the controller uses
an entry only when it is bit-identical to what the tick would compute.
"""

from __future__ import annotations

import threading
from typing import Any, Callable

from bcr_hop_planner.ros.scheduling import LOOKAHEAD_FORCE_TICKS

LOOKAHEAD_TICKS = 60  # wall mode: the tracking of up to this many ticks is computed ahead
LOOKAHEAD_CHUNK = 20  # ticks per lookahead request


class LookaheadFeed:
    """Takes the lookahead's answers to the controller and sends it the next requests.

    Args:
        process: The running ``LookaheadProcess``.
        controller: The node's ``HopController``.
        lock: The lock guarding ``controller``.
        tick_time: ``tick_time(k)``: controller time of tick ``k`` [s].
        log: ``log(level, key, text)``, throttled per key.
        report_error: Called with the text of a lookahead error (for /diagnostics).

    Attributes:
        stopped: The child died; the ticks compute their IK themselves from then on.
        stall_logged: The current stall was logged.
    """

    def __init__(self, process: Any, controller: Any, lock: threading.Lock,
                 tick_time: Callable[[int], float], log: Callable[[str, str, str], None],
                 report_error: Callable[[str], None]) -> None:
        self.process = process
        self.stopped = False
        self.stall_logged = False
        self._announced = False  # 'lookahead process ... running' logged
        self._controller = controller
        self._lock = lock
        self._tick_time = tick_time
        self._log = log
        self._report_error = report_error

    def feed(self, k: int) -> None:
        """After tick ``k``: take the answer if it is back, else send the next request.

        One of the two per call (each takes 0.1-0.3 ms), in the slack after a tick.
        """
        process = self.process
        if self.stopped:
            return
        if not self._announced and process.state == 'running':
            self._announced = True
            self._log('info', 'lookahead_running', f'lookahead process {process.pid} running')
        if process.busy:
            if not self.stall_logged and k % LOOKAHEAD_FORCE_TICKS == 0:
                state = process.state
                if state.startswith('stalled'):  # logged once per stall
                    self.stall_logged = True
                    self._log('warning', 'lookahead_stalled',
                              f'lookahead process {state}: the ticks compute their IK '
                              f'themselves meanwhile')
            entries = process.poll()
            if entries is not None:
                self.stall_logged = False
                with self._lock:
                    self._controller.add_lookahead(entries)
                if process.last_error:
                    self._report_error(f'lookahead: {process.last_error}')
            return
        controller = self._controller
        with self._lock:
            depth = controller.lookahead_depth
            if depth >= LOOKAHEAD_TICKS - LOOKAHEAD_CHUNK:
                return
            request = controller.lookahead_request(
                [self._tick_time(k + 1 + depth + i) for i in range(LOOKAHEAD_CHUNK)],
                unplanned=True)
            robot = controller.robot
        if request is not None and not process.submit(request, robot):
            state = process.state
            if state.startswith('stopped'):  # the child died: the ticks compute their IK
                self.stopped = True
                self._log('error', 'lookahead_stopped', f'lookahead process {state}: every '
                          f'tick computes its IK itself from now on')
