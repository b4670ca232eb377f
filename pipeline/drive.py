"""The drive stage (thesis 4.4.3-4.5): the exported model as the only obstacle sensor of the avoidance
controller on waypoint loops, against the laser oracle (upper bound) and a blind controller (lower
bound); the simulation prototype tests; the drive and bag prediction videos.

Four disjoint loop sets (`SETS`), each from its own seed stream (`loop_seed`): the validation loops of
`drive.validation_families` and their small-obstacle twins (what a model or controller may be chosen on;
never the held-out family), the test loops of `drive.families` and their small-obstacle loops (reported
only). The camera drives every loop, the oracle the first `drive.oracle_loops` of each set, blind the
first `drive.loops.blind` test loops. Each success rate comes with its Wilson 95 % interval, each failed
episode with its class (pipeline/driving/failures.py).

Reads `paths.model` (its ONNX export `model.onnx`, run by onnxruntime) and `paths.bags` when the camera
arm runs (`drive.arms`); drives the `loop` group's loops, the oracle on the `grid` group's threshold;
writes `paths.reports.drive` (`metrics.json`, `table.csv`, `failures.csv`, `episodes.csv`, and with the
camera arm `prototype.json`, `drive.mp4`, `bag_predictions.mp4`; `episodes/` holds the episodes written as
bags).
"""

from __future__ import annotations

import itertools
import os
import shutil
import sys
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from pipeline.bags.images import resize_to_model
from pipeline.bags.names import FrameNames, TopicNames, find_bags
from pipeline.bags.transfer import write_bag_files
from pipeline.driving import prototype
from pipeline.driving.episode_bag import EPISODES, EpisodeBags, EpisodeRecorder, episode_name, record_episode
from pipeline.driving.failures import CLASSES, Failure, FailureSettings, classify
from pipeline.driving.paired import EPISODE_COLUMNS, EPISODES_FILE
from pipeline.driving.settings import DriveSettings, ObstacleShares, PrototypeSettings
from pipeline.driving.video import write_bag_video, write_drive_video
from pipeline.evaluation.intervals import wilson_interval
from pipeline.labelling.labels import grid_from_cfg
from pipeline.labelling.oracle import GridGeometry
from pipeline.learning.model_io import ONNX_FILE, ExportedModel, load_export
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import build_settings, container
from pipeline.runtime.csvfile import write_csv
from pipeline.runtime.errors import ConfigError, InputFileError
from pipeline.runtime.executor import ExecutorSettings, executor_settings, run_jobs, scratch_dir
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.progress import progress
from sim.control.controllers import AVOIDANCE, BLIND, for_camera
from sim.control.motion import Controller
from sim.grid import LabelGrid
from sim.params import FAMILIES, RobotParams, WorldSpec
from sim.rollout.episode import EpisodeResult, Limits, LoopSettings, run_episode
from sim.rollout.scenarios import (
    SMALL_LOOPS,
    SMALL_VALIDATION_LOOPS,
    TEST_LOOPS,
    VALIDATION_LOOPS,
    LoopParams,
    Scenario,
    loop_seed,
    make_scenario,
)
from sim.simulator import Simulator

ARMS = ("camera", "oracle", "blind")  # the model; the laser grid (upper bound); no sensor (lower bound)
# metric prefix -> seed stream of the loop set; `small`: the test families, every obstacle thin or low


@dataclass(frozen=True)
class LoopSet:
    """One loop set: its seed stream, its key in `drive.loops` and `drive.oracle_loops`, whether it is
    driven in `drive.validation_families` (chosen on) or `drive.families` (reported only), and whether
    its obstacles are the small ones (`drive.loop_obstacles.small`: thin posts and low obstacles)."""

    stream: int
    count_key: str
    validation: bool
    small: bool


# metric prefix -> loop set; the small-obstacle sets have a validation twin, so small-obstacle choices
# are made on loops no report scores
SETS = {"val": LoopSet(VALIDATION_LOOPS, "validation", validation=True, small=False),
        "val_small": LoopSet(SMALL_VALIDATION_LOOPS, "validation_small", validation=True, small=True),
        "test": LoopSet(TEST_LOOPS, "test", validation=False, small=False),
        "small": LoopSet(SMALL_LOOPS, "small", validation=False, small=True)}
