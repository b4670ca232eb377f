"""Reading ROS 1 and ROS 2 (sqlite3 or MCAP) bags into per-topic numpy series; the bags our writer made
take the fast path (`pipeline.bags.mcapscan` and `pipeline.bags.cdr`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer

from pipeline.bags import cdr, mcapscan
from pipeline.bags.images import message_to_rgb, resize_to_model
from pipeline.bags.names import (
    HUMBLE,
    IMAGE_TYPES,
    ODOMETRY_TYPE,
    ROS2_STORAGE_SUFFIXES,
    SCAN_TYPE,
    TF_TYPE,
    FrameNames,
    TopicNames,
    bag_information,
    is_partial,
)
from pipeline.runtime.errors import BagError, MessageTypeError, MissingTopicError
from sim.geometry import wrap_angle

RawMessages = list[tuple[str, bytes | memoryview]]  # (message type, serialized message) of one topic


@dataclass(frozen=True)
class ScanSeries:
    """Laser scans of one bag, sorted by stamp; ranges (n, beams) float32 as recorded."""

    stamps: np.ndarray
    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    frame_id: str

    def beam_angles(self, mount_yaw: float) -> np.ndarray:
        """Beam angles in the robot base frame, wrapped to [-pi, pi)."""
        return wrap_angle(self.angle_min + self.angle_increment * np.arange(self.ranges.shape[1]) + mount_yaw)


@dataclass(frozen=True)
class OdometrySeries:
    """Odometry of one bag, sorted by stamp; pose (n, 3) = x, y, yaw."""

    stamps: np.ndarray
    pose: np.ndarray


@dataclass(frozen=True)
class CameraSeries:
    """Camera frames of one bag, sorted by stamp; images (n, H, W, 3) RGB uint8 at model size."""

    stamps: np.ndarray
    images: np.ndarray
    recorded_size: tuple[int, int]  # width, height of the smallest frame as recorded, before resizing


@dataclass(frozen=True)
class BagContents:
    """What extraction needs from one bag."""

    path: Path
    scans: ScanSeries
    odometry: OdometrySeries
    camera: CameraSeries | None
    laser_mount_yaw: float | None  # from /tf_static; None when the bag has no transform chain
    metadata: dict[str, str]
    duplicates: dict[str, int]  # messages dropped per topic: same topic and stamp as another


def read_bag(
    path: Path,
    topics: TopicNames,
    frames: FrameNames,
    *,
    image_size: tuple[int, int] | None,
) -> BagContents:
    """Read scans, odometry, the laser mount and, when `image_size` (width, height) is given, the
    camera frames as RGB resized to that size. Duplicate messages (same topic and stamp) are dropped
    and counted.

    Raises BagError (partial, incomplete, unknown format, unreadable: anything the bag library
    raises is converted), MissingTopicError (naming the topics present) or MessageTypeError.
    """
    path = Path(path)
    with _OpenBag(path) as bag:
        present = bag.topics()
        _check_topics(path, present, topics, with_camera=image_size is not None)
        wanted = {topics.scan, topics.odom, topics.tf_static} | ({topics.image} if image_size else set())
        try:
            raw = bag.collect(wanted)
            scans, scan_dups = _scans(bag, raw[topics.scan])
            odometry, odom_dups = _odometry(bag, raw[topics.odom])
            duplicates = {topics.scan: scan_dups, topics.odom: odom_dups}
            camera = None
            if image_size is not None:
                camera, duplicates[topics.image] = _camera(bag, raw[topics.image], image_size)
            mount_yaw = None
            if present.get(topics.tf_static) == TF_TYPE:
                mount_yaw = _mount_yaw(bag, raw[topics.tf_static], frames.base, scans.frame_id)
        except ValueError as exc:  # undecodable images, inconsistent scans
            raise BagError(path, str(exc)) from exc
        except Exception as exc:  # rosbags raises bare AssertionError/KeyError/... on broken data
            raise BagError(path, f"cannot read messages ({_describe(exc)})") from exc
    custom = (bag.information or {}).get("custom_data") or {}
    return BagContents(path=path, scans=scans, odometry=odometry, camera=camera, laser_mount_yaw=mount_yaw,
                       metadata={str(k): str(v) for k, v in custom.items()}, duplicates=duplicates)


@cache
def _humble_definition(msgtype: str) -> str | None:
    return HUMBLE.generate_msgdef(msgtype, ros_version=2)[0] if msgtype in HUMBLE.types else None


class _OpenBag:
    """An open bag of any kind; every failure to open it is a BagError naming the file and reason.

    ROS 2 bags made of one MCAP file with uncompressed chunks whose embedded definitions are
    Humble's (ours) are walked once by `pipeline.bags.mcapscan` and decoded with the shared Humble
    typestore: AnyReader would parse metadata.yaml and every channel's QoS with a pure-Python YAML
    parser and generate new deserializers for every bag, ~100 ms a bag, where the messages of a
    60-frame recording take ~10 ms. Everything else goes through AnyReader (with Humble's types for
    bags without definitions).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.information: dict[str, Any] | None = None
        self._reader: AnyReader | None = None
        self._scan: mcapscan.McapScan | None = None

    def __enter__(self) -> _OpenBag:
        path = self.path
        if is_partial(path):
            raise BagError(path, "partial bag: its writer has not finished (or was killed)")
        if not path.exists():
            raise BagError(path, "not found")
        if path.is_dir() and not (path / "metadata.yaml").exists():
            raise BagError(path, "incomplete ROS 2 bag: no metadata.yaml (recording not finished?)")
        if path.is_file() and path.suffix not in (".bag", *ROS2_STORAGE_SUFFIXES):
            raise BagError(path, f"unknown bag format {path.suffix!r}")
        kind = "ROS 1" if path.suffix == ".bag" else "ROS 2"
        self.information = bag_information(path)
        try:
            storage_file = _single_mcap_file(path, self.information)
            if storage_file is None or not self._scan_humble(storage_file):
                self._reader = AnyReader([path], default_typestore=HUMBLE)
                self._reader.open()
        except Exception as exc:
            self._close()
            raise BagError(path, f"not a readable {kind} bag{_ros1_format(path)} ({_describe(exc)})") from exc
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._close()

    def _scan_humble(self, storage_file: Path) -> bool:
        try:
            scanned = mcapscan.scan(storage_file.read_bytes())
        except mcapscan.Unsupported:
            return False
        if all(s.encoding == "ros2msg" and _humble_definition(s.name) == s.definition
               for s in scanned.schemas.values()):
            self._scan = scanned
            return True
        return False

    def _close(self) -> None:
        reader, self._reader, self._scan = self._reader, None, None
        if reader is not None and reader.stack is not None:
            reader.close()

    def topics(self) -> dict[str, str]:
        """Topic -> message type."""
        if self._scan is not None:
            return {topic: schema.name for topic, schema in self._scan.schemas.items()}
        assert self._reader is not None
        return {c.topic: c.msgtype for c in self._reader.connections}

    def collect(self, topics: set[str]) -> dict[str, RawMessages]:
        """(msgtype, raw) of the topics' messages, in one pass over the file (a pass per topic would
        parse the whole file each time)."""
        collected: dict[str, RawMessages] = {topic: [] for topic in topics}
        if self._scan is not None:
            for topic in topics & self._scan.messages.keys():
                msgtype = self._scan.schemas[topic].name
                collected[topic] = [(msgtype, raw) for raw in self._scan.messages[topic]]
            return collected
        assert self._reader is not None
        connections = [c for c in self._reader.connections if c.topic in topics]
        for connection, _, raw in self._reader.messages(connections=connections):
            collected[connection.topic].append((connection.msgtype, raw))
        return collected

    @property
    def is_cdr(self) -> bool:
        """Messages are CDR with Humble's definitions, so `pipeline.bags.cdr` can read them in place."""
        return self._scan is not None

    def deserialize(self, raw: bytes | memoryview, msgtype: str) -> Any:
        if self._scan is not None:
            return HUMBLE.deserialize_cdr(bytes(raw), msgtype)
        assert self._reader is not None
        return self._reader.deserialize(bytes(raw), msgtype)


