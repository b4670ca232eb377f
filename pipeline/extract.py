"""The extract stage (thesis 4.2): the bags under `extract.input_dir` -> camera frames labelled from
future laser scans and odometry, in `paths.dataset`; metrics, per-cell CSVs and a preview in
`paths.reports.extract`. With the acquisition's `manifest.json` in that folder it reads exactly the bags
listed there; without one (a folder of real bags), every bag found. Each bag is used once, whatever
its packaging (bag folder, loose `.mcap`, renamed copy)."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline.bags.images import much_smaller
from pipeline.bags.names import content_hash
from pipeline.bags.reader import BagContents
from pipeline.dataset.preview import write_preview
from pipeline.dataset.schema import DatasetMeta
from pipeline.dataset.writer import DatasetWriter
from pipeline.extraction.labelling import read_and_label
from pipeline.extraction.ledger import BagLedger
from pipeline.extraction.manifest import bags_to_read
from pipeline.extraction.preview import preview_counts, preview_indices
from pipeline.extraction.settings import ExtractParams, ExtractSettings, labelling_hash
from pipeline.extraction.splits import assign_splits, bag_family, bag_group
from pipeline.extraction.statistics import LabelStatistics
from pipeline.runtime.cli import run_stage
from pipeline.runtime.csvfile import LF, write_csv
from pipeline.runtime.errors import BagError, ConfigError, NoUsableInputError
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.progress import bar


def _check_image_size(name: str, path: Path, contents: BagContents, settings: ExtractSettings,
                      ledger: BagLedger, write: Callable[[str], None]) -> None:
    """Warn once per bag whose camera frames are far smaller than the model input (they are upscaled)."""
    if contents.camera is None or not much_smaller(contents.camera.recorded_size, settings.image_size):
        return
    (w, h), (model_w, model_h) = contents.camera.recorded_size, settings.image_size
    ledger.small_images[name] = {"topic": settings.topics.image, "recorded": [w, h],
                                 "model": [model_w, model_h]}
    write(f"extract: warning: {path} [{settings.topics.image}]: images are {w}x{h}, far smaller than the "
          f"model input {model_w}x{model_h}; they are upscaled")


def _check_invalid_beams(name: str, path: Path, fraction: float, settings: ExtractSettings,
                        write: Callable[[str], None]) -> None:
    """One line for a bag whose laser is mostly invalid: beyond 1 - min_valid_beam_fraction the typical
    range lacks the valid beams a free label needs, so most of the bag's labels are unknown."""
    if fraction > 1.0 - settings.min_valid_beam_fraction:
        write(f"extract: warning: {path} [{settings.topics.scan}]: {fraction:.0%} of the laser beams in the "
              "span are invalid (NaN, or outside range_min..range_max); ranges without enough valid beams "
              "are unknown")


def _split_families(cfg: DictConfig) -> tuple[str | None, str | None]:
    """The held-out family (all `test`) and the validation family (all `val`); either may be absent
    (configs for real bags have no `acquire` group). One family cannot be both."""
    heldout = OmegaConf.select(cfg, "acquire.heldout.family", default=None)
    validation = OmegaConf.select(cfg, "acquire.validation_family.family", default=None)
    if heldout is not None and heldout == validation:
        raise ConfigError(f"acquire.validation_family.family = {validation!r} is also "
                          "acquire.heldout.family: its bags cannot be both val and test")
    return heldout, validation


