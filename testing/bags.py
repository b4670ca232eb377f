"""Synthetic ROS 2 MCAP bags with known geometry, for tests and benchmarks.

The robot drives straight along +x from the origin; an optional wall faces it (perpendicular to x)
so every scan is computed exactly; chosen odometry samples can be pushed sideways (drift) and
chosen scans left out, chosen camera frames recorded twice, the recorded ranges rewritten (a dead or
blinded laser).
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.bags.writer import write_bag
from sim.types import CameraFrame, LaserScanData, OdometryData, Pose2D

ROBOT_CONF = Path(__file__).resolve().parents[1] / "conf" / "robot"


def robot_names(robot: str = "tiago") -> tuple[TopicNames, FrameNames]:
    """Topic and frame names of a robot config in conf/robot/."""
    conf = OmegaConf.load(ROBOT_CONF / f"{robot}.yaml")
    return TopicNames.from_cfg(conf.topics), FrameNames.from_cfg(conf.frames)


@dataclass(frozen=True)
class Wall:
    """A wall facing the robot: the segment x = `x`, `y_min` <= y <= `y_max` (world frame)."""

    x: float
    y_min: float
    y_max: float


@dataclass(frozen=True)
class SyntheticRun:
    """The geometry of a synthetic bag (defaults: a TIAGo-like robot at 0.5 m/s)."""

    frames: int = 60  # camera frames = scans (same stamps), 10 Hz
    speed: float = 0.5
    camera_hz: float = 10.0
    odom_hz: float = 20.0  # a multiple of camera_hz, so frames meet odometry rows exactly
    wall: Wall | None = Wall(2.01, 0.0, 1.0)
    beams: int = 666
    fov_deg: float = 220.0
    range_min: float = 0.05
    range_max: float = 10.0
    mount_yaw: float = 0.0  # laser yaw in the base frame, written to /tf_static
    drift: Mapping[int, float] = field(default_factory=dict)  # scan index -> odometry y offset (m)
    missing_scans: Collection[int] = ()
    repeated_frames: Collection[int] = ()  # camera frames recorded twice (same stamp)
    image_size: tuple[int, int] = (80, 64)  # width, height
    start: float = 0.0  # first stamp, s
    # (frames, beams) float32 ranges as the geometry gives them -> the ranges recorded (e.g. NaN, -inf)
    ranges_override: Callable[[np.ndarray], np.ndarray] | None = None


def scan_ranges(run: SyntheticRun, robot_x: np.ndarray) -> np.ndarray:
    """(n, beams) ranges of the wall seen from (robot_x, 0) heading +x; inf where a beam misses."""
    fov = np.radians(run.fov_deg)
    laser_angles = -fov / 2 + fov / (run.beams - 1) * np.arange(run.beams)
    theta = laser_angles + run.mount_yaw  # beam angle in the base frame
    ranges = np.full((len(robot_x), run.beams), np.inf, dtype=np.float64)
    if run.wall is None:
        return ranges.astype(np.float32)
    ahead = (run.wall.x - robot_x)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = ahead / np.cos(theta)[None, :]
        y_hit = ahead * np.tan(theta)[None, :]
    hits = (np.cos(theta)[None, :] > 0) & (y_hit >= run.wall.y_min) & (y_hit <= run.wall.y_max) \
        & (distance >= run.range_min) & (distance <= run.range_max)
    ranges[hits] = distance[hits]
    return ranges.astype(np.float32)


def _image(width: int, height: int, frame: int) -> np.ndarray:
    """A cheap, compressible picture that changes from frame to frame."""
    rgb = np.empty((height, width, 3), dtype=np.uint8)
    rgb[...] = np.linspace(60, 200, width, dtype=np.uint8)[None, :, None]
    rgb[height // 2:, :, 1] = 120
    band = (frame * 3) % width
    rgb[:, band:band + 4, 0] = 250
    return rgb


def write_synthetic_bag(
    directory: Path,
    name: str = "synthetic",
    run: SyntheticRun | None = None,
    *,
    robot: str = "tiago",
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write `directory/name` (a ROS 2 MCAP bag folder) for `run`; returns its path."""
    run = run or SyntheticRun()
    topics, frames = robot_names(robot)
    dt = 1.0 / run.camera_hz
    stamps = run.start + dt * np.arange(run.frames)
    robot_x = run.speed * dt * np.arange(run.frames)
    width, height = run.image_size
    camera = [CameraFrame(float(t), _image(width, height, i)) for i, t in enumerate(stamps)
              for _ in range(2 if i in run.repeated_frames else 1)]
    fov = np.radians(run.fov_deg)
    ranges = scan_ranges(run, robot_x)
    if run.ranges_override is not None:
        ranges = np.asarray(run.ranges_override(ranges.copy()), dtype=np.float32)
    scans = [LaserScanData(float(t), -fov / 2, fov / (run.beams - 1), run.range_min, run.range_max, ranges[i])
             for i, t in enumerate(stamps) if i not in run.missing_scans]
    per_frame = round(run.odom_hz / run.camera_hz)
    odom_dt = 1.0 / run.odom_hz
    n_odom = (run.frames - 1) * per_frame + 1
    odom_x = run.speed * odom_dt * np.arange(n_odom)
    odom_y = np.zeros(n_odom)
    for scan_index, offset in run.drift.items():
        odom_y[scan_index * per_frame] = offset
    odom_t = run.start + odom_dt * np.arange(n_odom)
    odometry = [OdometryData(float(t), Pose2D(float(x), float(y), 0.0), run.speed, 0.0)
                for t, x, y in zip(odom_t, odom_x, odom_y, strict=True)]
    truth = [OdometryData(float(t), Pose2D(float(x), 0.0, 0.0), run.speed, 0.0)
             for t, x in zip(odom_t, odom_x, strict=True)]
    path = Path(directory) / name
    write_bag(path, camera=camera, scans=scans, odometry=odometry, ground_truth=truth, topics=topics,
              frames=frames, metadata=dict(metadata or {"family": "dense", "seed": "0"}),
              laser_mount_yaw=run.mount_yaw)
    return path
