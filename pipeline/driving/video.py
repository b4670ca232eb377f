"""Frames and MP4 files for the drive videos (thesis 4.4.4, 4.5.4): the camera frame beside the live
prediction heatmap and a top-down map of the trajectory, written with cv2's 'mp4v' codec."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.bags.reader import read_bag
from pipeline.learning.model_io import ExportedModel
from pipeline.runtime.atomic import publish, remove_stale_temps, temp_path
from pipeline.runtime.errors import PipelineError

Point = tuple[float, float]
DriveFrame = tuple[np.ndarray, np.ndarray, tuple[float, float, float]]  # camera, grid, true (x, y, yaw)


class Mp4Writer:
    """Context manager writing RGB frames of one size to an MP4, atomically (renamed on success)."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = Path(path)
        self.fps = fps
        self.frames = 0
        self._tmp = temp_path(self.path, keep_suffix=True)  # OpenCV picks the container by the suffix
        self._writer: cv2.VideoWriter | None = None

    def __enter__(self) -> Mp4Writer:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)
        return self

    def write(self, rgb: np.ndarray) -> None:
        if self._writer is None:
            height, width = rgb.shape[:2]
            self._writer = cv2.VideoWriter(str(self._tmp), cv2.VideoWriter.fourcc(*"mp4v"), self.fps,
                                           (width, height))
            if not self._writer.isOpened():
                raise PipelineError(f"{self.path}: cv2 cannot open an mp4v writer")
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.frames += 1

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._writer is not None:
            self._writer.release()
        if exc_type is None and self.frames:
            publish(self._tmp, self.path)
        else:
            self._tmp.unlink(missing_ok=True)


def upscale(rgb: np.ndarray, height: int) -> np.ndarray:
    """Nearest-neighbour resize to `height` rows, keeping the aspect (pixels stay visible)."""
    width = round(rgb.shape[1] * height / rgb.shape[0])
    return cv2.resize(rgb, (width, height), interpolation=cv2.INTER_NEAREST)


def heatmap(grid: np.ndarray, height: int, width: int | None = None) -> np.ndarray:
    """The (P, R) probabilities as an RGB heatmap, farthest row on top as in Fig. 13 / Fig. 22."""
    levels = (np.clip(grid[::-1], 0.0, 1.0) * 255).astype(np.uint8)
    width = width or round(height * grid.shape[1] / grid.shape[0] * 2)
    cells = cv2.resize(levels, (width, height), interpolation=cv2.INTER_NEAREST)
    rgb = cv2.cvtColor(cv2.applyColorMap(cells, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
    for r in range(1, grid.shape[1]):  # column borders: the laser ranges
        x = round(r * width / grid.shape[1])
        rgb[:, x] = (90, 90, 90)
    return rgb


class TopDown:
    """A square top-down map of a region: obstacles, waypoints and the trajectory so far."""

    def __init__(self, center: Point, extent: float, size: int) -> None:
        self.center, self.extent, self.size = center, extent, size
        self.scale = size / extent

    def pixel(self, point: Point) -> tuple[int, int]:
        x = (point[0] - self.center[0]) * self.scale + self.size / 2
        y = self.size / 2 - (point[1] - self.center[1]) * self.scale  # world y up
        return round(x), round(y)

    def draw(self, obstacles: Sequence[tuple[Point, float]], waypoints: Sequence[Point],
             trajectory: Sequence[Point], heading: float, label: str = "") -> np.ndarray:
        """Obstacles as (centre, radius) discs, waypoints as squares, path and robot on top."""
        canvas = np.full((self.size, self.size, 3), 245, np.uint8)
        for center, radius in obstacles:
            cv2.circle(canvas, self.pixel(center), max(2, round(radius * self.scale)), (120, 120, 120), -1)
        for i, waypoint in enumerate(waypoints):
            x, y = self.pixel(waypoint)
            cv2.rectangle(canvas, (x - 4, y - 4), (x + 4, y + 4), (30, 140, 30), -1)
            cv2.putText(canvas, str(i), (x + 6, y - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (30, 140, 30), 1)
        if len(trajectory) > 1:
            pts = np.array([self.pixel(p) for p in trajectory], np.int32)
            cv2.polylines(canvas, [pts], False, (40, 90, 220), 1, cv2.LINE_AA)
        if trajectory:
            x, y = self.pixel(trajectory[-1])
            tip = (round(x + 10 * np.cos(heading)), round(y - 10 * np.sin(heading)))
            cv2.circle(canvas, (x, y), 5, (220, 50, 50), -1)
            cv2.line(canvas, (x, y), tip, (220, 50, 50), 2)
        if label:
            cv2.putText(canvas, label, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1)
        return canvas


def side_by_side(*panels: np.ndarray) -> np.ndarray:
    """Panels of possibly different heights in one row, padded to the tallest, even-sized for mp4v."""
    height = max(p.shape[0] for p in panels)
    padded = [np.pad(p, ((0, height - p.shape[0]), (0, 4), (0, 0)), constant_values=255) for p in panels]
    frame = np.concatenate(padded, axis=1)
    return frame[: frame.shape[0] // 2 * 2, : frame.shape[1] // 2 * 2]


def write_drive_video(path: Path, frames: Sequence[DriveFrame], obstacles: Sequence[tuple[Point, float]],
                      waypoints: Sequence[Point], label: str, fps: float, max_frames: int,
                      height: int) -> int:
    """Camera | live heatmap | top-down map with the trajectory so far; at most `max_frames`, evenly
    subsampled. Returns the frames written."""
    keep = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), max_frames)).astype(int))
    xs, ys = zip(*waypoints, strict=True)
    top = TopDown((float(np.mean(xs)), float(np.mean(ys))), float(max(np.ptp(xs), np.ptp(ys))) + 3.0, height)
    with Mp4Writer(path, fps) as writer:
        for i in keep:
            rgb, grid, (_, _, heading) = frames[i]
            trail = [(x, y) for _, _, (x, y, _) in frames[: i + 1]]
            writer.write(side_by_side(upscale(rgb, height), heatmap(grid, height),
                                      top.draw(obstacles, waypoints, trail, heading, label)))
    return len(keep)


def write_bag_video(path: Path, bags: Sequence[Path], model: ExportedModel, topics: TopicNames,
                    names: FrameNames, fps: float, max_frames: int, height: int) -> int:
    """Recorded bags (thesis 4.4.4): each camera frame beside the model's prediction and the odometry
    trajectory, bag after bag until `max_frames`. Returns the frames written."""
    model_height, model_width = model.image_size
    written = 0
    with Mp4Writer(path, fps) as writer:
        for bag in bags:
            contents = read_bag(bag, topics, names, image_size=(model_width, model_height))
            if contents.camera is None or not len(contents.camera.images) or not len(contents.odometry.pose):
                continue
            images = contents.camera.images[: max_frames - written]
            pose = contents.odometry.pose
            upto = np.clip(np.searchsorted(contents.odometry.stamps, contents.camera.stamps[: len(images)]),
                           1, len(pose))
            top = TopDown((float(pose[:, 0].mean()), float(pose[:, 1].mean())),
                          float(max(np.ptp(pose[:, 0]), np.ptp(pose[:, 1]))) + 2.0, height)
            for image, grid, n in zip(images, model.predict(images), upto, strict=True):
                trail = [(float(x), float(y)) for x, y in pose[:n, :2]]
                writer.write(side_by_side(upscale(image, height), heatmap(grid, height),
                                          top.draw([], [], trail, float(pose[n - 1, 2]), bag.name)))
            written += len(images)
            if written >= max_frames:
                break
    return written
