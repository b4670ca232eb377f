"""Evaluation: per-cell AUC against sklearn, NaN for undefined cells, bootstrap, and the stage outputs."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf
from sklearn.metrics import roc_auc_score
from test_train import tiny_cfg

from pipeline import evaluate, train
from pipeline.evaluation.auc import (
    bootstrap_auc,
    cell_auc,
    near_miss_negatives,
    row_auc_by_negatives,
    summarize,
    weighted_auc,
)
from testing.datasets import SyntheticBag, write_synthetic_dataset

# train on three worlds; val: new worlds of the trained family and two of a validation family; test: two
# held-out worlds
EVALUATION_BAGS = [SyntheticBag(family, split, f"{family}/world-{world}") for family, split, world in (
    ("dense", "train", 0), ("dense", "train", 0), ("dense", "train", 1), ("dense", "train", 1),
    ("dense", "train", 2), ("dense", "train", 2), ("dense", "val", 3), ("dense", "val", 3),
    ("dense", "val", 4), ("novel", "val", 5), ("novel", "val", 6), ("unknown", "test", 7),
    ("unknown", "test", 8))]


def test_cell_auc_equals_sklearn_and_is_nan_for_single_class_cells() -> None:
    scores = np.array([0.2, 0.4, 0.6, 0.9, 0.3, 0.7])[:, None, None].repeat(3, axis=2)
    labels = np.zeros((6, 1, 3), np.uint8)
    labels[:, 0, 0] = [0, 0, 1, 1, 1, 0]   # mixed: a real AUC
    labels[:, 0, 1] = 1                     # one class only
    labels[:, 0, 2] = [0, 1, 0, 1, 0, 1]   # mixed, but the mask leaves one class
    mask = np.ones((6, 1, 3), bool)
    mask[[0, 1, 3, 5], 0, 0] = [True, True, True, False]
    mask[[1, 3, 5], 0, 2] = False
    cells = cell_auc(scores, labels, mask)
    known = mask[:, 0, 0]
    assert cells.auc[0, 0] == pytest.approx(roc_auc_score(labels[known, 0, 0], scores[known, 0, 0]))
    assert math.isnan(cells.auc[0, 1]) and math.isnan(cells.auc[0, 2])
    assert cells.nan_cells == [(0, 1), (0, 2)]
    assert (cells.n_pos[0, 2], cells.n_neg[0, 2]) == (0, 3)


def test_cell_auc_is_sklearns_in_every_cell_with_ties_and_unknown_frames() -> None:
    rng = np.random.default_rng(3)
    labels = (rng.random((400, 4, 3)) < 0.3).astype(np.uint8)
    scores = np.round(labels * 0.2 + rng.random((400, 4, 3)), 1)  # coarse: many tied scores
    mask = rng.random((400, 4, 3)) < 0.7
    scores[~mask] = 5.0  # what unknown frames score must not matter
    cells = cell_auc(scores, labels, mask)
    for p, r in np.ndindex(4, 3):
        known = mask[:, p, r]
        assert cells.auc[p, r] == pytest.approx(roc_auc_score(labels[known, p, r], scores[known, p, r]))
    scores[0, 1, 1], mask[0, 1, 1] = np.nan, True  # a diverged network: that cell has no AUC, not a number
    after = cell_auc(scores, labels, mask)
    assert math.isnan(after.auc[1, 1]) and np.isfinite(np.delete(after.auc.ravel(), 1 * 3 + 1)).all()


def test_thesis_example_auc() -> None:
    scores = np.array([0.2, 0.4, 0.6, 0.9])[:, None, None]
    labels = np.array([0, 0, 1, 1], np.uint8)[:, None, None]
    assert cell_auc(scores, labels, np.ones_like(labels, bool)).auc[0, 0] == 1.0
    assert cell_auc(scores[::-1], labels, np.ones_like(labels, bool)).auc[0, 0] == 0.0


def test_weighted_auc_with_unit_weights_is_sklearn_including_ties() -> None:
    rng = np.random.default_rng(1)
    scores = np.round(rng.random(200), 1)  # many ties
    positive = rng.random(200) < 0.3
    unit = weighted_auc(scores, positive, np.ones((1, 200)))[0]
    assert unit == pytest.approx(roc_auc_score(positive, scores))
    counts = rng.multinomial(200, np.full(200, 1 / 200), size=1)[0]
    repeated = np.repeat(np.arange(200), counts)
    expected = roc_auc_score(positive[repeated], scores[repeated])
    assert weighted_auc(scores, positive, counts[None])[0] == pytest.approx(expected)


def test_bootstrap_intervals_bracket_the_estimate_and_are_seeded() -> None:
    rng = np.random.default_rng(2)
    labels = (rng.random((300, 2, 2)) < 0.4).astype(np.uint8)
    scores = labels * 0.3 + rng.random((300, 2, 2))
    mask = rng.random((300, 2, 2)) < 0.9
    labels[:, 1, 1] = 0  # a NaN cell must not poison the means
    cells = cell_auc(scores, labels, mask)
    boot = bootstrap_auc(scores, labels, mask, 100, np.random.default_rng(0))
    summary = summarize(cells, boot)
    assert summary.mean_ci[0] < summary.mean < summary.mean_ci[1]
    assert summary.mean == pytest.approx(np.nanmean(cells.auc))
    assert np.isfinite(summary.per_range[1]) and math.isnan(boot[0, 1, 1])
    np.testing.assert_array_equal(boot, bootstrap_auc(scores, labels, mask, 100, np.random.default_rng(0)))


def test_a_world_repeated_frame_by_frame_is_no_more_evidence_than_once() -> None:
    """Resampling worlds: 40 worlds of 25 identical frames give the intervals of the 40 frames alone,
    where resampling frames would treat them as 1000 independent looks (a far narrower interval)."""
    rng = np.random.default_rng(3)
    labels = (rng.random((40, 2, 2)) < 0.5).astype(np.uint8)
    scores = labels * 0.4 + rng.random((40, 2, 2))
    mask = np.ones((40, 2, 2), bool)
    repeat = np.repeat(np.arange(40), 25)
    alone = bootstrap_auc(scores, labels, mask, 200, np.random.default_rng(0))
    by_world = bootstrap_auc(scores[repeat], labels[repeat], mask[repeat], 200, np.random.default_rng(0),
                             clusters=repeat)
    np.testing.assert_allclose(by_world, alone)
    by_frame = bootstrap_auc(scores[repeat], labels[repeat], mask[repeat], 200, np.random.default_rng(0))
    cells = cell_auc(scores, labels, mask)
    world_ci, frame_ci = summarize(cells, by_world).mean_ci, summarize(cells, by_frame).mean_ci
    assert frame_ci[1] - frame_ci[0] < 0.5 * (world_ci[1] - world_ci[0])
    one_world = bootstrap_auc(scores, labels, mask, 20, np.random.default_rng(0), clusters=np.zeros(40))
    assert np.isnan(one_world).all()  # the spread of one world cannot be estimated


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Train the tiny model on the synthetic dataset, then run the evaluate stage on its export."""
    tmp = tmp_path_factory.mktemp("eval")
    dataset = write_synthetic_dataset(tmp / "dataset.h5", frames=520, bags=EVALUATION_BAGS)
    cfg = tiny_cfg(tmp, dataset)
    train.run(cfg)
    OmegaConf.update(cfg, "paths.reports", {"evaluate": str(tmp / "evaluate")}, merge=True)
    OmegaConf.update(cfg, "evaluate", {
        "bootstrap": 50, "roc_cells": [[0, 0], [3, 1], [5, 2]], "sample_frames": 3,
    }, merge=True)
    evaluate.run(cfg)
    return tmp / "evaluate"


