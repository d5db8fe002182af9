"""HopPlannerNode in-process with real rclpy: private context, parameter overrides, lockstep."""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import Odometry
from lockstep import DT_NS, Lockstep, RATE_HZ, TIMEOUT_S
from nodeproc import wait_for_lookahead
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker

from bcr_hop_planner.ros import messages as rm
from bcr_hop_planner.ros import params as rm_params
from bcr_hop_planner.planning.config import HopParams
from bcr_hop_planner.exceptions import BcrError
from bcr_hop_planner.ros.node import HopPlannerNode
from bcr_hop_planner.ros.publishing import diagnostics
from bcr_hop_planner.robot.model import default_robot, default_urdf_path

T0_NS = 5_000_000_000
AHEAD_TICKS = round(rm_params.SPECS_BY_NAME['plan_ahead_s'].default * RATE_HZ)  # >= 1


def goal_msg(x: float, y: float = 0.0, yaw: float = 0.0, frame: str = 'world',
             stamp_ns: int = 0) -> PoseStamped:
    return PoseStamped(header=rm.header(stamp_ns, frame), pose=rm.goal_poses([(x, y, yaw)])[0])


def test_lockstep_ticks_are_stamped_exactly_and_carry_the_urdf_joints(context):
    run = Lockstep(context)
    try:
        run.step(20)
        stamps = [rm.ns_from_time(m.header.stamp) for m in run.joint_states]
        assert stamps == [T0_NS + k * DT_NS for k in range(21)]
        assert tuple(run.joint_states[-1].name) == default_robot().joint_names
        assert len(run.joint_states[-1].velocity) == len(run.joint_states[-1].name)
        assert run.node.ticks == 21
    finally:
        run.close()


