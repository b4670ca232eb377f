"""`python -m pipeline.predict <bag or folder> [--out PATH] [overrides]`: the trained model (`paths.model`'s
`model.pt`) run over recorded bags, each written as an MCAP bag for Foxglove (pipeline/bags/prediction.py
says which topics): its camera, scan and odometry with the predicted grid as a heatmap on the camera, the
per-cell probabilities, markers on the floor and the transforms between them. Not a DVC stage.

Reads any bag extract reads (ROS 1, ROS 2 sqlite3 or MCAP) with the robot config's topic names (`robot=`);
the camera frames are resized to the model's input, as extract and drive do, and the bag holds them at that
size. A bag gives `--out` (default `data/predictions/<bag name>`); a folder is a set of bags, each written
under `--out` (default `data/predictions`) at its path in the folder. A bag that cannot be used (no camera
topic, unreadable) gets one line and the others go on; the exit status is 1 when any failed. An output that
exists is replaced only when pipeline.predict wrote it.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig

from pipeline.bags.names import ROS2_STORAGE_SUFFIXES, FrameNames, TopicNames, find_bags, read_metadata
from pipeline.bags.prediction import PredictionBag, in_time_order, odometry_from_poses
from pipeline.bags.reader import BagContents, read_bag
from pipeline.learning.model_io import MODEL_FILE, Predictor, TrainedModel, load_model
from pipeline.runtime import config
from pipeline.runtime.cli import run_stage
from pipeline.runtime.errors import BagError, InputFileError, MissingTopicError, NoUsableInputError
from sim.grid import LabelGrid
from sim.params import RobotParams
from sim.types import LaserScanData

DEFAULT_OUT = Path("data/predictions")
PRODUCER = "pipeline.predict"  # the `producer` metadata of its bags: which outputs it may replace
BATCH = 128  # frames per forward pass


def is_bag(path: Path) -> bool:
    """A bag itself (as `find_bags` lists them), not a folder of bags."""
    if path.is_file():
        return path.suffix == ".bag" or path.suffix in ROS2_STORAGE_SUFFIXES
    return path.is_dir() and ((path / "metadata.yaml").exists()
                              or any(p.suffix in ROS2_STORAGE_SUFFIXES for p in path.iterdir()))


def targets(source: Path, out: Path | None) -> list[tuple[Path, Path]]:
    """(input bag, output bag) pairs for a bag or a folder of bags."""
    if is_bag(source):
        return [(source, out or DEFAULT_OUT / _stem(source))]
    if not source.is_dir():
        raise InputFileError(source, "no such bag or folder")
    bags = find_bags(source)
    if not bags:
        raise NoUsableInputError(f"{source}: no bag in it (.bag file, ROS 2 bag folder or loose .mcap/.db3)")
    root = out or DEFAULT_OUT
    return [(bag, root / bag.relative_to(source).parent / _stem(bag)) for bag in bags]


def _stem(bag: Path) -> str:
    return bag.name if bag.is_dir() else bag.stem


def predict_frames(model: TrainedModel, images: np.ndarray) -> np.ndarray:
    """(N, P, R) probabilities of uint8 frames (N, H, W, 3) at the model's input size."""
    predictor = Predictor(model.net).eval()
    with torch.inference_mode():
        batches = [predictor(torch.from_numpy(np.ascontiguousarray(images[i:i + BATCH]))).numpy()
                   for i in range(0, len(images), BATCH)]
    return np.concatenate(batches) if batches else np.zeros((0, model.positions, model.ranges), np.float32)


def read_camera_bag(path: Path, topics: TopicNames, frames: FrameNames, image_size: tuple[int, int]
                    ) -> BagContents:
    """`read_bag` with the frames at `image_size` (width, height); a bag without the camera topic says so."""
    try:
        contents = read_bag(path, topics, frames, image_size=image_size)
    except MissingTopicError as exc:
        if exc.topic != topics.image:
            raise
        raise BagError(path, f"no camera topic: {exc.reason}; predictions need camera frames "
                       "(robot=<name> sets the topic names)") from None
    assert contents.camera is not None
    return contents


