"""The loop sets' seeds: patrols (trained on), validation loops (chosen on), test and small-obstacle loops
(reported) come from separate streams of `loop_seed`, so no loop is in two sets, whatever the run seed."""

from __future__ import annotations

import pytest

from pipeline import drive
from pipeline.acquisition.patrol import plan_patrols
from pipeline.runtime.config import compose
from sim.rollout.scenarios import (
    PATROL_LOOPS,
    SMALL_LOOPS,
    SMALL_VALIDATION_LOOPS,
    TEST_LOOPS,
    VALIDATION_LOOPS,
    loop_seed,
)


@pytest.mark.parametrize("seed", [0, 7, 11, 2026])
def test_patrol_validation_test_and_small_seeds_are_pairwise_disjoint(seed: int) -> None:
    cfg = compose([f"seed={seed}"])
    patrols = {job.world_seed for job in plan_patrols(cfg)}
    episodes = [job for job in drive.plan(cfg) if isinstance(job, drive.EpisodeJob)]
    sets = {name: {job.seed for job in episodes if job.loops == name}
            for name in ("val", "val_small", "test", "small")}
    loops = cfg.drive.loops
    # every loop of a set is its own (no two families or indices share a seed) ...
    assert len(sets["val"]) == loops.validation * len(cfg.drive.validation_families)
    assert len(sets["val_small"]) == loops.validation_small * len(cfg.drive.validation_families)
    assert len(sets["test"]) == loops.test * len(cfg.drive.families)
    assert len(sets["small"]) == loops.small * len(cfg.drive.families)
    assert len(patrols) == len(plan_patrols(cfg))
    # ... and no loop is in two sets
    seeds = [patrols, *sets.values()]
    assert sum(map(len, seeds)) == len(set().union(*seeds))


def test_patrols_and_drive_loops_draw_from_their_own_streams() -> None:
    cfg = compose(["acquire.patrol.loops=3"])
    assert [job.world_seed for job in plan_patrols(cfg)[:3]] == [
        loop_seed(int(cfg.seed), "sparse", k, PATROL_LOOPS) for k in range(3)]
    episodes = [job for job in drive.plan(cfg) if isinstance(job, drive.EpisodeJob)]
    streams = {"val": VALIDATION_LOOPS, "val_small": SMALL_VALIDATION_LOOPS, "test": TEST_LOOPS,
               "small": SMALL_LOOPS}
    assert all(job.seed == loop_seed(int(cfg.seed), job.family, job.index, streams[job.loops])
               for job in episodes)
    # the blind arm drives the first test loops, the very loops camera and oracle drive
    blind = {(job.family, job.seed) for job in episodes if job.arm == "blind"}
    camera = {(job.family, job.seed) for job in episodes if job.arm == "camera" and job.loops == "test"}
    assert blind and blind <= camera


def test_a_family_outside_the_catalogue_has_no_seed() -> None:
    with pytest.raises(ValueError):
        loop_seed(7, "forest", 0, TEST_LOOPS)