def test_a_goal_sequence_is_hopped_and_the_com_reference_reaches_the_goal(context):
    run = Lockstep(context)
    try:
        poses = rm.goal_poses([(0.04, 0.0, 0.0), (0.08, 0.02, 0.1)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(int(2 * HopParams().T * RATE_HZ) + 15)
        final = run.com[-1]
        assert final.header.frame_id == 'world'
        np.testing.assert_allclose([final.point.x, final.point.y], [0.08, 0.02], atol=2e-3)
        assert run.node.controller.hops_completed == 2
        namespaces = {m.ns for array in run.markers for m in array.markers}
        assert namespaces == {rm.NS_ZMP_NOW, rm.NS_COM_NOW, rm.NS_SUPPORT_POLYGON,
                              rm.NS_COM_TRAJECTORY, rm.NS_ZMP_TRAJECTORY}
        for array in run.markers:
            assert array.markers  # something on the topic every tick
            for marker in array.markers:
                assert marker.header.frame_id == 'world'
                assert marker.action in (Marker.ADD, Marker.DELETE)
        level, values = run.last_diagnostics()
        assert level == DiagnosticStatus.OK and values['hops_completed'] == '2'
    finally:
        run.close()


def test_a_goal_in_another_frame_is_rejected_in_diagnostics_and_the_node_goes_on(context):
    run = Lockstep(context)
    try:
        run.send(run.goal, goal_msg(0.05, frame='map'), 'hop_goal')
        run.send(run.goal, goal_msg(1.5), 'hop_goal')  # infeasible: too far
        run.send(run.goal, goal_msg(0.03), 'hop_goal')
        run.step(int(HopParams().T * RATE_HZ) + 15)
        level, values = run.last_diagnostics()
        assert level == DiagnosticStatus.WARN
        assert values['rejected_invalid'] == '1' and values['rejected_infeasible'] == '1'
        assert 'infeasible' in values['last_rejection']
        assert run.node.controller.hops_completed == 1
        np.testing.assert_allclose(run.com[-1].point.x, 0.03, atol=2e-3)
    finally:
        run.close()


def test_the_com_estimate_is_used_at_the_hop_boundary(context):
    run = Lockstep(context, overrides=[Parameter('com_state_timeout_s', value=0.5)])
    try:
        odometry = Odometry()
        odometry.header = rm.header(run.now_ns, 'world')
        odometry.pose.pose.position.x, odometry.pose.pose.position.z = 0.003, 0.262
        odometry.twist.twist.linear.x = 0.04
        run.send(run.com_state, odometry, 'com_state')
        run.send(run.goal, goal_msg(0.05), 'hop_goal')
        run.step(2)
        plan = run.node.controller._plan
        assert run.node.controller._planned_from == 'estimate'
        np.testing.assert_array_equal(plan.start.com.position_in_world, [0.003, 0.0, 0.262])
        np.testing.assert_array_equal(plan.start.com.velocity_in_world, [0.04, 0.0, 0.0])
    finally:
        run.close()


def test_parameters_are_validated_and_applied_from_the_next_hop(context):
    run = Lockstep(context)
    try:
        node = run.node
        result = node.set_parameters([Parameter('hop.T2', value=0.1)])[0]
        assert not result.successful and 'T2' in result.reason
        result = node.set_parameters([Parameter('hop.lift_height', value=0.03)])[0]
        assert result.successful
        run.send(run.goal, goal_msg(0.04), 'hop_goal')
        run.step(2)
        assert node.controller._plan.params.lift_height == 0.03
    finally:
        run.close()


def test_cancel_drops_the_queue_and_the_hop_in_flight_finishes(context):
    run = Lockstep(context)
    try:
        poses = rm.goal_poses([(0.03, 0.0, 0.0), (0.06, 0.0, 0.0), (0.09, 0.0, 0.0)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(3)
        client = run.driver.create_client(Trigger, '/planner_node/cancel')
        run.spin_until(client.service_is_ready)
        future = client.call_async(Trigger.Request())
        run.spin_until(future.done)
        assert future.result().success and 'dropped 2' in future.result().message
        run.step(int(HopParams().T * RATE_HZ) + 5)
        assert run.node.controller.hops_completed == 1
        np.testing.assert_allclose(run.com[-1].point.x, 0.03, atol=2e-3)
    finally:
        run.close()


def test_a_malformed_robot_description_is_rejected_and_the_model_kept(context):
    run = Lockstep(context)
    try:
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
        publisher = run.driver.create_publisher(String, 'robot_description', qos)
        original = run.node.controller.robot
        run.send(publisher, String(data='<robot name="broken"><link'), 'robot_description')
        run.step(2)
        assert run.node.controller.robot is original
        assert tuple(run.joint_states[-1].name) == default_robot().joint_names
        assert 'robot_description rejected' in run.node.status.last_error
        with open(default_urdf_path(), encoding='utf-8') as stream:
            run.send(publisher, String(data=stream.read()), 'robot_description')
        run.step(2)
        assert run.node.controller.robot is not original  # a valid one is adopted
        assert tuple(run.joint_states[-1].name) == default_robot().joint_names
    finally:
        run.close()


def drive_and_record(context) -> list[tuple[int, bytes, bytes]]:
    run = Lockstep(context)
    try:
        odometry = Odometry()
        odometry.header = rm.header(T0_NS + 3 * DT_NS, 'world')
        odometry.pose.pose.position.z = 0.26
        odometry.twist.twist.linear.y = 0.01
        run.send(run.com_state, odometry, 'com_state')
        poses = rm.goal_poses([(0.05, 0.0, 0.0), (0.02, 0.03, -0.1)])
        run.send(run.goals, PoseArray(header=rm.header(T0_NS + 5 * DT_NS, 'world'),
                                      poses=poses), 'hop_goals')
        run.step(60)
        return [(rm.ns_from_time(m.header.stamp), bytes(m.position), bytes(m.velocity))
                for m in run.joint_states]
    finally:
        run.close()


def test_two_fresh_nodes_fed_the_same_inputs_publish_identical_joint_states(context):
    first = drive_and_record(context)
    second = drive_and_record(context)
    assert len(first) == 61 and first == second
    assert first[10][1] != first[50][1]  # it did move


def test_wall_clock_mode_keeps_publishing_while_idle(context):
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200)])
    probe = rclpy.create_node('probe', context=context)
    received: list[JointState] = []
    probe.create_subscription(JointState, 'joint_states', received.append, 1000)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while len(received) < 50 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert len(received) >= 50
        stamps = np.array([rm.ns_from_time(m.header.stamp) for m in received])
        assert np.all(np.diff(stamps) > 0)
        assert np.all((stamps - stamps[0]) % (1_000_000_000 // 200) == 0)  # on the schedule
    finally:
        executor.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_the_urdf_path_parameter_loads_that_robot_and_a_bad_one_fails_at_start(context):
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('urdf_path', value=default_urdf_path())])
    try:
        assert node.controller.robot.joint_names == default_robot().joint_names
    finally:
        node.destroy_node()
    with pytest.raises(BcrError, match='no_such.urdf'):
        HopPlannerNode(context=context, parameter_overrides=[
            Parameter('use_sim_time', value=True), Parameter('urdf_path', value='/no_such.urdf')])


def test_an_input_stamped_by_another_clock_is_applied_at_once(context):
    run = Lockstep(context)
    try:
        wall_stamp = time.time_ns()  # far ahead of the sim clock (T0 = 5 s)
        run.send(run.goal, goal_msg(0.03, stamp_ns=wall_stamp), 'hop_goal')
        run.step(1)  # taken in (and launched) at the tick after it was sent
        assert run.node.controller._hop_index == 0 and run.node.controller.busy
        run.step(AHEAD_TICKS)
        assert run.node.controller._hop_index == 1  # the hop started plan_ahead_s later
    finally:
        run.close()


def test_output_safety_is_on_by_default_and_can_be_switched_off(context):
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True)])
    try:
        assert node.config.settings.limit_output and node.controller._limiter is not None
    finally:
        node.destroy_node()
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('limit_output', value=False)])
    try:
        assert node.controller._limiter is None
    finally:
        node.destroy_node()


