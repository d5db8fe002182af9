"""Viewer topics: the TF tree of a bag is complete and matches pinocchio's forward kinematics."""

from __future__ import annotations

from pathlib import Path
import shutil

import numpy as np
import pinocchio as pin
import pytest
import yaml

from bcr_hop_planner.bags.bag import read_bag
from bcr_hop_planner.bags.compare import compare_bags
from bcr_hop_planner.bags.viewer import add_viewer_topics
from bcr_hop_planner.robot.model import default_robot

GOLDEN = Path(__file__).resolve().parent / 'data' / 'golden' / 'demo_bag'
NS = 1_000_000_000


@pytest.fixture(scope='module')
def robot():
    return default_robot()


@pytest.fixture(scope='module')
def viewer_bag(tmp_path_factory, robot):
    path = tmp_path_factory.mktemp('viewer') / 'bag'
    shutil.copytree(GOLDEN, path)
    counts = add_viewer_topics(path, robot)
    return path, counts


def stamp(message) -> int:
    return message.header.stamp.sec * NS + message.header.stamp.nanosec


def se3(transform) -> pin.SE3:
    r, t = transform.rotation, transform.translation
    return pin.SE3(pin.Quaternion(r.w, r.x, r.y, r.z).toRotationMatrix(),
                   np.array([t.x, t.y, t.z]))


def links(robot) -> set[str]:
    return {frame.name for frame in robot.model.frames if frame.type == pin.FrameType.BODY}


def test_one_tf_per_published_tick_and_the_static_parts_once(viewer_bag):
    path, counts = viewer_bag
    bag = read_bag(path)
    assert counts == {'/tf': bag.count('/joint_states'), '/tf_static': 1,
                      '/robot_description': 1}
    assert bag.count('/tf') == bag.count('/base_pose') == bag.count('/joint_states') > 600
    metadata = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    durability = {topic['topic_metadata']['name']: topic['topic_metadata']['offered_qos_profiles']
                  for topic in metadata['topics_with_message_count']}
    assert 'transient_local' in str(durability['/tf_static'])
    assert 'transient_local' in str(durability['/robot_description'])
    assert 'transient_local' not in str(durability['/tf'])


def test_the_tree_has_every_link_once_and_is_rooted_at_the_world_frame(viewer_bag, robot):
    bag = read_bag(viewer_bag[0])
    edges = [(t.header.frame_id, t.child_frame_id)
             for message in (bag.decoded('/tf')[0], bag.decoded('/tf_static')[0])
             for t in message.transforms]
    children = [child for _, child in edges]
    assert sorted(children) == sorted(links(robot))  # each link exactly once
    parent_of = dict((child, parent) for parent, child in edges)
    for link in children:  # every chain ends at the world frame, without a cycle
        seen = set()
        while link in parent_of:
            assert link not in seen
            seen.add(link)
            link = parent_of[link]
        assert link == 'world'


def test_composed_transforms_equal_the_forward_kinematics_of_the_published_motion(viewer_bag,
                                                                                  robot):
    bag = read_bag(viewer_bag[0])
    static = {t.child_frame_id: (t.header.frame_id, se3(t.transform))
              for t in bag.decoded('/tf_static')[0].transforms}
    poses = {stamp(m): m.pose for m in bag.decoded('/base_pose')}
    states = {stamp(m): m for m in bag.decoded('/joint_states')}
    model, data = robot.model, robot.model.createData()
    tf_messages = bag.decoded('/tf')
    worst = 0.0
    for message in tf_messages[::50]:
        t = stamp(message.transforms[0])
        tree = dict(static)
        tree.update({x.child_frame_id: (x.header.frame_id, se3(x.transform))
                     for x in message.transforms})
        # the published configuration, rebuilt here from the two published topics
        pose, state = poses[t], states[t]
        base = np.eye(4)
        o = pose.orientation
        base[:3, :3] = pin.Quaternion(o.w, o.x, o.y, o.z).toRotationMatrix()
        base[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
        joints = dict(zip(state.name, state.position))
        q = robot.configuration_from_joints(base, np.array([joints[n]
                                                            for n in robot.joint_names]))
        pin.framesForwardKinematics(model, data, q)
        for index, frame in enumerate(model.frames):
            if frame.type != pin.FrameType.BODY:
                continue
            placement, link = pin.SE3.Identity(), frame.name
            while link != 'world':
                parent, local = tree[link]
                placement = local * placement
                link = parent
            worst = max(worst, float(np.abs(placement.homogeneous
                                            - data.oMf[index].homogeneous).max()))
    assert worst < 1e-9, worst


def test_the_robot_description_is_the_urdf_and_replay_ignores_the_viewer_topics(viewer_bag,
                                                                                robot):
    bag = read_bag(viewer_bag[0])
    assert bag.decoded('/robot_description')[0].data == robot.urdf_xml
    comparison = compare_bags(bag, bag)
    compared = {row.topic for row in comparison.topics}
    assert comparison.ok and '/joint_states' in compared
    assert not compared & {'/tf', '/tf_static', '/robot_description'}
    golden = read_bag(GOLDEN)  # everything else is kept byte for byte
    for topic in golden.topics:
        assert [m.raw for m in golden.on(topic)] == [m.raw for m in bag.on(topic)], topic


def test_adding_twice_replaces_the_viewer_topics(tmp_path, robot):
    path = tmp_path / 'bag'
    shutil.copytree(GOLDEN, path)
    first = add_viewer_topics(path, robot)
    assert add_viewer_topics(path, robot) == first
    assert read_bag(path).count('/tf_static') == 1


def test_the_rewritten_bag_keeps_its_file_name_and_leaves_no_scratch(tmp_path, robot):
    path = tmp_path / 'run_bag'
    shutil.copytree(GOLDEN, path)
    (path / 'bag.mcap').rename(path / 'run_bag.mcap')  # a bag folder named as rosbag2 does
    metadata = (path / 'metadata.yaml').read_text().replace('bag.mcap', 'run_bag.mcap')
    (path / 'metadata.yaml').write_text(metadata)
    add_viewer_topics(path, robot)
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'run_bag.mcap']
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run_bag']
    assert read_bag(path).count('/tf') > 0
