"""Direct readers for the fields extraction needs from the three high-rate ROS 2 messages in
little-endian CDR (odometry, laser scans, raw images), without building the message objects.

Building them costs more than everything else extraction does with a frame (a full Odometry carries
two 36-value covariances and a twist). Only for messages whose definitions are Humble's (checked by
the bag reader); tests compare every field with rosbags' deserializer. CDR aligns each primitive to
its size, counted from the end of the 4-byte encapsulation header.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

_HEADER = struct.Struct("<iII")  # header.stamp.sec, .nanosec, length of header.frame_id
_UINT32 = struct.Struct("<I")
_POSE = struct.Struct("<7d")  # position x y z, orientation x y z w
# angle_min, angle_max, angle_increment, time_increment, scan_time, range_min, range_max
_SCAN = struct.Struct("<7f")
_IMAGE_SIZE = struct.Struct("<II")  # height, width


class ScanFields(NamedTuple):
    stamp: float
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray


class ImageFields(NamedTuple):
    """The attributes `pipeline.bags.images.message_to_rgb` reads from a sensor_msgs/Image."""

    stamp: float
    height: int
    width: int
    encoding: str
    step: int
    data: np.ndarray


def is_little_endian(data: bytes | memoryview) -> bool:
    return data[1] == 1  # encapsulation kind CDR_LE


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - 4) % size)


def _header(data: bytes | memoryview) -> tuple[float, str, int]:
    """Stamp (s), frame id and the offset after std_msgs/Header."""
    sec, nanosec, length = _HEADER.unpack_from(data, 4)
    frame_id = bytes(data[16:16 + length - 1]).decode()  # the length counts the terminating NUL
    return sec + 1e-9 * nanosec, frame_id, 16 + length


def _string_end(data: bytes | memoryview, offset: int) -> int:
    offset = _align(offset, 4)
    return offset + 4 + _UINT32.unpack_from(data, offset)[0]


def odometry_pose(data: bytes | memoryview) -> tuple[float, float, float, float, float, float, float]:
    """(stamp, x, y, qx, qy, qz, qw) of a nav_msgs/Odometry."""
    stamp, _, offset = _header(data)
    offset = _align(_string_end(data, offset), 8)  # after child_frame_id
    x, y, _, qx, qy, qz, qw = _POSE.unpack_from(data, offset)
    return (stamp, x, y, qx, qy, qz, qw)


def laser_scan(data: bytes | memoryview) -> ScanFields:
    """The geometry and ranges of a sensor_msgs/LaserScan (ranges: a float32 view of `data`)."""
    stamp, frame_id, offset = _header(data)
    offset = _align(offset, 4)
    angle_min, _, increment, _, _, range_min, range_max = _SCAN.unpack_from(data, offset)
    offset += _SCAN.size
    (count,) = _UINT32.unpack_from(data, offset)
    ranges = np.frombuffer(data, dtype="<f4", count=count, offset=offset + 4)
    return ScanFields(stamp, frame_id, angle_min, increment, range_min, range_max, ranges)


def image(data: bytes | memoryview) -> ImageFields:
    """Size, encoding and pixel bytes (a uint8 view of `data`) of a sensor_msgs/Image."""
    stamp, _, offset = _header(data)
    offset = _align(offset, 4)
    height, width = _IMAGE_SIZE.unpack_from(data, offset)
    offset += _IMAGE_SIZE.size
    (length,) = _UINT32.unpack_from(data, offset)
    encoding = bytes(data[offset + 4:offset + 4 + length - 1]).decode()
    offset = _align(offset + 4 + length + 1, 4)  # + is_bigendian (uint8)
    (step,) = _UINT32.unpack_from(data, offset)
    (count,) = _UINT32.unpack_from(data, offset + 4)
    pixels = np.frombuffer(data, dtype=np.uint8, count=count, offset=offset + 8)
    return ImageFields(stamp, height, width, encoding, step, pixels)