def test_the_gated_plan_worker_parks_while_held_and_waiting_for_it_opens_the_gate():
    from bcr_hop_planner.ros.scheduling import GatedFuture, PlanWorker
    worker = PlanWorker(gated=True)
    steps: list[int] = []
    started = threading.Event()

    def job():
        started.set()
        for i in range(200):
            steps.append(i)
            time.sleep(0.0005)
        return 'done'

    try:
        worker.hold()
        future = GatedFuture(worker.submit(job), worker)
        time.sleep(0.05)
        assert len(steps) <= 1  # parked at its first call
        worker.release()
        assert started.wait(TIMEOUT_S)
        worker.hold()
        time.sleep(0.02)
        parked_at = len(steps)
        time.sleep(0.05)
        assert len(steps) <= parked_at + 1 and parked_at < 200
        assert future.result() == 'done' and len(steps) == 200  # result() opened the gate
    finally:
        worker.close()


def test_in_wall_clock_mode_the_gated_plan_worker_plans_the_hops(context):
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200), Parameter('plan_ahead_s', value=0.05)])
    try:
        runs = []
        submit = node._worker.submit
        node._worker.submit = lambda job: runs.append(threading.current_thread().name) or \
            submit(job)
        with node._lock:
            node.controller.push_goals([rm.goal_from_pose(p) for p in rm.goal_poses(
                [(0.03, 0.0, 0.0), (0.0, 0.0, 0.0)])])
        deadline = time.monotonic() + TIMEOUT_S
        while node.controller.hops_completed < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert node.controller.hops_completed == 2
        assert sum(node.controller.rejection_counts.values()) == 0
        # launched by the control thread: each plan, then its display polylines
        assert runs == ['bcr_control'] * 4
        trajectories = node._publisher.trajectories
        assert trajectories is None or trajectories[0].shape == (60, 3)
    finally:
        node.destroy_node()


def test_no_published_command_float_is_nan_or_inf_while_hopping(context):
    run = Lockstep(context)
    try:
        poses = rm.goal_poses([(0.04, 0.0, 0.0), (0.0, 0.02, -0.2)])
        run.send(run.goals, PoseArray(header=rm.header(0, 'world'), poses=poses), 'hop_goals')
        run.step(int(2 * HopParams().T * RATE_HZ) + 5)
        assert run.node.controller.hops_completed == 2
        for msg in run.joint_states:
            assert np.all(np.isfinite(msg.position)) and np.all(np.isfinite(msg.velocity))
        assert all(np.all(np.isfinite([m.point.x, m.point.y, m.point.z])) for m in run.com)
        # The ZMP is published in support only (undefined in flight), and never as NaN.
        assert 0 < len(run.zmp) < len(run.com)
        assert all(np.all(np.isfinite([m.point.x, m.point.y, m.point.z])) for m in run.zmp)
        for array in run.markers:
            for marker in array.markers:
                p = marker.pose.position
                values = [p.x, p.y, p.z, marker.scale.x] + [
                    c for q in marker.points for c in (q.x, q.y, q.z)]
                assert np.all(np.isfinite(values)), marker.ns
    finally:
        run.close()


