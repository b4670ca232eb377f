"""Drive episodes as MCAP bags for Foxglove (`drive.bags`), written while they run: the odometry with its
transforms, the scan, the camera with the grid the controller decided on (the laser oracle's grid without a
camera; none for the blind arm), the current goal, the loop's waypoints and the controller's command
(pipeline/bags/prediction.py names the topics).

The scan of a camera or blind episode is a scan of its own, its noise from the recorder's stream
(`Simulator.scan_aside`): the laser's stream, and so every scan the episode scores with, is the same
whether the episode is recorded or not.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.bags.names import FrameNames, TopicNames
from pipeline.bags.prediction import PredictionBag
from pipeline.bags.transfer import bag_files
from pipeline.runtime.executor import scratch_dir
from sim.geometry import to_robot
from sim.grid import LabelGrid
from sim.params import RobotParams
from sim.rollout.episode import EpisodeResult
from sim.simulator import Simulator
from sim.types import Command, LaserScanData, OdometryData

EPISODES = "episodes"  # the folder of the episodes' bags in paths.reports.drive
RECORDER_STREAM = 7919  # seeds the recorder's own laser noise beside the episode's seed
ROOT_FRAME = "odom"  # what the drive's goals and path are given in: the robot's odometry frame


@dataclass(frozen=True)
class EpisodeBags:
    """Where a worker writes episode bags, with the robot's names: `folder` when the workers share the
    stage's files, else None (each bag is written to scratch and sent back as its files' bytes)."""

    topics: TopicNames
    frames: FrameNames
    folder: Path | None


def episode_name(loops: str, family: str, index: int, arm: str) -> str:
    """The bag's name: set, family, loop number and arm, as failures.csv names an episode."""
    return f"{loops}_{family}_{index:03d}_{arm}"


class EpisodeRecorder:
    """The hooks `run_episode` calls (`on_step`, `on_goal`), writing each control step to `bag`."""

    def __init__(self, bag: PredictionBag, arm: str, route: Sequence[tuple[float, float]], seed: int) -> None:
        self.bag, self.arm, self.route = bag, arm, list(route)
        self._rng = np.random.default_rng([seed, RECORDER_STREAM])
        self._goal: tuple[float, float] | None = None
        self._goal_changed = False
        self.files: dict[str, bytes] | None = None  # the bag's files, when sent back

    def on_goal(self, goal: Any) -> None:
        self._goal, self._goal_changed = (float(goal[0]), float(goal[1])), True

    def on_step(self, sim: Simulator, observation: Any, grid: np.ndarray | None, command: Command) -> None:
        stamp, bag = sim.stamp, self.bag
        odometry: OdometryData = sim.odometry()
        bag.odometry(odometry)
        bag.scan(observation if isinstance(observation, LaserScanData) else sim.scan_aside(self._rng))
        if self.arm == "camera":
            bag.camera(stamp, observation, grid)
        elif grid is not None:
            bag.grid_cells(stamp, grid)
        if self._goal is not None:
            if self._goal_changed:
                bag.route(stamp, self.route)
                self._goal_changed = False
            bag.goal(stamp, self._goal)
        bag.command(stamp, command)

    def finish(self, result: EpisodeResult) -> None:
        """The episode's outcome in the bag's metadata."""
        for key in ("success", "collisions", "waypoints_reached", "waypoints", "time_s", "timed_out"):
            self.bag.set_metadata(key, getattr(result, key))


@contextmanager
def record_episode(bags: EpisodeBags, name: str, sim: Simulator, goals: Sequence[tuple[float, float]],
                   robot: RobotParams, grid: LabelGrid, arm: str, seed: int, metadata: dict[str, object]
                   ) -> Iterator[EpisodeRecorder]:
    """`with record_episode(...) as recorder:` the episode's bag, complete when the block ends; the goals
    (world frame) become the route in the odometry frame, as `run_episode` gives them to the controller."""
    start = sim.ground_truth().pose
    route = [to_robot(goal, start) for goal in goals]
    with nullcontext(bags.folder) if bags.folder is not None else scratch_dir("drive-bag") as folder:
        path = Path(folder) / name
        with PredictionBag(path, topics=bags.topics, frames=bags.frames, robot=robot, grid=grid,
                           laser_frame=bags.frames.laser, laser_mount_yaw=robot.laser.mount_yaw) as bag:
            for key, value in metadata.items():
                bag.set_metadata(key, value)
            recorder = EpisodeRecorder(bag, arm, [(float(x), float(y)) for x, y in route], seed)
            yield recorder
        if bags.folder is None:
            recorder.files = bag_files(path)
