"""The acquire stage: run the acquisition state machine in generated worlds, one ROS 2 bag per recording.

Work is planned as worlds of `bags_per_world` recordings each, every world seeded from the run's
seed, its family and its index, so the set of bags does not depend on how many workers share them.
`acquire.patrol` adds whole waypoint loops driven on the laser (pipeline/patrol.py), one bag each.
Bags already recorded with the same recording parameters are reused (thesis 4.4.5 "reuse files").
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
import shutil
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline import bagio
from pipeline.cli import run_stage
from pipeline.config import params_hash
from pipeline.errors import ConfigError, SimulationError
from pipeline.monitor import StageMonitor, write_json
from pipeline.patrol import PatrolJob, plan_patrols, record_patrol_job
from pipeline.progress import bar
from pipeline.recording import save_recording, sensor_costs
from sim.params import ACQUISITION_BEHAVIOUR, FAMILIES, AcquisitionParams, RobotParams, WorldSpec

BAGS_DIR = Path("data/bags")
REPORT_DIR = Path("reports/acquire")
MANIFEST = "manifest.json"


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


def world_seed(seed: int, family: str, world_index: int) -> int:
    """A world's seed from the run seed, its family and index: independent of the worker count."""
    sequence = np.random.SeedSequence([seed, FAMILIES.index(family), world_index])
    return int(sequence.generate_state(1)[0])


def plan(cfg: DictConfig) -> list[WorldJob | PatrolJob]:
    """Every world to simulate: the training family, the `mixed` ones (also for training), the held-out
    family (the test split), then the patrols (training)."""
    acquire = cfg.acquire
    per_world = int(acquire.bags_per_world)
    if per_world < 1:
        raise ConfigError(f"acquire.bags_per_world must be >= 1, got {per_world}")
    world = OmegaConf.to_container(cfg.world, resolve=True)
    families = [(world, int(acquire.bags))]
    mixed = OmegaConf.select(cfg, "acquire.mixed", default=None)
    mixed = {} if mixed is None else OmegaConf.to_container(mixed, resolve=True)
    heldout = OmegaConf.select(cfg, "acquire.heldout", default=None)
    extra = [(f"acquire.mixed.{family}", {**changes, "family": family}) for family, changes in mixed.items()]
    if heldout is not None:
        extra.append(("acquire.heldout", OmegaConf.to_container(heldout, resolve=True)))
    for key, changes in extra:
        # A family recorded alongside takes the training world's settings, only the keys it names change.
        family_cfg = {**world, **{k: v for k, v in changes.items() if k != "bags"}}
        if family_cfg["family"] in [f["family"] for f, _ in families]:
            raise ConfigError(f"{key}: family {family_cfg['family']!r} is already recorded by the plan")
        if int(changes["bags"]) > 0:
            families.append((family_cfg, int(changes["bags"])))
    robot = OmegaConf.to_container(cfg.robot, resolve=True)
    acquisition = OmegaConf.to_container(acquire, resolve=True)
    jobs = []
    for family_cfg, bags in families:
        family = str(family_cfg["family"])
        if family not in FAMILIES:
            raise ConfigError(f"world family {family!r} is not one of {FAMILIES}")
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


def record_world(job: WorldJob, out_dir: Path,
                 progress: Any = None) -> tuple[list[dict[str, Any]], tuple[float, float]]:
    """Simulate one world and write its missing bags.

    Returns their manifest entries and the world's (render, scan) cost in seconds, the yardstick
    of the stage's frame rate.
    """
    from sim.acquisition import record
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


def _reusable(job: WorldJob | PatrolJob, out_dir: Path,
              previous: dict[str, dict[str, Any]]) -> list[dict[str, Any]] | None:
    """The world's manifest entries when every one of its bags is already on disk."""
    entries = [previous.get(name) for name in job.bag_names]
    if all(e is not None and (out_dir / e["name"]).is_dir() for e in entries):
        return entries  # type: ignore[return-value]
    return None


_progress_queue: Any = None


def _init_worker(progress: Any) -> None:
    global _progress_queue
    _progress_queue = progress


def _run_job(args: tuple[WorldJob | PatrolJob, Path]) -> tuple[list[dict[str, Any]], tuple[float, float]]:
    job, out_dir = args
    if isinstance(job, PatrolJob):
        return record_patrol_job(job, out_dir, _progress_queue)
    return record_world(job, out_dir, _progress_queue)


