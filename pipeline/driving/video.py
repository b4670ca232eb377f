"""Frames and MP4 files for the drive videos (thesis 4.4.4, 4.5.4): the camera frame beside the live
prediction heatmap and a top-down map of the trajectory, encoded as H.264 (yuv420p) through PyAV, the
codec browsers, chat and pull-request tools play (OpenCV's 'mp4v' is MPEG-4 part 2, which they do not)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import cv2
import numpy as np

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.bags.reader import read_bag
from pipeline.learning.model_io import ExportedModel
from pipeline.runtime.atomic import naming_file, publish, remove_stale_temps, temp_path
from pipeline.runtime.errors import PipelineError

Point = tuple[float, float]
DriveFrame = tuple[np.ndarray, np.ndarray, tuple[float, float, float]]  # camera, grid, true (x, y, yaw)
CODEC = "h264"           # libx264 in PyAV's own ffmpeg build
PIXEL_FORMAT = "yuv420p"  # the chroma layout every H.264 decoder plays (it halves both sizes: even only)
# Quality 20 keeps the heatmap's cell borders sharp; `veryfast` because the encoder shares the CPUs with
# the stage. No mb-tree: its floating-point lookahead gave another first frame, a byte apart, in a
# process that had just run onnxruntime and TorchScript (tests/test_video.py), and the same frames
# must give the same file. `faststart` puts the index first so a browser plays before it has it all.
ENCODER_OPTIONS = {"crf": "20", "preset": "veryfast", "x264-params": "mbtree=0"}
CONTAINER_OPTIONS = {"movflags": "+faststart"}


class Mp4Writer:
    """Context manager writing RGB frames of one size to an H.264 MP4, atomically (renamed on success).

    An odd width or height loses its last column or row (yuv420p needs even sizes); a frame of another
    size than the first is an error, not a silently dropped frame."""

    def __init__(self, path: Path, fps: float) -> None:
        self.path = Path(path)
        self.fps = fps
        self.frames = 0
        self._tmp = temp_path(self.path)  # the container is named, not guessed from the suffix
        self._container: av.container.OutputContainer | None = None
        self._stream: av.video.stream.VideoStream | None = None

    def __enter__(self) -> Mp4Writer:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temps(self.path)
        return self

    def write(self, rgb: np.ndarray) -> None:
        if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
            raise ValueError(f"{self.path}: frames must be uint8 RGB (H, W, 3), got {rgb.dtype} {rgb.shape}")
        rgb = rgb[: rgb.shape[0] // 2 * 2, : rgb.shape[1] // 2 * 2]
        with self._errors():
            if self._stream is None:
                self._stream = self._open(rgb.shape[1], rgb.shape[0])
            if (rgb.shape[1], rgb.shape[0]) != (self._stream.width, self._stream.height):
                raise ValueError(f"{self.path}: frame {self.frames} is {rgb.shape[1]}x{rgb.shape[0]}, the "
                                 f"video {self._stream.width}x{self._stream.height}")
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb), format="rgb24")
            self._encode(frame.reformat(format=PIXEL_FORMAT))  # ffmpeg's scaler: BT.601, limited range
        self.frames += 1

    def _open(self, width: int, height: int) -> av.video.stream.VideoStream:
        if width < 2 or height < 2:
            raise ValueError(f"{self.path}: a {width}x{height} frame is too small for {CODEC}")
        self._container = av.open(str(self._tmp), mode="w", format="mp4", options=CONTAINER_OPTIONS)
        stream = self._container.add_stream(CODEC, rate=Fraction(self.fps).limit_denominator(1001),
                                            options=ENCODER_OPTIONS)
        assert isinstance(stream, av.video.stream.VideoStream)  # a video codec's stream, for mypy
        stream.width, stream.height, stream.pix_fmt = width, height, PIXEL_FORMAT
        # x264's output depends on its thread count, which it would take from the CPUs this process may
        # use at the time: one thread, the same bytes for the same frames anywhere
        stream.codec_context.thread_count = 1
        # what the scaler's conversion produces, tagged so that players convert it back the same way
        context = stream.codec_context
        context.colorspace, context.color_primaries, context.color_trc = 6, 6, 6  # BT.601 (smpte170m)
        context.color_range = 1  # limited (16..235), the video default
        return stream

    def _encode(self, frame: av.VideoFrame | None) -> None:
        """Encode one frame (None: flush the encoder's delayed frames) and mux what comes out."""
        assert self._container is not None and self._stream is not None
        for packet in self._stream.encode(frame):
            self._container.mux(packet)

    @contextmanager
    def _errors(self) -> Iterator[None]:
        """ffmpeg's errors name the temporary file or nothing: say which video, in one line (an OSError
        stays one, naming the video, with its errno)."""
        try:
            with naming_file(self.path, self._tmp):
                yield
        except av.FFmpegError as exc:
            if isinstance(exc, OSError):
                raise
            raise PipelineError(f"{self.path}: cannot encode the {CODEC} video ({exc})") from exc

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        try:
            if self._container is not None:
                with self._errors():
                    if exc_type is None and self._stream is not None:
                        self._encode(None)
                    self._container.close()
        except BaseException:
            self._tmp.unlink(missing_ok=True)
            raise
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
    """Panels of possibly different heights in one row, padded to the tallest, even-sized for yuv420p."""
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
