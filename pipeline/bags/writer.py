"""Writing one recording as a ROS 2 MCAP bag, atomically: under `.<name>.partial/`, renamed to `<name>`
only once complete, so a crashed or killed writer never leaves anything `find_bags` or `read_bag` accepts.
"""

from __future__ import annotations

import math
import shutil
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer

from pipeline.bags.names import (
    HUMBLE,
    IMAGE_TYPES,
    ODOMETRY_TYPE,
    PARTIAL_SUFFIX,
    SCAN_TYPE,
    TF_TYPE,
    FrameNames,
    TopicNames,
)
from pipeline.runtime.errors import BagError
from sim.types import CameraFrame, LaserScanData, OdometryData

if TYPE_CHECKING:  # rosbags declares its message protocol for type checkers only
    from rosbags.typesys.store import Msg


def write_bag(
    path: Path,
    *,
    camera: Sequence[CameraFrame],
    scans: Sequence[LaserScanData],
    odometry: Sequence[OdometryData],
    ground_truth: Sequence[OdometryData],
    topics: TopicNames,
    frames: FrameNames,
    metadata: Mapping[str, str],
    laser_mount_yaw: float = 0.0,
) -> None:
    """Write one recording as a ROS 2 MCAP bag folder at `path`, atomically.

    Camera frames become rgb8 `sensor_msgs/msg/Image`, odometry and ground truth
    `nav_msgs/msg/Odometry` (in `frames.odom` and `frames.world`), and `/tf_static` carries the
    laser mount (base -> laser, yaw `laser_mount_yaw`). `metadata` (world family, seed, ...) is
    stored as the bag's `custom_data`; `read_metadata` returns it.
    """
    with staged_bag(path) as writer:
        for key, value in metadata.items():
            writer.set_custom_data(str(key), str(value))
        _write_messages(writer, camera, scans, odometry, ground_truth, topics, frames, laser_mount_yaw)


@contextmanager
def staged_bag(path: Path, replace: bool = False) -> Iterator[Writer]:
    """`with staged_bag(path) as writer:` an open MCAP bag writer (rosbag2 version 9) under the staging
    folder, renamed to `path` when the block ends normally; nothing at `path` otherwise. An existing bag
    at `path` is a BagError unless `replace` (then it is swapped out only once the new one is complete).
    """
    path = Path(path)
    if path.exists() and not replace:
        raise BagError(path, "exists already; bags are never overwritten")
    staging = _staging_dir(path)
    shutil.rmtree(staging, ignore_errors=True)  # left by a writer that was killed
    staging.mkdir(parents=True)
    inner = staging / path.name  # the MCAP file inside takes this name, so it is final already
    try:
        with Writer(inner, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            yield writer
        if path.exists():
            old = staging / f"{path.name}.old"
            path.rename(old)
        inner.rename(path)
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def clean_partial_bags(directory: Path) -> list[Path]:
    """Remove the staging folders of writers that never finished; returns what was removed."""
    removed = sorted(Path(directory).glob(f".*{PARTIAL_SUFFIX}"))
    for partial in removed:
        shutil.rmtree(partial, ignore_errors=True)
    return removed


def _staging_dir(path: Path) -> Path:
    return path.parent / f".{path.name}{PARTIAL_SUFFIX}"


def _write_messages(
    writer: Writer,
    camera: Sequence[CameraFrame],
    scans: Sequence[LaserScanData],
    odometry: Sequence[OdometryData],
    ground_truth: Sequence[OdometryData],
    topics: TopicNames,
    frames: FrameNames,
    laser_mount_yaw: float,
) -> None:
    types = HUMBLE.types
    conn_tf = writer.add_connection(topics.tf_static, TF_TYPE, typestore=HUMBLE)
    conn_image = writer.add_connection(topics.image, IMAGE_TYPES[0], typestore=HUMBLE)
    conn_scan = writer.add_connection(topics.scan, SCAN_TYPE, typestore=HUMBLE)
    conn_odom = writer.add_connection(topics.odom, ODOMETRY_TYPE, typestore=HUMBLE)
    conn_truth = writer.add_connection(topics.ground_truth, ODOMETRY_TYPE, typestore=HUMBLE)
    first = min((m.stamp for series in (camera, scans, odometry) for m in series[:1]), default=0.0)

    mount = types["geometry_msgs/msg/TransformStamped"](
        header=header(first, frames.base),
        child_frame_id=frames.laser,
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            rotation=yaw_quaternion(laser_mount_yaw),
        ),
    )
    write_message(writer, conn_tf, first, types[TF_TYPE](transforms=[mount]))

    for frame in camera:
        write_message(writer, conn_image, frame.stamp, image_message(frame.stamp, frame.rgb, frames.camera))
    for scan in scans:
        write_message(writer, conn_scan, scan.stamp, scan_message(scan, frames.laser))
    for series, connection, parent in ((odometry, conn_odom, frames.odom),
                                       (ground_truth, conn_truth, frames.world)):
        for odom in series:
            write_message(writer, connection, odom.stamp, odometry_message(odom, parent, frames.base))