CAMERA_OUTPUTS = ("prototype.json", "drive.mp4", "bag_predictions.mp4")  # written only with the camera arm
PROTOTYPE_KINDS = ("empty", "distances", "ranges")
FLOOR = "floor:"  # a prototype job's kind prefix: empty floors of the family named after it
WARMUP_CALLS = 3


@dataclass(frozen=True)
class EpisodeJob:
    loops: str  # the loop set: a key of SETS
    family: str
    index: int  # the loop's number in its set and family
    seed: int  # its scenario seed
    arm: str
    record: bool = False  # keep frames for drive.mp4
    bag: bool = False  # write the episode as an MCAP bag (drive.bags)


@dataclass(frozen=True)
class PrototypeJob:
    kind: str


@dataclass
class EpisodeOutcome:
    job: EpisodeJob
    result: EpisodeResult
    loop_length: float
    failure: Failure | None = None
    pairs: tuple[np.ndarray, np.ndarray] | None = None  # camera arm: (predictions, laser grids)
    frames: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]] = field(default_factory=list)
    obstacles: list[tuple[tuple[float, float], float]] = field(default_factory=list)
    waypoints: tuple[tuple[float, float], ...] = ()
    bag: dict[str, bytes] | None = None  # the episode's bag files, when the worker shares no files


@dataclass(frozen=True)
class Context:
    """Everything a worker needs, as plain picklable values."""

    model_path: Path | None  # None: no camera arm, no model loaded
    robot: RobotParams
    world: WorldSpec
    loop_worlds: dict[str, WorldSpec]  # per loop set: the world with its shares of posts and low obstacles
    loops: dict[str, LoopParams]  # per family: the distractor count differs
    limits: Limits
    controller: dict[str, Any]
    grid: LabelGrid  # the `grid` group's: the oracle's cells when no model gives its own
    pair_every: int
    failures: FailureSettings
    prototype: PrototypeSettings
    seed: int
    mirror_average: bool  # each frame's prediction averaged with its mirror's (ExportedModel.predict)
    bags: EpisodeBags  # where the episodes marked `bag` are written


@dataclass(frozen=True)
class Worker:
    """What a drive worker holds: the context and the export (when the camera arm runs), loaded once per
    process, and the grid the oracle computes: the model's with the oracle's threshold."""

    context: Context
    model: ExportedModel | None
    geometry: GridGeometry  # seen from this robot

    @classmethod
    def load(cls, context: Context) -> Worker:
        """Load the export; one thread, as the latency target is per core."""
        robot = context.robot
        if context.model_path is None:
            return cls(context, None, GridGeometry(context.grid, robot.radius, robot.laser.mount_yaw))
        import torch

        torch.set_num_threads(1)
        model = load_export(context.model_path)
        height, width = model.image_size
        for _ in range(WARMUP_CALLS):  # first calls allocate and optimize: not part of the latency
            model.predict(np.zeros((height, width, 3), np.uint8), context.mirror_average)
        grid = LabelGrid(model.distances, model.range_edges, context.grid.threshold)
        return cls(context, model, GridGeometry(grid, robot.radius, robot.laser.mount_yaw))

    def predict(self, rgb: np.ndarray) -> np.ndarray:
        """(P, R) probabilities of one camera frame."""
        if self.model is None:
            raise RuntimeError("the camera arm needs the model: the plan and the context disagree")
        height, width = self.model.image_size
        return self.model.predict(resize_to_model(rgb, width, height), self.context.mirror_average)

    def oracle_grid(self, scan: Any) -> np.ndarray:
        return self.geometry.laser(scan)

    def controller_for(self, arm: str) -> Controller:
        params = self.context.controller
        if arm == "blind":
            params = {**params, "name": BLIND}
        elif arm == "camera":  # its grids place obstacles less exactly than the laser's: a wider berth
            params = for_camera(params)
        return self.geometry.controller(params, self.context.robot)


def scenario_of(job: EpisodeJob, context: Context) -> Scenario:
    return make_scenario(job.family, job.seed, context.loop_worlds[job.loops], context.loops[job.family])


def loop_world(world: WorldSpec, shares: ObstacleShares) -> WorldSpec:
    """`world` with the loop set's shares of posts and low obstacles (the other sizes are the world's)."""
    sizes = world.obstacles
    return replace(world, obstacles=replace(sizes, post=replace(sizes.post, fraction=shares.post),
                                            low=replace(sizes.low, fraction=shares.low)))


