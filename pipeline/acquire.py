"""The acquire stage: run the acquisition state machine in generated worlds, one ROS 2 bag per recording.

Work is planned as worlds of `bags_per_world` recordings each, every world seeded from the run's
seed, its family and its index, so the set of bags does not depend on how many workers share them.
Besides the training family (`world`) and the `mixed` ones, `acquire.heldout` records the test family and
`acquire.validation_family` the validation one (new obstacle kinds, the `val` split only); each bag's
metadata names its family, which is how extract splits them.
`acquire.patrol` adds whole waypoint loops driven on the laser (pipeline/acquisition/patrol.py), one bag each.
Bags already recorded with the same recording parameters are reused (thesis 4.4.5 "reuse files"):
`manifest.json` is rewritten as each world finishes, so a killed run resumes where it stopped. Finished
bags the plan does not name (other parameters, or beyond smaller counts) are kept, never deleted, and
listed apart (`not_in_plan`), reusable when the plan grows back; `bags` lists exactly the plan's.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import queue
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline.acquisition.patrol import PatrolJob, plan_patrols, record_patrol_job
from pipeline.acquisition.recording import count, save_recording, sensor_costs
from pipeline.bags.names import MANIFEST
from pipeline.bags.transfer import bag_files, write_bag_files
from pipeline.bags.writer import clean_partial_bags
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import build_settings, container, params_hash
from pipeline.runtime.errors import ConfigError, SimulationError
from pipeline.runtime.executor import ExecutorSettings, executor_settings, run_jobs, scratch_dir, start
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.progress import bar
from sim.params import ACQUISITION_BEHAVIOUR, FAMILIES, AcquisitionParams, RobotParams, WorldSpec


@dataclass(frozen=True)
class WorldJob:
    """One generated world and the recordings to make in it."""

    family: str
    world_index: int
    world_seed: int
    recordings: int
    recorded_before: int  # the family's recordings in the worlds before: where its empty runs fall
    world: dict[str, Any]
    robot: dict[str, Any]
    acquisition: dict[str, Any]
    topics: dict[str, str]
    frames: dict[str, str]
    params_hash: str

    def bag_name(self, recording: int) -> str:
        return f"{self.family}-w{self.world_index:03d}-r{recording:02d}-{self.params_hash}"

    @property
    def bag_names(self) -> list[str]:
        return [self.bag_name(i) for i in range(self.recordings)]


Job = WorldJob | PatrolJob
JobResult = tuple[list[dict[str, Any]], tuple[float, float]]  # manifest entries, (render, scan) seconds
BagFiles = dict[str, dict[str, bytes]]  # bag name -> its files' bytes (transfer.bag_files)


def world_seed(seed: int, family: str, world_index: int) -> int:
    """A world's seed from the run seed, its family and index: independent of the worker count."""
    sequence = np.random.SeedSequence([seed, FAMILIES.index(family), world_index])
    return int(sequence.generate_state(1)[0])


