"""Bag IO: round trip through rosbags and the independent `mcap` reader, atomic writing, image
decoding."""

from __future__ import annotations

import math
import multiprocessing
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from pipeline.bags import cdr, mcapscan
from pipeline.bags.images import image_to_rgb, message_to_rgb, much_smaller, resize_to_model
from pipeline.bags.names import (
    HUMBLE,
    PARTIAL_SUFFIX,
    content_hash,
    find_bags,
    find_empty_folders,
    read_metadata,
)
from pipeline.bags.reader import read_bag
from pipeline.bags.writer import clean_partial_bags
from pipeline.runtime.errors import BagError
from testing.bags import SyntheticRun, robot_names, write_synthetic_bag

TOPICS, FRAMES = robot_names()


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = SyntheticRun(frames=12, mount_yaw=0.25)
    return write_synthetic_bag(tmp_path_factory.mktemp("bags"), "rec_0001", run,
                               metadata={"family": "dense", "seed": "7"})


def test_round_trip_through_rosbags(bag: Path) -> None:
    with AnyReader([bag]) as reader:
        topics = {topic: (info.msgtype, info.msgcount) for topic, info in reader.topics.items()}
        assert topics == {
            TOPICS.image: ("sensor_msgs/msg/Image", 12), TOPICS.scan: ("sensor_msgs/msg/LaserScan", 12),
            TOPICS.odom: ("nav_msgs/msg/Odometry", 23), TOPICS.ground_truth: ("nav_msgs/msg/Odometry", 23),
            TOPICS.tf_static: ("tf2_msgs/msg/TFMessage", 1),
        }
        image_conn = next(c for c in reader.connections if c.topic == TOPICS.image)
        _, stamp, raw = next(reader.messages([image_conn]))
        msg = reader.deserialize(raw, image_conn.msgtype)
        assert (msg.encoding, msg.width, msg.height, msg.header.frame_id) == ("rgb8", 80, 64, FRAMES.camera)
        assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert read_metadata(bag) == {"family": "dense", "seed": "7"}

    contents = read_bag(bag, TOPICS, FRAMES, image_size=(80, 64))
    assert contents.camera is not None and contents.camera.images.shape == (12, 64, 80, 3)
    assert contents.scans.ranges.shape == (12, 666) and contents.scans.frame_id == FRAMES.laser
    np.testing.assert_allclose(contents.odometry.pose[:, 0], 0.025 * np.arange(23), atol=1e-9)
    assert contents.laser_mount_yaw == pytest.approx(0.25)
    assert contents.metadata == {"family": "dense", "seed": "7"}


def test_bag_metadata_has_one_layout_on_every_install(bag: Path) -> None:
    """rosbags writes metadata.yaml (and its copy inside the MCAP file) with ruamel's C emitter when
    ruamel.yaml.clib is installed and with the pure one otherwise, which folds long values onto a second
    line: the same bag would hash differently by install. The project requires the C one (and it is
    15 ms a bag faster); a folded type hash would mean the pure emitter wrote it."""
    lines = (bag / "metadata.yaml").read_text().splitlines()
    hashes = [line for line in lines if "type_description_hash:" in line]
    assert len(hashes) == 5 and all("RIHS01_" in line for line in hashes)


def test_round_trip_through_the_independent_mcap_reader(bag: Path) -> None:
    storage = next(bag.glob("*.mcap"))
    with storage.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    channels = {c.topic: (summary.schemas[c.schema_id].name, summary.statistics.channel_message_counts[c.id])
                for c in summary.channels.values()}
    assert channels[TOPICS.image] == ("sensor_msgs/msg/Image", 12)
    assert channels[TOPICS.scan] == ("sensor_msgs/msg/LaserScan", 12)
    assert channels[TOPICS.odom] == ("nav_msgs/msg/Odometry", 23)
    assert channels[TOPICS.tf_static] == ("tf2_msgs/msg/TFMessage", 1)
    assert all(c.message_encoding == "cdr" for c in summary.channels.values())