def run_job(worker: Worker, job: EpisodeJob | PrototypeJob
            ) -> EpisodeOutcome | tuple[str, np.ndarray, np.ndarray]:
    """One episode with its failure class, or one prototype test's (predictions, laser grids)."""
    context = worker.context
    if isinstance(job, PrototypeJob):
        return job.kind, *_prototype_frames(job.kind, worker)
    scenario = scenario_of(job, context)
    frames: list[tuple[np.ndarray, np.ndarray, tuple[float, float, float]]] = []
    predictions: list[np.ndarray] = []
    truths: list[np.ndarray] = []
    at_contact: list[tuple[np.ndarray, np.ndarray]] = []  # camera arm: (camera, oracle) grids
    steps = itertools.count()
    with Simulator(scenario.world(context.world), context.robot, scenario.seed, start=scenario.start,
                   extra_obstacles=scenario.obstacles) as sim, \
            _recorder(job, worker, scenario, sim) as recorder:
        record = None if recorder is None else recorder.on_step
        on_goal = None if recorder is None else recorder.on_goal
        if job.arm == "camera":
            def observe(s: Simulator) -> np.ndarray:
                return s.camera().rgb

            def on_step(s: Simulator, rgb: np.ndarray, grid: np.ndarray, command: Any) -> None:
                if next(steps) % context.pair_every == 0:
                    predictions.append(grid)
                    truths.append(worker.oracle_grid(s.scan()))
                if job.record:
                    pose = s.ground_truth().pose
                    frames.append((rgb, grid, (pose.x, pose.y, pose.yaw)))
                if record is not None:
                    record(s, rgb, grid, command)

            def on_contact(s: Simulator, grid: np.ndarray) -> None:
                if not at_contact:  # the refused move left the robot where it saw `grid`: scan there
                    at_contact.append((grid, worker.oracle_grid(s.scan())))

            result = run_episode(sim, scenario.goals, worker.controller_for("camera"), observe,
                                 worker.predict, context.limits, context.robot.radius, on_step, on_contact,
                                 on_goal)
        elif job.arm == "oracle":
            result = run_episode(sim, scenario.goals, worker.controller_for("oracle"), Simulator.scan,
                                 worker.oracle_grid, context.limits, context.robot.radius, record,
                                 on_goal=on_goal)
        else:
            result = run_episode(sim, scenario.goals, worker.controller_for("blind"), lambda s: None,
                                 lambda _: None, context.limits, context.robot.radius, record,
                                 on_goal=on_goal)
        if recorder is not None:
            recorder.finish(result)
        obstacles = [((o.x, o.y), o.radius) for o in sim.world.obstacles]
    failure = classify(result, context.failures, context.limits.control_dt,
                       at_contact[0] if at_contact else None, worker.geometry.grid)
    pairs = (np.array(predictions), np.array(truths)) if predictions else None
    if not job.record:
        result.trajectory = []
    return EpisodeOutcome(job, result, scenario.loop_length, failure, pairs, frames,
                          obstacles if job.record else [], scenario.waypoints,
                          None if recorder is None else recorder.files)


def _recorder(job: EpisodeJob, worker: Worker, scenario: Scenario, sim: Simulator
              ) -> AbstractContextManager[EpisodeRecorder | None]:
    """The episode's bag writer (pipeline/driving/episode_bag.py) when the plan marked it, else nothing."""
    if not job.bag:
        return nullcontext(None)
    context = worker.context
    metadata = {"set": job.loops, "family": job.family, "loop": job.index, "seed": job.seed, "arm": job.arm,
                "controller": context.controller["name"]}
    return record_episode(context.bags, episode_name(job.loops, job.family, job.index, job.arm), sim,
                          scenario.goals, context.robot, worker.geometry.grid, job.arm, job.seed, metadata)


def _prototype_frames(kind: str, worker: Worker) -> tuple[np.ndarray, np.ndarray]:
    context = worker.context
    tests = context.prototype
    world = context.world
    if kind == "empty":
        scenes = prototype.empty_scenes(tests.empty_frames, np.random.default_rng([context.seed, 4431]))
    elif kind.startswith(FLOOR):  # the family's look; each view's arena seeded apart, so another floor
        world = replace(world, family=kind.removeprefix(FLOOR))
        scenes = prototype.empty_scenes(tests.floor_frames, np.random.default_rng(
            [context.seed, 4432, FAMILIES.index(world.family)]))
    elif kind == "distances":
        scenes = prototype.distance_scenes(list(tests.distances))
    else:
        scenes = prototype.range_scenes(list(tests.range_distances), tests.range_bearing_deg)
    seen = [prototype.observe(scene, world, context.robot, context.seed + k, worker.predict,
                              worker.geometry)
            for k, scene in enumerate(scenes)]
    return np.array([s[0] for s in seen]), np.array([s[1] for s in seen])


