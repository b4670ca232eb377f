"""The acquire stage: planning, identical bags for any worker count, reuse, the manifest."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline.acquire import acquire, plan, world_seed
from pipeline.bags.names import PARTIAL_SUFFIX, content_hash, find_bags, read_metadata
from pipeline.runtime.config import compose
from pipeline.runtime.errors import ConfigError

SMALL = ["profile=tiny", "acquire.bags=2", "acquire.bags_per_world=1", "acquire.heldout.bags=1",
         "acquire.validation_family.bags=0", "acquire.recording_distance=1.0"]
NO_VALIDATION = "acquire.validation_family.bags=0"
NO_ASSORTED = "acquire.mixed.assorted.bags=0"


def _bag_hashes(directory: Path) -> dict[str, str]:
    return {path.name: content_hash(path) for path in find_bags(directory)}


@pytest.fixture(scope="module")
def one_worker_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("one")
    metrics = acquire(compose([*SMALL, "acquire.workers=1"]), root / "bags", root / "report")
    return root, metrics


def test_plan_splits_bags_into_seeded_worlds() -> None:
    jobs = plan(compose(["acquire.bags=25", "acquire.bags_per_world=10", "acquire.heldout.bags=3",
                         "acquire.patrol.loops=0", NO_VALIDATION, NO_ASSORTED]))
    assert [(j.family, j.recordings, j.recorded_before) for j in jobs] == [
        ("dense", 10, 0), ("dense", 10, 10), ("dense", 5, 20), ("unknown", 3, 0)]
    assert len({j.world_seed for j in jobs}) == len(jobs)
    assert jobs[0].world_seed == world_seed(7, "dense", 0)


def test_plan_rejects_a_heldout_family_equal_to_the_training_family() -> None:
    with pytest.raises(ConfigError, match="heldout"):
        plan(compose(["world=unknown"]))


def test_plan_records_mixed_families_with_their_own_changes_to_the_world() -> None:
    cfg = compose(["acquire.bags=3", "acquire.bags_per_world=2", "acquire.heldout.bags=1", NO_VALIDATION,
                   "acquire.patrol.loops=0", "acquire.mixed.assorted.bags=3",
                   "+acquire.mixed.sparse={bags:3,obstacle_count:[4,6]}"])
    jobs = plan(cfg)
    assert [(j.family, j.recordings) for j in jobs] == [
        ("dense", 2), ("dense", 1), ("assorted", 2), ("assorted", 1), ("sparse", 2), ("sparse", 1),
        ("unknown", 1)]
    assert jobs[2].world["obstacle_count"] == [10, 14]  # the default mix's own count
    sparse = [j for j in jobs if j.family == "sparse"]
    assert sparse[0].world["obstacle_count"] == [4, 6]
    assert jobs[0].world["obstacle_count"] == list(cfg.world.obstacle_count)  # the training world's own
    assert sparse[0].params_hash != jobs[0].params_hash
    with pytest.raises(ConfigError, match=r"acquire\.mixed\.dense"):
        plan(compose(["+acquire.mixed.dense={bags:2}"]))
    with pytest.raises(ConfigError, match=r"acquire\.heldout"):
        plan(compose(["+acquire.mixed.unknown={bags:2}"]))


def test_plan_records_the_validation_family_apart_with_the_training_sizes() -> None:
    small = ["acquire.bags=2", "acquire.bags_per_world=2", "acquire.heldout.bags=1", "acquire.patrol.loops=0",
             NO_ASSORTED]
    jobs = plan(compose([*small, "acquire.validation_family.bags=3"]))
    assert [(j.family, j.recordings) for j in jobs] == [
        ("dense", 2), ("unknown", 1), ("novel", 2), ("novel", 1)]
    novel = [j for j in jobs if j.family == "novel"]  # the family the bags' metadata and manifest carry
    assert all(j.world["family"] == "novel" and j.bag_names[0].startswith("novel-") for j in novel)
    assert novel[0].world["obstacles"] == jobs[0].world["obstacles"]  # the training world's size draws
    assert [j.world_seed for j in novel] == [world_seed(7, "novel", index) for index in range(2)]
    assert "novel" not in {j.family for j in plan(compose([*small, "acquire.validation_family.bags=0"]))}
    with pytest.raises(ConfigError, match=r"acquire\.validation_family: family 'unknown'"):
        plan(compose(["acquire.validation_family.family=unknown"]))  # the test family is never validated on
    with pytest.raises(ConfigError, match=r"acquire\.patrol\.families: 'novel'"):
        plan(compose(["acquire.patrol.families=[sparse,novel]"]))  # nor trained on in the patrols


def test_plan_refuses_obstacles_the_laser_cannot_see() -> None:
    with pytest.raises(ConfigError, match=r"world\.obstacles\.low\.height = 0\.08 m.*robot\.laser"):
        plan(compose(["world.obstacles.low.height=[0.08,0.3]"]))
    with pytest.raises(ConfigError, match=r"world\.obstacles\.post\.radius = \[0\.1, 0\.05\]"):
        plan(compose(["world.obstacles.post.radius=[0.1,0.05]"]))


def test_bag_names_carry_the_recording_parameters() -> None:
    base = plan(compose())[0]
    assert plan(compose(["acquire.bags=999", "acquire.workers=1"]))[0].params_hash == base.params_hash
    assert plan(compose(["acquire.safe_d=0.6"]))[0].params_hash != base.params_hash


def test_manifest_lists_every_bag_with_its_family(one_worker_run: tuple[Path, dict]) -> None:
    root, metrics = one_worker_run
    manifest = json.loads((root / "bags" / "manifest.json").read_text())
    names = {entry["name"] for entry in manifest["bags"]}
    assert names == set(_bag_hashes(root / "bags"))
    assert [(entry["family"], entry["kind"] == "patrol") for entry in manifest["bags"]] == [
        ("dense", False), ("dense", False), ("unknown", False), ("sparse", True)]  # tiny: one patrol loop
    assert all(entry["frames"] > 0 and entry["collisions"] == 0 for entry in manifest["bags"])
    assert metrics["bags"] == 4 and metrics["collisions"] == 0 and metrics["patrol_loops_closed"] == 1.0
    for entry in manifest["bags"]:
        assert read_metadata(root / "bags" / entry["name"])["family"] == entry["family"]


def test_same_bags_for_one_and_two_workers(one_worker_run: tuple[Path, dict], tmp_path: Path) -> None:
    root, _ = one_worker_run
    acquire(compose([*SMALL, "acquire.workers=2"]), tmp_path / "bags", tmp_path / "report")
    assert _bag_hashes(tmp_path / "bags") == _bag_hashes(root / "bags")


def test_more_bags_reuse_the_recorded_ones_and_new_parameters_record_anew(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    acquire(compose([*SMALL, "acquire.workers=1"]), bags, tmp_path / "report")
    first = _bag_hashes(bags)
    stamps = {name: (bags / name).stat().st_mtime_ns for name in first}
    grown = acquire(compose([*SMALL, "acquire.workers=1", "acquire.bags=3"]), bags, tmp_path / "report")
    assert grown["bags_reused"] == 4 and grown["bags_recorded"] == 1
    assert {name: (bags / name).stat().st_mtime_ns for name in first} == stamps
    grown_hashes = _bag_hashes(bags)
    changed = acquire(compose([*SMALL, "acquire.workers=1", "acquire.safe_d=0.6"]), bags, tmp_path / "report")
    # The state machine's bags record anew; the patrol loop does not depend on it and is reused.
    assert changed["bags_reused"] == 1 and changed["bags_recorded"] == 3
    # The other parameters' bags stay on disk, unchanged, outside the manifest.
    assert changed["bags_not_in_plan"] == 4
    assert {name: _bag_hashes(bags)[name] for name in grown_hashes} == grown_hashes
    manifest = json.loads((bags / "manifest.json").read_text())
    assert len(manifest["bags"]) == manifest["planned"] == 4
    assert {entry["name"] for entry in manifest["bags"]} & set(grown_hashes) == {
        name for name in first if "patrol" in name}
    back = acquire(compose([*SMALL, "acquire.workers=1", "acquire.bags=3"]), bags, tmp_path / "report")
    assert back["bags_reused"] == 5 and back["bags_recorded"] == 0 and back["bags_not_in_plan"] == 3


def test_leftover_partial_bags_are_cleaned(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    leftover = bags / f".dense-w000-r00-x{PARTIAL_SUFFIX}"
    leftover.mkdir(parents=True)
    (leftover / "half.mcap").write_bytes(b"\x89MCAP0\r\n")
    acquire(compose([*SMALL, "acquire.workers=1", "acquire.bags=1", "acquire.heldout.bags=0",
                     "acquire.patrol.loops=0"]),
            bags, tmp_path / "report")
    assert not leftover.exists()