def run(cfg: DictConfig) -> None:
    settings, stage = ExtractSettings.from_cfg(cfg), ExtractParams.from_group(cfg.extract)
    heldout, validation = _split_families(cfg)  # checked before any bag is read
    input_dir, report_dir = Path(stage.input_dir), Path(cfg.paths.reports.extract)
    positions, ranges = len(settings.distances), len(settings.edges) - 1
    width, height = settings.image_size
    if not input_dir.is_dir():
        raise NoUsableInputError(f"{input_dir}: no such folder; run the acquire stage first")
    ledger = BagLedger()
    bags = bags_to_read(input_dir, ledger)
    if not bags:
        why = (f"{len(ledger.skipped)} skipped; reasons above" if ledger.skipped
               else "no .bag file, ROS 2 bag folder or loose .mcap/.db3 file in it")
        raise NoUsableInputError(f"{input_dir}: no bag to extract ({why})")
    stats = LabelStatistics(positions, ranges)
    preview: list[tuple[np.ndarray, np.ndarray, np.ndarray, str]] = []
    previews_per_bag = preview_counts(len(bags), stage.preview_frames)
    with StageMonitor("extract") as monitor, \
            DatasetWriter(Path(cfg.paths.dataset), (height, width), positions, ranges,
                          chunk_frames=stage.chunk_frames) as writer, \
            bar(len(bags), "extract", "bag") as progress:
        def write(line: str) -> None:
            progress.write(line, file=sys.stderr)

        for path, n_preview in zip(bags, previews_per_bag, strict=True):
            progress.update()
            name = str(path.relative_to(input_dir))
            try:
                digest = content_hash(path)
                if digest in ledger.by_hash:
                    ledger.duplicates[name] = ledger.by_hash[digest]
                    continue
                contents, labelled = read_and_label(path, settings)
            except BagError as exc:
                ledger.skip(name, exc, write)
                continue
            _check_image_size(name, path, contents, settings, ledger, write)
            n = len(labelled.labels)
            assert labelled.images is not None
            writer.append(labelled.images, labelled.labels, labelled.mask,
                          np.full(n, len(ledger.names), dtype=np.int32), labelled.stamps, labelled.pose)
            for i in preview_indices(n, n_preview):
                preview.append((labelled.images[i], labelled.labels[i], labelled.mask[i], name))
            stats.add(labelled, contents.duplicates, name, straight=contents.metadata.get("kind") != "patrol")
            _check_invalid_beams(name, path, stats.invalid_beam_fraction[name], settings, write)
            ledger.use(name, digest, bag_family(contents.metadata), bag_group(name, contents.metadata))
            elapsed = max(progress.format_dict["elapsed"], 1e-9)
            progress.set_postfix_str(f"{stats.frames / elapsed:.0f} frames/s", refresh=False)
        if not ledger.names:
            raise NoUsableInputError(f"{input_dir}: no usable bag ({len(ledger.skipped)} skipped, "
                                     f"{len(ledger.duplicates)} duplicates; reasons above)")
        splits = assign_splits(ledger.groups, ledger.families, heldout, validation, stage.val_fraction,
                               int(cfg.seed))
        writer.finish(DatasetMeta(
            distances=settings.distances, range_edges=settings.edges, threshold=settings.threshold,
            tolerances=settings.tolerances.as_tuple(), params_hash=labelling_hash(cfg),
            bag_names=ledger.names, bag_hashes=ledger.hashes, bag_families=ledger.families, bag_splits=splits,
            bag_groups=ledger.groups,
        ))
        monitor.record(stats.frames, "frames")
    _write_reports(report_dir, monitor, stats, ledger, splits, settings)
    write_preview(report_dir / "preview.png", preview, settings.distances, settings.edges)


def _write_reports(report_dir: Path, monitor: StageMonitor, stats: LabelStatistics, ledger: BagLedger,
                   splits: list[str], settings: ExtractSettings) -> None:
    stage = monitor.summary()
    metrics = {
        "stage": stage,
        "frames": {"kept": stats.frames, "dropped": stats.dropped_frames,
                   "dropped_by_reason": stats.dropped, "duplicate_messages_dropped": stats.duplicate_messages,
                   "frames_per_s": stage["throughput"]},
        "bags": {"used": len(ledger.names), "skipped": len(ledger.skipped), "skipped_reasons": ledger.skipped,
                 "duplicates_dropped": len(ledger.duplicates), "duplicates": ledger.duplicates,
                 "per_split": {s: splits.count(s) for s in ("train", "val", "test")},
                 "per_family": {f: ledger.families.count(f) for f in sorted(set(ledger.families))},
                 "invalid_beam_fraction": stats.bags_with_invalid_beams(), **ledger.counts()},
        "groups": _group_counts(ledger, splits),
        "labels": stats.summary(),
    }
    write_json(report_dir / "metrics.json", metrics)
    _write_cell_csv(report_dir / "positive_rate.csv", stats.positive / np.maximum(stats.known, 1), settings)
    _write_cell_csv(report_dir / "unknown_fraction.csv", 1.0 - stats.known / max(stats.frames, 1), settings)


def _group_counts(ledger: BagLedger, splits: list[str]) -> dict[str, Any]:
    """Worlds (or recording sessions) per split, and per family and split: the split's unit."""
    by_family: dict[str, dict[str, set[str]]] = {}
    for group, family, split in zip(ledger.groups, ledger.families, splits, strict=True):
        by_family.setdefault(family, {}).setdefault(split, set()).add(group)
    return {
        "per_split": {s: len({g for g, t in zip(ledger.groups, splits, strict=True) if t == s})
                      for s in ("train", "val", "test")},
        "per_family": {f: {s: len(groups) for s, groups in sorted(split_groups.items())}
                       for f, split_groups in sorted(by_family.items())},
    }


def _write_cell_csv(path: Path, values: np.ndarray, settings: ExtractSettings) -> None:
    """One row per distance, one column per range (column 0 = leftmost)."""
    header = ["distance_m", *(f"range_{r}" for r in range(values.shape[1]))]
    rows = [[f"{d:.4f}", *(f"{v:.4f}" for v in row)]
            for d, row in zip(settings.distances, values, strict=True)]
    write_csv(path, header, rows, line_end=LF)


if __name__ == "__main__":
    run_stage("extract", run)
