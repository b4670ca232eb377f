"""The extract stage end to end: outputs and metrics, bad inputs reported and skipped, duplicates,
the split by world (or recording session), and the dataset schema check."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from omegaconf import DictConfig

from pipeline.bags.names import PARTIAL_SUFFIX, TopicNames
from pipeline.bags.writer import write_bag
from pipeline.dataset.schema import Dataset, read_dataset
from pipeline.extract import run
from pipeline.extraction.settings import labelling_hash
from pipeline.extraction.splits import assign_splits, bag_group, session_name
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError, NoUsableInputError, SchemaError
from testing.bags import SyntheticRun, robot_names, write_synthetic_bag
from testing.datasets import SyntheticBag, write_synthetic_dataset

TOPICS, FRAMES = robot_names()


def stage_config(paths: list[str], input_dir: Path, *overrides: str) -> DictConfig:
    """The stage's config on the bags in `input_dir`, its outputs where `paths` (the stage_paths fixture) put
    them."""
    return config.compose([*paths, f"extract.input_dir={input_dir}", "extract.preview_frames=4", *overrides])


def write_good_bags(bags: Path, families: list[str]) -> list[Path]:
    return [write_synthetic_bag(bags, f"rec_{i:02d}", SyntheticRun(frames=30, start=10.0 * i),
                                metadata={"family": family, "world_seed": str(i)})
            for i, family in enumerate(families)]


def write_bad_bags(bags: Path, good: Path) -> dict[str, str]:
    """One bag per failure the stage must report; returns name -> words its reason must contain."""
    incomplete = bags / "incomplete"
    shutil.copytree(good, incomplete)
    (incomplete / "metadata.yaml").unlink()

    truncated = bags / "truncated"
    shutil.copytree(good, truncated)
    storage = next(truncated.glob("*.mcap"))
    storage.write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])

    (bags / "garbage.bag").write_bytes(b"#ROSBAG V2.0\nthis is not a bag")

    write_synthetic_bag(bags, "turtlebot_topics", SyntheticRun(frames=5), robot="turtlebot4")

    swapped = TopicNames(image=TOPICS.image, scan=TOPICS.odom, odom=TOPICS.scan,
                         ground_truth=TOPICS.ground_truth, tf_static=TOPICS.tf_static)
    write_bag(bags / "wrong_type", camera=[], scans=[], odometry=[], ground_truth=[], topics=swapped,
              frames=FRAMES, metadata={})

    (bags / f".partial_one{PARTIAL_SUFFIX}").mkdir()
    return {
        "incomplete": "no metadata.yaml",
        "truncated": "not a readable ROS 2 bag",
        "garbage.bag": "not a readable ROS 1 bag",
        "turtlebot_topics": f"topic {TOPICS.image!r} not found; topics in the bag: /ground_truth_odom, /oakd",
        "wrong_type": "carries nav_msgs/msg/Odometry, expected sensor_msgs/msg/LaserScan",
        f".partial_one{PARTIAL_SUFFIX}": "partial bag",
    }


def test_stage_extracts_good_bags_and_reports_each_bad_one(tmp_path: Path, stage_paths: list[str],
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    bags = tmp_path / "bags"
    good = write_good_bags(bags, ["dense", "dense", "dense", "unknown"])
    shutil.copytree(good[0], bags / "rec_00_copy")  # the same recording twice
    reasons = write_bad_bags(bags, good[0])

    cfg = stage_config(stage_paths, bags)
    run(cfg)

    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert metrics["bags"]["used"] == 4
    assert metrics["bags"]["duplicates"] == {"rec_00_copy": "rec_00"}
    assert set(metrics["bags"]["skipped_reasons"]) == set(reasons)
    for name, words in reasons.items():
        assert words in metrics["bags"]["skipped_reasons"][name], name
    stderr = capsys.readouterr().err
    assert str(bags / "truncated") in stderr and "wrong_type" in stderr

    dataset = read_dataset(tmp_path / "data/dataset.h5")
    assert dataset.meta.bag_names == ["rec_00", "rec_01", "rec_02", "rec_03"]
    assert dataset.meta.bag_families == ["dense", "dense", "dense", "unknown"]
    assert dataset.meta.bag_splits[3] == "test"  # acquire.heldout.family is `unknown`
    assert len(dataset) == 4 * 30 == metrics["frames"]["kept"]
    grid = (cfg.grid.positions, cfg.grid.ranges)
    assert dataset.images.shape[1:] == (cfg.extract.image_height, cfg.extract.image_width, 3)
    assert dataset.labels.shape[1:] == grid
    assert len(set(dataset.meta.bag_hashes)) == 4 and all(len(h) == 64 for h in dataset.meta.bag_hashes)
    assert dataset.meta.params_hash == labelling_hash(cfg)
    assert np.all(np.diff(dataset.meta.range_edges) < 0)
    assert len(metrics["labels"]["unknown_fraction_per_distance"]) == grid[0]
    assert len(metrics["labels"]["positive_rate_per_range"]) == grid[1]
    assert metrics["stage"]["throughput_unit"] == "frames/s"
    for report in ("preview.png", "positive_rate.csv", "unknown_fraction.csv"):
        assert (tmp_path / "reports/extract" / report).stat().st_size > 0


def test_duplicate_messages_are_dropped_and_counted(tmp_path: Path, stage_paths: list[str]) -> None:
    write_synthetic_bag(tmp_path / "bags", "twice", SyntheticRun(frames=20, repeated_frames={3, 7}))
    run(stage_config(stage_paths, tmp_path / "bags"))
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert metrics["frames"]["duplicate_messages_dropped"][TOPICS.image] == 2
    assert metrics["frames"]["kept"] == 20


def test_no_usable_bag_fails_the_stage(tmp_path: Path, stage_paths: list[str]) -> None:
    bags = tmp_path / "bags"
    good = write_synthetic_bag(tmp_path / "elsewhere", "good", SyntheticRun(frames=5))
    write_bad_bags(bags, good)
    with pytest.raises(NoUsableInputError, match="no usable bag"):
        run(stage_config(stage_paths, bags))
    assert not (tmp_path / "data/dataset.h5").exists()
    assert not list((tmp_path / "data").glob(".*.tmp"))


def test_bad_label_parameters_are_config_errors(tmp_path: Path, stage_paths: list[str]) -> None:
    with pytest.raises(ConfigError, match="spacing 'log' unknown"):
        run(stage_config(stage_paths, tmp_path, "grid.spacing=log"))
    with pytest.raises(ConfigError, match="at least 2 positions"):
        run(stage_config(stage_paths, tmp_path, "grid.positions=1"))


def splits_by_group(dataset: Dataset) -> dict[str, set[str]]:
    """The splits each group's frames are in, from the frames themselves (not the per-bag lists)."""
    seen: dict[str, set[str]] = {}
    for split in ("train", "val", "test"):
        for b in np.unique(dataset.bag_index[dataset.split_indices(split)]):
            seen.setdefault(dataset.meta.bag_groups[b], set()).add(split)
    return seen


