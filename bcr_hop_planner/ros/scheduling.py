"""The wall-clock control thread of ``planner_node`` and the machinery that keeps it on time.

:class:`ControlThread` runs tick ``k`` at ``t0 + k * 1e9 // control_rate_hz`` ns (absolute
schedule on the monotonic clock: no drift, a late tick does not shift later ones) and drops the
backlog when more than ``MAX_BACKLOG_S`` behind. Each period: the plan worker
(:class:`PlanWorker`) is parked ``GATE_LEAD_NS`` before the tick; the tick runs; then, in the
slack, each only if enough of the period is left: one deferred job (diagnostics, log lines),
the lookahead feed, a GC generation (:class:`GarbageCollector`), and, with the worker running
again, the goals. ``docs/realtime.md`` gives the measurement behind each of these.

Nothing here imports rclpy: the node hands its tick and its slack jobs in as callables.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import gc
import os
import sys
import threading
import time
from typing import Any, Callable, Optional

NS_PER_S = 1_000_000_000
MAX_BACKLOG_S = 0.1  # wall mode: drop the backlog when this far behind [s]
SWITCH_INTERVAL_S = 2e-4  # Python GIL switch interval set by main() [s]
DEFERRED_SLACK_S = 4e-4  # wall mode: deferred work runs if this much of the period is left [s]
MAX_DEFERRED = 4  # deferred diagnostics waiting at most (more are dropped)
GATE_LEAD_NS = 250_000  # wall mode: the plan worker is parked this long before a tick [ns]
GOAL_SLACK_S = 4e-4  # wall mode: goals are taken in until this much of the period is left [s]
GOAL_FORCE_TICKS = 10  # wall mode: a goal is taken in at least every so many ticks
GC_SLACK_NS = (300_000, 1_500_000, 5_000_000)  # wall mode: slack a GC generation needs [ns]
GC_FORCE_FACTOR = 20  # collect anyway when this many times the threshold is waiting
LOOKAHEAD_SLACK_S = 5e-4  # wall mode: the lookahead is fed if this much of the period is left [s]
LOOKAHEAD_FORCE_TICKS = 4  # wall mode: and at least every so many ticks


def set_fifo_priority(priority: int, what: str) -> str:
    """Give the calling thread SCHED_FIFO ``priority`` if it is >= 1.

    Args:
        priority: SCHED_FIFO priority; below 1: leave the thread alone.
        what: The thread, for the message.

    Returns:
        '' or why the priority was refused (needs CAP_SYS_NICE or rtprio limits).
    """
    if priority < 1:
        return ''
    try:  # Linux: pid 0 = the calling thread
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exn:
        return f'{what}: SCHED_FIFO {priority} refused: {exn}'
    return ''


class TickClock:
    """The tick schedule on the node clock: tick ``k`` is stamped ``t0 + k * 1e9 // rate`` ns.

    Args:
        rate_hz: Control rate [Hz].

    Attributes:
        t0_ns: Stamp of tick 0 [ns] (None until the first tick is scheduled).
        last_tick_stamp_ns: Stamp of the last tick run [ns], or None.
    """

    def __init__(self, rate_hz: int) -> None:
        self.rate_hz = rate_hz
        self.t0_ns: Optional[int] = None
        self.last_tick_stamp_ns: Optional[int] = None

    def tick_stamp_ns(self, k: int) -> int:
        """Stamp of tick ``k`` [ns] (requires ``t0_ns``)."""
        return self.t0_ns + (k * NS_PER_S) // self.rate_hz

    def controller_time(self, stamp_ns: int) -> float:
        """Controller time of node stamp ``stamp_ns`` [s] (requires ``t0_ns``)."""
        return (stamp_ns - self.t0_ns) / NS_PER_S

    def last_tick_time(self) -> float:
        """Controller time of the last tick [s] (0 before the first)."""
        if self.last_tick_stamp_ns is None:
            return 0.0
        return self.controller_time(self.last_tick_stamp_ns)


class PlanWorker:
    """One worker thread for the hop plans; gated, it only runs between the ticks.

    Python threads share the GIL: a plan running while a tick runs would slow the tick down
    (the interpreter switches threads every switch interval). Gated, the worker parks itself
    (at its next Python or C call, via a thread-local profile hook; ~2000 calls per plan) while
    the control thread holds the gate, from shortly before each tick to the end of its work.
    The results do not depend on the gating (the controller waits for the plan at the tick
    that starts the hop).

    Args:
        gated: Honour :meth:`hold` (wall clock); False: run freely (sim time).
    """

    def __init__(self, gated: bool = True) -> None:
        self.gated = gated
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix='bcr_plan')
        self._open = threading.Event()
        self._open.set()

    def submit(self, job: Any) -> Any:
        """Run ``job()`` in the worker; return its ``concurrent.futures.Future``."""
        return self._pool.submit(self._run, job)

    def start(self, realtime_priority: int = 0) -> str:
        """Start the worker thread now (the pool starts it at the first job otherwise).

        Args:
            realtime_priority: SCHED_FIFO priority of the worker thread if >= 1.

        Returns:
            '' or why the priority was refused.
        """
        return self._pool.submit(set_fifo_priority, realtime_priority, 'plan worker').result()

    def hold(self) -> None:
        """Park the worker at its next call (until :meth:`release`)."""
        if self.gated:
            self._open.clear()

    def release(self) -> None:
        """Let the worker run again."""
        self._open.set()

    def close(self) -> None:
        """Stop the worker (a plan in progress finishes; queued ones are dropped)."""
        self._open.set()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def _run(self, job: Any) -> Any:
        if not self.gated:
            return job()
        sys.setprofile(self._park)  # this thread only
        try:
            return job()
        finally:
            sys.setprofile(None)

    def _park(self, frame: Any, event: str, arg: Any) -> None:
        # Never inside the code of locks, futures and imports: parked there, the worker would
        # hold a lock the control thread may need (a tick calling Future.done() on a plan
        # future whose result() the worker was parked in deadlocked the node: soak, 92 s).
        if not self._open.is_set() and frame.f_code.co_filename not in _NO_PARK_FILES:
            self._open.wait()


def _no_park_files() -> frozenset:
    import concurrent.futures._base
    import concurrent.futures.thread
    import logging
    import queue
    files = {module.__file__ for module in (threading, concurrent.futures._base,
                                            concurrent.futures.thread, logging, queue)}
    return frozenset(files | {'<frozen importlib._bootstrap>',
                              '<frozen importlib._bootstrap_external>'})


_NO_PARK_FILES = _no_park_files()


class GatedFuture:
    """A worker's future; waiting for it opens the gate (else the worker could not finish)."""

    def __init__(self, future: Any, worker: PlanWorker) -> None:
        self._future = future
        self._worker = worker

    def done(self) -> bool:
        """Whether the job has finished."""
        return self._future.done()

    def result(self) -> Any:
        """The job's result; opens the gate first if it is still running."""
        if not self._future.done():
            self._worker.release()
        return self._future.result()


