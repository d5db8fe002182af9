"""URDF text edits and the robot's string parameters: joints locked at an angle, angles by name.

Pure functions of the URDF text (xml.etree) and of ``'joint: angle, ...'`` strings;
:mod:`bcr_hop_planner.robot.model` applies them before pinocchio parses the URDF.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from bcr_hop_planner.exceptions import ModelError

__all__ = ['lock_joints', 'parse_named_angles']


def _named_angles(what: str, pairs) -> tuple[tuple[str, float], ...]:
    """Validate ``((name, angle), ...)``: strings, finite angles, each name once."""
    try:
        out = tuple((str(name), float(angle)) for name, angle in pairs)
    except (TypeError, ValueError) as exn:
        raise ModelError(f'{what} must be (joint name, angle [rad]) pairs, got {pairs!r}') \
            from exn
    names = [name for name, _ in out]
    if len(set(names)) != len(names) or not all(names):
        raise ModelError(f'{what} must name each joint once, got {names}')
    if not all(math.isfinite(angle) for _, angle in out):
        raise ModelError(f'{what} angles must be finite, got {out!r}')
    return out


def parse_named_angles(text: str, what: str = 'angles') -> tuple[tuple[str, float], ...]:
    """Parse ``'joint: angle, joint: angle'`` [rad] (the node's string parameters).

    Raises:
        ModelError: An entry that is not ``name: number``, or a name given twice.
    """
    pairs = []
    for entry in (part.strip() for part in str(text).replace(';', ',').split(',')):
        if not entry:
            continue
        name, sep, value = entry.partition(':')
        try:
            if not sep:
                raise ValueError(entry)
            pairs.append((name.strip(), float(value)))
        except ValueError as exn:
            raise ModelError(f"{what}: each entry must be 'joint: angle' [rad], got "
                             f'{entry!r} in {text!r}') from exn
    return _named_angles(what, pairs)


def lock_joints(urdf_xml: str, locked: tuple[tuple[str, float], ...]) -> str:
    """Return the URDF text with each named joint made fixed at its angle.

    A revolute joint at angle a becomes a fixed joint whose origin is the old origin rotated
    by a about the joint axis (a prismatic joint: translated by a along it), so every link
    keeps the placement it had at that angle.

    Raises:
        ModelError: A name that is not a revolute, continuous or prismatic joint of the URDF.
    """
    if not locked:
        return urdf_xml
    import xml.etree.ElementTree as ElementTree
    root = ElementTree.fromstring(urdf_xml.encode('utf-8'))
    joints = {joint.get('name'): joint for joint in root.iter('joint')}
    movable = sorted(name for name, joint in joints.items()
                     if joint.get('type') in ('revolute', 'continuous', 'prismatic'))
    for name, angle in locked:
        joint = joints.get(name)
        if joint is None or joint.get('type') not in ('revolute', 'continuous', 'prismatic'):
            raise ModelError(f'locked joint {name!r} is not a movable joint of the URDF; '
                             f'movable joints: {movable}')
        origin = joint.find('origin')
        if origin is None:
            origin = ElementTree.SubElement(joint, 'origin')
        xyz = np.array([float(v) for v in origin.get('xyz', '0 0 0').split()])
        rpy = [float(v) for v in origin.get('rpy', '0 0 0').split()]
        axis_element = joint.find('axis')
        axis = np.array([1.0, 0.0, 0.0]) if axis_element is None else np.array(
            [float(v) for v in axis_element.get('xyz', '1 0 0').split()])
        axis = axis / np.linalg.norm(axis)
        rotation = pin.rpy.rpyToMatrix(*rpy)
        if joint.get('type') == 'prismatic':
            xyz = xyz + rotation @ (axis * angle)
        else:
            rotation = rotation @ pin.exp3(axis * angle)
        origin.set('xyz', ' '.join(repr(float(v)) for v in xyz))
        origin.set('rpy', ' '.join(repr(float(v)) for v in pin.rpy.matrixToRpy(rotation)))
        joint.set('type', 'fixed')
        for tag in ('axis', 'limit', 'dynamics', 'mimic', 'safety_controller', 'calibration'):
            for element in joint.findall(tag):
                joint.remove(element)
    return ElementTree.tostring(root, encoding='unicode')
