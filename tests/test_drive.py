"""The drive stage in the real simulator: scenarios block every leg, the laser oracle closes a loop that
the blind controller cannot, the camera path runs a real TorchScript export, and the stage writes its
metrics with their intervals, table, failures, prototype scores and videos, the same for any worker
count; the oracle alone runs without a model."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import av
import numpy as np
import pytest
import torch
from omegaconf import DictConfig

from pipeline import drive
from pipeline.driving import prototype
from pipeline.driving.paired import pair, paired_rows, read_episodes
from pipeline.driving.video import heatmap
from pipeline.labelling.oracle import laser_grid
from pipeline.learning.model_io import load_export
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError
from sim.control.controllers import make_controller
from sim.control.motion import Controller
from sim.grid import LabelGrid
from sim.params import FAMILIES, RobotParams, WorldSpec
from sim.rollout.episode import Limits, run_episode
from sim.rollout.scenarios import LoopParams, footprints_of, legs, make_scenario, segment_clearance
from sim.simulator import Simulator
from sim.types import LaserScanData, Pose2D
from testing.bags import write_synthetic_bag
from testing.exports import write_untrained_export

CFG = config.compose()
ROBOT = RobotParams.from_dict(CFG.robot)
BASE = WorldSpec.from_dict(CFG.world, 0)
LOOP = LoopParams(3.5, 0.8, 1.5, (1, 3), ROBOT.radius)
LIMITS = Limits(0.2, 150.0, 1, 0.3)
GRID = LabelGrid.from_settings(3.0, 16, "linear", math.radians(58.0), 5, 1.0)


def controller(name: str = "v3") -> Controller:
    params = {**config.compose([f"controller={'v2' if name == 'blind' else name}"]).controller, "name": name}
    return make_controller(params, ROBOT.max_linear, ROBOT.max_angular, math.radians(29.0), GRID)


def oracle(scan: LaserScanData) -> np.ndarray:
    return laser_grid(scan, GRID, ROBOT.radius)


@pytest.fixture(scope="module")
def export_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small, untrained LeNet exported by the real export code at the camera's size."""
    return write_untrained_export(tmp_path_factory.mktemp("model"), GRID)


@pytest.mark.parametrize("family", FAMILIES)
def test_scenarios_block_every_leg_and_repeat_from_the_seed(family: str) -> None:
    scenario = make_scenario(family, 3, BASE, LOOP)
    assert scenario == make_scenario(family, 3, BASE, LOOP)
    prints = footprints_of(scenario.obstacles)
    assert len(scenario.waypoints) == 4
    assert all(segment_clearance(prints, a, b) < ROBOT.radius for a, b in legs(scenario.waypoints))
    assert all(prints.clearance(x, y) >= LOOP.waypoint_clearance for x, y in scenario.waypoints)


def test_laser_oracle_closes_the_loop_that_blind_cannot() -> None:
    scenario = make_scenario("sparse", 1, BASE, LOOP)
    results = {}
    for arm in ("oracle", "blind"):
        with Simulator(scenario.world(BASE), ROBOT, scenario.seed, start=scenario.start,
                       extra_obstacles=scenario.obstacles) as sim:
            if arm == "oracle":
                results[arm] = run_episode(sim, scenario.goals, controller(), Simulator.scan, oracle, LIMITS,
                                           ROBOT.radius)
            else:
                results[arm] = run_episode(sim, scenario.goals, controller("blind"), lambda s: None,
                                           lambda _: None, LIMITS, ROBOT.radius)
    assert results["oracle"].success and results["oracle"].collisions == 0
    assert results["oracle"].min_clearance > 0
    assert results["oracle"].path_length > scenario.loop_length
    assert not results["blind"].success and results["blind"].collisions == 1


def test_camera_path_runs_the_onnx_export_and_times_every_step(export_path: Path) -> None:
    torch.set_num_threads(1)
    model = load_export(export_path)
    scenario = make_scenario("dense", 0, BASE, LOOP)
    with Simulator(scenario.world(BASE), ROBOT, 0, start=scenario.start,
                   extra_obstacles=scenario.obstacles) as sim:
        result = run_episode(sim, scenario.goals, controller("v1"), lambda s: s.camera().rgb, model.predict,
                             Limits(0.2, 4.0, 1, 0.3), ROBOT.radius)
    assert len(result.step_ms) == len(result.step_cpu_ms) == 20
    # every control step is timed (the budget is bench/train's export latency, not a test's)
    assert np.all(np.isfinite(result.step_ms)) and np.all(np.asarray(result.step_cpu_ms) >= 0)