def _hop_in_wall_clock(node, hops: int) -> None:
    with node._lock:
        node.controller.push_goals([rm.goal_from_pose(p) for p in rm.goal_poses(
            [(0.03 * ((k + 1) % 2), 0.0, 0.0) for k in range(hops)])])
    deadline = time.monotonic() + TIMEOUT_S
    while node.controller.hops_completed < hops and time.monotonic() < deadline:
        time.sleep(0.05)
    assert node.controller.hops_completed == hops
    assert sum(node.controller.rejection_counts.values()) == 0


def test_in_wall_clock_mode_the_lookahead_process_computes_most_ticks(context):
    """The child process computes the IK of most ticks (bit-identity: test_controller), it is
    reported in /diagnostics, and it ends with the node."""
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200)])
    process = node._lookahead
    try:
        wait_for_lookahead(process, TIMEOUT_S)
        ticks0 = node.ticks
        _hop_in_wall_clock(node, 2)
        hop_ticks = node.ticks - ticks0
        assert node.controller.lookahead_hits > 0.5 * hop_ticks, (node.controller.lookahead_hits,
                                                                  hop_ticks)
        with node._lock:
            out = node.controller.step(node.clock.controller_time(node.last_tick_stamp_ns) + 1.0)
        message = diagnostics(out, 0, node.diagnostic_values(out), node.status)
        values = {kv.key: kv.value for kv in message.status[0].values}
        assert values['lookahead'] == 'running'
        assert int(values['ticks_from_lookahead']) == node.controller.lookahead_hits
    finally:
        node.destroy_node()
    assert process.state.startswith('stopped')


def test_if_the_lookahead_process_dies_the_ticks_compute_their_ik_and_say_so(context):
    import os
    import signal
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200)])
    try:
        os.kill(node._lookahead.pid, signal.SIGKILL)
        ticks0, hits0 = node.ticks, node.controller.lookahead_hits
        _hop_in_wall_clock(node, 2)
        assert node.ticks - ticks0 >= 2 * HopParams().T * 200
        assert node.controller.lookahead_hits == hits0
        assert node._lookahead.state == 'stopped (exit code -9)' and node._lookahead_feed.stopped
    finally:
        node.destroy_node()

    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200), Parameter('lookahead', value=False)])
    try:
        assert node._lookahead is None
        _hop_in_wall_clock(node, 1)
        assert node.controller.lookahead_hits == 0
    finally:
        node.destroy_node()


def test_a_stalled_lookahead_process_is_reported_and_the_ticks_go_on_until_it_answers(context):
    import os
    import signal
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200)])
    process = node._lookahead
    try:
        wait_for_lookahead(process, TIMEOUT_S)
        os.kill(process.pid, signal.SIGSTOP)  # alive, but it answers nothing
        try:
            ticks0, hits0 = node.ticks, node.controller.lookahead_hits
            with node._lock:
                node.controller.push_goals([rm.goal_from_pose(p) for p in rm.goal_poses(
                    [(0.03, 0.0, 0.0)])])
            deadline = time.monotonic() + TIMEOUT_S
            while not process.state.startswith('stalled') and time.monotonic() < deadline:
                time.sleep(0.05)
            assert process.state.startswith('stalled'), process.state
            time.sleep(0.3)
            assert node.ticks - ticks0 >= 200 * 1.0  # the ticks went on, computing their IK
            assert node.controller.lookahead_hits - hits0 < 40  # (what was computed before)
            assert node._lookahead_feed.stall_logged
        finally:
            os.kill(process.pid, signal.SIGCONT)
        _hop_in_wall_clock(node, 2)  # answers again: hits resume
        assert process.state == 'running' and not node._lookahead_feed.stall_logged
        assert node.controller.lookahead_hits - hits0 > 50
    finally:
        node.destroy_node()


def test_log_lines_of_every_severity_from_the_control_thread_are_all_printed(context):
    """rclpy refuses a call site whose severity changes (a ValueError): the node's own
    throttled logging has one call site per severity, so an info, a warning and an error in a
    row from the control thread (deferred to the slack) all come out."""
    node = HopPlannerNode(context=context, parameter_overrides=[
        Parameter('control_rate_hz', value=200)])
    printed = []
    try:
        node._emit_log = lambda level, text, emit=node._emit_log: (
            printed.append(level), emit(level, text))
        with node._lock:  # run from the control thread: queue three lines in the slack
            node._deferred.append((node._log_throttled, ('info', 'a', 'an info line')))
            node._deferred.append((node._log_throttled, ('warning', 'b', 'a warning line')))
            node._deferred.append((node._log_throttled, ('error', 'c', 'an error line')))
        deadline = time.monotonic() + TIMEOUT_S
        while len(printed) < 3 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert printed == ['info', 'warning', 'error']
        assert 'tick_failed' not in node._log_state  # no ValueError in the control loop
    finally:
        node.destroy_node()


