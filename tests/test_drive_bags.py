"""Drive episodes as MCAP bags (`drive.bags`): the plan marks the filmed episode, all or none; a recorded
camera episode holds the sensors, the grid, the goal, the path and the command, every frame in /tf, and
recording it changes nothing of the episode; without shared files the bag comes back as bytes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from omegaconf import DictConfig

from pipeline import drive
from pipeline.bags.names import read_metadata
from pipeline.bags.prediction import (
    COMMAND_TOPIC,
    GOAL_TOPIC,
    GRID_TOPIC,
    HEATMAP_TOPIC,
    PATH_TOPIC,
    TF_TOPIC,
)
from pipeline.driving.episode_bag import EPISODES, episode_name
from pipeline.runtime import config
from sim.grid import LabelGrid
from sim.rollout.scenarios import TEST_LOOPS, loop_seed
from testing.bags import robot_names
from testing.exports import write_untrained_export
from tests.test_predict import read_output

GRID = LabelGrid.from_settings(3.0, 16, "linear", math.radians(58.0), 5, 1.0)
STEPS = 20  # control steps of an episode: loop.timeout_s = 4 s at 5 Hz


@pytest.fixture(scope="module")
def export_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small, untrained LeNet exported by the real export code at the camera's size."""
    return write_untrained_export(tmp_path_factory.mktemp("model"), GRID)


def compose(stage_paths: list[str], export_path: Path, *overrides: str) -> DictConfig:
    return config.compose([*stage_paths, f"paths.model={export_path.parent}", "loop.timeout_s=4",
                           "drive.loops.validation=1", "drive.loops.validation_small=0", "drive.loops.test=2",
                           "drive.loops.small=0",
                           "drive.loops.blind=1", "drive.families=[dense]",
                           "drive.validation_families=[sparse]", "drive.video.family=dense", *overrides])


def job(arm: str, bag: bool) -> drive.EpisodeJob:
    seed = loop_seed(0, "dense", 0, TEST_LOOPS)
    return drive.EpisodeJob("test", "dense", 0, seed, arm, record=True, bag=bag)


@pytest.mark.parametrize(("bags", "marked"), [("filmed", 1), ("all", 7), ("none", 0)])
def test_the_plan_marks_the_filmed_episode_all_or_none(stage_paths: list[str], export_path: Path,
                                                        bags: str, marked: int) -> None:
    jobs = [j for j in drive.plan(compose(stage_paths, export_path, f"drive.bags={bags}"))
            if isinstance(j, drive.EpisodeJob)]
    assert len(jobs) == 7  # camera and oracle: 1 validation + 2 test loops each; blind: 1
    assert sum(j.bag for j in jobs) == marked
    if bags == "filmed":
        assert [j for j in jobs if j.bag] == [j for j in jobs if j.record]


def test_a_recorded_camera_episode_holds_the_drive_and_changes_nothing(
        stage_paths: list[str], export_path: Path, tmp_path: Path) -> None:
    cfg = compose(stage_paths, export_path)
    worker = drive.Worker.load(drive.make_context(cfg, export_path))
    recorded = drive.run_job(worker, job("camera", True))
    plain = drive.run_job(worker, job("camera", False))
    assert isinstance(recorded, drive.EpisodeOutcome) and isinstance(plain, drive.EpisodeOutcome)
    assert recorded.result.trajectory == plain.result.trajectory
    assert recorded.failure == plain.failure
    assert recorded.pairs is not None and plain.pairs is not None
    np.testing.assert_array_equal(recorded.pairs[1], plain.pairs[1])  # the laser's stream is untouched
    bag = tmp_path / "reports" / "drive" / EPISODES / episode_name("test", "dense", 0, "camera")
    topics, frames = robot_names("tiago")
    messages = read_output(bag, topics)
    steps = len(recorded.result.step_ms)
    assert steps == STEPS
    for topic in (topics.image, HEATMAP_TOPIC, GRID_TOPIC, topics.scan, topics.odom, TF_TOPIC, GOAL_TOPIC,
                  COMMAND_TOPIC):
        assert len(messages[topic]) == steps, topic
    (route,) = messages[PATH_TOPIC]  # the first goal held for these 4 s
    assert route.header.frame_id == frames.odom and len(route.poses) == 4
    goal = messages[GOAL_TOPIC][0].pose.position
    assert (goal.x, goal.y) == (route.poses[0].pose.position.x, route.poses[0].pose.position.y)
    commands = np.array([(m.linear.x, m.angular.z) for m in messages[COMMAND_TOPIC]])
    assert np.abs(commands).max() > 0  # the controller's commands, not a placeholder
    metadata = read_metadata(bag)
    assert metadata["arm"] == "camera" and metadata["success"] == str(recorded.result.success)


def test_an_oracle_episode_has_its_grid_and_no_camera_and_comes_back_as_bytes(
        stage_paths: list[str], export_path: Path, tmp_path: Path) -> None:
    cfg = compose(stage_paths, export_path, "executor=ray")
    context = drive.make_context(cfg, export_path)
    assert context.bags.folder is None  # Ray's workers share no files with the stage
    outcome = drive.run_job(drive.Worker.load(context), job("oracle", True))
    assert isinstance(outcome, drive.EpisodeOutcome) and outcome.bag is not None
    folder = tmp_path / "episodes"
    assert drive._write_shipped_bags(folder, [outcome]) == 1 and outcome.bag is None
    topics, _ = robot_names("tiago")
    messages = read_output(folder / episode_name("test", "dense", 0, "oracle"), topics)
    assert topics.image not in messages and HEATMAP_TOPIC not in messages
    assert len(messages[GRID_TOPIC]) == len(messages[topics.scan]) == STEPS


def test_the_stage_writes_the_filmed_episode_bag(stage_paths: list[str], export_path: Path,
                                                 tmp_path: Path) -> None:
    from testing.bags import write_synthetic_bag

    write_synthetic_bag(tmp_path / "data" / "bags", "run0", None)
    out = tmp_path / "reports" / "drive"
    stale = out / EPISODES / "old_bag"
    stale.mkdir(parents=True)
    drive.run(compose(stage_paths, export_path, "drive.workers=1", "drive.video.frames=5",
                      "drive.video.bag_frames=5"))
    assert sorted(p.name for p in (out / EPISODES).iterdir()) == [episode_name("test", "dense", 0, "camera")]
    assert json.loads((out / "metrics.json").read_text())["episode_bags"] == 1
