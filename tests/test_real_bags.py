"""The real bags in ../shared/real-bags (recorded by others, read-only) behave as their README says."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.bags.reader import read_bag
from pipeline.extract import run
from pipeline.extraction.labelling import label_scan_odometry
from pipeline.extraction.settings import ExtractSettings
from pipeline.runtime import config
from pipeline.runtime.errors import BagError, MissingTopicError, NoUsableInputError
from testing.bags import robot_names

REAL_BAGS = Path(__file__).resolve().parents[1].parent / "shared" / "real-bags"
TURTLEBOT = REAL_BAGS / "turtlebot4_scan_odom"
ROS1 = REAL_BAGS / "ros1"

pytestmark = pytest.mark.skipif(not REAL_BAGS.is_dir(),
                                reason=f"real bags not found at {REAL_BAGS} (shared folder absent)")


def test_turtlebot_scan_and_odometry_are_read_and_labelled() -> None:
    topics, frames = robot_names("turtlebot4")
    contents = read_bag(TURTLEBOT, topics, frames, image_size=None)
    assert contents.camera is None
    assert contents.scans.ranges.shape == (357 - contents.duplicates["/scan"], 720)
    assert len(contents.odometry.stamps) == 920 - contents.duplicates["/odom"]
    assert contents.scans.frame_id == "rplidar_link"
    assert contents.laser_mount_yaw == pytest.approx(math.pi / 2, abs=1e-6)  # from /tf_static
    angles = contents.scans.beam_angles(contents.laser_mount_yaw)
    assert angles.min() >= -math.pi and angles.max() < math.pi  # 360 deg wraps cleanly

    # Nothing came closer than 1.1 m ahead in this drive: a 1.5 m threshold gives positives.
    cfg = config.compose(["robot=turtlebot4", "grid.threshold=1.5"])
    labelled = label_scan_odometry(contents, ExtractSettings.from_cfg(cfg))
    n, positions, ranges = labelled.labels.shape
    assert (positions, ranges) == (cfg.grid.positions, cfg.grid.ranges)
    assert n > 300  # most scans have odometry within the sync tolerance
    assert labelled.mask[:, 0].mean() > 0.9  # d = 0 is the scan itself, nearly always placed
    assert 0 < labelled.mask.mean() < 1  # real driving turns: far distances are often unknown
    assert labelled.labels[labelled.mask].any() and not labelled.labels[~labelled.mask].any()
    assert np.all(np.isfinite(labelled.pose))


def test_turtlebot_asked_for_images_names_the_topics_it_has() -> None:
    topics, frames = robot_names("turtlebot4")
    message = ("'/oakd/rgb/preview/image_raw' not found; "
               "topics in the bag: /cmd_vel, /odom, /robot_description, /scan, /tf, /tf_static")
    with pytest.raises(MissingTopicError, match=message):
        read_bag(TURTLEBOT, topics, frames, image_size=(80, 64))


def test_ros1_scan_only_bag_is_readable_and_missing_topics_are_named() -> None:
    topics, frames = robot_names("tiago")
    with pytest.raises(MissingTopicError, match="topics in the bag: /front_scan, /rear_scan") as error:
        read_bag(ROS1 / "two_lasers_scan_only.bag", topics, frames, image_size=None)
    assert error.value.path.name == "two_lasers_scan_only.bag"


def test_ros1_bag_with_a_broken_index_names_the_file_and_reason() -> None:
    topics, frames = robot_names("tiago")
    with pytest.raises(BagError, match=r"index_unreadable_by_rosbags\.bag: not a readable ROS 1 bag "
                                       r"\(AssertionError raised by the bag reader\)"):
        read_bag(ROS1 / "index_unreadable_by_rosbags.bag", topics, frames, image_size=None)


def test_old_ros1_format_names_the_file_and_format() -> None:
    topics, frames = robot_names("tiago")
    message = (r"old_format_v1_2\.bag: not a readable ROS 1 bag: format '#ROSRECORD V1\.2'"
               r".*File magic is invalid")
    with pytest.raises(BagError, match=message):
        read_bag(ROS1 / "old_format_v1_2.bag", topics, frames, image_size=None)


def test_stage_over_the_real_bags_reports_each_and_fails_without_a_camera(
        stage_paths: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(NoUsableInputError):
        run(config.compose([*stage_paths, f"extract.input_dir={REAL_BAGS}", "robot=turtlebot4"]))
    stderr = capsys.readouterr().err
    for name in ("turtlebot4_scan_odom", "two_lasers_scan_only.bag", "index_unreadable_by_rosbags.bag",
                 "old_format_v1_2.bag"):
        assert name in stderr