class GarbageCollector:
    """Python's cyclic GC run by the control thread in the tick slack instead of automatically.

    Attributes:
        collections: Collections run so far, by generation.
    """

    def __init__(self) -> None:
        self.collections = [0, 0, 0]
        self.active = False
        self._threshold = 700

    def take_over(self) -> None:
        """Disable the automatic GC (process-wide); :meth:`collect` runs it from now on."""
        self._threshold = gc.get_threshold()[0] or 700
        gc.disable()
        self.active = True

    def collect(self, deadline_ns: int) -> None:
        """Run the oldest GC generation that is due and fits before ``deadline_ns``.

        A generation is due like in CPython's own scheme (gen 0 past the threshold, gen 1 after
        10 gen-0 runs, gen 2 after 10 gen-1 runs); one that never fits runs anyway once
        ``GC_FORCE_FACTOR`` times overdue.
        """
        young, middle, old = gc.get_count()
        if young < self._threshold:
            return
        remaining_ns = deadline_ns - time.monotonic_ns()
        due = ((2, old >= 10 and middle >= 10, old >= 20),  # rare: ~every 10 min at 1 kHz
               (1, middle >= 10, middle >= 10 * GC_FORCE_FACTOR),
               (0, True, young >= self._threshold * GC_FORCE_FACTOR))
        for generation, is_due, overdue in due:
            if is_due and (GC_SLACK_NS[generation] < remaining_ns or overdue):
                gc.collect(generation)
                self.collections[generation] += 1
                return


