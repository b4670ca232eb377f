"""The drive stage (thesis 4.4.3-4.5): the exported model as the only obstacle sensor of the avoidance
controller on waypoint loops of every family, against the laser oracle (upper bound) and a blind
controller (lower bound); the simulation prototype tests; the drive and bag prediction videos.

Reads `paths.model` (its `model.ts`) and `paths.bags`; drives the `loop` group's loops, the oracle on the
`grid` group's threshold; writes `paths.reports.drive` (`metrics.json`, `table.csv`, `prototype.json`,
`drive.mp4`, `bag_predictions.mp4`).
"""

from __future__ import annotations

import itertools
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from pipeline.bags.images import resize_to_model
from pipeline.bags.names import FrameNames, TopicNames, find_bags
from pipeline.driving import prototype
from pipeline.driving.settings import DriveSettings, PrototypeSettings
from pipeline.driving.video import write_bag_video, write_drive_video
from pipeline.labelling.labels import GridParams
from pipeline.labelling.oracle import GridGeometry
from pipeline.learning.model_io import EXPORT_FILE, ExportedModel, load_export
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import build_settings, container
from pipeline.runtime.csvfile import write_csv
from pipeline.runtime.errors import ConfigError, InputFileError
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.pool import run_jobs
from pipeline.runtime.progress import progress
from sim.control.controllers import AVOIDANCE, BLIND
from sim.control.motion import Controller
from sim.grid import LabelGrid
from sim.params import FAMILIES, RobotParams, WorldSpec
from sim.rollout.episode import EpisodeResult, Limits, LoopSettings, run_episode
from sim.rollout.scenarios import LoopParams, Scenario, make_scenario
from sim.simulator import Simulator

ARMS = ("camera", "oracle", "blind")  # the model; the laser grid (upper bound); no sensor (lower bound)
PROTOTYPE_KINDS = ("empty", "distances", "ranges")
WARMUP_CALLS = 3


@dataclass(frozen=True)
class EpisodeJob:
    family: str
    seed: int
    arm: str
    record: bool = False  # keep frames for drive.mp4


@dataclass(frozen=True)
class PrototypeJob:
    kind: str


@dataclass
class EpisodeOutcome:
    job: EpisodeJob
    result: EpisodeResult
    loop_length: float
    pairs: tuple[np.ndarray, np.ndarray] | None = None  # camera arm: (predictions, laser grids)
    frames: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]] = field(default_factory=list)
    obstacles: list[tuple[tuple[float, float], float]] = field(default_factory=list)
    waypoints: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Context:
    """Everything a worker needs, as plain picklable values."""

    model_path: Path
    robot: RobotParams
    world: WorldSpec
    loops: dict[str, LoopParams]  # per family: the distractor count differs
    limits: Limits
    controller: dict[str, Any]
    threshold: float
    pair_every: int
    prototype: PrototypeSettings
    seed: int
    mirror_average: bool  # each frame's prediction averaged with its mirror's (ExportedModel.predict)


@dataclass(frozen=True)
class Worker:
    """What a drive worker holds: the context and the export, loaded once per process."""

    context: Context
    model: ExportedModel
    geometry: GridGeometry  # the model's grid with the oracle's threshold, seen from this robot

    @classmethod
    def load(cls, context: Context) -> Worker:
        """Load the export; one thread, as the latency target is per core."""
        import torch

        torch.set_num_threads(1)
        model = load_export(context.model_path)
        height, width = model.image_size
        for _ in range(WARMUP_CALLS):  # TorchScript optimizes on the first calls: not part of the latency
            model.predict(np.zeros((height, width, 3), np.uint8), context.mirror_average)
        grid = LabelGrid(model.distances, model.range_edges, context.threshold)
        return cls(context, model, GridGeometry(grid, context.robot.radius, context.robot.laser.mount_yaw))

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """(P, R) probabilities of one camera frame."""
        height, width = self.model.image_size
        return self.model.predict(resize_to_model(rgb, width, height), self.context.mirror_average)

    def oracle_grid(self, scan: Any) -> np.ndarray:
        return self.geometry.laser(scan)

    def controller_for(self, arm: str) -> Controller:
        context = self.context
        params = {**context.controller, "name": BLIND} if arm == "blind" else context.controller
        return self.geometry.controller(params, context.robot)