def set_families(drive: DriveSettings) -> dict[str, list[str]]:
    """The families each loop set is driven in."""
    return {name: list(drive.validation_families if loops.validation else drive.families)
            for name, loops in SETS.items()}


def check_settings(drive: DriveSettings, heldout: str | None) -> None:
    """What the plan needs of the `drive` group; one ConfigError naming the key otherwise."""
    for key, families in (("drive.families", drive.families),
                          ("drive.validation_families", drive.validation_families),
                          ("drive.prototype.floor_families", drive.prototype.floor_families)):
        unknown = sorted(set(families) - set(FAMILIES))
        if unknown:
            raise ConfigError(f"{key}: unknown families {unknown}; known: {list(FAMILIES)}")
        if len(set(families)) < len(families):
            raise ConfigError(f"{key}: a family is listed twice: {list(families)}")
    if heldout in drive.validation_families:
        raise ConfigError(f"drive.validation_families: {heldout!r} is the held-out family "
                          "(acquire.heldout.family), the test split: nothing may be chosen on it")
    arms = list(drive.arms)
    if not arms or set(arms) - set(ARMS) or len(set(arms)) < len(arms):
        raise ConfigError(f"drive.arms: expected some of {list(ARMS)}, each once, got {arms}")
    for name in ("standard", "small"):
        shares: ObstacleShares = getattr(drive.loop_obstacles, name)
        if shares.post + shares.low > 1.0:
            raise ConfigError(f"drive.loop_obstacles.{name}: post + low = {shares.post + shares.low:g}: "
                              "expected at most 1")
    loops = drive.loops
    if loops.blind > loops.test:
        raise ConfigError(f"drive.loops.blind = {loops.blind}: blind drives the first test loops, "
                          f"of which there are drive.loops.test = {loops.test}")
    driven_in = set_families(drive)
    if not sum(getattr(loops, s.count_key) * len(driven_in[name]) for name, s in SETS.items()):
        raise ConfigError("drive.loops: no loop to drive (every loop set's count is 0)")


def plan(cfg: DictConfig) -> list[EpisodeJob | PrototypeJob]:
    """Every episode (set x arm x family x loop) and, with the camera arm, the prototype tests: camera and
    oracle episodes first, blind ones last (the fastest), so the workers end together."""
    drive = DriveSettings.from_group(cfg.drive)
    check_settings(drive, str(cfg.acquire.heldout.family))
    camera_counts = {name: int(getattr(drive.loops, s.count_key)) for name, s in SETS.items()}
    counts = {"camera": camera_counts,  # the oracle: the first of each set's loops
              "oracle": {name: min(int(getattr(drive.oracle_loops, s.count_key)), camera_counts[name])
                         for name, s in SETS.items()}}
    families = set_families(drive)
    seed = int(cfg.seed)
    episodes = [EpisodeJob(loops, family, k, loop_seed(seed, family, k, SETS[loops].stream), arm)
                for loops in SETS for arm in ("camera", "oracle") if arm in drive.arms
                for family in families[loops] for k in range(counts[arm][loops])]
    camera = [j for j in episodes if j.arm == "camera"]
    if camera:  # drive.mp4: the first test loop of the video family, else the first camera episode
        shown = next((j for j in camera if (j.loops, j.family) == ("test", drive.video.family)), camera[0])
        episodes = [replace(j, record=True) if j == shown else j for j in episodes]
    blind = [EpisodeJob("test", family, k, loop_seed(seed, family, k, TEST_LOOPS), "blind")
             for family in families["test"] for k in range(drive.loops.blind)]
    prototypes = ([PrototypeJob(kind) for kind in PROTOTYPE_KINDS]
                  + [PrototypeJob(f"{FLOOR}{family}") for family in drive.prototype.floor_families]
                  if camera else [])

    def with_bag(job: EpisodeJob) -> EpisodeJob:  # drive.bags: filmed = drive.mp4's episode, all, none
        wanted = drive.bags == "all" or (drive.bags == "filmed" and job.record)
        return replace(job, bag=True) if wanted else job

    episodes, blind = [with_bag(j) for j in episodes], [with_bag(j) for j in blind]
    return [*episodes, *prototypes, *(blind if "blind" in drive.arms else [])]


