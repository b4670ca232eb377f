"""Patrol recordings: a waypoint loop driven on the laser becomes one bag that extract labels like any
other, every frame at the robot's own position; the plan keeps patrol loops apart from drive's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import pipeline.acquire as acquire_module
import pipeline.acquisition.patrol as patrol_module
from pipeline import drive
from pipeline.acquire import plan
from pipeline.acquisition.patrol import plan_patrols, record_patrol_job
from pipeline.bags.reader import read_bag
from pipeline.extraction.labelling import label_bag
from pipeline.extraction.settings import ExtractSettings
from pipeline.labelling.labels import obstacle_table
from pipeline.runtime.config import compose
from pipeline.runtime.errors import ConfigError, SimulationError
from sim.control.motion import Blind, Motion
from sim.params import ACQUISITION_BEHAVIOUR
from sim.rollout.patrol import Disturbance, Disturbed
from sim.rollout.scenarios import PATROL_LOOPS, loop_seed
from sim.types import Pose2D

MOTION = Motion(speed=0.4, gain=1.5, heading_gate=math.radians(25), max_linear=0.5, max_angular=1.0,
                goal_tolerance=0.3)


def test_plan_draws_loops_per_family_on_seeds_the_drive_stage_never_uses() -> None:
    jobs = plan_patrols(compose(["acquire.patrol.loops=2"]))
    assert [(j.family, j.world_index) for j in jobs] == [
        ("sparse", 0), ("sparse", 1), ("dense", 0), ("dense", 1)]
    patrol_seeds = {j.world_seed for j in plan_patrols(compose())}
    drive_seeds = {j.seed for j in drive.plan(compose()) if isinstance(j, drive.EpisodeJob)}
    assert len(patrol_seeds) == len(plan_patrols(compose())) and not patrol_seeds & drive_seeds
    seed = int(compose().seed)
    assert [j.world_seed for j in jobs] == [loop_seed(seed, j.family, j.world_index, PATROL_LOOPS)
                                          for j in jobs]
    assert plan_patrols(compose(["acquire.patrol.loops=0"])) == []


def test_bag_names_follow_what_shapes_a_patrol_and_only_that() -> None:
    base = plan_patrols(compose())[0].params_hash
    assert plan_patrols(compose(["acquire.patrol.loops=3"]))[0].params_hash == base
    assert plan_patrols(compose(["controller=v2"]))[0].params_hash == base  # the evaluated controller
    assert plan_patrols(compose(["acquire.patrol.driver.speed=0.3"]))[0].params_hash != base
    assert plan_patrols(compose(["acquire.patrol.disturbance.rate=0.5"]))[0].params_hash != base
    assert plan_patrols(compose(["grid.threshold=0.8"]))[0].params_hash != base  # the driver's grid
    assert plan_patrols(compose(["loop.shape.side=3.0"]))[0].params_hash != base


def test_plan_refuses_to_patrol_the_heldout_family() -> None:
    with pytest.raises(ConfigError, match=r"acquire\.patrol\.families.*held-out"):
        plan_patrols(compose(["acquire.patrol.families=[sparse,unknown]"]))
    with pytest.raises(ConfigError, match=r"acquire\.patrol\.families: 'forest'"):
        plan_patrols(compose(["acquire.patrol.families=[forest]"]))


def test_a_loop_that_cannot_be_drawn_is_a_simulation_error_naming_the_patrol(tmp_path: Path) -> None:
    cfg = compose(["loop.shape.waypoint_clearance=5.0", "acquire.patrol.loops=1",
                   "acquire.patrol.families=[sparse]"])
    with pytest.raises(SimulationError, match=r"patrol sparse-patrol000-\w+: .*no loop"):
        record_patrol_job(plan_patrols(cfg)[0], tmp_path)
    assert not list(tmp_path.iterdir())


def test_a_patrol_bag_labels_every_frame_at_its_own_position(tmp_path: Path) -> None:
    cfg = compose(["acquire.patrol.loops=1", "acquire.patrol.families=[sparse]"])
    [entry], _ = record_patrol_job(plan_patrols(cfg)[0], tmp_path)
    assert entry["kind"] == "patrol" and entry["loop_closed"] and entry["collisions"] == 0
    settings = ExtractSettings.from_cfg(cfg)
    contents = read_bag(tmp_path / entry["name"], settings.topics, settings.frames,
                        image_size=settings.image_size)
    run = label_bag(contents, settings)
    # Camera, scan and odometry of a step share one instant: no frame is lost to the sync.
    assert len(run.stamps) == entry["frames"] and run.dropped == 0
    assert run.mask[:, 0].all()
    scans = contents.scans
    own = obstacle_table(scans.ranges, scans.beam_angles(run.mount_yaw), settings.edges, settings.threshold,
                         scans.range_min, scans.range_max, settings.min_valid_beam_fraction)
    assert own.invalid == {"nan": 0, "below_min": 0, "above_max": 0} and own.known.all()  # the sim's laser
    np.testing.assert_array_equal(run.labels[:, 0], own.obstacle)
    # Straight stretches label the rows ahead; turns in place leave the far rows unknown.
    known = run.mask[:, :, 0].mean(axis=0)
    assert known[1] > 0.2 and known[-1] < known[1]


def test_disturbance_holds_each_offset_within_the_turn_rate_and_repeats_from_its_seed() -> None:
    # Blind drives straight at a goal dead ahead: every angular velocity is the disturbance alone.
    def driver(rate: float = 0.8, hold: int = 3) -> Disturbed:
        return Disturbed(Blind(MOTION), Disturbance(rate, hold), np.random.default_rng(4))

    pose, goal = Pose2D(0.0, 0.0, 0.0), (5.0, 0.0)
    pushed = driver()
    first = [pushed.act(None, pose, goal).angular for _ in range(9)]
    assert first[0] == first[1] == first[2] and first[3] == first[4] == first[5]
    assert len(set(first)) == 3 and all(0 < abs(w) <= 0.8 for w in first)
    assert pushed.act(None, pose, goal).linear == MOTION.speed  # only the heading is pushed
    strong = driver(rate=5.0, hold=1)
    assert all(abs(strong.act(None, pose, goal).angular) <= 1.0 for _ in range(20))
    replay = driver()
    assert [replay.act(None, pose, goal).angular for _ in range(9)] == first
    held = replay.act(None, pose, goal).angular  # a new offset, to be held for two more steps
    replay.reset()  # a new episode draws a new offset at once instead of finishing the old hold
    assert replay.act(None, pose, goal).angular != held


def test_a_new_behaviour_renames_straight_runs_and_patrols(monkeypatch: pytest.MonkeyPatch) -> None:
    # A change to how worlds are built (ACQUISITION_BEHAVIOUR) must not leave old patrols to be reused.
    before = plan(compose())
    monkeypatch.setattr(acquire_module, "ACQUISITION_BEHAVIOUR", ACQUISITION_BEHAVIOUR + 1)
    monkeypatch.setattr(patrol_module, "ACQUISITION_BEHAVIOUR", ACQUISITION_BEHAVIOUR + 1)
    after = plan(compose())
    assert len(before) == len(after)
    assert all(a.params_hash != b.params_hash for a, b in zip(before, after, strict=True))
    assert {type(j).__name__ for j in after} == {"WorldJob", "PatrolJob"}