def _header(frame_id: str) -> object:
    types = HUMBLE.types
    return types["std_msgs/msg/Header"](stamp=types["builtin_interfaces/msg/Time"](sec=12, nanosec=345),
                                        frame_id=frame_id)


# Frame ids of every length modulo 8 move the later fields across CDR alignment boundaries.
FRAME_IDS = ["", "o", "od", "odo", "odom", "base_lin", "base_link", "base_footprint_x"]


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_cdr_odometry_reader_equals_full_deserialization(frame_id: str) -> None:
    types = HUMBLE.types
    msg = types["nav_msgs/msg/Odometry"](
        header=_header(frame_id), child_frame_id=frame_id[::-1] + "x",
        pose=types["geometry_msgs/msg/PoseWithCovariance"](
            pose=types["geometry_msgs/msg/Pose"](
                position=types["geometry_msgs/msg/Point"](x=1.5, y=-2.25, z=0.1),
                orientation=types["geometry_msgs/msg/Quaternion"](x=0.1, y=0.2, z=0.3, w=0.9)),
            covariance=np.arange(36, dtype=np.float64)),
        twist=types["geometry_msgs/msg/TwistWithCovariance"](
            twist=types["geometry_msgs/msg/Twist"](linear=types["geometry_msgs/msg/Vector3"](x=1, y=0, z=0),
                                                   angular=types["geometry_msgs/msg/Vector3"](x=0, y=0, z=1)),
            covariance=np.zeros(36)),
    )
    raw = bytes(HUMBLE.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
    assert cdr.odometry_pose(raw) == pytest.approx((12 + 345e-9, 1.5, -2.25, 0.1, 0.2, 0.3, 0.9))


@pytest.mark.parametrize("frame_id", FRAME_IDS)
def test_cdr_scan_reader_equals_full_deserialization(frame_id: str) -> None:
    ranges = np.array([0.5, np.inf, np.nan, 3.25], dtype=np.float32)
    msg = HUMBLE.types["sensor_msgs/msg/LaserScan"](
        header=_header(frame_id), angle_min=-1.5, angle_max=1.5, angle_increment=1.0, time_increment=0.0,
        scan_time=0.1, range_min=0.05, range_max=10.0, ranges=ranges, intensities=np.ones(4, np.float32))
    fields = cdr.laser_scan(bytes(HUMBLE.serialize_cdr(msg, "sensor_msgs/msg/LaserScan")))
    assert fields[:6] == pytest.approx((12 + 345e-9, frame_id, -1.5, 1.0, 0.05, 10.0))
    np.testing.assert_array_equal(fields.ranges, ranges)


@pytest.mark.parametrize(("frame_id", "encoding"), [(f, e) for f in FRAME_IDS for e in ("rgb8", "mono8")])
def test_cdr_image_reader_equals_full_deserialization(frame_id: str, encoding: str) -> None:
    data = np.arange(2 * 3 * 3, dtype=np.uint8)
    msg = HUMBLE.types["sensor_msgs/msg/Image"](header=_header(frame_id), height=2, width=3,
                                                encoding=encoding, is_bigendian=0, step=9, data=data)
    fields = cdr.image(bytes(HUMBLE.serialize_cdr(msg, "sensor_msgs/msg/Image")))
    assert fields[:5] == pytest.approx((12 + 345e-9, 2, 3, encoding, 9))
    np.testing.assert_array_equal(fields.data, data)


def test_mcap_walk_yields_the_messages_rosbags_reads(bag: Path) -> None:
    scanned = mcapscan.scan(next(bag.glob("*.mcap")).read_bytes())
    with AnyReader([bag]) as reader:
        for connection in reader.connections:
            expected = [bytes(raw) for _, _, raw in reader.messages([connection])]
            assert [bytes(raw) for raw in scanned.messages[connection.topic]] == expected
            assert scanned.schemas[connection.topic].name == connection.msgtype


def test_bags_the_mcap_walk_leaves_alone_are_read_by_rosbags(tmp_path: Path, bag: Path) -> None:
    copy = tmp_path / "zstd_chunks"
    writer = Writer(copy, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with AnyReader([bag]) as reader, writer:
        connections = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=HUMBLE)
                       for c in reader.connections}
        for connection, stamp, raw in reader.messages():
            writer.write(connections[connection.id], stamp, raw)
    with pytest.raises(mcapscan.Unsupported, match="zstd"):
        mcapscan.scan(next(copy.glob("*.mcap")).read_bytes())
    original = read_bag(bag, TOPICS, FRAMES, image_size=(80, 64))
    fallback = read_bag(copy, TOPICS, FRAMES, image_size=(80, 64))
    assert original.camera is not None and fallback.camera is not None
    np.testing.assert_array_equal(fallback.camera.images, original.camera.images)
    np.testing.assert_array_equal(fallback.scans.ranges, original.scans.ranges)
    np.testing.assert_array_equal(fallback.odometry.pose, original.odometry.pose)
    assert fallback.laser_mount_yaw == pytest.approx(original.laser_mount_yaw)


