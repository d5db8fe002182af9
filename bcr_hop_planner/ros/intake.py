"""``planner_node``'s inputs: goals, COM estimates and sole wrenches into the controller.

Sim time: subscription callbacks (the lockstep drivers wait for ``received_counts``). Wall
clock: polled by the control thread (:class:`Intake` ``poll_*``), not callbacks: an estimator
at several kHz or a flood of goals would otherwise keep the executor thread, and the GIL the
ticks need, busy. The polled subscriptions are the planner node's own (``ros2 node info``
lists them; namespace and remappings apply as to any other topic of the node), in a callback
group that never lets the executor run them (:class:`PolledCallbackGroup`), which keeps them
out of the executor's wait set: a message on them does not even wake the executor.

Inputs are applied at the first tick with ``t_k >= header.stamp`` (zero stamp: the next tick).
Sole wrenches (``left_foot_wrench``, ``right_foot_wrench``, ``geometry_msgs/WrenchStamped`` in
each sole frame, as a ros2_control force-torque sensor broadcaster publishes them) give the
controller each sole's normal force at its stamp; a wrench in another frame, with a NaN, or
older than the contact staleness bound is refused with a reason (a throttled warning and
``last_error``). Measured sole poses (``left_foot_pose``, ``right_foot_pose``,
``geometry_msgs/PoseStamped`` in the world frame) give the controller each sole's placement at
its stamp; one in another frame, with a NaN, or older than ``foot_pose_timeout_s`` is refused
the same way and counted (``foot_poses_refused``).
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Optional

from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, qos_profile_sensor_data, ReliabilityPolicy

from geometry_msgs.msg import PoseArray, PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry

from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.ros import messages as ros_messages
from bcr_hop_planner.ros.publishing import NodeStatus
from bcr_hop_planner.ros.scheduling import NS_PER_S, TickClock

MAX_FUTURE_STAMP_S = 10.0  # inputs stamped further ahead than this are applied at once [s]
WRENCH_TOPICS = (('left', 'left_foot_wrench'), ('right', 'right_foot_wrench'))
FOOT_POSE_TOPICS = (('left', 'left_foot_pose'), ('right', 'right_foot_pose'))


class Intake:
    """Converts goals and COM estimates, stamps them on the tick clock, queues or rejects them.

    Args:
        controller: The node's ``HopController``.
        lock: The lock guarding ``controller``.
        frame: World frame id the inputs must be in.
        clock: The node's tick clock.
        status: The node's status (rejections and input errors are recorded there).
        received_counts: Messages taken in per subscription (counted here).
        log: ``log(level, key, text)``, throttled per key.
        sole_frames: (left, right) sole frames the wrenches must be in.
        max_wrench_age_s: A wrench older than this (from the last tick) is refused [s].
    """

    def __init__(self, controller: Any, lock: threading.Lock, frame: str, clock: TickClock,
                 status: NodeStatus, received_counts: dict[str, int],
                 log: Callable[..., None], sole_frames: tuple[str, str] = ('l_sole', 'r_sole'),
                 max_wrench_age_s: float = 0.02) -> None:
        self._controller = controller
        self._lock = lock
        self._frame = frame
        self._clock = clock
        self._status = status
        self._counts = received_counts
        self._log = log
        self._com_subscription: Any = None
        self._goal_subscriptions: list = []
        self._wrench_subscriptions: list = []
        self._sole_frames = dict(zip(('left', 'right'), sole_frames))
        self._max_wrench_age_ns = int(max_wrench_age_s * NS_PER_S)
        self.wrenches_rejected = 0
        self._foot_pose_subscriptions: list = []
        self.foot_poses_refused = 0  # wrong frame, not finite, stale (at the intake)

    def subscribe(self, node: Node, polled: bool, goal_qos: QoSProfile,
                  wrenches: bool = False) -> None:
        """Create the ``com_state``, foot pose, ``hop_goal`` and ``hop_goals`` subscriptions.

        Args:
            node: The planner node.
            polled: Wall clock: polled by the control thread (:class:`PolledCallbackGroup`).
            goal_qos: QoS of the goal subscriptions.
            wrenches: Also subscribe to the two sole wrenches.
        """
        goals = ((PoseStamped, 'hop_goal', self.hop_goal), (PoseArray, 'hop_goals',
                                                            self.hop_goals))
        if not polled:
            node.create_subscription(Odometry, 'com_state', self.com_state,
                                     qos_profile_sensor_data)
            for side, topic in WRENCH_TOPICS if wrenches else ():
                node.create_subscription(WrenchStamped, topic,
                                         lambda msg, side=side: self.wrench(side, msg),
                                         qos_profile_sensor_data)
            for side, topic in FOOT_POSE_TOPICS:
                node.create_subscription(PoseStamped, topic,
                                         lambda msg, side=side: self.foot_pose(side, msg),
                                         qos_profile_sensor_data)
            for msg_type, topic, handle in goals:
                node.create_subscription(msg_type, topic, handle, goal_qos)
            return
        group = PolledCallbackGroup()
        best_effort_newest = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                                        reliability=ReliabilityPolicy.BEST_EFFORT)
        # the newest COM sample only (depth 1)
        self._com_subscription = node.create_subscription(
            Odometry, 'com_state', _ignore, best_effort_newest, callback_group=group)
        for side, topic in WRENCH_TOPICS if wrenches else ():  # the newest force of each sole
            self._wrench_subscriptions.append((side, node.create_subscription(
                WrenchStamped, topic, _ignore, best_effort_newest, callback_group=group)))
        for side, topic in FOOT_POSE_TOPICS:  # the newest pose of each sole
            self._foot_pose_subscriptions.append((side, node.create_subscription(
                PoseStamped, topic, _ignore, best_effort_newest, callback_group=group)))
        # Goals within a time budget in the slack; reliable KEEP_ALL: what is not taken yet
        # waits in DDS, and the sender is throttled by flow control.
        for msg_type, topic, handle in goals:
            subscription = node.create_subscription(msg_type, topic, _ignore, goal_qos,
                                                    callback_group=group)
            self._goal_subscriptions.append((subscription, msg_type, handle))

    def input_time(self, stamp_ns: int) -> Optional[float]:
        """Controller time of an input stamp, or None (= the next tick).

        None for a zero stamp, before the first tick, or more than ``MAX_FUTURE_STAMP_S`` ahead
        of the last tick (a stamp from another clock, e.g. wall time sent to a sim-time node).
        """
        clock = self._clock
        if stamp_ns == 0 or clock.t0_ns is None:
            return None
        now_ns = clock.last_tick_stamp_ns if clock.last_tick_stamp_ns is not None \
            else clock.t0_ns
        if stamp_ns - now_ns > MAX_FUTURE_STAMP_S * NS_PER_S:
            self._log(
                'warning', 'future_stamp',
                f'input stamped {(stamp_ns - now_ns) / NS_PER_S:.1f} s ahead of the node clock '
                f'(another clock?): applied at the next tick', 5.0)
            return None
        return clock.controller_time(stamp_ns)

    # ------------------------------------------------------------------ COM state
    def com_state(self, msg: Odometry) -> None:
        """Take in a COM estimate (applied at the first tick at or after its stamp)."""
        with self._lock:
            self._take_com_state(msg)
        self._counts['com_state'] += 1

    def _take_com_state(self, msg: Odometry) -> None:
        try:
            com, stamp_ns = ros_messages.com_state_from_odometry(msg, self._frame)
        except BcrError as exn:
            self._log('warning', 'com_state', f'com_state ignored: {exn}')
            self._status.last_error = f'com_state ignored: {exn}'
        else:
            self._controller.push_com_estimate(com, self.input_time(stamp_ns))

    def poll_com_state(self) -> None:
        """Wall clock: take the newest com_state sample, if any (call with the lock held)."""
        if self._com_subscription is None:
            return
        latest = self._take_newest(self._com_subscription, Odometry, 'com_state')
        if latest is not None:
            self._take_com_state(latest)

    def _take_newest(self, subscription: Any, msg_type: Any, topic: str) -> Any:
        """Take every waiting message of a polled subscription (counted); the newest, or None."""
        latest = None
        with subscription.handle:
            while True:
                taken = subscription.handle.take_message(msg_type, False)
                if taken is None:
                    break
                latest = taken[0]
                self._counts[topic] += 1
        return latest

    # ------------------------------------------------------------------ sole wrenches
    def wrench(self, side: str, msg: WrenchStamped) -> None:
        """Take in a sole wrench (its normal force at its stamp)."""
        with self._lock:
            self._take_wrench(side, msg)
        self._counts[f'{side}_foot_wrench'] += 1

    def _take_wrench(self, side: str, msg: WrenchStamped) -> None:
        try:
            force, stamp_ns = ros_messages.sole_force_from_wrench(msg, self._sole_frames[side])
            last = self._clock.last_tick_stamp_ns
            if stamp_ns == 0:
                stamp_ns = last if last is not None else 0
            elif last is not None and last - stamp_ns > self._max_wrench_age_ns:
                raise BcrError(f'stale: stamped {(last - stamp_ns) / NS_PER_S:.3f} s before '
                               f'the last tick (more than {self._max_wrench_age_ns / NS_PER_S}'
                               f' s)')
            t = self.input_time(stamp_ns) if stamp_ns else None
            self._controller.push_contact(side, self._clock.last_tick_time() if t is None
                                          else t, force)
        except BcrError as exn:
            self.wrenches_rejected += 1
            self._log('warning', f'{side}_foot_wrench', f'{side}_foot_wrench refused: {exn}')
            self._status.last_error = f'{side}_foot_wrench refused: {exn}'

    def poll_wrenches(self) -> None:
        """Wall clock: take the newest wrench of each sole, if any (call with the lock held)."""
        for side, subscription in self._wrench_subscriptions:
            latest = self._take_newest(subscription, WrenchStamped, f'{side}_foot_wrench')
            if latest is not None:
                self._take_wrench(side, latest)

    # ------------------------------------------------------------------ sole poses
    def foot_pose(self, side: str, msg: PoseStamped) -> None:
        """Take in a measured sole pose (applied at the first tick at or after its stamp)."""
        with self._lock:
            self._take_foot_pose(side, msg)
        self._counts[f'{side}_foot_pose'] += 1

    def _take_foot_pose(self, side: str, msg: PoseStamped) -> None:
        topic = f'{side}_foot_pose'
        try:
            pose, stamp_ns = ros_messages.foot_pose_from_pose_stamped(msg, self._frame, topic)
            last = self._clock.last_tick_stamp_ns
            max_age_ns = int(self._controller.settings.foot_pose_timeout_s * NS_PER_S)
            if stamp_ns and last is not None and last - stamp_ns > max_age_ns:
                raise BcrError(f'stale: stamped {(last - stamp_ns) / NS_PER_S:.3f} s before '
                               f'the last tick (more than foot_pose_timeout_s='
                               f'{max_age_ns / NS_PER_S} s)')
        except BcrError as exn:
            self.foot_poses_refused += 1
            self._log('warning', topic, f'{topic} refused: {exn}')
            self._status.last_error = f'{topic} refused: {exn}'
        else:
            self._controller.push_foot_pose(side, pose, self.input_time(stamp_ns))

    def poll_foot_poses(self) -> None:
        """Wall clock: take the newest pose of each sole, if any (call with the lock held)."""
        for side, subscription in self._foot_pose_subscriptions:
            latest = self._take_newest(subscription, PoseStamped, f'{side}_foot_pose')
            if latest is not None:
                self._take_foot_pose(side, latest)

    # ------------------------------------------------------------------ goals
    def poll_goals(self, deadline_ns: int, force: bool = False) -> int:
        """Wall clock: take in the goals waiting until ``deadline_ns``.

        With ``force``, one at least, whatever the time: goals never wait for ever, however
        busy the node is.

        Returns:
            The number of messages taken.
        """
        taken = 0
        for subscription, msg_type, handle in self._goal_subscriptions:
            while (force and taken == 0) or time.monotonic_ns() < deadline_ns:
                with subscription.handle:
                    message = subscription.handle.take_message(msg_type, False)
                if message is None:
                    break
                handle(message[0])
                taken += 1
        return taken

    def hop_goal(self, msg: PoseStamped) -> None:
        """Queue one goal."""
        self._take_goals('hop_goal', 1, lambda: ros_messages.goal_from_pose_stamped(
            msg, self._frame), self._controller.push_goal)

    def hop_goals(self, msg: PoseArray) -> None:
        """Queue a sequence of goals (all or nothing if one pose is malformed)."""
        self._take_goals('hop_goals', len(msg.poses), lambda: ros_messages.goals_from_pose_array(
            msg, self._frame), self._controller.push_goals)

    def _take_goals(self, topic: str, count: int, convert: Callable[[], tuple[Any, int]],
                    push: Callable[[Any, Optional[float]], None]) -> None:
        """Queue the ``count`` goals of one message (``convert()``: goals, stamp), or reject.

        A full queue rejects them without converting them (cheap in a flood).
        """
        if self._controller.free_goal_slots <= 0 and count:
            self._reject_queue_full(topic, count)
        else:
            try:
                goals, stamp_ns = convert()
            except BcrError as exn:
                self._reject_input(topic, exn)
            else:
                with self._lock:
                    push(goals, self.input_time(stamp_ns))
        self._counts[topic] += 1

    def _reject_queue_full(self, topic: str, count: int) -> None:
        """Count goals refused because the queue is full without converting them (floods)."""
        controller = self._controller
        with self._lock:
            t = self._clock.last_tick_time()
            for _ in range(count):
                rejection = controller.reject(
                    t, 'queue_full', f'goal queue is full (goal_queue_size='
                    f'{controller.settings.goal_queue_size}); {topic} goal rejected '
                    f'(newest dropped)')
        self._rejected(rejection)

    def _reject_input(self, topic: str, exn: BcrError) -> None:
        with self._lock:
            rejection = self._controller.reject(self._clock.last_tick_time(), 'invalid',
                                                f'{topic}: {exn}')
        self._rejected(rejection)

    def _rejected(self, rejection: Any) -> None:
        self._status.rejected(rejection, self._clock.last_tick_stamp_ns)
        self._log('warning', 'rejection',
                  f'goal rejected ({rejection.reason}): {rejection.message}')


class PolledCallbackGroup(CallbackGroup):
    """A callback group whose entities the executor never waits on nor runs.

    rclpy's executors build each wait set from the entities whose group ``can_execute``
    (``Executor._wait_for_ready_callbacks``), so the subscriptions of this group stay the
    node's own, visible and remapped like the others, while only the control thread reads
    them, with ``take_message``.
    """

    def can_execute(self, entity: Any) -> bool:
        """Never: the control thread takes the messages itself."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Never (see :meth:`can_execute`)."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release: nothing ever began."""


def _ignore(msg: Any) -> None:
    """Callback of the polled subscriptions (never called: not in an executor)."""
