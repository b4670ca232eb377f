"""The model's grid beside the sensors, as MCAP bags Foxglove opens: shared by `pipeline.predict` (recorded
bags) and the drive stage (its episodes).

A `PredictionBag` holds the camera (`topics.image`, rgb8), the scan (`topics.scan`) and the odometry
(`topics.odom`) under the robot's topic names, and the grid as its own topics:

- `/prediction/heatmap` (`sensor_msgs/msg/Image`, rgb8, the camera's size and frame): the camera frame
  with the grid projected on the floor it shows. Each pixel that sees the floor takes the colour of the
  cell whose tip (`LabelGrid.tips`: d_k ahead, then the threshold along the range's bearing, where an
  obstacle that row k first reports stands) lies nearest the floor point, blended half and half with the
  camera; pixels above the horizon or farther than the tips' spacing from every tip keep the camera's
  colour. The projection is a pinhole camera `height_m` above the base, pitched down `pitch_deg`, with
  the robot config's horizontal field of view and its recorded aspect (so frames resized to the model's
  input project as recorded).
- `/prediction/grid` (`std_msgs/msg/Float32MultiArray`): the (P, R) probabilities row-major, the layout's
  dims labelled `distance` (P rows, d_0 nearest) and `range` (R columns, column 0 leftmost). A standard
  type every ROS tool decodes without our definitions, and Foxglove's Plot panel plots one cell as
  `/prediction/grid.data[k * R + r]`; it has no header, so its time is the log time (the camera stamp).
- `/prediction/markers` (`visualization_msgs/msg/MarkerArray`): one CUBE_LIST in the base frame, a flat
  square on the floor at each cell's tip coloured by its probability (inferno, as the heatmap).
- `/tf` (`tf2_msgs/msg/TFMessage`): odom -> base from each odometry message; `topics.tf_static`: base ->
  laser (the scan's frame, the laser's mount yaw and height) and base -> camera (the optical frame: z ahead
  and pitched down, x right, y down), so every header's frame_id is in the transform tree.

Drive episodes add `/drive/goal` (`geometry_msgs/msg/PoseStamped`, the current waypoint in odom),
`/drive/path` (`nav_msgs/msg/Path`, the loop's waypoints in odom) and `/drive/cmd_vel`
(`geometry_msgs/msg/Twist`, the controller's command). Topics appear with their first message.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from contextlib import ExitStack
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from rosbags.rosbag2 import Writer

from pipeline.bags.names import HUMBLE, IMAGE_TYPES, ODOMETRY_TYPE, SCAN_TYPE, TF_TYPE, FrameNames, TopicNames
from pipeline.bags.writer import (
    header,
    image_message,
    odometry_message,
    scan_message,
    staged_bag,
    write_message,
    yaw_quaternion,
)
from sim.grid import LabelGrid
from sim.params import CameraParams, RobotParams
from sim.types import Command, LaserScanData, OdometryData, Pose2D

if TYPE_CHECKING:  # rosbags declares its message protocol for type checkers only
    from rosbags.typesys.store import Msg

HEATMAP_TOPIC = "/prediction/heatmap"
GRID_TOPIC = "/prediction/grid"
MARKERS_TOPIC = "/prediction/markers"
TF_TOPIC = "/tf"
GOAL_TOPIC = "/drive/goal"
PATH_TOPIC = "/drive/path"
COMMAND_TOPIC = "/drive/cmd_vel"
GRID_TYPE = "std_msgs/msg/Float32MultiArray"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
GOAL_TYPE = "geometry_msgs/msg/PoseStamped"
PATH_TYPE = "nav_msgs/msg/Path"
COMMAND_TYPE = "geometry_msgs/msg/Twist"
OVERLAY_WEIGHT = 0.5  # the heatmap's share of a floor pixel's colour
MARKER_ALPHA = 0.85
MARKER_HEIGHT = 0.02  # m: the squares' thickness, on the floor
CUBE_LIST, ADD = 6, 0  # visualization_msgs/Marker's type and action constants


def topic_types(topics: TopicNames) -> dict[str, str]:
    """Every topic a prediction or episode bag may hold, with its message type."""
    return {topics.image: IMAGE_TYPES[0], topics.scan: SCAN_TYPE, topics.odom: ODOMETRY_TYPE,
            topics.tf_static: TF_TYPE, TF_TOPIC: TF_TYPE, HEATMAP_TOPIC: IMAGE_TYPES[0],
            GRID_TOPIC: GRID_TYPE, MARKERS_TOPIC: MARKERS_TYPE, GOAL_TOPIC: GOAL_TYPE, PATH_TOPIC: PATH_TYPE,
            COMMAND_TOPIC: COMMAND_TYPE}


def probability_colours(probabilities: np.ndarray) -> np.ndarray:
    """RGB uint8 (..., 3) of probabilities on the inferno colour map (0 black, 1 pale yellow)."""
    levels = (np.clip(np.nan_to_num(probabilities), 0.0, 1.0) * 255).astype(np.uint8)
    return _inferno()[levels]


@cache
def _inferno() -> np.ndarray:
    ramp = np.arange(256, dtype=np.uint8)[:, None]
    return cv2.cvtColor(cv2.applyColorMap(ramp, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)[:, 0]


def floor_points(camera: CameraParams, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(height, width) base-frame x (ahead) and y (left) of the floor point each pixel centre sees; NaN
    for pixels at or above the horizon. Pinhole: the horizontal field of view spans `width` pixels, the
    vertical one (`camera.vfov_deg`, from the recorded aspect) spans `height`."""
    fx = width / 2 / math.tan(math.radians(camera.hfov_deg) / 2)
    fy = height / 2 / math.tan(math.radians(camera.vfov_deg) / 2)
    right = (np.arange(width) + 0.5 - width / 2) / fx  # image x, optical frame: right
    down = (np.arange(height) + 0.5 - height / 2) / fy  # image y: down
    right, down = np.meshgrid(right, down)
    pitch = math.radians(camera.pitch_deg)
    # The ray forward + right * x + down * y in the base frame (x ahead, y left, z up).
    dx = math.cos(pitch) - down * math.sin(pitch)
    dy = -right
    dz = -math.sin(pitch) - down * math.cos(pitch)
    with np.errstate(divide="ignore", invalid="ignore"):
        reach = np.where(dz < 0, camera.height_m / -dz, np.nan)
    return reach * dx, reach * dy


