"""Pre-serialized messages: the per-tick outputs written straight into their CDR bytes.

Building a message object and serializing it costs 3-10x the DDS write at the control rate
(measured), so each per-tick output is laid out once and only its stamp and numbers are
written into the same buffer every tick. Each class is checked byte for byte against
``rclpy.serialization.serialize_message`` (test/test_ros_messages.py).
"""

from __future__ import annotations

import struct
from typing import Optional, Sequence

from builtin_interfaces.msg import Time
import numpy as np
from rclpy.serialization import serialize_message
from visualization_msgs.msg import MarkerArray

from bcr_hop_planner.exceptions import ConfigError

NS_PER_S = 1_000_000_000
MAX_STAMP_NS = 2**31 * NS_PER_S  # builtin_interfaces/Time.sec is an int32


# ---------------------------------------------------------------------------- raw (CDR) fast path
# rclpy spends most of a publish converting the Python message to C. The node publishes the
# same message shapes every tick, so it serializes them itself: a CDR template per shape, whose
# numbers are patched in place. tests/test_ros_messages.py checks every encoder byte for byte
# against rclpy.serialization.serialize_message.
_CDR_LE = b'\x00\x01\x00\x00'  # encapsulation header: plain CDR, little endian


class _CdrLayout:
    """Builds a CDR buffer and records where the variable numbers go."""

    def __init__(self) -> None:
        self.buffer = bytearray(_CDR_LE)

    def align(self, size: int) -> None:
        self.buffer += bytes((-(len(self.buffer) - 4)) % size)

    def uint32(self, value: int) -> None:
        self.align(4)
        self.buffer += struct.pack('<I', value)

    def string(self, text: str) -> None:
        data = text.encode('utf-8') + b'\x00'
        self.uint32(len(data))
        self.buffer += data

    def stamp(self) -> int:
        self.align(4)
        offset = len(self.buffer)
        self.buffer += bytes(8)
        return offset

    def doubles(self, count: int) -> int:
        if count:
            self.align(8)
        offset = len(self.buffer)
        self.buffer += bytes(8 * count)
        return offset


def stamp_values(stamp_ns: int) -> tuple[int, int]:
    stamp_ns = int(stamp_ns)
    if not 0 <= stamp_ns < MAX_STAMP_NS:
        raise ConfigError(f'stamp must be in [0, 2^31 s), got {stamp_ns=}')
    return stamp_ns // NS_PER_S, stamp_ns % NS_PER_S


class RawJointState:
    """CDR encoder of JointState for fixed joint names (see :func:`fill_joint_state`).

    Args:
        names: Joint names, in published order.
    """

    def __init__(self, names: Sequence[str]) -> None:
        layout = _CdrLayout()
        self._stamp = layout.stamp()
        layout.string('')
        layout.uint32(len(names))
        for name in names:
            layout.string(name)
        layout.uint32(len(names))
        self._position = layout.doubles(len(names))
        layout.uint32(len(names))
        self._velocity = layout.doubles(len(names))
        layout.uint32(0)  # effort: empty
        self.names = tuple(names)
        self._template = bytes(layout.buffer)
        self._format = f'<{len(names)}d'

    def encode(self, stamp_ns: int, positions: np.ndarray, velocities: np.ndarray) -> bytes:
        """Return the serialized JointState (positions [rad], velocities [rad/s])."""
        count = len(self.names)
        positions = np.ascontiguousarray(positions, dtype='<f8')
        velocities = np.ascontiguousarray(velocities, dtype='<f8')
        if positions.shape != (count,) or velocities.shape != (count,):
            raise ConfigError(f'joint_state needs {count} positions and velocities, got '
                              f'{positions.shape=} {velocities.shape=}')
        buffer = bytearray(self._template)
        struct.pack_into('<iI', buffer, self._stamp, *stamp_values(stamp_ns))
        buffer[self._position:self._position + 8 * count] = positions.tobytes()
        buffer[self._velocity:self._velocity + 8 * count] = velocities.tobytes()
        return bytes(buffer)