def plan(cfg: DictConfig) -> list[Job]:
    """Every world to simulate: the training family, the `mixed` ones (also for training), the held-out
    family (the test split), the validation family (the val split), then the patrols (training)."""
    check_counts(cfg)
    acquire = cfg.acquire
    per_world = int(acquire.bags_per_world)
    world = container(cfg.world)
    families = [(world, int(acquire.bags))]
    mixed_cfg = OmegaConf.select(cfg, "acquire.mixed", default=None)
    mixed = {} if mixed_cfg is None else container(mixed_cfg)
    extra = [(f"acquire.mixed.{family}", {**changes, "family": family}) for family, changes in mixed.items()]
    for key in ("acquire.heldout", "acquire.validation_family"):
        recorded_apart = OmegaConf.select(cfg, key, default=None)
        if recorded_apart is not None:
            extra.append((key, container(recorded_apart)))
    check_unpatrolled(cfg)
    for key, changes in extra:
        # A family recorded alongside takes the training world's settings, only the keys it names change.
        family_cfg = {**world, **{k: v for k, v in changes.items() if k != "bags"}}
        if family_cfg["family"] in [f["family"] for f, _ in families]:
            raise ConfigError(f"{key}: family {family_cfg['family']!r} is already recorded by the plan")
        if int(changes["bags"]) > 0:
            families.append((family_cfg, int(changes["bags"])))
    robot = container(cfg.robot)
    robot_params = RobotParams.from_dict(robot)
    acquisition = container(acquire)
    jobs = []
    for family_cfg, bags in families:
        family = str(family_cfg["family"])
        if family not in FAMILIES:
            raise ConfigError(f"world family {family!r} is not one of {FAMILIES}")
        check_world(family_cfg, robot_params)
        # What shapes a recording: the world, the robot, the state machine; never bags or workers.
        recording_params = {"seed": int(cfg.seed), "world": family_cfg, "robot": robot,
                            "acquire": asdict(AcquisitionParams.from_dict(acquisition)),
                            "per_world": per_world, "behaviour": ACQUISITION_BEHAVIOUR}
        digest = params_hash(OmegaConf.create(recording_params), list(recording_params))[:8]
        for index in range(math.ceil(bags / per_world)):
            jobs.append(WorldJob(
                family=family, world_index=index, world_seed=world_seed(int(cfg.seed), family, index),
                recordings=min(per_world, bags - index * per_world), recorded_before=index * per_world,
                world=family_cfg, robot=robot,
                acquisition=acquisition, topics=dict(robot["topics"]), frames=dict(robot["frames"]),
                params_hash=digest,
            ))
    return [*jobs, *plan_patrols(cfg)]


def check_counts(cfg: DictConfig) -> None:
    """The counts that size the plan of straight runs (`plan_patrols` checks the loops): one ConfigError
    naming the key before anything on disk is touched, also where the config was not loaded through
    `pipeline.runtime.config.load`'s schema (a direct call, the `+acquire.mixed.<family>` keys)."""
    count(cfg, "acquire.bags")
    count(cfg, "acquire.bags_per_world", minimum=1)
    count(cfg, "acquire.workers")
    for family in OmegaConf.select(cfg, "acquire.mixed", default=None) or {}:
        count(cfg, f"acquire.mixed.{family}.bags")
    for key in ("acquire.heldout", "acquire.validation_family"):
        if OmegaConf.select(cfg, key, default=None) is not None:
            count(cfg, f"{key}.bags")


def check_unpatrolled(cfg: DictConfig) -> None:
    """The validation family is never driven in the training patrols (the held-out one `plan_patrols`
    refuses itself): a ConfigError naming acquire.patrol.families otherwise."""
    patrolled = OmegaConf.select(cfg, "acquire.patrol.families", default=None) or []
    validation = OmegaConf.select(cfg, "acquire.validation_family.family", default=None)
    bags = OmegaConf.select(cfg, "acquire.validation_family.bags", default=0)
    if validation is not None and bags and validation in patrolled and count(cfg, "acquire.patrol.loops"):
        raise ConfigError(f"acquire.patrol.families: {validation!r} is acquire.validation_family.family: "
                          "its worlds are for choosing on, never for training")


def check_world(family_cfg: dict[str, Any], robot: RobotParams) -> None:
    """The world's settings build (`WorldSpec`), and every obstacle stands above the laser: one the laser
    cannot see would be labelled free. A ConfigError naming the key otherwise."""
    spec = build_settings(WorldSpec, family_cfg, "world", seed=0)
    sizes = spec.obstacles
    laser = robot.laser.height_m
    heights = {"low.height": sizes.low.height, "height": sizes.height, "wall.height": sizes.wall.height,
               "brick_wall.height": sizes.brick_wall.height}
    for key, (lowest, _) in heights.items():
        if lowest <= laser:
            raise ConfigError(f"world.obstacles.{key} = {lowest:g} m at its lowest: expected above the laser "
                              f"(robot.laser.height_m = {laser:g} m), which must see every obstacle")


