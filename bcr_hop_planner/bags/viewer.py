"""Viewer topics for a recorded bag: ``/tf``, ``/tf_static`` and ``/robot_description``.

A bag of the planner's outputs holds the joint positions (``/joint_states``) and the floating
base (``/base_pose``), which is all a robot receives, but a viewer (Foxglove, RViz) draws a robot
from the TF tree and the URDF. :func:`add_viewer_topics` derives them from the published motion
with pinocchio forward kinematics, the way ``robot_state_publisher`` does for a real robot:

- ``/tf`` (``tf2_msgs/msg/TFMessage``), one message per tick that has both a joint state and a
  base pose with the same stamp: ``world_frame -> root link`` (the base pose) and, for every
  movable URDF joint, ``parent link -> child link``;
- ``/tf_static``, once, at the first tick (transient local): every fixed URDF joint;
- ``/robot_description`` (``std_msgs/msg/String``), once, at the first tick (transient local):
  the URDF text.

Every link of the model then has exactly one parent in the tree, and composing the transforms
from the world frame gives pinocchio's ``oMf`` of that link for the published configuration
(``test/test_viewer.py`` checks both). Messages are built with rosbags' typestore, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import shutil
from typing import Any, Optional

import numpy as np
import pinocchio as pin

from bcr_hop_planner.bags.bag import (
    _typestore, Bag, BagMessage, BagWriter, CUSTOM_PARAMETERS, flat_parameters, read_bag,
    VIEWER_TOPICS)
from bcr_hop_planner.exceptions import BagError

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TfEdge:
    """One edge of the TF tree: the URDF joint that connects ``child`` to ``parent``.

    Attributes:
        parent: Parent link (pinocchio BODY frame) name.
        child: Child link name.
        fixed: Whether the joint is fixed (published on ``/tf_static``).
        parent_frame_id: Pinocchio frame index of the parent link.
        child_frame_id: Pinocchio frame index of the child link.
    """

    parent: str
    child: str
    fixed: bool
    parent_frame_id: int
    child_frame_id: int


def tf_edges(model: pin.Model) -> tuple[TfEdge, ...]:
    """The link tree of a model: for each link but the root, its parent link and joint type.

    Walks pinocchio's frame tree: a link (BODY frame) is created by a joint frame (JOINT for a
    movable URDF joint, FIXED_JOINT for a fixed one), whose own parent is the parent link. The
    root link (the one under the free-flyer ``root_joint``) is left out: its parent is the world
    frame, given by the base pose.

    Raises:
        BagError: A link whose frame chain does not reach a parent link.
    """
    edges = []
    for index, frame in enumerate(model.frames):
        if frame.type != pin.FrameType.BODY:
            continue
        joint = model.frames[frame.parentFrame]
        parent = joint.parentFrame
        if joint.name == 'root_joint' or (joint.type == pin.FrameType.JOINT
                                          and model.frames[parent].name == 'universe'):
            continue  # the root link
        while model.frames[parent].type not in (pin.FrameType.BODY,) and parent != 0:
            parent = model.frames[parent].parentFrame
        if model.frames[parent].type != pin.FrameType.BODY:
            raise BagError(f'link {frame.name!r} has no parent link in model {model.name!r}')
        edges.append(TfEdge(model.frames[parent].name, frame.name,
                            joint.type == pin.FrameType.FIXED_JOINT, parent, index))
    return tuple(edges)


def root_link(model: pin.Model) -> tuple[str, int]:
    """(name, frame index) of the link carried by the floating base."""
    for index, frame in enumerate(model.frames):
        if frame.type == pin.FrameType.BODY and model.frames[frame.parentFrame].name == (
                'root_joint'):
            return frame.name, index
    raise BagError(f'model {model.name!r} has no link under a root_joint (floating base)')


def _transform_message(store: Any, stamp_ns: int, parent: str, child: str,
                       placement: pin.SE3) -> Any:
    types = store.types
    x, y, z, w = pin.Quaternion(placement.rotation).coeffs()  # coeffs() is (x, y, z, w)
    return types['geometry_msgs/msg/TransformStamped'](
        header=types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=stamp_ns // NS_PER_S,
                                                       nanosec=stamp_ns % NS_PER_S),
            frame_id=parent),
        child_frame_id=child,
        transform=types['geometry_msgs/msg/Transform'](
            translation=types['geometry_msgs/msg/Vector3'](*map(float, placement.translation)),
            rotation=types['geometry_msgs/msg/Quaternion'](float(x), float(y), float(z),
                                                           float(w))))


def _tf_raw(store: Any, transforms: list) -> bytes:
    message = store.types['tf2_msgs/msg/TFMessage'](transforms=transforms)
    return bytes(store.serialize_cdr(message, 'tf2_msgs/msg/TFMessage'))


def published_configurations(bag: Bag, robot: Any) -> list[tuple[int, np.ndarray]]:
    """(stamp [ns], q) for every tick with a joint state and a base pose of the same stamp.

    Joints are matched by name (``robot.joint_names``); q is pinocchio's configuration.

    Raises:
        BagError: A joint state lacks one of the robot's joints.
    """
    poses = {}
    for message in bag.on('/base_pose'):
        pose = bag.decode(message)
        stamp = pose.header.stamp.sec * NS_PER_S + pose.header.stamp.nanosec
        p, o = pose.pose.position, pose.pose.orientation
        transform = np.eye(4)
        transform[:3, :3] = pin.Quaternion(o.w, o.x, o.y, o.z).normalized().toRotationMatrix()
        transform[:3, 3] = (p.x, p.y, p.z)
        poses[stamp] = transform
    out = []
    for message in bag.on('/joint_states'):
        state = bag.decode(message)
        stamp = state.header.stamp.sec * NS_PER_S + state.header.stamp.nanosec
        if stamp not in poses:
            continue
        by_name = dict(zip(state.name, state.position))
        missing = [name for name in robot.joint_names if name not in by_name]
        if missing:
            raise BagError(f'joint_states at {stamp} ns lacks the joints {missing} of '
                           f'{robot.model.name!r}: wrong --urdf?')
        joints = np.array([by_name[name] for name in robot.joint_names])
        out.append((stamp, robot.configuration_from_joints(poses[stamp], joints)))
    return out


def add_viewer_topics(bag_path: Path | str, robot: Any = None,
                      world_frame: Optional[str] = None,
                      urdf_text: Optional[str] = None) -> dict[str, int]:
    """Rewrite a bag with ``/tf``, ``/tf_static`` and ``/robot_description`` added.

    The bag is written to a sibling folder and swapped in; its other messages and custom data
    are kept byte for byte. Viewer topics already in the bag are replaced.

    Args:
        bag_path: The bag folder.
        robot: The :class:`~bcr_hop_planner.robot.model.RobotModel` that published the motion
            (default: the node's ``urdf_path`` parameter stored in the bag, else the shipped
            robot).
        world_frame: Parent frame of the base pose (default: the stored ``world_frame``
            parameter, else ``'world'``).
        urdf_text: The URDF for ``/robot_description`` (default: ``robot.urdf_xml``).

    Returns:
        Message counts of the added topics.

    Raises:
        BagError: No tick with both a joint state and a base pose, or no URDF text.
    """
    bag_path = Path(bag_path)
    bag = read_bag(bag_path)
    stored = flat_parameters(bag.custom_data.get(CUSTOM_PARAMETERS, '') or '{}')
    if robot is None:
        from bcr_hop_planner.robot.model import default_robot, load_robot
        urdf = str(stored.get('urdf_path', '') or '')
        robot = load_robot(urdf_path=urdf) if urdf else default_robot()
    if world_frame is None:
        world_frame = str(stored.get('world_frame', 'world') or 'world')
    urdf_text = urdf_text if urdf_text is not None else robot.urdf_xml
    if not urdf_text:
        raise BagError('no URDF text for /robot_description: pass urdf_text')
    configurations = published_configurations(bag, robot)
    if not configurations:
        raise BagError(f'{bag_path}: no tick with both /joint_states and /base_pose')
    store = _typestore()
    model, data = robot.model, robot.model.createData()
    edges = tf_edges(model)
    root_name, root_id = root_link(model)
    viewer = {spec.name for spec in VIEWER_TOPICS}
    specs = [spec for name, spec in bag.topics.items() if name not in viewer]
    added: list[BagMessage] = []
    for number, (stamp, q) in enumerate(configurations):
        pin.framesForwardKinematics(model, data, q)
        moving = [_transform_message(store, stamp, world_frame, root_name, data.oMf[root_id])]
        fixed = []
        for edge in edges:
            placement = data.oMf[edge.parent_frame_id].actInv(data.oMf[edge.child_frame_id])
            (fixed if edge.fixed else moving).append(
                _transform_message(store, stamp, edge.parent, edge.child, placement))
        if number == 0:
            added.append(BagMessage('/robot_description', 'std_msgs/msg/String', stamp, bytes(
                store.serialize_cdr(store.types['std_msgs/msg/String'](data=urdf_text),
                                    'std_msgs/msg/String'))))
            added.append(BagMessage('/tf_static', 'tf2_msgs/msg/TFMessage', stamp,
                                    _tf_raw(store, fixed)))
        added.append(BagMessage('/tf', 'tf2_msgs/msg/TFMessage', stamp, _tf_raw(store, moving)))
    messages = sorted([m for m in bag.messages if m.topic not in viewer] + added,
                      key=lambda m: m.log_time_ns)  # stable: same-time order is kept
    # Written next to the bag under the bag's own name (the MCAP file is named after its
    # folder), then swapped in.
    scratch = bag_path.with_name(bag_path.name + '.viewer-tmp')
    if scratch.exists():
        shutil.rmtree(scratch)
    scratch.mkdir()
    staging = scratch / bag_path.name
    with BagWriter(staging, [*specs, *VIEWER_TOPICS], bag.custom_data) as writer:
        for message in messages:
            writer.write(message.topic, message.log_time_ns, message.raw)
    shutil.rmtree(bag_path)
    staging.rename(bag_path)
    scratch.rmdir()
    return {spec.name: sum(1 for m in added if m.topic == spec.name) for spec in VIEWER_TOPICS}