def test_evaluate_writes_metrics_with_val_and_held_out_test_auc(evaluated: Path) -> None:
    metrics = json.loads((evaluated / "metrics.json").read_text())
    assert metrics["mean_auc_val"] > 0.8
    low, high = metrics["mean_auc_val_ci95"]
    assert low <= metrics["mean_auc_val"] <= high
    assert metrics["test_unknown_auc_mean"] is not None and metrics["test_families"] == ["unknown"]
    assert len(metrics["val"]["auc_per_range"]) == 3 and len(metrics["val"]["auc_per_distance"]) == 6
    assert metrics["val"]["nan_cells"] == len(metrics["val"]["nan_cell_list"])
    assert set(metrics["stage"]) >= {"wall_s", "throughput", "peak_rss_mib"}


def test_evaluate_shows_each_val_family_the_worst_row_and_the_worlds_behind_each_split(evaluated: Path
                                                                                       ) -> None:
    metrics = json.loads((evaluated / "metrics.json").read_text())
    val = metrics["val"]
    assert set(val["per_family"]) == {"dense", "novel"}
    assert sum(f["frames"] for f in val["per_family"].values()) == val["frames"] == 5 * 40
    assert (val["per_family"]["dense"]["groups"], val["per_family"]["novel"]["groups"]) == (2, 2)
    for family in ("dense", "novel"):
        assert metrics[f"val_auc_{family}"] == val["per_family"][family]["auc_mean"]
        low, high = metrics[f"val_auc_{family}_ci95"]
        assert low <= high
    # the split's mean pools both families' frames per cell: it is not one of the family means
    assert metrics["val_auc_dense"] != metrics["mean_auc_val"] != metrics["val_auc_novel"]
    for split in ("val", "test_unknown"):
        rows = metrics[split]["auc_per_distance"]
        assert metrics[f"{split}_min_row_auc"] == min(rows)
        assert metrics[split]["min_row_distance_m"] == metrics["distances"][rows.index(min(rows))]
    assert (metrics["train_groups"], metrics["val_groups"], metrics["test_unknown_groups"]) == (3, 4, 2)
    assert metrics["test_families"] == ["unknown"] and "val_auc_unknown" not in metrics