def pixel_cells(grid: LabelGrid, camera: CameraParams, width: int, height: int) -> np.ndarray:
    """(height, width) index k * R + r of the cell whose tip lies nearest the floor point each pixel sees,
    -1 where the pixel sees no floor or none within the tips' spacing (the largest distance from a tip to
    its nearest neighbour)."""
    tip_x, tip_y = grid.tips()
    tips = np.column_stack([tip_x.ravel(), tip_y.ravel()])
    x, y = floor_points(camera, width, height)
    points = np.column_stack([x.ravel(), y.ravel()])
    distance = np.linalg.norm(points[:, None, :] - tips[None, :, :], axis=2)
    cells = np.argmin(np.nan_to_num(distance, nan=np.inf), axis=1)
    nearest = distance[np.arange(len(points)), cells]
    cells[~(nearest <= _spacing(tips, max))] = -1  # NaN (no floor) compares false
    return cells.reshape(height, width)


def _spacing(tips: np.ndarray, pick: Any) -> float:
    """`pick` (min or max) over the tips of each one's distance to its nearest neighbour."""
    if len(tips) < 2:
        return 0.5
    distance = np.linalg.norm(tips[:, None, :] - tips[None, :, :], axis=2)
    np.fill_diagonal(distance, np.inf)
    return float(pick(distance.min(axis=1)))


