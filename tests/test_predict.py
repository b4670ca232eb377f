"""`python -m pipeline.predict`: a fixture bag (ROS 2 MCAP), the same bag as ROS 1 and the real TurtleBot 4
bag (no camera) through the command; the outputs open with the independent `mcap` reader and with rosbags,
every topic carries its declared type, every header's frame is in the transform tree, and the grid topics
hold the model's predictions of the camera frames."""

from __future__ import annotations

import math
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from mcap.reader import make_reader
from rosbags.convert import convert
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pipeline import predict
from pipeline.bags.names import TopicNames
from pipeline.bags.prediction import (
    GRID_TOPIC,
    HEATMAP_TOPIC,
    MARKERS_TOPIC,
    TF_TOPIC,
    camera_optical_quaternion,
    floor_points,
    heatmap_overlay,
    pixel_cells,
    topic_types,
)
from pipeline.learning.model_io import MODEL_FILE, TrainedModel, load_model, save_model
from pipeline.learning.models import build_model
from sim.grid import LabelGrid
from sim.params import CameraParams
from testing.bags import robot_names

ROOT = Path(__file__).resolve().parents[1]
TURTLEBOT = ROOT.parent / "shared" / "real-bags" / "turtlebot4_scan_odom"
GRID = LabelGrid.from_settings(3.0, 16, "linear", math.radians(58.0), 5, 1.0)
FRAMES = 12  # camera frames of the fixture bags (odometry at twice the rate)


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small untrained LeNet at the camera's size, written by the real model writer."""
    torch.manual_seed(0)
    cfg = {"name": "lenet", "conv_channels": [4, 8], "kernel_size": 3, "dense_units": [16], "dropout": 0.0}
    net = build_model(cfg, 16, 5, (64, 80), [120.0] * 3, [60.0] * 3)
    folder = tmp_path_factory.mktemp("model")
    save_model(folder / MODEL_FILE, TrainedModel(net=net.eval(), model_config=cfg, image_size=(64, 80),
                                                 mean=[120.0] * 3, std=[60.0] * 3, distances=GRID.distances,
                                                 range_edges=GRID.range_edges))
    return folder