def scenario_of(job: EpisodeJob, context: Context) -> Scenario:
    return make_scenario(job.family, job.seed, context.world, context.loops[job.family])


def run_job(worker: Worker, job: EpisodeJob | PrototypeJob
            ) -> EpisodeOutcome | tuple[str, np.ndarray, np.ndarray]:
    """One episode, or one prototype test's (predictions, laser grids)."""
    context = worker.context
    if isinstance(job, PrototypeJob):
        return job.kind, *_prototype_frames(job.kind, worker)
    scenario = scenario_of(job, context)
    frames: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]] = []
    predictions: list[np.ndarray] = []
    truths: list[np.ndarray] = []
    steps = itertools.count()
    with Simulator(scenario.world(context.world), context.robot, scenario.seed, start=scenario.start,
                   extra_obstacles=scenario.obstacles) as sim:
        if job.arm == "camera":
            def observe(s: Simulator) -> np.ndarray:
                return s.camera().rgb

            def on_step(s: Simulator, rgb: np.ndarray, grid: np.ndarray, _: Any) -> None:
                if next(steps) % context.pair_every == 0:
                    predictions.append(grid)
                    truths.append(worker.oracle_grid(s.scan()))
                if job.record:
                    pose = s.ground_truth().pose
                    frames.append((rgb, grid, (pose.x, pose.y, pose.yaw)))

            result = run_episode(sim, scenario.goals, worker.controller_for("camera"), observe,
                                 worker.predict, context.limits, context.robot.radius, on_step)
        elif job.arm == "oracle":
            result = run_episode(sim, scenario.goals, worker.controller_for("oracle"), Simulator.scan,
                                 worker.oracle_grid, context.limits, context.robot.radius)
        else:
            result = run_episode(sim, scenario.goals, worker.controller_for("blind"), lambda s: None,
                                 lambda _: None, context.limits, context.robot.radius)
        obstacles = [((o.x, o.y), o.radius) for o in sim.world.obstacles]
    pairs = (np.array(predictions), np.array(truths)) if predictions else None
    if not job.record:
        result.trajectory = []
    return EpisodeOutcome(job, result, scenario.loop_length, pairs, frames, obstacles if job.record else [],
                          scenario.waypoints)


def _prototype_frames(kind: str, worker: Worker) -> tuple[np.ndarray, np.ndarray]:
    context = worker.context
    tests = context.prototype
    if kind == "empty":
        scenes = prototype.empty_scenes(tests.empty_frames, np.random.default_rng([context.seed, 4431]))
    elif kind == "distances":
        scenes = prototype.distance_scenes(list(tests.distances))
    else:
        scenes = prototype.range_scenes(list(tests.range_distances), tests.range_bearing_deg)
    seen = [prototype.observe(scene, context.world, context.robot, context.seed + k, worker.predict,
                              worker.geometry)
            for k, scene in enumerate(scenes)]
    return np.array([s[0] for s in seen]), np.array([s[1] for s in seen])


def plan(cfg: DictConfig) -> list[EpisodeJob | PrototypeJob]:
    """Every episode (family x seed x arm) and prototype test, slowest first so workers end together."""
    drive = DriveSettings.from_group(cfg.drive)
    families = list(drive.families)
    unknown = sorted(set(families) - set(FAMILIES))
    if unknown:
        raise ConfigError(f"drive.families: unknown families {unknown}; known: {list(FAMILIES)}")
    seeds = drive.seeds
    if seeds < 1:
        raise ConfigError(f"drive.seeds must be >= 1, got {seeds}")
    video_family = drive.video.family if drive.video.family in families else families[0]
    episodes = [EpisodeJob(family, 1000 * int(cfg.seed) + k, arm,
                           record=arm == "camera" and family == video_family and k == 0)
                for arm in ARMS for family in families for k in range(seeds)]
    return [*episodes[: 2 * len(families) * seeds], *(PrototypeJob(kind) for kind in PROTOTYPE_KINDS),
            *episodes[2 * len(families) * seeds:]]