def _single_mcap_file(path: Path, information: dict[str, Any] | None) -> Path | None:
    """The storage file of a ROS 2 bag folder made of one uncompressed MCAP file, else None."""
    if information is None:
        return None
    files = information.get("relative_file_paths") or []
    if (information.get("storage_identifier") != "mcap" or len(files) != 1
            or information.get("compression_mode") or information.get("version", 0) > Writer.VERSION_LATEST):
        return None
    storage_file = path / Path(files[0]).name
    return storage_file if storage_file.suffix == ".mcap" and storage_file.is_file() else None


def _ros1_format(path: Path) -> str:
    """`: format V1.2, ...` for a ROS 1 file whose header names a format other than V2.0."""
    if path.suffix != ".bag":
        return ""
    with path.open("rb") as stream:
        magic = stream.read(16)
    if magic.startswith(b"#ROS") and not magic.startswith(b"#ROSBAG V2.0"):
        version = magic.split(b"\n")[0].decode("ascii", "replace")
        return f": format {version!r}, rosbags reads only '#ROSBAG V2.0'"
    return ""


def _describe(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text}" if text else f"{type(exc).__name__} raised by the bag reader"


def _check_topics(path: Path, present: dict[str, str], topics: TopicNames, with_camera: bool) -> None:
    wanted: list[tuple[str, tuple[str, ...]]] = [(topics.scan, (SCAN_TYPE,)), (topics.odom, (ODOMETRY_TYPE,))]
    if with_camera:
        wanted.insert(0, (topics.image, IMAGE_TYPES))
    for topic, types in wanted:
        if topic not in present:
            raise MissingTopicError(path, topic, list(present))
        if present[topic] not in types:
            raise MessageTypeError(path, f"topic carries {present[topic]}, expected {' or '.join(types)}",
                                   field=topic)