def test_prototype_scores_hand_made_grids() -> None:
    grid = np.zeros((16, 5))
    grid[6:, 2] = 1.0
    assert prototype.rise_row(grid, 0.5) == 6
    assert prototype.rise_row(np.zeros((16, 5)), 0.5) == 16
    left = np.zeros((16, 5))
    left[:, 0] = 1.0
    scenes = [prototype.Scene(Pose2D(0.0, 0.0, 0.0), (2.0, 0.7))]
    assert prototype.score_ranges(left[None], left[None], scenes)["passed"]
    assert not prototype.score_empty(np.full((4, 16, 5), 0.6), 0.5)["passed"]


def test_empty_floors_count_the_views_with_a_false_obstacle_on_the_map() -> None:
    clean = np.full((10, 16, 5), 0.1)
    far = clean.copy()
    far[:4, 12, 2] = 0.9  # beyond the map's rows: the map never reads it
    near = clean.copy()
    near[:3, 2, 4] = 0.4  # just above the map's threshold, in three views
    scored = prototype.score_floors({"dense": far, "novel": near}, slice(0, 10), 0.35, 0.2)
    shares = {case["family"]: case["false_obstacle_share"] for case in scored["cases"]}
    assert shares == {"dense": 0.0, "novel": 0.3}
    novel = scored["cases"][1]
    assert novel["ci95_low"] < 0.3 < novel["ci95_high"]
    assert not scored["passed"]  # 0.3 of the novel views against a limit of 0.2
    assert prototype.score_floors({"dense": far}, slice(0, 10), 0.35, 0.2)["passed"]


def test_heatmap_puts_the_farthest_row_on_top() -> None:
    grid = np.zeros((16, 5))
    grid[-1] = 1.0
    image = heatmap(grid, 160, 100)
    assert image[:10].mean() > image[-10:].mean()


def stage_cfg(stage_paths: list[str], tmp_path: Path, export_path: Path, workers: int) -> DictConfig:
    bags = tmp_path / "data" / "bags"  # where stage_paths puts paths.bags
    if not bags.exists():
        write_synthetic_bag(bags, "run0")
    return config.compose([
        *stage_paths, f"paths.model={export_path.parent}",
        "drive.loops.validation=1", "drive.loops.validation_small=1", "drive.loops.test=1",
        "drive.loops.small=1", "drive.loops.blind=1",
        "drive.oracle_loops.validation=1", "drive.oracle_loops.test=1", "drive.oracle_loops.small=1",
        "drive.families=[sparse]",
        "drive.validation_families=[dense]",
        "loop.timeout_s=12", f"drive.workers={workers}", "drive.video.frames=20",
        "drive.video.bag_frames=10",
        "drive.prototype.empty_frames=2", "drive.prototype.distances=[1.5,2.5]",
        "drive.prototype.range_distances=[2.0]", "drive.prototype.floor_families=[dense,novel]",
        "drive.prototype.floor_frames=2",
    ])


