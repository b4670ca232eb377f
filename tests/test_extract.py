"""The extract stage end to end: outputs and metrics, bad inputs reported and skipped, duplicates,
the split by bag, and the dataset schema check."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from omegaconf import DictConfig

from pipeline.bags.names import PARTIAL_SUFFIX, TopicNames
from pipeline.bags.writer import write_bag
from pipeline.dataset.schema import read_dataset
from pipeline.extract import run
from pipeline.extraction.settings import labelling_hash
from pipeline.extraction.splits import assign_splits
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError, NoUsableInputError, SchemaError
from testing.bags import SyntheticRun, robot_names, write_synthetic_bag

TOPICS, FRAMES = robot_names()


def stage_config(paths: list[str], input_dir: Path, *overrides: str) -> DictConfig:
    """The stage's config on the bags in `input_dir`, its outputs where `paths` (the stage_paths fixture) put
    them."""
    return config.compose([*paths, f"extract.input_dir={input_dir}", "extract.preview_frames=4", *overrides])


def write_good_bags(bags: Path, families: list[str]) -> list[Path]:
    return [write_synthetic_bag(bags, f"rec_{i:02d}", SyntheticRun(frames=30, start=10.0 * i),
                                metadata={"family": family, "seed": str(i)})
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


def test_split_is_by_bag_seeded_and_keeps_the_heldout_family_for_test() -> None:
    families = ["dense"] * 10 + ["unknown"] * 3
    splits = assign_splits(families, "unknown", 0.2, seed=7)
    assert splits == assign_splits(families, "unknown", 0.2, seed=7)
    assert splits[10:] == ["test"] * 3
    assert splits[:10].count("val") == 2 and splits[:10].count("train") == 8
    assert assign_splits(families, None, 0.2, seed=7).count("test") == 0  # real-robot configs
    assert assign_splits(["real"], None, 0.2, seed=7) == ["train"]


def test_every_bag_is_on_one_side_of_the_split(tmp_path: Path, stage_paths: list[str]) -> None:
    bags = tmp_path / "bags"
    write_good_bags(bags, ["dense"] * 5 + ["unknown"])
    run(stage_config(stage_paths, bags, "extract.val_fraction=0.4"))
    dataset = read_dataset(tmp_path / "data/dataset.h5")
    seen = [set() for _ in dataset.meta.bag_names]
    for split in ("train", "val", "test"):
        for b in np.unique(dataset.bag_index[dataset.split_indices(split)]):
            seen[b].add(split)
    assert all(len(s) == 1 for s in seen)
    assert dataset.meta.bag_splits.count("val") == 2 and dataset.meta.bag_splits[-1] == "test"


def test_reader_rejects_another_schema_version_or_shape(tmp_path: Path,
                                                         stage_paths: list[str]) -> None:
    write_good_bags(tmp_path / "bags", ["dense"])
    run(stage_config(stage_paths, tmp_path / "bags"))
    path = tmp_path / "data/dataset.h5"
    other_version = tmp_path / "v2.h5"
    shutil.copy(path, other_version)
    with h5py.File(other_version, "a") as f:
        f.attrs["schema_version"] = 2
    with pytest.raises(SchemaError, match="schema version 2"):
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
