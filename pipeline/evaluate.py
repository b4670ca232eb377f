"""Stage `evaluate`: ROC AUC per (distance, range) cell of the ONNX export (what `drive` runs) on
the val split (new worlds of the trained families, and the validation family) and on the held-out
`unknown` family of the test split, overall and per val family, with bootstrap intervals over worlds
(thesis 4.4.1, Fig. 14). The test AUC is reported on its own and feeds no selection."""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig
from sklearn.metrics import roc_curve

from pipeline.dataset.schema import Dataset, read_dataset
from pipeline.evaluation.auc import (
    AUCSummary,
    CellAUC,
    bootstrap_auc,
    cell_auc,
    row_auc_by_negatives,
    summarize,
)
from pipeline.evaluation.figures import plot_auc_heatmaps, plot_predictions, plot_roc
from pipeline.learning.model_io import ONNX_FILE, ExportedModel, load_export
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import build_settings
from pipeline.runtime.csvfile import write_csv
from pipeline.runtime.errors import ConfigError, NoUsableInputError, SchemaError
from pipeline.runtime.monitor import StageMonitor, write_json

SPLIT_NAMES = {"val": "val", "test": "test_unknown"}  # dataset split -> name in metrics and figures
ROC_GRID = np.linspace(0.0, 1.0, 101)                 # common FPR axis of roc.csv, one TPR column per cell


@dataclass
class SplitResult:
    """Predictions of one split and the AUC figures derived from them."""

    indices: np.ndarray
    probs: np.ndarray
    cells: CellAUC
    summary: AUCSummary
    groups: int                            # worlds (recording sessions) behind the frames
    families: dict[str, FamilyResult]      # the same figures on each family's frames alone
    near_miss: np.ndarray                  # (P,) row AUC against the near-miss negatives alone
    clear: np.ndarray                      # (P,) row AUC against the other negatives alone


@dataclass
class FamilyResult:
    """The AUC figures of one family's frames within a split."""

    frames: int
    bags: int
    groups: int
    summary: AUCSummary


def assess(probs: np.ndarray, labels: np.ndarray, mask: np.ndarray, groups: np.ndarray, reps: int,
           rng: np.random.Generator) -> tuple[CellAUC, AUCSummary]:
    """Cell AUCs of (N, P, R) predictions and their summary, with intervals from resampling the frames'
    groups (worlds): frames of one world are alike, so frames would overstate the evidence."""
    cells = cell_auc(probs, labels, mask)
    return cells, summarize(cells, bootstrap_auc(probs, labels, mask, reps, rng, clusters=groups))


def stream(seed: int, name: str) -> np.random.Generator:
    """A generator of its own per bootstrap and figure: adding a family leaves the others' draws alone."""
    return np.random.default_rng([seed, zlib.crc32(name.encode())])


@dataclass(frozen=True)
class EvaluateSettings:
    """The `evaluate` group, typed."""

    threads: int
    batch_size: int                          # frames per forward pass
    bootstrap: int                           # resamples of the worlds for the 95 % intervals
    roc_cells: tuple[tuple[int, int], ...]   # (distance index, range index) of roc.png
    sample_frames: int                       # rows of predictions.png
    near_miss_rows: int                      # a negative with a positive this many rows beyond is a near miss


def run(cfg: DictConfig) -> None:
    ecfg = build_settings(EvaluateSettings, cfg.evaluate, "evaluate")
    torch.set_num_threads(ecfg.threads)
    dataset_path, reports = Path(cfg.paths.dataset), Path(cfg.paths.reports.evaluate)
    seed = int(cfg.seed)
    with StageMonitor("evaluate") as monitor:
        dataset = read_dataset(dataset_path, splits=tuple(SPLIT_NAMES))  # train frames are never used here
        export_path = Path(cfg.paths.model) / ONNX_FILE  # what is deployed is what is scored
        export = load_export(export_path)
        check_compatible(export, dataset, export_path)
        results: dict[str, SplitResult] = {}
        for split in SPLIT_NAMES:
            indices = dataset.split_indices(split)
            if len(indices) == 0:
                continue
            probs = predict(export, dataset.images[indices], ecfg.batch_size)
            results[split] = split_result(dataset, indices, probs, ecfg, seed, SPLIT_NAMES[split])
        if "val" not in results:
            raise NoUsableInputError(f"{dataset_path}: no val frames to evaluate on")
        reports.mkdir(parents=True, exist_ok=True)
        write_auc_csv(reports / "auc.csv", results, dataset)
        write_auc_per_distance_csv(reports / "auc_per_distance.csv", results, dataset)
        plot_auc_heatmaps(reports / "auc_heatmap.png",
                          {SPLIT_NAMES[s]: r.cells.auc for s, r in results.items()},
                          dataset.meta.distances, dataset.meta.range_edges)
        write_roc(reports, results["val"], dataset, list(ecfg.roc_cells))
        write_predictions(reports / "predictions.png", results["val"], dataset, ecfg.sample_frames,
                          stream(seed, "predictions"))
        monitor.record(sum(len(r.indices) for r in results.values()), "frames")
    write_json(reports / "metrics.json", evaluation_metrics(results, dataset, ecfg.bootstrap, monitor))