def write_prediction(source: Path, out: Path, model: TrainedModel, grid: LabelGrid, robot: RobotParams,
                     topics: TopicNames, frames: FrameNames) -> int:
    """Predict every camera frame of `source` and write the bag at `out`; returns the frames written."""
    height, width = model.image_size
    contents = read_camera_bag(source, topics, frames, (width, height))
    camera = contents.camera
    assert camera is not None
    replace = out.exists()
    if replace and read_metadata(out).get("producer") != PRODUCER:
        raise InputFileError(out, "exists and is not an output of pipeline.predict; choose another --out")
    probabilities = predict_frames(model, camera.images)
    scans = contents.scans
    scan_records = [LaserScanData(float(t), scans.angle_min, scans.angle_increment, scans.range_min,
                                  scans.range_max, ranges) for t, ranges in zip(scans.stamps, scans.ranges,
                                                                                strict=True)]
    odometry = odometry_from_poses(contents.odometry.stamps, contents.odometry.pose)
    mount_yaw = robot.laser.mount_yaw if contents.laser_mount_yaw is None else contents.laser_mount_yaw
    with PredictionBag(out, topics=topics, frames=frames, robot=robot, grid=grid,
                       laser_frame=scans.frame_id or frames.laser, laser_mount_yaw=mount_yaw,
                       replace=replace) as bag:
        for key, value in {"producer": PRODUCER, "source": source, "model": model.model_config.get("name"),
                           "robot": robot.name, "threshold": grid.threshold}.items():
            bag.set_metadata(key, value)
        streams = ([(float(t), i) for i, t in enumerate(camera.stamps)],
                   [(s.stamp, s) for s in scan_records], [(o.stamp, o) for o in odometry])
        for kind, item in in_time_order(*streams):
            if kind == 0:
                bag.camera(float(camera.stamps[item]), camera.images[item], probabilities[item])
            elif kind == 1:
                bag.scan(item)
            else:
                bag.odometry(item)
    return len(camera.stamps)


def run(cfg: DictConfig, source: Path, out: Path | None) -> None:
    topics, frames = TopicNames.from_cfg(cfg.robot.topics), FrameNames.from_cfg(cfg.robot.frames)
    robot = RobotParams.from_dict(cfg.robot)
    pairs = targets(source, out)
    model = load_model(Path(cfg.paths.model) / MODEL_FILE)
    grid = LabelGrid(model.distances, model.range_edges, float(cfg.grid.threshold))
    if len(pairs) == 1 and is_bag(source):  # one bag: its error is the run's one line
        bag, target = pairs[0]
        count = write_prediction(bag, target, model, grid, robot, topics, frames)
        print(f"predict: {bag} -> {target} ({count} frames)")
        return
    failed = 0
    for bag, target in pairs:
        try:
            count = write_prediction(bag, target, model, grid, robot, topics, frames)
        except InputFileError as exc:
            failed += 1
            print(f"predict: error: {exc}", file=sys.stderr)
            continue
        print(f"predict: {bag} -> {target} ({count} frames)")
    if failed:
        raise NoUsableInputError(f"{source}: {failed} of {len(pairs)} bags failed (reasons above); "
                                 f"{len(pairs) - failed} written")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m pipeline.predict", description=__doc__.split("\n")[0])
    parser.add_argument("source", type=Path, help="a bag, or a folder of bags")
    parser.add_argument("--out", type=Path, default=None, help="the output bag (for a folder: its folder)")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides, e.g. robot=turtlebot4")
    args = parser.parse_intermixed_args(argv)  # overrides may follow --out
    run_stage("predict", lambda cfg: run(cfg, args.source, args.out),
              load=lambda: config.load(args.overrides))


if __name__ == "__main__":
    main()
