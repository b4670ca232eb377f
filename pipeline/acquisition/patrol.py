"""Patrol jobs of the acquire stage: waypoint loops of the drive stage's kind (other seeds) in the known
families, driven by a pinned controller on the laser oracle, each loop one bag (sim/rollout/patrol.py).

They add the views a drive meets and the straight runs never show: obstacles passed at an angle,
free floor towards far walls, obstacles that come into view mid-turn. Extract labels them like any
bag; their seeds are the patrol stream of `loop_seed`, apart from the drive stage's validation and test
loops, so no loop a model is chosen or scored on is trained on.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline.acquisition.recording import count, save_recording, sensor_costs
from pipeline.labelling.labels import grid_from_cfg
from pipeline.labelling.oracle import GridGeometry
from pipeline.runtime.config import container, params_hash
from pipeline.runtime.errors import ConfigError, SimulationError
from sim.grid import LabelGrid
from sim.params import ACQUISITION_BEHAVIOUR, FAMILIES, RobotParams, WorldSpec
from sim.rollout.scenarios import PATROL_LOOPS, loop_seed
from sim.types import Recording

if TYPE_CHECKING:  # the simulator is imported in the worker that drives, not by the stage's planning
    from sim.rollout.episode import EpisodeResult

HELDOUT_REASON = "the held-out family is the test split; a patrol there would train on it"


@dataclass(frozen=True)
class PatrolJob:
    """One loop to drive and record; `world_index` is the loop's number, `world_seed` its scenario seed."""

    family: str
    world_index: int
    world_seed: int
    world: dict[str, Any]
    robot: dict[str, Any]
    patrol: dict[str, Any]
    grid: dict[str, Any]  # label geometry: distances, range_edges, threshold (the `grid` group)
    topics: dict[str, str]
    frames: dict[str, str]
    params_hash: str
    recordings: int = 1

    def bag_name(self, recording: int) -> str:
        return f"{self.family}-patrol{self.world_index:03d}-{self.params_hash}"

    @property
    def bag_names(self) -> list[str]:
        return [self.bag_name(0)]


def patrol_settings(cfg: DictConfig) -> dict[str, Any]:
    """`acquire.patrol` with the `loop` group's shape and limits under the keys the patrols have always
    had (`loop`, `control_hz`, `timeout_s`, `max_collisions`): what each job drives by, and, less the
    counts, what its bag's name hashes, so the names did not change when the loop became a group."""
    patrol, loop = container(cfg.acquire.patrol), container(cfg.loop)
    return {**patrol, "loop": loop["shape"], "control_hz": loop["control_hz"], "timeout_s": loop["timeout_s"],
            "max_collisions": loop["max_collisions"]}


def plan_patrols(cfg: DictConfig) -> list[PatrolJob]:
    """`acquire.patrol.loops` loops per family of `acquire.patrol.families`; none without the key."""
    if OmegaConf.select(cfg, "acquire.patrol", default=None) is None:
        return []
    loops = count(cfg, "acquire.patrol.loops")
    if loops == 0:
        return []
    patrol = patrol_settings(cfg)
    heldout = OmegaConf.select(cfg, "acquire.heldout.family", default=None)
    for family in patrol["families"]:
        if family not in FAMILIES:
            raise ConfigError(f"acquire.patrol.families: {family!r} is not one of {FAMILIES}")
        if family == heldout:
            raise ConfigError(f"acquire.patrol.families: {family!r}: {HELDOUT_REASON}")
    world, robot = container(cfg.world), container(cfg.robot)
    grid = grid_from_cfg(cfg).as_dict()  # the grid the model will learn: the oracle driver sees it
    jobs = []
    for family in patrol["families"]:
        family_world = {**world, "family": family}
        # As the straight runs' hash: a change to how worlds are built re-records the patrols in them too.
        shaping = {"seed": int(cfg.seed), "world": family_world, "robot": robot, "grid": grid,
                   "patrol": {k: v for k, v in patrol.items() if k not in ("loops", "families")},
                   "behaviour": ACQUISITION_BEHAVIOUR}
        digest = params_hash(OmegaConf.create(shaping), list(shaping))[:8]
        jobs += [PatrolJob(family, index, loop_seed(int(cfg.seed), family, index, PATROL_LOOPS), family_world,
                           robot, patrol, grid, dict(robot["topics"]), dict(robot["frames"]), digest)
                 for index in range(loops)]
    return jobs


def drive_patrol(job: PatrolJob) -> tuple[Recording, EpisodeResult, tuple[float, float]]:
    """Drive the job's loop: its recording, the episode's scores and the (render, scan) cost."""
    from sim.rollout.episode import Limits
    from sim.rollout.patrol import Disturbance, Disturbed, record_patrol
    from sim.rollout.scenarios import LoopParams, make_scenario
    from sim.simulator import Simulator

    robot = RobotParams.from_dict(job.robot)
    patrol = job.patrol
    loop = LoopParams.from_dict(patrol["loop"], job.family, robot.radius)
    base = WorldSpec.from_dict(job.world, job.world_seed)
    try:
        scenario = make_scenario(job.family, job.world_seed, base, loop)
    except RuntimeError as exc:  # no loop fits the arena with these `loop.shape` settings
        raise SimulationError(f"patrol {job.bag_name(0)}: {exc}") from exc
    geometry = GridGeometry(LabelGrid.from_dict(job.grid), robot.radius, robot.laser.mount_yaw)
    driver = patrol["driver"]
    limits = Limits(1.0 / float(patrol["control_hz"]), float(patrol["timeout_s"]),
                    int(patrol["max_collisions"]), float(driver["goal_tolerance"]))
    controller = geometry.controller(driver, robot)
    shove = patrol["disturbance"]
    if float(shove["rate"]) > 0:
        hold_steps = max(1, round(float(shove["hold_s"]) * float(patrol["control_hz"])))
        controller = Disturbed(controller, Disturbance(float(shove["rate"]), hold_steps),
                               np.random.default_rng(job.world_seed))
    with Simulator(scenario.world(base), robot, scenario.seed, start=scenario.start,
                   extra_obstacles=scenario.obstacles) as sim:
        recording, result = record_patrol(sim, scenario.goals, controller, geometry.laser, limits,
                                          robot.radius)
        costs = sensor_costs(sim)
    return recording, result, costs


def record_patrol_job(job: PatrolJob, out_dir: Path,
                      progress: Any = None) -> tuple[list[dict[str, Any]], tuple[float, float]]:
    """Drive the job's loop and write its bag; its manifest entry and the (render, scan) cost."""
    recording, result, costs = drive_patrol(job)
    entry = save_recording(job, 0, recording, result.path_length, out_dir, progress,
                           loop_closed=result.success)
    return [entry], costs