def test_evaluate_writes_per_cell_csv_roc_and_figures(evaluated: Path) -> None:
    with open(evaluated / "auc.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert {r["split"] for r in rows} == {"val", "test_unknown"} and len(rows) == 2 * 6 * 3
    assert set(rows[0]) == {"split", "distance_index", "distance", "range", "auc", "n_pos", "n_neg"}
    header = (evaluated / "roc.csv").read_text().splitlines()[0]
    assert header.startswith("fpr,tpr_d")
    for name in ("auc_heatmap.png", "roc.png", "predictions.png"):
        assert (evaluated / name).stat().st_size > 1000


def test_a_near_miss_is_a_known_negative_with_a_known_positive_just_beyond_in_its_range() -> None:
    labels = np.zeros((1, 5, 2), np.uint8)
    labels[0, 3, 0] = 1                  # range 0: obstacle at row 3
    labels[0, 1, 1] = labels[0, 4, 1] = 1  # range 1: at row 1 and, unknown, at row 4
    mask = np.ones((1, 5, 2), bool)
    mask[0, 4, 1] = False
    near = near_miss_negatives(labels, mask, rows_ahead=2)
    assert near[0, :, 0].tolist() == [False, True, True, False, False]  # rows 1-2 lie 2 and 1 before it
    assert near[0, :, 1].tolist() == [True, False, False, False, False]  # an unknown positive is no evidence


def test_row_auc_by_negatives_separates_the_hard_negatives_from_the_easy_ones() -> None:
    # one row, one range: positives score 0.8; near misses 0.9 (all ranked wrong), the others 0.1
    labels = np.zeros((9, 2, 1), np.uint8)
    labels[:3, 0, 0] = 1                 # positives at row 0
    labels[3:6, 1, 0] = 1                # frames 3-5: free at row 0, the obstacle one row beyond
    scores = np.zeros((9, 2, 1))
    scores[:3, 0, 0], scores[3:6, 0, 0], scores[6:, 0, 0] = 0.8, 0.9, 0.1
    near, clear = row_auc_by_negatives(scores, labels, np.ones((9, 2, 1), bool), rows_ahead=1)
    assert near[0] == 0.0 and clear[0] == 1.0
    assert cell_auc(scores, labels, np.ones((9, 2, 1), bool)).auc[0, 0] == 0.5  # the mix of the two


def test_auc_per_distance_csv_is_each_splits_distance_rows_with_intervals(evaluated: Path) -> None:
    """The table `dvc plots` draws per distance: the metrics' per-distance means, one row per distance."""
    metrics = json.loads((evaluated / "metrics.json").read_text())
    with open(evaluated / "auc_per_distance.csv", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [float(row["distance_m"]) for row in rows] == pytest.approx(metrics["distances"], abs=1e-4)
    for split in ("val", "test_unknown"):
        means = [float(row[f"auc_{split}"]) for row in rows]
        assert means == pytest.approx(metrics[split]["auc_per_distance"], abs=1e-6)
        intervals = [bound for row in rows for bound in (float(row[f"auc_{split}_low"]),
                                                          float(row[f"auc_{split}_high"]))]
        expected = [bound for interval in metrics[split]["auc_per_distance_ci95"] for bound in interval]
        assert intervals == pytest.approx(expected, abs=1e-6)
        for kind in ("near_miss", "clear"):  # AUCs where defined (NaN where a row has no such negatives)
            values = np.array([float(row[f"auc_{split}_{kind}"]) for row in rows])
            assert np.isfinite(values).any() and np.nanmin(values) >= 0 and np.nanmax(values) <= 1