def make_context(cfg: DictConfig, model_path: Path) -> Context:
    drive = DriveSettings.from_group(cfg.drive)
    loop = build_settings(LoopSettings, cfg.loop, "loop")
    controller = container(cfg.controller)
    robot = RobotParams.from_dict(cfg.robot)
    return Context(
        model_path=model_path,
        robot=robot,
        world=WorldSpec.from_dict(cfg.world, int(cfg.seed)),
        loops={family: LoopParams.from_shape(loop.shape, family, robot.radius) for family in FAMILIES},
        limits=loop.limits(float(controller["goal_tolerance"])),
        controller=controller,
        threshold=build_settings(GridParams, cfg.grid, "grid").threshold,
        pair_every=drive.pair_every,
        prototype=drive.prototype,
        seed=int(cfg.seed),
        mirror_average=drive.mirror_average,
    )


def run_all(jobs: list[EpisodeJob | PrototypeJob], context: Context, workers: int) -> list[Any]:
    """Results in plan order (so identical for any worker count), with a bar of jobs, rate and ETA."""
    results: list[Any] = [None] * len(jobs)
    finished = run_jobs(run_job, jobs, workers, Worker.load, (context,))
    for index, result in progress(finished, total=len(jobs), desc="drive", unit="episode"):
        results[index] = result
    return results