def test_write_refuses_to_overwrite(bag: Path) -> None:
    with pytest.raises(BagError, match="exists already"):
        write_synthetic_bag(bag.parent, bag.name)


def _write_long_bag(directory: str) -> None:
    write_synthetic_bag(Path(directory), "killed", SyntheticRun(frames=4000, beams=1000))


def test_a_writer_killed_mid_write_leaves_nothing_a_reader_accepts(tmp_path: Path) -> None:
    process = multiprocessing.get_context("spawn").Process(target=_write_long_bag, args=(str(tmp_path),))
    process.start()
    staging = tmp_path / f".killed{PARTIAL_SUFFIX}"
    deadline = time.monotonic() + 30
    while not any(staging.glob("killed/*.mcap")) and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)
    process.kill()
    process.join()
    assert process.exitcode != 0, "the writer finished before it was killed; make the bag longer"
    assert staging.exists() and not (tmp_path / "killed").exists()
    assert find_bags(tmp_path) == []
    with pytest.raises(BagError, match="partial bag"):
        read_bag(staging / "killed", TOPICS, FRAMES, image_size=None)
    assert clean_partial_bags(tmp_path) == [staging]
    assert list(tmp_path.iterdir()) == []


def test_find_bags_lists_ros1_ros2_and_unfinished_folders(tmp_path: Path, bag: Path) -> None:
    (tmp_path / "a.bag").write_bytes(b"x")
    (tmp_path / "notes.txt").write_text("not a bag")
    (tmp_path / "nested" / "unfinished").mkdir(parents=True)
    (tmp_path / "nested" / "unfinished" / "unfinished.mcap").write_bytes(b"")
    (tmp_path / ".x.partial").mkdir()
    assert find_bags(tmp_path) == [tmp_path / "a.bag", tmp_path / "nested" / "unfinished"]
    assert find_bags(bag.parent) == [bag]