def test_no_world_straddles_two_splits(tmp_path: Path, stage_paths: list[str],
                                       make_bag: Callable[..., Path]) -> None:
    """Two recordings per world, as acquire makes them: each world lies in one split, the held-out family
    in test, the validation family in val only; val_fraction counts worlds, not bags."""
    worlds = [("dense", seed) for seed in range(6)] + [("unknown", 100), ("novel", 200), ("novel", 201)]
    for i, (family, seed) in enumerate(worlds):
        for recording in range(2):
            make_bag(f"{family}-w{i:02d}-r{recording:02d}", frames=20, start=30.0 * i + 10.0 * recording,
                     metadata={"family": family, "world_seed": str(seed), "recording": str(recording)})
    run(stage_config(stage_paths, tmp_path / "bags", "extract.val_fraction=0.34",
                     "++acquire.validation_family.family=novel"))
    dataset = read_dataset(tmp_path / "data/dataset.h5")
    seen = splits_by_group(dataset)
    assert len(seen) == len(worlds) and all(len(splits) == 1 for splits in seen.values())
    assert dataset.meta.bag_groups.count("dense/world-3") == 2
    split_of = {group: splits.pop() for group, splits in seen.items()}
    assert [split_of[f"dense/world-{s}"] for s in range(6)].count("val") == 2  # round(0.34 * 6) worlds
    assert split_of["unknown/world-100"] == "test"
    assert split_of["novel/world-200"] == split_of["novel/world-201"] == "val"
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert metrics["groups"]["per_split"] == {"train": 4, "val": 4, "test": 1}
    assert metrics["groups"]["per_family"]["novel"] == {"val": 2}