def summarize(outcomes: list[EpisodeOutcome], families: list[str]
              ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """DVC metrics `<arm>_<figure>_<family>` (+ `<arm>_success_rate` over all) and the table rows."""
    metrics: dict[str, Any] = {}
    rows = []
    for arm in ARMS:
        for family in [*families, "all"]:
            group = [o for o in outcomes if o.job.arm == arm and family in (o.job.family, "all")]
            if not group:
                continue
            done = [o for o in group if o.result.success]
            row = {
                "arm": arm, "family": family, "episodes": len(group),
                "success_rate": float(np.mean([o.result.success for o in group])),
                "collisions": int(sum(o.result.collisions for o in group)),
                "waypoints_reached": float(np.mean([o.result.waypoints_reached / o.result.waypoints
                                                    for o in group])),
                "time_s": float(np.mean([o.result.time_s for o in done])) if done else float("nan"),
                "path_over_shortest": (float(np.mean([o.result.path_length / o.loop_length for o in done]))
                                       if done else float("nan")),
                "min_clearance_m": float(min(o.result.min_clearance for o in group)),
                "timeouts": int(sum(o.result.timed_out for o in group)),
            }
            rows.append(row)
            suffix = "" if family == "all" else f"_{family}"
            for key in ("success_rate", "collisions", "waypoints_reached", "time_s", "path_over_shortest",
                        "min_clearance_m"):
                value = row[key]
                metrics[f"{arm}_{key}{suffix}"] = round(value, 4) if isinstance(value, float) else value
    camera = [o.result for o in outcomes if o.job.arm == "camera"]
    for name, clock in (("control_step_ms", "step_ms"), ("control_step_cpu_ms", "step_cpu_ms")):
        steps = np.concatenate([getattr(result, clock) for result in camera] or [np.zeros(0)])
        if len(steps):
            metrics[f"{name}_mean"] = round(float(steps.mean()), 3)
            metrics[f"{name}_p95"] = round(float(np.percentile(steps, 95)), 3)
            metrics[f"{name}_max"] = round(float(steps.max()), 3)
            metrics["control_steps"] = len(steps)
    return metrics, rows


def write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    write_csv(path, list(rows[0]), [[round(v, 4) if isinstance(v, float) else v for v in row.values()]
                                    for row in rows])


def score_prototype(frames: dict[str, tuple[np.ndarray, np.ndarray]], outcomes: list[EpisodeOutcome],
                    drive: DriveSettings, threshold: float) -> dict[str, Any]:
    """The four tests of thesis 4.4.3 by name, each with its numbers and pass/fail."""
    proto = drive.prototype
    pairs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for family in drive.families:
        got = [o.pairs for o in outcomes if o.job.arm == "camera" and o.job.family == family and o.pairs]
        if got:
            pairs[family] = (np.concatenate([g[0] for g in got]), np.concatenate([g[1] for g in got]))
    empty_predictions, _ = frames["empty"]
    distance_predictions, distance_truths = frames["distances"]
    range_predictions, range_truths = frames["ranges"]
    scenes = prototype.range_scenes(list(proto.range_distances), proto.range_bearing_deg)
    return {
        "unknown_obstacles": prototype.score_unknown(pairs, "unknown", proto.pass_auc),
        "empty_areas": prototype.score_empty(empty_predictions, proto.empty_limit),
        "correct_distances": prototype.score_distances(distance_predictions, distance_truths,
                                                       list(proto.distances), threshold,
                                                       proto.pass_distance_fraction),
        "correct_ranges": prototype.score_ranges(range_predictions, range_truths, scenes),
    }


def run(cfg: DictConfig) -> None:
    out = Path(cfg.paths.reports.drive)
    model_path = Path(cfg.paths.model) / EXPORT_FILE
    model = load_export(model_path)  # fail here, clearly, before any worker starts
    bags = find_bags(Path(cfg.paths.bags))
    if not bags:
        raise InputFileError(cfg.paths.bags, "no bags for bag_predictions.mp4; run the acquire stage first")
    if cfg.controller.name not in AVOIDANCE:
        raise ConfigError(f"controller.name: unknown controller {cfg.controller.name!r}; "
                          f"expected one of {', '.join(AVOIDANCE)}")
    context, drive = make_context(cfg, model_path), DriveSettings.from_group(cfg.drive)
    jobs = plan(cfg)
    workers = drive.workers or os.cpu_count() or 1
    with StageMonitor("drive") as monitor:
        results = run_all(jobs, context, workers)
        outcomes = [r for r in results if isinstance(r, EpisodeOutcome)]
        frames = {r[0]: (r[1], r[2]) for r in results if isinstance(r, tuple)}
        metrics, rows = summarize(outcomes, list(drive.families))
        tests = score_prototype(frames, outcomes, drive, drive.prototype.rise)
        video = drive.video
        recorded = next(o for o in outcomes if o.job.record)
        label = f"{recorded.job.family} seed {recorded.job.seed}: {cfg.controller.name}"
        video_frames = write_drive_video(out / "drive.mp4", recorded.frames, recorded.obstacles,
                                         recorded.waypoints, label, video.fps, video.frames, video.height)
        video_frames += write_bag_video(out / "bag_predictions.mp4", bags, model,
                                        TopicNames.from_cfg(cfg.robot.topics),
                                        FrameNames.from_cfg(cfg.robot.frames), video.fps,
                                        video.bag_frames, video.height)
        monitor.record(len(outcomes), "episodes")
    write_table(out / "table.csv", rows)
    write_json(out / "prototype.json", tests)
    passed = sum(bool(test["passed"]) for test in tests.values())
    metrics.update({
        "controller": str(cfg.controller.name),
        "episodes": len(outcomes),
        "workers": min(workers, len(jobs)),
        "video_frames": video_frames,
        "prototype_passed": passed,
        "prototype_total": len(tests),
        **{f"prototype_{name}_passed": bool(test["passed"]) for name, test in tests.items()},
        "stage": monitor.summary(),
    })
    write_json(out / "metrics.json", metrics)
    if metrics.get("blind_success_rate", 0.0) > 0:  # such a loop has a free straight leg: it tests nothing
        print("drive: warning: the blind controller closed a loop; check loop.shape", file=sys.stderr)
    print(f"drive: {cfg.controller.name}: camera {metrics.get('camera_success_rate', 0):.2f}, oracle "
          f"{metrics.get('oracle_success_rate', 0):.2f}, blind {metrics.get('blind_success_rate', 0):.2f} "
          f"success; control step {metrics.get('control_step_ms_mean', float('nan')):.2f} ms mean "
          f"({metrics.get('control_step_cpu_ms_mean', float('nan')):.2f} ms CPU); "
          f"prototype {passed}/{len(tests)} passed")


if __name__ == "__main__":
    run_stage("drive", run)