def _stamp(msg: Any) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _sorted_unique(stamps: np.ndarray) -> tuple[np.ndarray, int]:
    """Row order by stamp keeping the first message of each stamp, and how many were dropped."""
    _, first = np.unique(stamps, return_index=True)  # unique sorts by stamp
    return first, len(stamps) - len(first)


def _no_messages(raw: RawMessages, what: str) -> None:
    if not raw:
        raise ValueError(f"no {what} messages")


def _scans(bag: _OpenBag, raw: RawMessages) -> tuple[ScanSeries, int]:
    _no_messages(raw, "scan")
    fields = [_scan_fields(bag, msgtype, data) for msgtype, data in raw]
    beams = {len(f.ranges) for f in fields}
    if len(beams) != 1:
        raise ValueError(f"scans change their beam count ({sorted(beams)})")
    stamps = np.array([f.stamp for f in fields], dtype=np.float64)
    order, dropped = _sorted_unique(stamps)
    ranges = np.stack([f.ranges for f in fields]).astype(np.float32, copy=False)[order]
    first = fields[0]
    series = ScanSeries(stamps=stamps[order], ranges=ranges, angle_min=float(first.angle_min),
                        angle_increment=float(first.angle_increment), range_min=float(first.range_min),
                        range_max=float(first.range_max), frame_id=first.frame_id)
    return series, dropped


def _scan_fields(bag: _OpenBag, msgtype: str, data: bytes | memoryview) -> cdr.ScanFields:
    if bag.is_cdr and cdr.is_little_endian(data):
        return cdr.laser_scan(data)
    msg = bag.deserialize(data, msgtype)
    return cdr.ScanFields(_stamp(msg), str(msg.header.frame_id), msg.angle_min, msg.angle_increment,
                          msg.range_min, msg.range_max, msg.ranges)


def _odometry(bag: _OpenBag, raw: RawMessages) -> tuple[OdometrySeries, int]:
    _no_messages(raw, "odometry")
    rows = np.empty((len(raw), 7), dtype=np.float64)  # stamp, x, y, qx, qy, qz, qw
    for i, (msgtype, data) in enumerate(raw):
        if bag.is_cdr and cdr.is_little_endian(data):
            rows[i] = cdr.odometry_pose(data)
        else:
            msg = bag.deserialize(data, msgtype)
            position, q = msg.pose.pose.position, msg.pose.pose.orientation
            rows[i] = (_stamp(msg), position.x, position.y, q.x, q.y, q.z, q.w)
    order, dropped = _sorted_unique(rows[:, 0])
    rows = rows[order]
    yaw = quaternion_yaw(rows[:, 3], rows[:, 4], rows[:, 5], rows[:, 6])
    return OdometrySeries(stamps=rows[:, 0], pose=np.column_stack([rows[:, 1], rows[:, 2], yaw])), dropped


def _camera(bag: _OpenBag, raw: RawMessages, image_size: tuple[int, int]
            ) -> tuple[CameraSeries, int]:
    _no_messages(raw, "camera")
    width, height = image_size
    images = np.empty((len(raw), height, width, 3), dtype=np.uint8)
    stamps = np.empty(len(raw), dtype=np.float64)
    smallest = [math.inf, math.inf]
    for i, (msgtype, data) in enumerate(raw):
        if bag.is_cdr and msgtype == IMAGE_TYPES[0] and cdr.is_little_endian(data):
            msg = cdr.image(data)
            stamps[i] = msg.stamp
        else:
            msg = bag.deserialize(data, msgtype)
            stamps[i] = _stamp(msg)
        rgb = message_to_rgb(msg, msgtype)
        smallest = [min(smallest[0], rgb.shape[1]), min(smallest[1], rgb.shape[0])]
        images[i] = resize_to_model(rgb, width, height)
    order, dropped = _sorted_unique(stamps)
    recorded = (int(smallest[0]), int(smallest[1]))
    return CameraSeries(stamps=stamps[order], images=images[order], recorded_size=recorded), dropped


def quaternion_yaw(x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Yaw (rad, about z) of (x, y, z, w) quaternions, elementwise: the heading of a planar pose."""
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y ** 2 + z ** 2))


def _mount_yaw(bag: _OpenBag, raw: RawMessages, base: str, laser: str) -> float | None:
    """Yaw of the laser frame in the base frame, composed along the /tf_static chain; None when
    the chain does not reach the base frame."""
    parent_of: dict[str, tuple[str, np.ndarray]] = {}
    for msgtype, data in raw:
        for transform in bag.deserialize(data, msgtype).transforms:
            q = transform.transform.rotation
            parent_of[str(transform.child_frame_id)] = (str(transform.header.frame_id),
                                                        np.array([q.w, q.x, q.y, q.z]))
    rotation = np.array([1.0, 0.0, 0.0, 0.0])
    frame = laser
    while frame != base:
        if frame not in parent_of:
            return None
        frame, q = parent_of.pop(frame)  # pop: a cycle in a broken tree ends the walk
        rotation = _quaternion_product(q, rotation)
    return float(quaternion_yaw(rotation[1], rotation[2], rotation[3], rotation[0]))


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b for (w, x, y, z) quaternions: rotation b, then a (parent from child)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ])