def test_stage_writes_its_outputs_the_same_for_any_worker_count(tmp_path: Path, export_path: Path,
                                                                 stage_paths: list[str]) -> None:
    outputs = {}
    for workers in (1, 2):
        drive.run(stage_cfg(stage_paths, tmp_path, export_path, workers))
        out = tmp_path / "reports" / "drive"
        metrics = json.loads((out / "metrics.json").read_text())
        outputs[workers] = ((out / "table.csv").read_text(), (out / "failures.csv").read_text(),
                            json.loads((out / "prototype.json").read_text()),
                            (out / "episodes.csv").read_text())
    for key in ("test_camera_success_rate_sparse", "test_oracle_success_rate_sparse",
                "test_blind_success_rate_sparse", "val_camera_success_rate_dense",
                "val_oracle_success_rate_dense", "val_small_camera_success_rate_dense",
                "test_camera_success_rate", "val_camera_success_rate",
                "test_camera_collisions_sparse", "test_blind_collisions_sparse",
                "control_step_ms_mean", "control_step_ms_p95", "control_step_cpu_ms_mean"):
        assert key in metrics, key
        if "success_rate" in key:
            low, high = metrics[f"{key}_ci95"]
            assert 0 <= low <= metrics[key] <= high <= 1, key
    assert not any(key.startswith("val_blind") for key in metrics)  # blind drives test loops only
    assert "val_small_oracle_success_rate" not in metrics  # drive.oracle_loops.validation_small: 0
    assert metrics["stage"]["wall_s"] > 0 and metrics["episodes"] == 8
    assert metrics["test_blind_collisions_sparse"] == 1 and metrics["test_blind_success_rate_ci95"][0] == 0
    table = list(csv.DictReader(io.StringIO(outputs[1][0])))
    assert [(row["set"], row["arm"], row["family"]) for row in table] == [
        ("val", "camera", "dense"), ("val", "camera", "all"), ("val", "oracle", "dense"),
        ("val", "oracle", "all"), ("val_small", "camera", "dense"), ("val_small", "camera", "all"),
        ("test", "camera", "sparse"), ("test", "camera", "all"),
        ("test", "oracle", "sparse"), ("test", "oracle", "all"), ("test", "blind", "sparse"),
        ("test", "blind", "all"), ("small", "camera", "sparse"), ("small", "camera", "all"),
        ("small", "oracle", "sparse"), ("small", "oracle", "all")]
    failures = list(csv.DictReader(io.StringIO(outputs[1][1])))
    assert len(failures) == metrics["failed_episodes"] == 8 - sum(int(row["successes"]) for row in table
                                                                  if row["family"] != "all")
    [blind] = [row for row in failures if row["arm"] == "blind"]
    assert (blind["set"], blind["family"], blind["class"]) == ("test", "sparse", "head_on")
    assert all(row["class"] in ("head_on", "side_swipe", "misjudged", "timeout") for row in failures)
    episodes = list(csv.DictReader(io.StringIO(outputs[1][3])))
    assert len(episodes) == 8 and sum(row["success"] == "false" for row in episodes) == len(failures)
    def failed(row: dict[str, str]) -> tuple[str, ...]:
        return row["set"], row["family"], row["loop"], row["arm"], row["class"]

    assert [failed(row) for row in episodes if row["success"] == "false"] == [failed(row) for row in failures]
    # The paired reader takes the stage's file: a run against itself agrees with the table, loop for loop.
    runs = read_episodes(out), read_episodes(out)
    paired = {(row.set, row.arm, row.family): row for row in paired_rows(*runs, pair(*runs)[0])}
    assert {key: (row.successes_a, row.only_a + row.only_b) for key, row in paired.items()} == {
        (row["set"], row["arm"], row["family"]): (int(row["successes"]), 0) for row in table}
    assert set(outputs[1][2]) == {"unknown_obstacles", "empty_areas", "correct_distances", "correct_ranges",
                                  "empty_floors"}
    assert metrics["prototype_total"] == 5
    floors = outputs[1][2]["empty_floors"]["cases"]
    assert [(case["family"], case["views"]) for case in floors] == [("dense", 2), ("novel", 2)]
    assert metrics["floor_false_obstacles_novel"] == floors[1]["false_obstacle_share"]
    assert outputs[1] == outputs[2]
    for video, frames in (("drive.mp4", 20), ("bag_predictions.mp4", 10)):
        with av.open(str(out / video)) as container:  # H.264, the codec browsers play
            stream = container.streams.video[0]
            assert stream.codec_context.name == "h264", video
            assert sum(1 for _ in container.decode(stream)) == frames, video


def test_the_oracle_alone_drives_without_a_model_or_bags(tmp_path: Path, stage_paths: list[str]) -> None:
    out = tmp_path / "reports" / "drive"
    out.mkdir(parents=True)
    overrides = [*stage_paths, f"paths.model={tmp_path / 'no-model'}", "drive.arms=[oracle]",
                 "drive.loops.validation=0", "drive.loops.validation_small=0", "drive.loops.test=1",
                 "drive.loops.small=0", "drive.loops.blind=0", "drive.oracle_loops.validation=0",
                 "drive.oracle_loops.test=1", "drive.oracle_loops.small=0",
                 "drive.families=[sparse]", "loop.timeout_s=12", "drive.workers=1"]
    drive.run(config.compose(overrides))
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["episodes"] == 1 and metrics["arms"] == ["oracle"]
    assert "test_oracle_success_rate_sparse_ci95" in metrics and "control_step_ms_mean" not in metrics
    assert not (out / "prototype.json").exists()


def test_an_oracle_run_refuses_a_folder_with_a_camera_runs_video_and_keeps_it(
        tmp_path: Path, stage_paths: list[str]) -> None:
    out = tmp_path / "reports" / "drive"
    out.mkdir(parents=True)
    (out / "drive.mp4").write_bytes(b"an earlier run's")
    cfg = config.compose([*stage_paths, f"paths.model={tmp_path / 'no-model'}", "drive.arms=[oracle]",
                          "drive.loops.validation=0", "drive.loops.validation_small=0", "drive.loops.test=1",
                          "drive.loops.small=0",
                          "drive.loops.blind=0", "drive.oracle_loops.validation=0",
                          "drive.oracle_loops.test=1", "drive.oracle_loops.small=0",
                          "drive.families=[sparse]"])
    with pytest.raises(ConfigError, match=r"drive\.mp4"):
        drive.run(cfg)
    assert (out / "drive.mp4").read_bytes() == b"an earlier run's"