def record_world(job: WorldJob, out_dir: Path,
                 progress: Any = None) -> tuple[list[dict[str, Any]], tuple[float, float]]:
    """Simulate one world and write its missing bags.

    Returns their manifest entries and the world's (render, scan) cost in seconds, the yardstick
    of the stage's frame rate.
    """
    from sim.rollout.recorder import record
    from sim.simulator import Simulator

    robot = RobotParams.from_dict(job.robot)
    spec = WorldSpec.from_dict({k: v for k, v in job.world.items()}, seed=job.world_seed)
    params = AcquisitionParams.from_dict(job.acquisition)
    rng = np.random.default_rng(job.world_seed)
    entries = []
    with Simulator(spec, robot, seed=job.world_seed) as sim:
        for index, recording in enumerate(record(sim, params, job.recordings, rng, job.recorded_before)):
            length = math.dist((recording.start.x, recording.start.y), (recording.goal.x, recording.goal.y))
            entries.append(save_recording(job, index, recording, length, out_dir, progress))
        costs = sensor_costs(sim)
    if len(entries) != job.recordings:
        raise SimulationError(f"world {job.family}#{job.world_index} (seed {job.world_seed}) produced "
                              f"{len(entries)} of {job.recordings} recordings")
    return entries, costs


def _reusable(job: Job, out_dir: Path, known: dict[str, dict[str, Any]]) -> list[dict[str, Any]] | None:
    """The world's manifest entries when every one of its bags is already on disk."""
    entries = [known.get(name) for name in job.bag_names]
    if all(e is not None and (out_dir / e["name"]).is_dir() for e in entries):
        return entries  # type: ignore[return-value]
    return None


@dataclass(frozen=True)
class _Worker:
    """What an acquire worker writes to: the bags folder, and the queue of frames per finished bag."""

    out_dir: Path
    progress: Any


def _run_job(worker: _Worker, job: Job) -> JobResult:
    if isinstance(job, PatrolJob):
        return record_patrol_job(job, worker.out_dir, worker.progress)
    return record_world(job, worker.out_dir, worker.progress)


def _run_job_shipped(worker: _Worker, job: Job) -> tuple[JobResult, BagFiles]:
    """The job recorded into a scratch folder of the worker's machine, its bags sent back as bytes (the
    worker's own folder is unused: it may be on another machine)."""
    with scratch_dir("acquire") as scratch:
        result = _run_job(_Worker(scratch, None), job)
        return result, {entry["name"]: bag_files(scratch / entry["name"]) for entry in result[0]}