def _message(**fields: object) -> object:
    return type("Msg", (), fields)()


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8", "mono8"])
def test_every_raw_encoding_decodes_to_rgb(encoding: str) -> None:
    rgb = np.zeros((4, 6, 3), dtype=np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 50
    if encoding == "mono8":
        rgb[...] = 77
    data = {
        "rgb8": rgb, "bgr8": rgb[..., ::-1], "rgba8": np.dstack([rgb, np.full((4, 6), 255, np.uint8)]),
        "bgra8": np.dstack([rgb[..., ::-1], np.full((4, 6), 255, np.uint8)]), "mono8": rgb[..., :1],
    }[encoding]
    channels = data.shape[2]
    padded = np.zeros((4, 6 * channels + 2), dtype=np.uint8)  # rows padded by 2 bytes (step > width)
    padded[:, :6 * channels] = np.ascontiguousarray(data).reshape(4, -1)
    decoded = image_to_rgb(4, 6, encoding, 6 * channels + 2, padded.reshape(-1))
    np.testing.assert_array_equal(decoded, rgb)


@pytest.mark.parametrize("extension", [".png", ".jpg"])
def test_compressed_images_decode_to_rgb(extension: str) -> None:
    rgb = np.zeros((16, 16, 3), dtype=np.uint8)
    rgb[..., 0] = 220  # red in RGB
    ok, encoded = cv2.imencode(extension, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    decoded = message_to_rgb(_message(data=encoded.reshape(-1), format=extension[1:]),
                             "sensor_msgs/msg/CompressedImage")
    np.testing.assert_allclose(decoded.astype(int), rgb.astype(int), atol=3)


def test_unsupported_encoding_and_garbage_say_why() -> None:
    with pytest.raises(ValueError, match="'yuv422' not supported"):
        image_to_rgb(2, 2, "yuv422", 4, np.zeros(8, np.uint8))
    with pytest.raises(ValueError, match="neither a decodable jpeg nor png"):
        message_to_rgb(_message(data=np.zeros(10, np.uint8)), "sensor_msgs/msg/CompressedImage")


def test_resize_to_model_averages_pixels() -> None:
    checker = np.indices((64, 80)).sum(axis=0) % 2 * 255
    rgb = np.repeat(checker[..., None], 3, axis=2).astype(np.uint8)
    small = resize_to_model(rgb, 40, 32)
    assert small.shape == (32, 40, 3)
    assert np.all(np.abs(small.astype(int) - 128) <= 1)  # INTER_AREA: mean of each 2x2 block
    assert resize_to_model(rgb, 80, 64) is rgb
    assert math.isclose(float(small.mean()), 127.5, abs_tol=1)


def test_a_bag_hashes_the_same_in_any_packaging(tmp_path: Path, bag: Path,
                                                make_bag: Callable[..., Path]) -> None:
    loose = tmp_path / "loose.mcap"
    shutil.copy(next(bag.glob("*.mcap")), loose)
    renamed = tmp_path / "renamed"
    shutil.copytree(bag, renamed)
    metadata = renamed / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace("dense", "sparse"))  # relabelled: not the messages
    other = make_bag("other", frames=12, mount_yaw=0.3)
    digests = {path.name: content_hash(path) for path in (bag, loose, renamed, other)}
    assert digests[bag.name] == digests["loose.mcap"] == digests["renamed"]
    assert digests["other"] != digests[bag.name]


def test_a_bag_folder_without_storage_file_is_an_empty_bag(tmp_path: Path, bag: Path) -> None:
    (tmp_path / "metadata_only").mkdir()
    shutil.copy(bag / "metadata.yaml", tmp_path / "metadata_only")
    with pytest.raises(BagError, match="empty bag: no storage file"):
        content_hash(tmp_path / "metadata_only")


def test_folders_without_any_bag_are_found_outermost_first(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "deep" / "deeper").mkdir(parents=True)
    (tmp_path / "text_only").mkdir()
    (tmp_path / "text_only" / "notes.txt").write_text("no bag")
    (tmp_path / "holds_a_bag" / "nothing").mkdir(parents=True)
    (tmp_path / "holds_a_bag" / "a.bag").write_bytes(b"x")
    (tmp_path / ".hidden").mkdir()
    assert find_empty_folders(tmp_path) == [
        tmp_path / "deep", tmp_path / "empty", tmp_path / "holds_a_bag" / "nothing", tmp_path / "text_only"]
    assert find_bags(tmp_path) == [tmp_path / "holds_a_bag" / "a.bag"]


def test_the_recorded_image_size_is_kept_beside_the_resized_frames(make_bag: Callable[..., Path]) -> None:
    small = make_bag("small", frames=3, image_size=(8, 4))
    contents = read_bag(small, TOPICS, FRAMES, image_size=(80, 64))
    assert contents.camera is not None
    assert contents.camera.images.shape == (3, 64, 80, 3)
    assert contents.camera.recorded_size == (8, 4)
    assert much_smaller((8, 4), (80, 64)) and much_smaller((80, 20), (80, 64))
    assert not much_smaller((40, 32), (80, 64)) and not much_smaller((160, 128), (80, 64))