def split_result(dataset: Dataset, indices: np.ndarray, probs: np.ndarray, ecfg: EvaluateSettings, seed: int,
                 name: str) -> SplitResult:
    """The AUC figures of one split's frames `indices` (predictions `probs`), overall and per family."""
    reps = ecfg.bootstrap
    labels, mask, groups = dataset.labels[indices], dataset.mask[indices], dataset.frame_groups(indices)
    bags = dataset.bag_index[indices]
    frame_family = np.asarray(dataset.meta.bag_families, dtype=object)[bags]
    cells, summary = assess(probs, labels, mask, groups, reps, stream(seed, name))
    names = sorted(set(frame_family))
    families = {}
    for family in names:
        own = frame_family == family
        if len(names) > 1:
            _, summary_of_family = assess(probs[own], labels[own], mask[own], groups[own], reps,
                                          stream(seed, f"{name}/{family}"))
        else:
            summary_of_family = summary  # the split's own frames
        families[family] = FamilyResult(int(own.sum()), len(np.unique(bags[own])), len(set(groups[own])),
                                        summary_of_family)
    near_miss, clear = row_auc_by_negatives(probs, labels, mask, ecfg.near_miss_rows)
    return SplitResult(indices, probs, cells, summary, len(set(groups)), families, near_miss, clear)


def check_compatible(export: ExportedModel, dataset: Dataset, export_path: Path) -> None:
    """The export must predict the dataset's label grid from frames of the dataset's size."""
    meta = dataset.meta
    if export.positions != meta.positions or export.ranges != meta.ranges:
        raise SchemaError(export_path, f"predicts {export.positions}x{export.ranges} cells, the dataset has "
                          f"{meta.positions}x{meta.ranges}; re-run train", field="positions")
    if not (np.allclose(export.distances, meta.distances)
            and np.allclose(export.range_edges, meta.range_edges)):
        raise SchemaError(export_path, "distances/range_edges differ from the dataset's; re-run train",
                          field="distances")
    if tuple(dataset.images.shape[1:3]) != export.image_size:
        raise SchemaError(export_path, f"expects {export.image_size} images, the dataset has "
                          f"{dataset.images.shape[1:3]}; re-run train", field="image_size")


def predict(export: ExportedModel, images: np.ndarray, batch_size: int) -> np.ndarray:
    """Probabilities (N, P, R) of uint8 frames, in batches to bound memory."""
    starts = range(0, len(images), batch_size)
    return np.concatenate([export.predict(images[s:s + batch_size]) for s in starts])


def cell_name(p: int, r: int, dataset: Dataset) -> str:
    return f"d={dataset.meta.distances[p]:.2f}m r={r}"


def write_auc_csv(path: Path, results: dict[str, SplitResult], dataset: Dataset) -> None:
    """One row per split and cell; an undefined AUC is written as NaN, with its class counts."""
    rows = [[SPLIT_NAMES[split], p, f"{dataset.meta.distances[p]:.4f}", r, f"{result.cells.auc[p, r]:.6f}",
             int(result.cells.n_pos[p, r]), int(result.cells.n_neg[p, r])]
            for split, result in results.items() for p, r in np.ndindex(result.cells.auc.shape)]
    write_csv(path, ["split", "distance_index", "distance", "range", "auc", "n_pos", "n_neg"], rows)


def write_auc_per_distance_csv(path: Path, results: dict[str, SplitResult], dataset: Dataset) -> None:
    """One row per intermediary distance: each split's mean AUC over the ranges and its 95 % interval
    (`auc_val`, `auc_val_low`, `auc_val_high`, ...), the table `dvc plots` draws per distance, and the
    same mean against the near-miss negatives alone and against the others (`auc_val_near_miss`,
    `auc_val_clear`): why a row scores what it does."""
    header = ["distance_index", "distance_m"]
    for split in results:
        name = SPLIT_NAMES[split]
        header += [f"auc_{name}", f"auc_{name}_low", f"auc_{name}_high", f"auc_{name}_near_miss",
                   f"auc_{name}_clear"]
    rows = [[p, f"{distance:.4f}", *(f"{value:.6f}" for result in results.values()
                                     for value in (result.summary.per_distance[p],
                                                   *result.summary.per_distance_ci[p],
                                                   result.near_miss[p], result.clear[p]))]
            for p, distance in enumerate(dataset.meta.distances)]
    write_csv(path, header, rows)