def acquire(cfg: DictConfig, out_dir: Path, report_dir: Path) -> dict[str, Any]:
    """Record every planned bag into `out_dir` (reusing finished ones), write the manifest there and the
    metrics into `report_dir`.

    The plan's counts are checked first: a plan that fails them touches nothing on disk.
    """
    jobs = plan(cfg)
    executor = executor_settings(cfg)
    workers = int(cfg.acquire.workers) or os.cpu_count() or 1
    out_dir.mkdir(parents=True, exist_ok=True)
    clean_partial_bags(out_dir)
    known = _load_manifest(out_dir)
    entries: dict[int, list[dict[str, Any]]] = {}
    for number, job in enumerate(jobs):
        reused = _reusable(job, out_dir, known)
        if reused is not None:
            entries[number] = reused
    reused_bags = sum(len(e) for e in entries.values())
    planned = {name for job in jobs for name in job.bag_names}
    not_in_plan = sorted(path.name for path in out_dir.iterdir()
                         if path.is_dir() and not path.name.startswith(".") and path.name not in planned)
    if not_in_plan:
        print(f"acquire: {len(not_in_plan)} bags in {out_dir} are not in this plan "
              "(other parameters or beyond the counts); kept, not used")
    kept = [known[name] for name in not_in_plan if name in known]  # reusable when the plan grows back

    def write_manifest() -> None:
        bags = [entry for number in range(len(jobs)) if number in entries for entry in entries[number]]
        manifest = {"seed": int(cfg.seed), "planned": len(planned), "bags": bags, "not_in_plan": kept}
        write_json(out_dir / MANIFEST, manifest)  # atomic: a full disk names the manifest

    costs: dict[int, tuple[float, float]] = {}

    def finished(number: int, result: JobResult) -> None:
        entries[number], costs[number] = result
        write_manifest()  # a run killed from here on reuses this world

    write_manifest()
    todo = {number: job for number, job in enumerate(jobs) if number not in entries}
    with StageMonitor("acquire") as monitor:
        try:
            frames_recorded = _run_jobs(todo, out_dir, int(cfg.acquire.workers), finished, executor)
        except BaseException:
            clean_partial_bags(out_dir)  # the staging folders of workers stopped mid-bag
            raise
    bags = [entry for number in range(len(jobs)) for entry in entries[number]]
    monitor.record(frames_recorded, "frames")
    metrics = _metrics(bags, monitor, workers, reused_bags, [costs[number] for number in sorted(costs)])
    metrics["bags_not_in_plan"] = len(not_in_plan)
    metrics["executor"] = executor.kind
    write_json(report_dir / "metrics.json", metrics)
    return metrics


def _run_jobs(jobs: dict[int, Job], out_dir: Path, workers: int, finished: Callable[[int, JobResult], None],
              executor: ExecutorSettings) -> int:
    """Simulate the worlds (numbered in plan order) on the executor, `workers` at once (`acquire.workers`:
    0 is one per core, or on Ray as many as the cluster takes), with a bar of bags done, frames/s and
    ETA; `finished(number, result)` as each world is done, in the order they finish.

    Local workers write their bags into `out_dir` themselves; Ray's send them back and they are written
    here, a world's bags before its `finished` (its manifest entries). Returns the number of frames
    recorded. A failing world stops the others and its exception is raised here, an OSError as the
    OSError it was.
    """
    if jobs:  # every bag reused: no cluster needed
        start(executor, workers)
    progress_bar = bar(sum(job.recordings for job in jobs.values()), "acquire", "bag")
    shipped = not executor.shares_files
    progress = None if shipped else mp.get_context("fork").Queue()
    frames = 0

    def drain() -> None:
        nonlocal frames
        if progress is not None:
            frames += _drain(progress, progress_bar)

    numbers = list(jobs)
    results: Iterator[tuple[int, JobResult]]
    if shipped:
        results = _received(run_jobs(executor, _run_job_shipped, list(jobs.values()), workers, _Worker,
                                     (out_dir, None)), out_dir, progress_bar)
    else:
        results = run_jobs(executor, _run_job, list(jobs.values()), workers, _Worker, (out_dir, progress),
                           idle=drain)
    try:
        for index, result in results:
            if shipped:
                frames += sum(entry["frames"] for entry in result[0])
            finished(numbers[index], result)
            drain()
        drain()
    finally:
        progress_bar.close()
    return frames


def _received(results: Iterator[tuple[int, tuple[JobResult, BagFiles]]], out_dir: Path,
              progress_bar: Any) -> Iterator[tuple[int, JobResult]]:
    """Ray's results, each world's bags written into `out_dir` (before the caller lists them in the
    manifest) and counted on the bar."""
    for index, (result, bags) in results:
        for name, files in bags.items():
            if not (out_dir / name).exists():  # as a local worker does: a finished bag is kept
                write_bag_files(out_dir / name, files)
        for entry in result[0]:
            _advance(progress_bar, entry["frames"])
        yield index, result