def test_split_index_names_are_one_recording_session() -> None:
    assert session_name("office_run_0.bag") == session_name("office_run_12.bag") == "office_run"
    assert session_name("lab/tour-3") == "lab/tour"
    assert session_name("run_2024-01-31-12-00-00_3.bag") == "run_2024-01-31-12-00-00"
    assert session_name("run_2024-01-31-12-00-00.bag") == "run_2024-01-31-12-00-00"  # a stamp, no index
    assert session_name("rosbag2_2024_01_31-12_00_00") == "rosbag2_2024_01_31-12_00_00"
    assert session_name("hallway") == "hallway" and session_name("42") == "42"
    assert bag_group("a_0.bag", {}) == bag_group("a_1.bag", {}) != bag_group("b_0.bag", {})
    assert bag_group("a_0", {"session": "tuesday"}) == bag_group("b_7", {"session": "tuesday"})
    assert bag_group("x", {"family": "dense", "world_seed": "5"}) != bag_group("x", {"family": "sparse",
                                                                                      "world_seed": "5"})


def test_split_index_bags_of_one_session_share_a_split(tmp_path: Path, stage_paths: list[str],
                                                       make_bag: Callable[..., Path]) -> None:
    """Real bags (no world seed): `office_run_0` and `office_run_1` are one session, whatever the seed."""
    names = ["office_run_0", "office_run_1", "office_run_2", "lab_0", "lab_1", "yard_0", "yard_1"]
    for i, name in enumerate(names):
        make_bag(name, frames=15, start=10.0 * i, metadata={"family": "real"})
    for seed in (0, 1, 2):
        run(stage_config(stage_paths, tmp_path / "bags", "extract.val_fraction=0.34", f"seed={seed}"))
        dataset = read_dataset(tmp_path / "data/dataset.h5")
        seen = splits_by_group(dataset)
        assert sorted(seen) == ["real/session-lab", "real/session-office_run", "real/session-yard"]
        assert all(len(splits) == 1 for splits in seen.values())
        assert [s for splits in seen.values() for s in splits].count("val") == 1


def test_split_is_seeded_and_does_not_depend_on_the_order_of_the_bags() -> None:
    groups = [f"dense/world-{w}" for w in range(10) for _ in range(2)] + ["sparse/world-0", "sparse/world-1",
                                                                         "sparse/world-2", "unknown/world-0"]
    families = [g.split("/")[0] for g in groups]
    splits = assign_splits(groups, families, "unknown", None, 0.2, seed=7)
    by_group = dict(zip(groups, splits, strict=True))
    order = np.random.default_rng(0).permutation(len(groups))
    groups_shuffled, families_shuffled = [groups[i] for i in order], [families[i] for i in order]
    shuffled = assign_splits(groups_shuffled, families_shuffled, "unknown", None, 0.2, seed=7)
    assert dict(zip(groups_shuffled, shuffled, strict=True)) == by_group
    assert [by_group[f"dense/world-{w}"] for w in range(10)].count("val") == 2
    assert [by_group[f"sparse/world-{w}"] for w in range(3)].count("val") == 1  # each family has val worlds
    assert by_group["unknown/world-0"] == "test"
    assert assign_splits(groups, families, "unknown", None, 0.2, seed=8) != splits
    assert assign_splits(groups, families, None, None, 0.2, seed=7).count("test") == 0  # real-robot configs
    assert assign_splits(["real/session-a"], ["real"], None, None, 0.2, seed=7) == ["train"]