class TimingWindow:
    """O(1)-per-tick timing statistics over one diagnostics period (wall clock only)."""

    def __init__(self) -> None:
        self._reset()

    def _reset(self) -> None:
        self.count = 0
        self.compute_sum_s = 0.0
        self.compute_max_s = 0.0
        self.lateness_max_s = 0.0
        self.jitter_max_s = 0.0

    def add(self, compute_s: float, lateness_s: float, jitter_s: Optional[float]) -> None:
        """Add one tick: compute time, lateness and period jitter (None: first tick) [s]."""
        self.count += 1
        self.compute_sum_s += compute_s
        self.compute_max_s = max(self.compute_max_s, compute_s)
        self.lateness_max_s = max(self.lateness_max_s, lateness_s)
        if jitter_s is not None:
            self.jitter_max_s = max(self.jitter_max_s, jitter_s)

    def summary_and_reset(self) -> dict[str, float]:
        """The statistics since the last call [us] (empty if no tick); then start over."""
        if not self.count:
            return {}
        summary = {'tick_compute_us_mean': 1e6 * self.compute_sum_s / self.count,
                   'tick_compute_us_max': 1e6 * self.compute_max_s,
                   'tick_lateness_us_max': 1e6 * self.lateness_max_s,
                   'tick_period_jitter_us_max': 1e6 * self.jitter_max_s}
        self._reset()
        return summary


class TickTiming:
    """Per-tick timing: the diagnostics window, the late ticks, the CSV log (if a path is set).

    Args:
        rate_hz: Control rate [Hz].
        log_path: Where :meth:`write_log` writes the per-tick CSV ('' = no log).

    Attributes:
        late_ticks: Ticks whose outputs were out after the next tick was due.
    """

    def __init__(self, rate_hz: int, log_path: str) -> None:
        self.late_ticks = 0
        self.window = TimingWindow()
        self._rate = rate_hz
        self._log_path = log_path
        self._log: list[tuple[int, float, float, float, int, int]] = []
        self._last_start: Optional[float] = None

    def add(self, k: int, began_s: float, compute_s: float, lateness_s: float,
            ik_from_lookahead: bool, new_plan: bool) -> None:
        """Record tick ``k``: started at ``began_s`` (perf counter) [s], took ``compute_s``."""
        period_s = began_s - self._last_start if self._last_start is not None else None
        self._last_start = began_s
        self.window.add(compute_s, lateness_s,
                        None if period_s is None else abs(period_s - 1.0 / self._rate))
        # On time: the tick's outputs are out before the next tick is due.
        if lateness_s + compute_s > 1.0 / self._rate:
            self.late_ticks += 1
        if self._log_path:
            self._log.append((k, time.monotonic() - compute_s, lateness_s, compute_s,
                              int(ik_from_lookahead), int(new_plan)))

    def write_log(self) -> None:
        """Write the per-tick timing as CSV, if enabled.

        Columns: k, start (CLOCK_MONOTONIC) [s], lateness [s], compute [s], whether the IK
        came from the lookahead (0/1), whether a hop started at this tick (0/1).
        """
        if not self._log_path:
            return
        with open(self._log_path, 'w', encoding='utf-8') as stream:
            stream.write(f'# control_rate_hz={self._rate}\n'
                         'k,start_monotonic_s,lateness_s,compute_s,ik_from_lookahead,new_plan\n')
            for k, start_s, lateness_s, compute_s, ahead, new_plan in self._log:
                stream.write(f'{k},{start_s!r},{lateness_s!r},{compute_s!r},{ahead},{new_plan}\n')