def make_context(cfg: DictConfig, model_path: Path | None) -> Context:
    drive = DriveSettings.from_group(cfg.drive)
    loop = build_settings(LoopSettings, cfg.loop, "loop")
    controller = container(cfg.controller)
    robot = RobotParams.from_dict(cfg.robot)
    world = WorldSpec.from_dict(cfg.world, int(cfg.seed))
    shares = drive.loop_obstacles
    return Context(
        model_path=model_path,
        robot=robot,
        world=world,
        loop_worlds={name: loop_world(world, shares.small if loops.small else shares.standard)
                     for name, loops in SETS.items()},
        loops={family: LoopParams.from_shape(loop.shape, family, robot.radius) for family in FAMILIES},
        limits=loop.limits(float(controller["goal_tolerance"])),
        controller=controller,
        grid=grid_from_cfg(cfg),
        pair_every=drive.pair_every,
        failures=drive.failures,
        prototype=drive.prototype,
        seed=int(cfg.seed),
        mirror_average=drive.mirror_average,
        bags=EpisodeBags(TopicNames.from_cfg(cfg.robot.topics), FrameNames.from_cfg(cfg.robot.frames),
                         # Ray's workers may not see paths.reports.drive: their bags come back as bytes
                         Path(cfg.paths.reports.drive) / EPISODES if executor_settings(cfg).shares_files
                         else None),
    )


def run_all(jobs: list[EpisodeJob | PrototypeJob], context: Context, workers: int,
            executor: ExecutorSettings | None = None) -> list[Any]:
    """Results in plan order (so identical for any worker count and executor), with a bar of jobs, rate
    and ETA; `workers` as `drive.workers` (0: one per core, or on Ray as many as the cluster takes)."""
    results: list[Any] = [None] * len(jobs)
    executor = executor or ExecutorSettings()
    if executor.shares_files:
        finished = run_jobs(executor, run_job, jobs, workers, Worker.load, (context,))
    else:  # Ray's workers may not see paths.model: the export goes along, as bytes
        path = context.model_path
        model = None if path is None else (path.name, path.read_bytes())
        finished = run_jobs(executor, run_job, jobs, workers, load_shipped, (context, model))
    for index, result in progress(finished, total=len(jobs), desc="drive", unit="episode"):
        results[index] = result
    return results


def load_shipped(context: Context, model: tuple[str, bytes] | None) -> Worker:
    """`Worker.load` from the export's (file name, bytes), through a scratch copy on the worker's machine."""
    if model is None:
        return Worker.load(context)
    name, data = model
    with scratch_dir("drive-model") as scratch:
        (scratch / name).write_bytes(data)
        return Worker.load(replace(context, model_path=scratch / name))


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def summarize(outcomes: list[EpisodeOutcome], families: dict[str, list[str]]
              ) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """DVC metrics `<set>_<arm>_<figure>_<family>` (and `<set>_<arm>_<figure>` over the set's families),
    each success rate with its Wilson interval `..._ci95`, and the table rows with the failure counts."""
    metrics: dict[str, Any] = {}
    rows = []
    for loops in SETS:
        for arm in ARMS:
            for family in [*families[loops], "all"]:
                group = [o for o in outcomes
                         if (o.job.loops, o.job.arm) == (loops, arm) and family in (o.job.family, "all")]
                if not group:
                    continue
                row = _row(loops, arm, family, group)
                rows.append(row)
                stem, suffix = f"{loops}_{arm}", "" if family == "all" else f"_{family}"
                for key in ("success_rate", "collisions", "waypoints_reached", "time_s", "path_over_shortest",
                            "min_clearance_m"):
                    value = row[key]
                    metrics[f"{stem}_{key}{suffix}"] = round(value, 4) if isinstance(value, float) else value
                metrics[f"{stem}_success_rate{suffix}_ci95"] = [round(row["ci95_low"], 4),
                                                                round(row["ci95_high"], 4)]
                if family == "all":
                    metrics[f"{stem}_failures"] = {kind: row[kind] for kind in (*CLASSES, "stuck")}
    camera = [o.result for o in outcomes if o.job.arm == "camera"]
    for name, clock in (("control_step_ms", "step_ms"), ("control_step_cpu_ms", "step_cpu_ms")):
        steps = np.concatenate([getattr(result, clock) for result in camera] or [np.zeros(0)])
        if len(steps):
            metrics[f"{name}_mean"] = round(float(steps.mean()), 3)
            metrics[f"{name}_p95"] = round(float(np.percentile(steps, 95)), 3)
            metrics[f"{name}_max"] = round(float(steps.max()), 3)
            metrics["control_steps"] = len(steps)
    return metrics, rows