def heatmap_overlay(rgb: np.ndarray, probabilities: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The camera frame with each floor pixel blended with its cell's colour (`pixel_cells`)."""
    out = rgb.astype(np.float32)
    floor = cells >= 0
    colours = probability_colours(probabilities.ravel()[cells[floor]]).astype(np.float32)
    out[floor] = (1 - OVERLAY_WEIGHT) * out[floor] + OVERLAY_WEIGHT * colours
    return np.round(out).astype(np.uint8)


def odometry_from_poses(stamps: np.ndarray, pose: np.ndarray) -> list[OdometryData]:
    """Odometry records of (x, y, yaw) poses, the twist from the differences of consecutive poses (the
    bag reader keeps the poses only): forward speed along the heading, yaw rate; the first pose takes the
    second's."""
    if len(stamps) == 0:
        return []
    dt = np.diff(stamps)
    step = np.diff(pose[:, :2], axis=0)
    heading = pose[:-1, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        linear = (step[:, 0] * np.cos(heading) + step[:, 1] * np.sin(heading)) / dt
        angular = np.angle(np.exp(1j * np.diff(pose[:, 2]))) / dt
    linear = np.nan_to_num(np.concatenate([linear[:1], linear]) if len(linear) else np.zeros(1))
    angular = np.nan_to_num(np.concatenate([angular[:1], angular]) if len(angular) else np.zeros(1))
    return [OdometryData(float(t), Pose2D(float(row[0]), float(row[1]), float(row[2])), float(v), float(w))
            for t, row, v, w in zip(stamps, pose, linear, angular, strict=True)]


def _rotation_quaternion(matrix: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a proper rotation matrix whose columns are the child's axes in the parent."""
    m = matrix
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return x, y, z, w


def camera_optical_quaternion(pitch_deg: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the camera's optical frame (z ahead pitched down by `pitch_deg`, x right, y down)
    in the base frame."""
    pitch = math.radians(pitch_deg)
    right = [0.0, -1.0, 0.0]
    down = [-math.sin(pitch), 0.0, -math.cos(pitch)]
    forward = [math.cos(pitch), 0.0, -math.sin(pitch)]
    return _rotation_quaternion(np.array([right, down, forward]).T)


class PredictionBag:
    """`with PredictionBag(path, ...) as bag:` one MCAP bag folder at `path` (rosbag2 version 9, written
    under a staging folder and renamed when the block ends normally), fed message by message in time
    order. `replace` swaps out an earlier bag at `path` once the new one is complete."""

    def __init__(self, path: Path, *, topics: TopicNames, frames: FrameNames, robot: RobotParams,
                 grid: LabelGrid, laser_frame: str, laser_mount_yaw: float, replace: bool = False) -> None:
        self.path = Path(path)
        self.topics, self.frames, self.robot, self.grid = topics, frames, robot, grid
        self.laser_frame, self.laser_mount_yaw, self.replace = laser_frame, laser_mount_yaw, replace
        self.counts: dict[str, int] = {}
        self._writer: Writer | None = None
        self._stack = ExitStack()
        self._connections: dict[str, Any] = {}
        self._statics_written = False
        self._cells: dict[tuple[int, int], np.ndarray] = {}
        tip_x, tip_y = grid.tips()
        self._tips = np.column_stack([tip_x.ravel(), tip_y.ravel()])

    def __enter__(self) -> PredictionBag:
        self._writer = self._stack.enter_context(staged_bag(self.path, replace=self.replace))
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self._writer = None
        self._stack.__exit__(exc_type, exc, tb)

    def set_metadata(self, key: str, value: object) -> None:
        """A `custom_data` entry of the bag's metadata.yaml."""
        self._open().set_custom_data(str(key), str(value))

    def camera(self, stamp: float, rgb: np.ndarray, probabilities: np.ndarray | None) -> None:
        """A camera frame and, when given, the grid predicted from it: heatmap, probabilities, markers."""
        self._message(self.topics.image, stamp, image_message(stamp, rgb, self.frames.camera))
        if probabilities is None:
            return
        height, width = rgb.shape[:2]
        if (width, height) not in self._cells:
            self._cells[width, height] = pixel_cells(self.grid, self.robot.camera, width, height)
        overlay = heatmap_overlay(rgb, probabilities, self._cells[width, height])
        self._message(HEATMAP_TOPIC, stamp, image_message(stamp, overlay, self.frames.camera))
        self.grid_cells(stamp, probabilities)

    def grid_cells(self, stamp: float, probabilities: np.ndarray) -> None:
        """A (P, R) grid without its camera frame (the laser oracle's): probabilities and markers."""
        probabilities = np.asarray(probabilities, dtype=np.float32)
        if probabilities.shape != (self.grid.positions, self.grid.ranges):
            raise ValueError(f"grid of shape {probabilities.shape}, expected "
                             f"({self.grid.positions}, {self.grid.ranges})")
        self._message(GRID_TOPIC, stamp, _grid_message(probabilities))
        self._message(MARKERS_TOPIC, stamp, self._markers(stamp, probabilities))

    def scan(self, scan: LaserScanData) -> None:
        self._message(self.topics.scan, scan.stamp, scan_message(scan, self.laser_frame))

    def odometry(self, odom: OdometryData) -> None:
        """The odometry message and its odom -> base transform on /tf."""
        frames = self.frames
        self._message(self.topics.odom, odom.stamp, odometry_message(odom, frames.odom, frames.base))
        position = (float(odom.pose.x), float(odom.pose.y), 0.0)
        transform = _transform(odom.stamp, frames.odom, frames.base, position,
                               yaw_quaternion(float(odom.pose.yaw)))
        self._message(TF_TOPIC, odom.stamp, HUMBLE.types[TF_TYPE](transforms=[transform]))

    def goal(self, stamp: float, point: tuple[float, float]) -> None:
        """The current goal, in the odometry frame."""
        self._message(GOAL_TOPIC, stamp, _pose_stamped(stamp, self.frames.odom, point))

    def route(self, stamp: float, points: Sequence[tuple[float, float]]) -> None:
        """The waypoints to drive through, in the odometry frame, as a nav_msgs/Path."""
        msg = HUMBLE.types[PATH_TYPE](header=header(stamp, self.frames.odom),
                                      poses=[_pose_stamped(stamp, self.frames.odom, p) for p in points])
        self._message(PATH_TOPIC, stamp, msg)

    def command(self, stamp: float, command: Command) -> None:
        types = HUMBLE.types
        vector = types["geometry_msgs/msg/Vector3"]
        msg = types[COMMAND_TYPE](linear=vector(x=float(command.linear), y=0.0, z=0.0),
                                  angular=vector(x=0.0, y=0.0, z=float(command.angular)))
        self._message(COMMAND_TOPIC, stamp, msg)

    def _open(self) -> Writer:
        if self._writer is None:
            raise RuntimeError("PredictionBag is written inside its `with` block only")
        return self._writer

    def _message(self, topic: str, stamp: float, msg: Msg) -> None:
        writer = self._open()
        if not self._statics_written:
            self._statics_written = True
            self._message(self.topics.tf_static, stamp, self._statics(stamp))
        if topic not in self._connections:
            self._connections[topic] = writer.add_connection(topic, topic_types(self.topics)[topic],
                                                             typestore=HUMBLE)
        write_message(writer, self._connections[topic], stamp, msg)
        self.counts[topic] = self.counts.get(topic, 0) + 1

    def _statics(self, stamp: float) -> Msg:
        """base -> laser and base -> camera, from the robot config (the laser's yaw from the bag)."""
        robot, base = self.robot, self.frames.base
        quaternion = HUMBLE.types["geometry_msgs/msg/Quaternion"]
        x, y, z, w = camera_optical_quaternion(robot.camera.pitch_deg)
        laser = _transform(stamp, base, self.laser_frame, (0.0, 0.0, robot.laser.height_m),
                           yaw_quaternion(self.laser_mount_yaw))
        camera = _transform(stamp, base, self.frames.camera, (0.0, 0.0, robot.camera.height_m),
                            quaternion(x=x, y=y, z=z, w=w))
        return HUMBLE.types[TF_TYPE](transforms=[laser, camera])

    def _markers(self, stamp: float, probabilities: np.ndarray) -> Msg:
        types = HUMBLE.types
        colour = types["std_msgs/msg/ColorRGBA"]
        point = types["geometry_msgs/msg/Point"]
        side = 0.8 * _spacing(self._tips, min)
        rgb = probability_colours(probabilities.ravel()) / 255.0
        marker = types["visualization_msgs/msg/Marker"](
            header=header(stamp, self.frames.base), ns="grid", id=0, type=CUBE_LIST, action=ADD,
            pose=_pose((0.0, 0.0)),
            scale=types["geometry_msgs/msg/Vector3"](x=side, y=side, z=MARKER_HEIGHT),
            color=colour(r=1.0, g=1.0, b=1.0, a=MARKER_ALPHA),
            lifetime=types["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=True,
            points=[point(x=float(x), y=float(y), z=MARKER_HEIGHT / 2) for x, y in self._tips],
            colors=[colour(r=float(r), g=float(g), b=float(b), a=MARKER_ALPHA) for r, g, b in rgb],
            texture_resource="",
            texture=types["sensor_msgs/msg/CompressedImage"](
                header=header(stamp, self.frames.base), format="", data=np.zeros(0, dtype=np.uint8)),
            uv_coordinates=[], text="", mesh_resource="",
            mesh_file=types["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, dtype=np.uint8)),
            mesh_use_embedded_materials=False,
        )
        return types[MARKERS_TYPE](markers=[marker])


def _grid_message(probabilities: np.ndarray) -> Msg:
    types = HUMBLE.types
    dimension = types["std_msgs/msg/MultiArrayDimension"]
    positions, ranges = probabilities.shape
    layout = types["std_msgs/msg/MultiArrayLayout"](
        dim=[dimension(label="distance", size=positions, stride=positions * ranges),
             dimension(label="range", size=ranges, stride=ranges)],
        data_offset=0)
    return types[GRID_TYPE](layout=layout, data=np.ascontiguousarray(probabilities.ravel(), dtype=np.float32))


def _transform(stamp: float, parent: str, child: str, translation: tuple[float, float, float],
               rotation: Msg) -> Msg:
    types = HUMBLE.types
    x, y, z = translation
    return types["geometry_msgs/msg/TransformStamped"](
        header=header(stamp, parent), child_frame_id=child,
        transform=types["geometry_msgs/msg/Transform"](
            translation=types["geometry_msgs/msg/Vector3"](x=x, y=y, z=z), rotation=rotation))


def _pose(point: tuple[float, float]) -> Msg:
    types = HUMBLE.types
    return types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=float(point[0]), y=float(point[1]), z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))


def _pose_stamped(stamp: float, frame_id: str, point: tuple[float, float]) -> Msg:
    return HUMBLE.types[GOAL_TYPE](header=header(stamp, frame_id), pose=_pose(point))


def in_time_order(*streams: Sequence[tuple[float, Any]]) -> Iterator[tuple[int, Any]]:
    """(stream index, item) of (stamp, item) streams merged by stamp; ties keep the streams' order."""
    events = sorted((stamp, index, position) for index, stream in enumerate(streams)
                    for position, (stamp, _) in enumerate(stream))
    for _, index, position in events:
        yield index, streams[index][position][1]