def image_message(stamp: float, rgb: np.ndarray, frame_id: str) -> Msg:
    """An rgb8 `sensor_msgs/msg/Image` of an (H, W, 3) uint8 array."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    height, width = rgb.shape[:2]
    return HUMBLE.types[IMAGE_TYPES[0]](header=header(stamp, frame_id), height=height, width=width,
                                        encoding="rgb8", is_bigendian=0, step=3 * width, data=rgb.reshape(-1))


def scan_message(scan: LaserScanData, frame_id: str) -> Msg:
    """A `sensor_msgs/msg/LaserScan` of one scan, without intensities."""
    ranges = np.asarray(scan.ranges, dtype=np.float32)
    return HUMBLE.types[SCAN_TYPE](
        header=header(scan.stamp, frame_id),
        angle_min=float(scan.angle_min),
        angle_max=float(scan.angle_min + (len(ranges) - 1) * scan.angle_increment),
        angle_increment=float(scan.angle_increment),
        time_increment=0.0, scan_time=0.0,
        range_min=float(scan.range_min), range_max=float(scan.range_max),
        ranges=ranges, intensities=np.zeros(0, dtype=np.float32),
    )


def write_message(writer: Writer, connection: Any, stamp: float, msg: Msg) -> None:
    """Serialize `msg` (CDR, Humble's definitions) onto `connection` at log time `stamp` (s)."""
    writer.write(connection, _nanoseconds(stamp), HUMBLE.serialize_cdr(msg, connection.msgtype))


def _nanoseconds(stamp: float) -> int:
    return round(stamp * 1e9)


def header(stamp: float, frame_id: str) -> Msg:
    """A `std_msgs/msg/Header` at `stamp` (s)."""
    ns = _nanoseconds(stamp)
    types = HUMBLE.types
    return types["std_msgs/msg/Header"](
        stamp=types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
        frame_id=frame_id,
    )


def yaw_quaternion(yaw: float) -> Msg:
    """The `geometry_msgs/msg/Quaternion` of a rotation by `yaw` about z."""
    quaternion = HUMBLE.types["geometry_msgs/msg/Quaternion"]
    return quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


_ZERO_COVARIANCE = np.zeros(36, dtype=np.float64)


def odometry_message(odom: OdometryData, parent: str, child: str) -> Msg:
    """A `nav_msgs/msg/Odometry` of `child` in `parent`, covariances zero."""
    types = HUMBLE.types
    vector = types["geometry_msgs/msg/Vector3"]
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(odom.pose.x), y=float(odom.pose.y), z=0.0),
        orientation=yaw_quaternion(float(odom.pose.yaw)),
    )
    twist = types["geometry_msgs/msg/Twist"](linear=vector(x=float(odom.linear), y=0.0, z=0.0),
                                             angular=vector(x=0.0, y=0.0, z=float(odom.angular)))
    return types[ODOMETRY_TYPE](
        header=header(odom.stamp, parent),
        child_frame_id=child,
        pose=types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=_ZERO_COVARIANCE),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=_ZERO_COVARIANCE),
    )