def _drain(progress: Any, progress_bar: Any) -> int:
    """Count the bags finished since the last call; the bar shows bags/s, frames/s and the ETA."""
    frames = 0
    while True:
        try:
            bag_frames = progress.get_nowait()
        except queue.Empty:
            return frames
        frames += bag_frames
        _advance(progress_bar, bag_frames)


def _advance(progress_bar: Any, bag_frames: int) -> None:
    """One more bag of `bag_frames` frames on the bar."""
    progress_bar.frames = getattr(progress_bar, "frames", 0) + bag_frames
    elapsed = max(progress_bar.format_dict["elapsed"], 1e-9)
    progress_bar.set_postfix_str(f"{progress_bar.frames / elapsed:.0f} frames/s", refresh=False)
    progress_bar.update(1)


def _load_manifest(out_dir: Path) -> dict[str, dict[str, Any]]:

    """The entries of every bag the manifest knows: the last plan's and those it kept."""
    path = out_dir / MANIFEST
    if not path.exists():
        return {}
    try:
        manifest = json.loads(path.read_text())
        return {entry["name"]: entry for entry in [*manifest["bags"], *manifest.get("not_in_plan", [])]}
    except (ValueError, KeyError, TypeError, AttributeError):
        return {}  # an unreadable manifest only costs re-recording


def _metrics(bags: list[dict[str, Any]], monitor: StageMonitor, workers: int, reused: int,
             costs: list[tuple[float, float]]) -> dict[str, Any]:
    timeouts: Counter[str] = Counter()
    for entry in bags:
        timeouts.update(entry["state_timeouts"])
    families = Counter(entry["family"] for entry in bags)
    kinds = Counter(entry["kind"] for entry in bags)
    closed = [entry["loop_closed"] for entry in bags if entry["kind"] == "patrol"]
    summary = monitor.summary()
    frames_recorded = int(monitor.count)
    # The stage's ceiling: every core doing nothing but render + scan, once per recorded frame.
    frames_per_s = frames_recorded / summary["wall_s"] if summary["wall_s"] > 0 else 0.0
    limit: dict[str, float | None] = {"render_ms": None, "scan_ms": None, "limit_frames_per_s": None,
                                      "limit_ratio": None}  # nothing simulated: every bag reused
    if costs:
        render_s, scan_s = (float(np.mean(c)) for c in zip(*costs, strict=True))
        ceiling = min(workers, os.cpu_count() or 1) / (render_s + scan_s)
        limit = {"render_ms": round(1000 * render_s, 3), "scan_ms": round(1000 * scan_s, 3),
                 "limit_frames_per_s": round(ceiling, 2), "limit_ratio": round(frames_per_s / ceiling, 3)}
    return {
        "bags": len(bags),
        "bags_reused": reused,
        "bags_recorded": len(bags) - reused,
        "frames": sum(entry["frames"] for entry in bags),
        "frames_recorded": frames_recorded,
        "frames_per_s": round(frames_per_s, 2),
        **limit,
        "collisions": sum(entry["collisions"] for entry in bags),
        "state_timeouts": dict(sorted(timeouts.items())),
        "bags_per_family": dict(sorted(families.items())),
        "bags_per_kind": dict(sorted(kinds.items())),
        "length_m_total": round(sum(entry["length_m"] for entry in bags), 2),
        "patrol_loops_closed": round(float(np.mean(closed)), 4) if closed else None,  # the laser driver's
        "workers": workers,
        "stage": summary,
    }


def run(cfg: DictConfig) -> None:
    metrics = acquire(cfg, Path(cfg.paths.bags), Path(cfg.paths.reports.acquire))
    print(f"acquire: {metrics['bags']} bags ({metrics['bags_reused']} reused), {metrics['frames']} frames, "
          f"{metrics['collisions']} collisions, {metrics['frames_per_s']} frames/s")


if __name__ == "__main__":
    run_stage("acquire", run)