def _row(loops: str, arm: str, family: str, group: list[EpisodeOutcome]) -> dict[str, Any]:
    """One table row: the episodes of a set, arm and family (or all of the set's families)."""
    done = [o for o in group if o.result.success]
    low, high = wilson_interval(len(done), len(group))
    failures = [o.failure for o in group if o.failure is not None]
    return {
        "set": loops, "arm": arm, "family": family, "episodes": len(group), "successes": len(done),
        "success_rate": len(done) / len(group), "ci95_low": low, "ci95_high": high,
        "collisions": int(sum(o.result.collisions for o in group)),
        "waypoints_reached": _mean([o.result.waypoints_reached / o.result.waypoints for o in group]),
        "time_s": _mean([o.result.time_s for o in done]),
        "path_over_shortest": _mean([o.result.path_length / o.loop_length for o in done]),
        "min_clearance_m": float(min(o.result.min_clearance for o in group)),
        **{kind: sum(f.kind == kind for f in failures) for kind in CLASSES},
        "stuck": sum(bool(f.stuck) for f in failures),
    }


def write_table(path: Path, rows: list[dict[str, Any]]) -> None:
    write_csv(path, list(rows[0]), [[round(v, 4) if isinstance(v, float) else v for v in row.values()]
                                    for row in rows])


FAILURE_COLUMNS = ["set", "family", "loop", "seed", "arm", "class", "time_s", "x", "y", "bearing_deg",
                   "touched", "stuck"]


def write_failures(path: Path, outcomes: list[EpisodeOutcome]) -> int:
    """failures.csv: one line per failed episode, in plan order; returns how many."""
    rows = [[o.job.loops, o.job.family, o.job.index, o.job.seed, o.job.arm, o.failure.kind,
             round(o.failure.time_s, 2), round(o.failure.x, 3), round(o.failure.y, 3),
             "" if o.failure.bearing_deg is None else o.failure.bearing_deg, o.failure.touched,
             "" if o.failure.stuck is None else str(o.failure.stuck).lower()]
            for o in outcomes if o.failure is not None]
    write_csv(path, FAILURE_COLUMNS, rows)
    return len(rows)


def write_episodes(path: Path, outcomes: list[EpisodeOutcome]) -> None:
    """episodes.csv: one line per episode, in plan order (what `pipeline.compare_loops` pairs)."""
    rows = [[o.job.loops, o.job.family, o.job.index, o.job.seed, o.job.arm, str(o.result.success).lower(),
             "" if o.failure is None else o.failure.kind, round(o.result.time_s, 2),
             o.result.waypoints_reached] for o in outcomes]
    write_csv(path, EPISODE_COLUMNS, rows)


def score_prototype(frames: dict[str, tuple[np.ndarray, np.ndarray]], outcomes: list[EpisodeOutcome],
                    drive: DriveSettings, threshold: float, memory: dict[str, Any]) -> dict[str, Any]:
    """The four tests of thesis 4.4.3 and the empty floors by name, each with its numbers and pass/fail.
    The floors are scored on the cells the controller's map reads (`memory`: its rows, its threshold;
    without a map, every row at the rise threshold)."""
    proto = drive.prototype
    map_rows = slice(*memory.get("rows", (0, None)))
    map_threshold = float(memory.get("threshold", threshold))
    pairs: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for family in dict.fromkeys([*drive.families, *drive.validation_families]):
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
        "empty_floors": prototype.score_floors(
            {family: frames[f"{FLOOR}{family}"][0] for family in proto.floor_families}, map_rows,
            map_threshold, proto.floor_limit),
    }


def _rate(metrics: dict[str, Any], key: str) -> str:
    if key not in metrics:
        return "-"
    low, high = metrics[f"{key}_ci95"]
    return f"{metrics[key]:.2f} [{low:.2f}, {high:.2f}]"