def write_roc(reports: Path, result: SplitResult, dataset: Dataset, roc_cells: list[tuple[int, int]]) -> None:
    """roc.png and roc.csv (fpr and one tpr_d<p>_r<r> column per cell, on a common FPR grid)."""
    shape = result.cells.auc.shape
    for p, r in roc_cells:
        if not (0 <= p < shape[0] and 0 <= r < shape[1]):
            raise ConfigError(f"evaluate.roc_cells: cell [{p}, {r}] outside the {shape[0]}x{shape[1]} "
                              "label grid")
    labels, mask = dataset.labels[result.indices], dataset.mask[result.indices]
    curves, columns = {}, {"fpr": ROC_GRID}
    for p, r in roc_cells:
        if not np.isfinite(result.cells.auc[p, r]):
            continue  # one class only: no curve exists
        known = mask[:, p, r]
        fpr, tpr, _ = roc_curve(labels[known, p, r], result.probs[known, p, r])
        curves[cell_name(p, r, dataset)] = (fpr, tpr, float(result.cells.auc[p, r]))
        columns[f"tpr_d{p}_r{r}"] = np.interp(ROC_GRID, fpr, tpr)
    plot_roc(reports / "roc.png", curves)
    write_csv(reports / "roc.csv", list(columns), np.column_stack(list(columns.values())).round(6).tolist())


def write_predictions(path: Path, result: SplitResult, dataset: Dataset, count: int,
                      rng: np.random.Generator) -> None:
    """predictions.png for `count` val frames drawn at random (seeded), in frame order."""
    picks = np.sort(rng.choice(len(result.indices), size=min(count, len(result.indices)), replace=False))
    frames = result.indices[picks]
    titles = [f"frame {dataset.rows[i]} ({dataset.meta.bag_names[dataset.bag_index[i]]})" for i in frames]
    plot_predictions(path, dataset.images[frames], result.probs[picks], dataset.labels[frames],
                     dataset.mask[frames], dataset.meta.distances, dataset.meta.range_edges, titles)


def evaluation_metrics(results: dict[str, SplitResult], dataset: Dataset, reps: int,
                       monitor: StageMonitor) -> dict[str, Any]:
    """Headline means (`mean_auc_val`, `test_unknown_auc_mean`), the val mean of each family
    (`val_auc_<family>`), the worst distance row of each split (`<split>_min_row_auc`), the split sizes
    in worlds (`<split>_groups`) and one detail block per split."""
    val = results["val"].summary
    metrics: dict[str, Any] = {"mean_auc_val": _number(val.mean), "mean_auc_val_ci95": _numbers(val.mean_ci)}
    if "test" in results:
        test = results["test"].summary
        metrics["test_unknown_auc_mean"] = _number(test.mean)
        metrics["test_unknown_auc_mean_ci95"] = _numbers(test.mean_ci)
        metrics["test_families"] = sorted(results["test"].families)
    for family, of_family in results["val"].families.items():
        metrics[f"val_auc_{family}"] = _number(of_family.summary.mean)
        metrics[f"val_auc_{family}_ci95"] = _numbers(of_family.summary.mean_ci)
    train_bags = [b for b, s in enumerate(dataset.meta.bag_splits) if s == "train"]
    metrics["train_groups"] = len({dataset.meta.bag_groups[b] for b in train_bags})
    for split, result in results.items():
        summary = result.summary
        row, worst = _min_row(summary)
        metrics[f"{SPLIT_NAMES[split]}_min_row_auc"] = _number(worst)
        metrics[f"{SPLIT_NAMES[split]}_groups"] = result.groups
        metrics[SPLIT_NAMES[split]] = {
            "frames": len(result.indices),
            "bags": len(np.unique(dataset.bag_index[result.indices])),
            "groups": result.groups,
            "per_family": {family: {"frames": f.frames, "bags": f.bags, "groups": f.groups,
                                    "auc_mean": _number(f.summary.mean),
                                    "auc_mean_ci95": _numbers(f.summary.mean_ci),
                                    "auc_per_range": _numbers(f.summary.per_range)}
                           for family, f in result.families.items()},
            "min_row_distance_m": None if row is None else float(dataset.meta.distances[row]),
            "min_row_auc_ci95": None if row is None else _numbers(summary.per_distance_ci[row]),
            "auc_per_range": _numbers(summary.per_range),
            "auc_per_range_ci95": _numbers(summary.per_range_ci),
            "auc_per_distance": _numbers(summary.per_distance),
            "auc_per_distance_ci95": _numbers(summary.per_distance_ci),
            "nan_cells": len(result.cells.nan_cells),
            "nan_cell_list": [list(c) for c in result.cells.nan_cells],
        }
    metrics.update(distances=[float(d) for d in dataset.meta.distances], bootstrap=reps,
                   inference="ONNX export " + ONNX_FILE, stage=monitor.summary())
    return metrics


def _min_row(summary: AUCSummary) -> tuple[int | None, float]:
    """The distance row with the lowest mean AUC, and that mean (None and NaN when no row has one)."""
    rows = summary.per_distance
    if not np.isfinite(rows).any():
        return None, float("nan")
    row = int(np.nanargmin(rows))
    return row, float(rows[row])


def _number(value: float) -> float | None:
    """JSON has no NaN: an undefined AUC is null (and listed in nan_cell_list)."""
    return round(float(value), 6) if np.isfinite(value) else None


def _numbers(values: np.ndarray) -> list[Any]:
    return [_numbers(v) if np.ndim(v) else _number(v) for v in values]


if __name__ == "__main__":
    run_stage("evaluate", run)