def acquire(cfg: DictConfig, out_dir: Path = BAGS_DIR, report_dir: Path = REPORT_DIR) -> dict[str, Any]:
    """Record every planned bag (reusing finished ones), write the manifest and the metrics."""
    out_dir.mkdir(parents=True, exist_ok=True)
    bagio.clean_partial_bags(out_dir)
    jobs = plan(cfg)
    previous = _load_manifest(out_dir)
    entries: dict[int, list[dict[str, Any]]] = {}
    for number, job in enumerate(jobs):
        reused = _reusable(job, out_dir, previous)
        if reused is not None:
            entries[number] = reused
    todo = [number for number in range(len(jobs)) if number not in entries]
    reused_bags = sum(len(e) for e in entries.values())
    workers = int(cfg.acquire.workers) or os.cpu_count() or 1
    with StageMonitor("acquire") as monitor:
        results, frames_recorded = _run_jobs([jobs[i] for i in todo], out_dir, workers)
    for number, (world_entries, _) in zip(todo, results, strict=True):
        entries[number] = world_entries
    bags = [entry for number in range(len(jobs)) for entry in entries[number]]
    _remove_unplanned(out_dir, {entry["name"] for entry in bags})
    write_json(out_dir / MANIFEST, {"seed": int(cfg.seed), "bags": bags})
    monitor.record(frames_recorded, "frames")
    metrics = _metrics(bags, monitor, workers, reused_bags, [costs for _, costs in results])
    write_json(report_dir / "metrics.json", metrics)
    return metrics


def _run_jobs(jobs: list[WorldJob | PatrolJob], out_dir: Path, workers: int
              ) -> tuple[list[tuple[list[dict[str, Any]], tuple[float, float]]], int]:
    """Simulate the worlds over `workers` processes, with a bar of bags done, frames/s and ETA.

    Returns each world's result in plan order and the number of frames recorded.
    """
    progress_bar = bar(sum(job.recordings for job in jobs), "acquire", "bag")
    context = mp.get_context("fork")  # the parent holds no PyBullet client, so forking is safe
    progress = context.Queue()
    args = [(job, out_dir) for job in jobs]
    frames = 0
    try:
        if workers == 1 or len(jobs) <= 1:
            _init_worker(progress)
            results = []
            for arg in args:
                results.append(_run_job(arg))
                frames += _drain(progress, progress_bar)
        else:
            with context.Pool(min(workers, len(jobs)), initializer=_init_worker,
                              initargs=(progress,)) as pool:
                pending = pool.map_async(_run_job, args, chunksize=1)
                while not pending.ready():
                    pending.wait(0.5)
                    frames += _drain(progress, progress_bar)
                results = pending.get()
        frames += _drain(progress, progress_bar)
    finally:
        progress_bar.close()
    return results, frames


def _drain(progress: Any, progress_bar: Any) -> int:
    """Count the bags finished since the last call; the bar shows bags/s, frames/s and the ETA."""
    frames = 0
    while True:
        try:
            count = progress.get_nowait()
        except queue.Empty:
            return frames
        frames += count
        progress_bar.frames = getattr(progress_bar, "frames", 0) + count
        elapsed = max(progress_bar.format_dict["elapsed"], 1e-9)
        progress_bar.set_postfix_str(f"{progress_bar.frames / elapsed:.0f} frames/s", refresh=False)
        progress_bar.update(1)


def _load_manifest(out_dir: Path) -> dict[str, dict[str, Any]]:
    import json

    path = out_dir / MANIFEST
    if not path.exists():
        return {}
    try:
        return {entry["name"]: entry for entry in json.loads(path.read_text())["bags"]}
    except (ValueError, KeyError, TypeError):
        return {}  # an unreadable manifest only costs re-recording


def _remove_unplanned(out_dir: Path, planned: set[str]) -> None:
    """Bags of other parameters or beyond the bag count: the output is exactly the plan."""
    for path in out_dir.iterdir():
        if path.is_dir() and path.name not in planned:
            shutil.rmtree(path)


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
    metrics = acquire(cfg)
    print(f"acquire: {metrics['bags']} bags ({metrics['bags_reused']} reused), {metrics['frames']} frames, "
          f"{metrics['collisions']} collisions, {metrics['frames_per_s']} frames/s")


if __name__ == "__main__":
    run_stage("acquire", run)
