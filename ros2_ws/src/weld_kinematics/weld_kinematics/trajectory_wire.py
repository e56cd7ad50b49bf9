"""A WeldTrajectory as serialised CDR bytes, built with numpy (no rclpy import).

A 300 mm seam sampled every 10 ms is ~4400 trajectory points. Building 4400
JointTrajectoryPoint objects in Python and letting rclpy convert them back to C costs tens of
milliseconds, a frame or more of the camera; encoding the same bytes with one numpy structured
array costs well under one. ``rclpy`` publishers accept serialised bytes
(``Publisher.publish(bytes)``), and every subscriber receives an ordinary WeldTrajectory:
test_trajectory_wire checks that rclpy deserialises these bytes into exactly the message built
field by field (trajectory_planner_node.plan_to_message).

The layout is XCDR1 little endian as ROS 2's Fast DDS type support writes it: a 4-byte
encapsulation header (0x00 0x01 0x00 0x00), then the fields in message order, each aligned to
its own size (at most 8) counted from the end of that header; a string is a uint32 length with
its NUL, the bytes and the NUL; a sequence is a uint32 count and its elements (an empty
sequence of doubles adds no alignment).
"""

from __future__ import annotations

import struct

import numpy as np

from weld_kinematics.trajectory_planner import WeldPlan

ENCAPSULATION_CDR_LE = b'\x00\x01\x00\x00'


class _Writer:
    """Appends CDR primitives to a buffer, aligned from the end of the encapsulation header."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION_CDR_LE)

    @property
    def offset(self) -> int:
        return len(self.buf) - 4

    def align(self, size: int) -> None:
        self.buf.extend(b'\x00' * (-self.offset % size))

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack('<I', value))

    def i32(self, value: int) -> None:
        self.align(4)
        self.buf.extend(struct.pack('<i', value))

    def f64(self, value: float) -> None:
        self.align(8)
        self.buf.extend(struct.pack('<d', value))

    def string(self, text: str) -> None:
        data = text.encode('utf-8')
        self.u32(len(data) + 1)
        self.buf.extend(data + b'\x00')

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        self.i32(sec)
        self.u32(nanosec)
        self.string(frame_id)


def _point_layout(phase: int) -> tuple[list[tuple[str, int, str]], int]:
    """Field offsets of one JointTrajectoryPoint (3 joints) starting at offset ≡ phase (mod 8).

    :return: ([(field, offset, numpy format)], size in bytes)
    """
    fields, pos = [], phase
    for name in ('positions', 'velocities', 'accelerations'):
        pos += -pos % 4
        fields.append((name + '_count', pos - phase, '<u4'))
        pos += 4
        pos += -pos % 8
        fields.append((name, pos - phase, '(3,)<f8'))
        pos += 24
    pos += -pos % 4
    fields.append(('effort_count', pos - phase, '<u4'))   # empty: no double alignment
    pos += 4
    fields.append(('sec', pos - phase, '<i4'))
    fields.append(('nanosec', pos + 4 - phase, '<u4'))
    pos += 8
    return fields, pos - phase


def _points_bytes(plan: WeldPlan, start_offset: int) -> bytes:
    """The trajectory points (after their count), the first starting at start_offset."""
    sec = np.floor(plan.time).astype(np.int64)
    nsec = np.round((plan.time - sec) * 1e9).astype(np.int64)
    carry = nsec >= 1_000_000_000
    sec, nsec = sec + carry, np.where(carry, nsec - 1_000_000_000, nsec)
    data = (plan.positions, plan.velocities, plan.accelerations)
    chunks, k, offset, count = [], 0, start_offset, len(plan.time)
    while k < count:
        fields, size = _point_layout(offset % 8)
        # Every point after one that starts at this phase starts at the same phase, unless the
        # size moves it: take as many points as keep the phase (all of them when size % 8 == 0).
        n = count - k if size % 8 == 0 else 1
        dtype = np.dtype({'names': [f[0] for f in fields], 'formats': [f[2] for f in fields],
                          'offsets': [f[1] for f in fields], 'itemsize': size})
        rec = np.zeros(n, dtype=dtype)
        for name, values in zip(('positions', 'velocities', 'accelerations'), data):
            rec[name + '_count'] = 3
            rec[name] = values[k:k + n]
        rec['sec'] = sec[k:k + n]
        rec['nanosec'] = nsec[k:k + n]
        chunks.append(rec.tobytes())
        k += n
        offset += n * size
    return b''.join(chunks)


def encode_weld_trajectory(plan: WeldPlan, joint_names: list[str], stamp_sec: int,
                           stamp_nanosec: int, frame_id: str = 'base_link',
                           run_id: str = '') -> bytes:
    """Serialised weld_msgs/WeldTrajectory of a plan, ready for Publisher.publish(bytes).

    header and trajectory.header carry the stamp [s, ns] and frame_id; run_id is the run of
    the stack the plan belongs to.
    """
    w = _Writer()
    w.header(stamp_sec, stamp_nanosec, frame_id)
    w.string(run_id)
    w.header(stamp_sec, stamp_nanosec, frame_id)          # trajectory.header
    w.u32(len(joint_names))
    for name in joint_names:
        w.string(name)
    w.u32(len(plan.time))
    w.buf.extend(_points_bytes(plan, w.offset))
    for value in (plan.arc_on_time, plan.weld_start_time, plan.weld_end_time,
                  plan.arc_off_time, plan.travel_speed, plan.requested_travel_speed,
                  plan.seam_length, plan.wire_feed_speed, plan.voltage):
        w.f64(value)
    w.string(plan.note)
    return bytes(w.buf)