class RawPointStamped:
    """CDR encoder of PointStamped in a fixed frame (NaNs for an undefined point)."""

    def __init__(self, frame_id: str) -> None:
        layout = _CdrLayout()
        self._stamp = layout.stamp()
        layout.string(frame_id)
        self._point = layout.doubles(3)
        self._template = bytes(layout.buffer)

    def encode(self, stamp_ns: int, xyz: Optional[Sequence[float]]) -> bytes:
        """Return the serialized PointStamped [m]."""
        buffer = bytearray(self._template)
        struct.pack_into('<iI', buffer, self._stamp, *stamp_values(stamp_ns))
        nan = float('nan')
        x, y, z = (nan, nan, nan) if xyz is None else (float(v) for v in xyz[:3])
        struct.pack_into('<3d', buffer, self._point, x, y, z)
        return bytes(buffer)


class RawPoseStamped:
    """CDR encoder of PoseStamped in a fixed frame."""

    def __init__(self, frame_id: str) -> None:
        layout = _CdrLayout()
        self._stamp = layout.stamp()
        layout.string(frame_id)
        self._pose = layout.doubles(7)
        self._template = bytes(layout.buffer)

    def encode(self, stamp_ns: int, position: Sequence[float],
               quaternion_xyzw: Sequence[float]) -> bytes:
        """Return the serialized PoseStamped (position [m], quaternion x, y, z, w)."""
        buffer = bytearray(self._template)
        struct.pack_into('<iI', buffer, self._stamp, *stamp_values(stamp_ns))
        values = [float(v) for v in position[:3]] + [float(v) for v in quaternion_xyzw[:4]]
        struct.pack_into('<7d', buffer, self._pose, *values)
        return bytes(buffer)


class MarkerPairTemplate:
    """Serialized [zmp_now, com_now] MarkerArray with the stamps and positions patchable.

    Built from the real message by serializing it with sentinel values and locating them.
    """

    _SEC, _NSEC = 0x5A5A1234, 0x0A5A4321
    _DOUBLES = (-1.234567890123e-299, -2.345678901234e-299, -3.456789012345e-299,
                -4.567890123456e-299, -5.678901234567e-299, -6.789012345678e-299)

    def __init__(self, array_msg: MarkerArray) -> None:
        markers = array_msg.markers
        saved = [(m.header.stamp, m.pose.position.x, m.pose.position.y, m.pose.position.z)
                 for m in markers]
        sentinels = iter(self._DOUBLES)
        for marker in markers:
            marker.header.stamp = Time(sec=self._SEC, nanosec=self._NSEC)
            marker.pose.position.x = next(sentinels)
            marker.pose.position.y = next(sentinels)
            marker.pose.position.z = next(sentinels)
        try:
            data = serialize_message(array_msg)
        finally:
            for marker, (stamp, x, y, z) in zip(markers, saved):
                marker.header.stamp = stamp
                marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = x, y, z
        self._stamps = _find_all(data, struct.pack('<iI', self._SEC, self._NSEC), 2)
        self._positions = [_find_all(data, struct.pack('<d', value), 1)[0]
                           for value in self._DOUBLES[::3]]
        self._template = bytes(data)

    def encode(self, stamp_ns: int, com_in_world: Sequence[float],
               zmp_in_world: Sequence[float]) -> bytes:
        """Return the serialized pair with this stamp [ns], ZMP and COM positions [m]."""
        buffer = bytearray(self._template)
        sec, nanosec = stamp_values(stamp_ns)
        for offset in self._stamps:
            struct.pack_into('<iI', buffer, offset, sec, nanosec)
        zmp_offset, com_offset = self._positions
        struct.pack_into('<3d', buffer, zmp_offset, *(float(v) for v in zmp_in_world[:3]))
        struct.pack_into('<3d', buffer, com_offset, *(float(v) for v in com_in_world[:3]))
        return bytes(buffer)


def _find_all(data: bytes, pattern: bytes, expected: int) -> list[int]:
    offsets = []
    start = data.find(pattern)
    while start >= 0:
        offsets.append(start)
        start = data.find(pattern, start + 1)
    if len(offsets) != expected:
        raise ConfigError(f'CDR template: expected {expected} sentinel(s), found {len(offsets)}')
    return offsets