def read_output(bag: Path, topics: TopicNames) -> dict[str, list[Any]]:
    """Every message of an output bag by topic, checked: the mcap reader's schemas and counts agree with
    rosbags', each topic has its declared type, each header's frame_id is in /tf or the static tree."""
    declared = topic_types(topics)
    (mcap_file,) = bag.glob("*.mcap")
    with mcap_file.open("rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None and summary.statistics is not None
    mcap_counts = {channel.topic: summary.statistics.channel_message_counts[channel.id]
                   for channel in summary.channels.values()}
    for channel in summary.channels.values():
        assert summary.schemas[channel.schema_id].name == declared[channel.topic], channel.topic
        assert channel.message_encoding == "cdr"
    messages: dict[str, list[Any]] = {}
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            assert connection.msgtype == declared[connection.topic]
            messages.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    assert {topic: len(items) for topic, items in messages.items()} == mcap_counts
    tree = {name for topic in (TF_TOPIC, topics.tf_static) for msg in messages.get(topic, [])
            for t in msg.transforms for name in (t.header.frame_id, t.child_frame_id)}
    for topic, items in messages.items():
        for msg in items:
            parts = [msg] + (list(msg.markers) if hasattr(msg, "markers") else [])
            for part in parts:
                if hasattr(part, "header"):
                    assert part.header.frame_id in tree, (topic, part.header.frame_id, tree)
    return messages


def run_predict(args: list[str]) -> None:
    predict.main([str(a) for a in args])


def test_a_fixture_bag_gives_camera_scan_odometry_and_the_models_grid(
        make_bag: Callable[..., Path], model_dir: Path, tmp_path: Path) -> None:
    bag = make_bag("run0", frames=FRAMES)
    out = tmp_path / "out" / "run0"
    run_predict([bag, "--out", out, f"paths.model={model_dir}"])
    topics, frames = robot_names("tiago")
    messages = read_output(out, topics)
    counts = Counter({topic: len(items) for topic, items in messages.items()})
    odometry = 2 * (FRAMES - 1) + 1
    assert counts == {topics.image: FRAMES, HEATMAP_TOPIC: FRAMES, GRID_TOPIC: FRAMES, MARKERS_TOPIC: FRAMES,
                      topics.scan: FRAMES, topics.odom: odometry, TF_TOPIC: odometry, topics.tf_static: 1}
    # The grid is the model's prediction of the camera frame written beside it.
    camera = np.stack([m.data.reshape(m.height, m.width, 3) for m in messages[topics.image]])
    model = load_model(model_dir / MODEL_FILE)
    expected = predict.predict_frames(model, camera)
    grids = np.stack([np.asarray(m.data).reshape(16, 5) for m in messages[GRID_TOPIC]])
    np.testing.assert_allclose(grids, expected, atol=1e-6)
    layout = messages[GRID_TOPIC][0].layout
    assert [(d.label, d.size, d.stride) for d in layout.dim] == [("distance", 16, 80), ("range", 5, 5)]
    # The heatmap is the camera frame with its floor overlaid: the same size, unchanged above the floor.
    heat = messages[HEATMAP_TOPIC][0]
    assert (heat.width, heat.height, heat.encoding) == (80, 64, "rgb8")
    assert heat.header.frame_id == messages[topics.image][0].header.frame_id == frames.camera
    heat_rgb = heat.data.reshape(64, 80, 3)
    assert np.array_equal(heat_rgb[:2], camera[0][:2])  # the top rows see beyond the last tip
    assert not np.array_equal(heat_rgb[40:50], camera[0][40:50])  # the floor ahead, 1-2 m
    # Markers: one square per cell on the floor of the base frame, coloured by probability.
    (marker,) = messages[MARKERS_TOPIC][0].markers
    assert marker.header.frame_id == frames.base and len(marker.points) == len(marker.colors) == 80
    order = np.argsort(grids[0].ravel())
    brightness = np.array([c.r + c.g + c.b for c in marker.colors])
    assert brightness[order[-1]] >= brightness[order[0]]
    # Written again over its own output: replaced; over anything else: refused.
    run_predict([bag, "--out", out, f"paths.model={model_dir}"])
    foreign = make_bag("foreign", folder="other")
    with pytest.raises(SystemExit) as exit_info:
        run_predict([bag, "--out", foreign, f"paths.model={model_dir}"])
    assert exit_info.value.code == 1


def test_a_ros1_bag_gives_the_same_predictions(make_bag: Callable[..., Path], model_dir: Path,
                                               tmp_path: Path) -> None:
    bag = make_bag("run0", frames=FRAMES)
    ros1 = tmp_path / "run0.bag"
    convert([bag], ros1, dst_storage="sqlite3", dst_version=None, compress=None, compress_mode="file",
            default_typestore=None, typestore=get_typestore(Stores.ROS1_NOETIC), exclude_topics=(),
            include_topics=(), exclude_msgtypes=(), include_msgtypes=())
    for source, name in ((bag, "ros2"), (ros1, "ros1")):
        run_predict([source, "--out", tmp_path / name, f"paths.model={model_dir}"])
    topics, _ = robot_names("tiago")
    ros2_messages = read_output(tmp_path / "ros2", topics)
    ros1_messages = read_output(tmp_path / "ros1", topics)
    assert {t: len(m) for t, m in ros1_messages.items()} == {t: len(m) for t, m in ros2_messages.items()}
    for a, b in zip(ros1_messages[GRID_TOPIC], ros2_messages[GRID_TOPIC], strict=True):
        np.testing.assert_array_equal(a.data, b.data)


@pytest.mark.skipif(not TURTLEBOT.is_dir(), reason=f"real bags not found at {TURTLEBOT} (shared folder "
                    "absent)")
def test_the_turtlebot_bag_without_camera_says_so_in_one_line(model_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "tb"
    result = subprocess.run([sys.executable, "-m", "pipeline.predict", str(TURTLEBOT), "--out", str(out),
                             "robot=turtlebot4", f"paths.model={model_dir}"],
                            capture_output=True, text=True, cwd=ROOT)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"predict: error: {TURTLEBOT}: no camera topic")
    assert "'/oakd/rgb/preview/image_raw' not found" in lines[0] and "/scan" in lines[0]
    assert not out.exists()


def test_a_folder_writes_each_bag_and_names_each_bad_one(make_bag: Callable[..., Path], model_dir: Path,
                                                        tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    make_bag("a", frames=FRAMES)
    make_bag("b", frames=FRAMES)
    (tmp_path / "bags" / "broken.bag").write_bytes(b"#ROSBAG V2.0\nnot a bag")
    out = tmp_path / "predictions"
    with pytest.raises(SystemExit) as exit_info:
        run_predict([tmp_path / "bags", "--out", out, f"paths.model={model_dir}"])
    assert exit_info.value.code == 1
    errors = capsys.readouterr().err.strip().splitlines()
    assert len(errors) == 2
    assert "broken.bag: not a readable ROS 1 bag" in errors[0] and "1 of 3 bags failed" in errors[1]
    topics, _ = robot_names("tiago")
    for name in ("a", "b"):
        assert len(read_output(out / name, topics)[GRID_TOPIC]) == FRAMES
    assert not (out / "broken").exists()


def test_the_camera_projection_and_its_frame_agree() -> None:
    camera = CameraParams(width=80, height=64, hfov_deg=58.0, height_m=1.0, pitch_deg=35.0, near=0.05,
                          far=12.0, noise_std=0.0, rate_hz=10.0)
    x, y = floor_points(camera, 80, 64)
    # The bottom row's centre sees the floor at height / tan(pitch + half the vertical view), nearly.
    lowest = math.radians(35.0) + math.atan(math.tan(math.radians(camera.vfov_deg) / 2) * 63 / 64)
    assert x[-1, 40] == pytest.approx(1.0 / math.tan(lowest), rel=0.02)
    assert np.all(y[:, :40] > 0) and np.all(y[:, 40:] < 0)  # image left is the robot's left
    assert np.isnan(x[0, 0]) or x[0, 0] > x[-1, 0]  # farther up the image
    # The optical frame's z axis (the view) is ahead and pitched down, its x axis to the right.
    qx, qy, qz, qw = camera_optical_quaternion(35.0)
    rotation = np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])
    pitch = math.radians(35.0)
    np.testing.assert_allclose(rotation[:, 2], [math.cos(pitch), 0, -math.sin(pitch)], atol=1e-9)
    np.testing.assert_allclose(rotation[:, 0], [0, -1, 0], atol=1e-9)
    # A cell's colour lands on the pixels that see the floor around its tip.
    cells = pixel_cells(GRID, camera, 80, 64)
    probabilities = np.zeros((16, 5))
    probabilities[0, 2] = 1.0
    overlay = heatmap_overlay(np.zeros((64, 80, 3), np.uint8), probabilities, cells)
    lit = np.argwhere(overlay.sum(axis=2) > 100)
    assert len(lit) and np.all(cells[lit[:, 0], lit[:, 1]] == 2)
    tip_x, tip_y = GRID.tips()
    rows, columns = lit[:, 0], lit[:, 1]
    assert np.allclose(np.median(x[rows, columns]), tip_x[0, 2], atol=0.15)
    assert abs(float(np.median(y[rows, columns])) - tip_y[0, 2]) < 0.15


def test_a_missing_input_or_model_is_one_line(model_dir: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        run_predict([tmp_path / "nothing", f"paths.model={model_dir}"])
    assert capsys.readouterr().err.strip() == f"predict: error: {tmp_path / 'nothing'}: no such bag or folder"
    (tmp_path / "bags").mkdir()
    (tmp_path / "bags" / "x.bag").write_bytes(b"x")
    with pytest.raises(SystemExit):
        run_predict([tmp_path / "bags" / "x.bag", f"paths.model={tmp_path / 'none'}"])
    assert "model file not found" in capsys.readouterr().err