class ControlThread:
    """Wall clock: the thread that runs the ticks on an absolute schedule, then the slack jobs.

    Args:
        rate_hz: Control rate [Hz].
        tick: ``tick(k, lateness_s)`` runs tick ``k`` and publishes its outputs.
        worker: The plan worker, parked during each tick.
        deferred: ``(function, args)`` jobs run one per period in the slack (shared list:
            the node appends to it from the tick).
        feed_lookahead: ``feed_lookahead(k)`` after tick ``k``, or None (no lookahead).
        poll_goals: ``poll_goals(deadline_ns, force)`` takes in the goals waiting until
            ``deadline_ns`` (one at least with ``force``); returns how many.
        collector: Collects garbage in the slack once it has taken over.
        ok: False once the ROS context is shut down (the loop ends).
        log: ``log(level, key, text)``, throttled per key.

    Attributes:
        ticks_skipped: Ticks dropped with a backlog.
    """

    def __init__(self, rate_hz: int, tick: Callable[[int, float], Any], worker: PlanWorker,
                 deferred: list, feed_lookahead: Optional[Callable[[int], None]],
                 poll_goals: Callable[[int, bool], int], collector: GarbageCollector,
                 ok: Callable[[], bool], log: Callable[[str, str, str], None]) -> None:
        self.ticks_skipped = 0
        self._rate = rate_hz
        self._tick = tick
        self._worker = worker
        self._deferred = deferred
        self._feed_lookahead = feed_lookahead
        self._poll_goals = poll_goals
        self._collector = collector
        self._ok = ok
        self._log = log
        self._stop = threading.Event()
        self._goals_polled_k = 0  # last tick that took in a goal (or tried when forced)
        self._lookahead_fed_k = 0  # last tick that fed the lookahead
        self.thread = threading.Thread(target=self._loop, name='bcr_control', daemon=True)

    def start(self, realtime_priority: int, started: Callable[[], None]) -> None:
        """Start the thread; it sets its priority, calls ``started()`` (t0), then ticks."""
        self._priority = realtime_priority
        self._started = started
        self.thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the loop and wait for the thread (unless called from it)."""
        self._stop.set()
        if self.thread.is_alive() and self.thread is not threading.current_thread():
            self.thread.join(timeout=timeout_s)

    def _loop(self) -> None:
        priority = self._priority
        refused = set_fifo_priority(priority, 'control thread')
        if refused:
            self._log('warning', 'control_priority',
                      f'{refused}; running the control thread with the default scheduler '
                      f'(needs CAP_SYS_NICE or rtprio limits)')
        elif priority > 0:
            self._log('info', 'control_priority', f'control thread: SCHED_FIFO priority '
                      f'{priority}')
        self._started()
        t0_mono = time.monotonic_ns()
        k = 0
        worker = self._worker
        while not self._stop.is_set():
            target = t0_mono + (k * NS_PER_S) // self._rate
            # Wake early to park the plan worker (taking the GIL from it can take up to the
            # switch interval), then sleep to the tick: the tick runs without the worker.
            remaining = target - GATE_LEAD_NS - time.monotonic_ns()
            if remaining > 0:
                time.sleep(remaining / NS_PER_S)
            worker.hold()
            remaining = target - time.monotonic_ns()
            if remaining > 0:
                time.sleep(remaining / NS_PER_S)
            lateness_s = (time.monotonic_ns() - target) / NS_PER_S
            if lateness_s > MAX_BACKLOG_S:
                skip = int(lateness_s * self._rate)
                self.ticks_skipped += skip
                k += skip
                worker.release()
                continue
            if not self._ok():
                worker.release()
                break  # shutting down (e.g. SIGINT): rclpy invalidated the publishers
            try:
                self._tick(k, lateness_s)
                self._slack(k, t0_mono + ((k + 1) * NS_PER_S) // self._rate)
            except Exception as exn:  # noqa: BLE001 - never stop publishing
                if not self._ok():
                    worker.release()
                    break
                self._log('error', 'tick_failed', f'tick {k} failed: {type(exn).__name__}: {exn}')
            worker.release()
            k += 1

    def _slack(self, k: int, next_target: int) -> None:
        """Work not needed for the command, after the tick's outputs are out.

        In what is left of the period: first the short jobs, then, with the plan worker
        running again (sharing the GIL), the goals.
        """
        if self._deferred:  # diagnostics, log lines
            if next_target - time.monotonic_ns() > DEFERRED_SLACK_S * NS_PER_S:
                function, args = self._deferred.pop(0)
                function(*args)
        if self._feed_lookahead is not None:
            # In the slack; and at least every LOOKAHEAD_FORCE_TICKS ticks, else a node
            # without slack (computing its IK because the lookahead is behind) would never
            # catch up.
            if (next_target - time.monotonic_ns() > LOOKAHEAD_SLACK_S * NS_PER_S
                    or k - self._lookahead_fed_k >= LOOKAHEAD_FORCE_TICKS):
                self._feed_lookahead(k)
                self._lookahead_fed_k = k
        if self._collector.active:
            self._collector.collect(next_target - GATE_LEAD_NS)
        self._worker.release()
        force = k - self._goals_polled_k >= GOAL_FORCE_TICKS
        if self._poll_goals(next_target - int(GOAL_SLACK_S * NS_PER_S), force) or force:
            self._goals_polled_k = k