def _write_shipped_bags(folder: Path, outcomes: list[EpisodeOutcome]) -> int:
    """Write the episode bags workers sent back as bytes (dropping them from the outcomes); returns how
    many episodes have a bag."""
    for outcome in outcomes:
        if outcome.bag is not None:
            job = outcome.job
            write_bag_files(folder / episode_name(job.loops, job.family, job.index, job.arm), outcome.bag)
            outcome.bag = None
    return sum(o.job.bag for o in outcomes)


def run(cfg: DictConfig) -> None:
    out = Path(cfg.paths.reports.drive)
    drive = DriveSettings.from_group(cfg.drive)
    if cfg.controller.name not in AVOIDANCE:
        raise ConfigError(f"controller.name: unknown controller {cfg.controller.name!r}; "
                          f"expected one of {', '.join(AVOIDANCE)}")
    jobs = plan(cfg)  # the settings are checked before anything is loaded
    camera = "camera" in drive.arms
    model_path = Path(cfg.paths.model) / ONNX_FILE  # 4x faster a frame than TorchScript (docs/performance.md)
    model, bags = None, []
    if camera:
        model = load_export(model_path)  # fail here, clearly, before any worker starts
        bags = find_bags(Path(cfg.paths.bags))
        if not bags:
            raise InputFileError(cfg.paths.bags,
                                 "no bags for bag_predictions.mp4; run the acquire stage first")
    else:  # a camera run's outputs left beside this run's would pass for its own; never delete them
        stale = [name for name in CAMERA_OUTPUTS if (out / name).exists()]
        if stale:
            raise ConfigError(f"paths.reports.drive: {out} holds a camera run's {', '.join(stale)}; a run "
                              f"without the camera arm writes elsewhere (paths.reports.drive=<folder>)")
    context = make_context(cfg, model_path if camera else None)
    shutil.rmtree(out / EPISODES, ignore_errors=True)  # the episode bags there are this run's only
    workers = drive.workers or os.cpu_count() or 1
    tests: dict[str, Any] = {}
    video_frames = 0
    with StageMonitor("drive") as monitor:
        results = run_all(jobs, context, drive.workers, executor_settings(cfg))
        outcomes = [r for r in results if isinstance(r, EpisodeOutcome)]
        episode_bags = _write_shipped_bags(out / EPISODES, outcomes)
        metrics, rows = summarize(outcomes, set_families(drive))
        if model is not None:
            frames = {r[0]: (r[1], r[2]) for r in results if isinstance(r, tuple)}
            tests = score_prototype(frames, outcomes, drive, drive.prototype.rise,
                                    dict(context.controller.get("memory") or {}))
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
    failed = write_failures(out / "failures.csv", outcomes)
    write_episodes(out / EPISODES_FILE, outcomes)
    if tests:
        write_json(out / "prototype.json", tests)
    passed = sum(bool(test["passed"]) for test in tests.values())
    metrics.update({
        "controller": str(cfg.controller.name),
        "arms": list(drive.arms),
        "episodes": len(outcomes),
        "failed_episodes": failed,
        "workers": min(workers, len(jobs)),
        "video_frames": video_frames,
        "episode_bags": episode_bags,
        "stage": monitor.summary(),
    })
    if tests:
        metrics.update({"prototype_passed": passed, "prototype_total": len(tests),
                        **{f"prototype_{name}_passed": bool(test["passed"]) for name, test in tests.items()},
                        # per family, for `dvc exp show` and `dvc metrics diff`
                        **{f"floor_false_obstacles_{case['family']}": case["false_obstacle_share"]
                           for case in tests["empty_floors"]["cases"]}})
    write_json(out / "metrics.json", metrics)
    if metrics.get("test_blind_success_rate", 0.0) > 0:  # a loop with a free straight leg: it tests nothing
        print("drive: warning: the blind controller closed a loop; check loop.shape", file=sys.stderr)
    rates = ", ".join(f"{loops} {arm} {_rate(metrics, f'{loops}_{arm}_success_rate')}"
                      for loops in SETS for arm in drive.arms if f"{loops}_{arm}_success_rate" in metrics)
    step = "" if "control_step_ms_mean" not in metrics else (
        f"; control step {metrics['control_step_ms_mean']:.2f} ms mean "
        f"({metrics['control_step_cpu_ms_mean']:.2f} ms CPU)")
    print(f"drive: {cfg.controller.name}: success {rates}; {failed} failed episodes (failures.csv){step}"
          + (f"; prototype {passed}/{len(tests)} passed" if tests else ""))


if __name__ == "__main__":
    run_stage("drive", run)