def test_the_validation_family_is_val_and_never_drawn_for_train() -> None:
    groups = ["dense/world-0", "dense/world-1", "novel/world-0", "novel/world-1", "unknown/world-0"]
    families = [g.split("/")[0] for g in groups]
    for fraction in (0.0, 0.5, 1.0):
        splits = assign_splits(groups, families, "unknown", "novel", fraction, seed=3)
        assert splits[2:] == ["val", "val", "test"]
        assert "train" in splits[:2]  # val_fraction never empties a trained family


def test_a_validation_family_that_is_also_held_out_is_a_config_error(tmp_path: Path,
                                                                       stage_paths: list[str]) -> None:
    with pytest.raises(ConfigError, match=r"acquire\.validation_family\.family = 'unknown' is also"):
        run(stage_config(stage_paths, tmp_path, "++acquire.validation_family.family=unknown"))


def test_a_world_in_two_splits_is_a_schema_error(tmp_path: Path) -> None:
    leaky = [SyntheticBag("dense", "train", "dense/world-0"), SyntheticBag("dense", "val", "dense/world-0")]
    with pytest.raises(SchemaError, match="group 'dense/world-0' is in both train and val"):
        write_synthetic_dataset(tmp_path / "leaky.h5", frames=20, bags=leaky)
    assert not (tmp_path / "leaky.h5").exists()


def test_reader_rejects_another_schema_version_or_shape(tmp_path: Path,
                                                         stage_paths: list[str]) -> None:
    write_good_bags(tmp_path / "bags", ["dense"])
    run(stage_config(stage_paths, tmp_path / "bags"))
    path = tmp_path / "data/dataset.h5"
    other_version = tmp_path / "v2.h5"
    shutil.copy(path, other_version)
    with h5py.File(other_version, "a") as f:
        f.attrs["schema_version"] = 1  # split by bag, before groups were stored
    with pytest.raises(SchemaError, match="schema version 1"):
        read_dataset(other_version)
    other_shape = tmp_path / "shape.h5"
    shutil.copy(path, other_shape)
    with h5py.File(other_shape, "a") as f:
        f.attrs["distances"] = np.arange(3.0)
    with pytest.raises(SchemaError, match="labels"):
        read_dataset(other_shape)


def test_labels_a_patrol_cannot_place_are_no_odometry_failures(tmp_path: Path,
                                                                stage_paths: list[str]) -> None:
    write_synthetic_bag(tmp_path / "bags", "straight", SyntheticRun(frames=30))
    run(stage_config(stage_paths, tmp_path / "bags"))
    alone = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    off_line = {i: 0.5 for i in range(10, 30)}  # samples 0.5 m beside the line: no label can use them
    write_synthetic_bag(tmp_path / "bags", "patrol", SyntheticRun(frames=30, start=10.0, drift=off_line),
                        metadata={"kind": "patrol", "family": "dense"})
    run(stage_config(stage_paths, tmp_path / "bags"))
    both = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert both["frames"]["kept"] == 60 and both["labels"]["straight_run_frames"] == 30
    labels, alone_labels = both["labels"], alone["labels"]
    assert labels["unplaced_fraction_per_distance"] == alone_labels["unplaced_fraction_per_distance"]
    assert labels["unknown_fraction_per_distance"] != alone_labels["unknown_fraction_per_distance"]