def test_the_gated_plan_worker_never_parks_holding_a_future_lock():
    """Regression (a deadlock in a 1 kHz soak after 92 s): a worker job waiting on a future
    while the gate closes must not park inside Future.result() holding the future's lock, or
    the control thread's Future.done() on it blocks for ever."""
    from bcr_hop_planner.ros.scheduling import PlanWorker
    worker = PlanWorker(gated=True)
    worker.start()
    first = worker.submit(lambda: 'plan')
    assert first.result(timeout=TIMEOUT_S) == 'plan'
    stop = threading.Event()
    looping = worker.submit(lambda: [first.result() for _ in iter(stop.is_set, True)])
    try:
        for _ in range(300):  # close and open the gate like the ticks do, probing each time
            worker.hold()
            time.sleep(0.0005)
            probe = threading.Thread(target=first.done, daemon=True)
            probe.start()
            probe.join(1.0)
            assert not probe.is_alive(), 'the worker is parked holding the future lock'
            worker.release()
            time.sleep(0.0005)
    finally:
        stop.set()
        worker.release()
        looping.result(timeout=TIMEOUT_S)
        worker.close()


def test_the_plan_worker_reports_a_refused_real_time_priority():
    """A priority the OS refuses (200 is out of range everywhere) comes back as a reason, which
    the node logs as a warning; the worker runs on without it."""
    from bcr_hop_planner.ros.scheduling import PlanWorker
    worker = PlanWorker(gated=True)
    try:
        assert 'plan worker: SCHED_FIFO 200 refused' in worker.start(200)
        assert worker.submit(lambda: 'planned').result(timeout=TIMEOUT_S) == 'planned'
    finally:
        worker.close()
    worker = PlanWorker(gated=True)
    try:
        assert worker.start(0) == ''
    finally:
        worker.close()


def test_the_diagnostics_status_is_named_after_the_fully_qualified_node_name(context):
    node = HopPlannerNode('hopper', namespace='/robot1', context=context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('control_rate_hz', value=RATE_HZ)])
    probe = rclpy.create_node('diagnostics_probe', context=context)
    received: list[DiagnosticArray] = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', received.append, 100)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while node.count_subscribers('/diagnostics') == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        every = node.config.diagnostics_every_ticks
        for k in (0, every):  # ticks 0 .. every: one diagnostics message at least
            node.clock_callback(Clock(clock=rm.time_from_ns(10 ** 9 + k * DT_NS)))
        while not received and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert received
        assert {status.name for msg in received for status in msg.status} == {'/robot1/hopper'}
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()


def test_in_wall_clock_mode_the_polled_inputs_are_the_nodes_own_remapped_and_not_executed(
        context):
    """One node in the graph: the polled subscriptions follow the namespace and the remaps, and
    no executor waits on them (the control thread takes their messages)."""
    node = HopPlannerNode('hopper', namespace='/robot1', context=context,
                          cli_args=['--ros-args', '-r', 'com_state:=estimator/com'],
                          parameter_overrides=[Parameter('control_rate_hz', value=200),
                                               Parameter('lookahead', value=False)])
    probe = rclpy.create_node('graph_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        executable = {sub.topic_name: executor.can_execute(sub) for sub in node.subscriptions}
        assert executable == {'/robot1/estimator/com': False, '/robot1/hop_goal': False,
                              '/robot1/hop_goals': False, '/robot1/left_foot_pose': False,
                              '/robot1/right_foot_pose': False,
                              '/robot1/left_foot_wrench': False,
                              '/robot1/right_foot_wrench': False,
                              '/robot1/robot_description': True}
        assert sorted(name for name, _ in node.get_node_names_and_namespaces()
                      if name != 'graph_probe') == ['hopper']
        publisher = probe.create_publisher(Odometry, '/robot1/estimator/com', 10)
        deadline = time.monotonic() + TIMEOUT_S
        while node.received_counts['com_state'] < 3:
            assert time.monotonic() < deadline, 'the remapped com_state was never taken in'
            publisher.publish(Odometry(header=rm.header(0, 'world')))
            executor.spin_once(timeout_sec=0.01)
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()
