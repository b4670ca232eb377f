"""The extract stage (thesis 4.2): the bags under `extract.input_dir` -> camera frames labelled from
future laser scans and odometry, in `data/dataset.h5`; metrics, per-cell CSVs and a preview in
`reports/extract/`. With the acquisition's `manifest.json` in that folder it reads exactly the bags
listed there; without one (a folder of real bags), every bag found. Each bag is used once, whatever
its packaging (bag folder, loose `.mcap`, renamed copy)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pipeline.bags.bagio import (
    MANIFEST,
    PARTIAL_SUFFIX,
    BagContents,
    FrameNames,
    TopicNames,
    content_hash,
    find_bags,
    find_empty_folders,
    read_bag,
)
from pipeline.bags.images import much_smaller
from pipeline.dataset.preview import write_preview
from pipeline.dataset.schema import DatasetMeta, DatasetWriter
from pipeline.labelling.labels import (
    INVALID_KINDS,
    Tolerances,
    forward_progress,
    gather_labels,
    label_distances,
    match_distances,
    obstacle_table,
    range_edges,
    within_recording,
)
from pipeline.labelling.sync import time_table
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import params_hash
from pipeline.runtime.errors import BagError, ConfigError, InputFileError, NoUsableInputError
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.progress import bar

DATASET_PATH = Path("data/dataset.h5")
REPORT_DIR = Path("reports/extract")


@dataclass(frozen=True)
class ExtractSettings:
    """The parameters of labelling, read once from the config."""

    topics: TopicNames
    frames: FrameNames
    distances: np.ndarray
    edges: np.ndarray
    threshold: float
    min_valid_beam_fraction: float  # of a range's beams, for a range without obstacle to count as free
    tolerances: Tolerances
    sync_tolerance: float
    image_size: tuple[int, int]  # width, height
    default_mount_yaw: float  # used when a bag's /tf_static has no base -> laser chain

    @classmethod
    def from_cfg(cls, cfg: DictConfig) -> ExtractSettings:
        ex, robot = cfg.extract, cfg.robot
        try:
            distances = label_distances(float(ex.distance), int(ex.positions), str(ex.spacing))
        except ValueError as exc:
            raise ConfigError(f"extract: {exc}") from exc
        if int(ex.ranges) < 1:
            raise ConfigError(f"extract.ranges must be at least 1, got {ex.ranges}")
        min_valid = float(ex.min_valid_beam_fraction)
        if not 0.0 <= min_valid <= 1.0:
            raise ConfigError(f"extract.min_valid_beam_fraction must lie in [0, 1], got {min_valid}")
        return cls(
            topics=TopicNames.from_cfg(robot.topics),
            frames=FrameNames.from_cfg(robot.frames),
            distances=distances,
            edges=range_edges(math.radians(float(ex.span_deg)), int(ex.ranges)),
            threshold=float(ex.threshold),
            min_valid_beam_fraction=min_valid,
            tolerances=Tolerances(float(ex.tolerance.forward), float(ex.tolerance.lateral),
                                  math.radians(float(ex.tolerance.heading_deg))),
            sync_tolerance=float(ex.sync_tolerance_s),
            image_size=(int(ex.image_width), int(ex.image_height)),
            default_mount_yaw=float(robot.laser.mount_yaw),
        )


@dataclass
class LabelledRun:
    """Labelled anchors (camera frames, or scans when labelling without images) of one bag."""

    stamps: np.ndarray
    pose: np.ndarray
    labels: np.ndarray
    mask: np.ndarray  # (N, P, R): placed, and the sample's range known (enough valid beams)
    placed: np.ndarray  # (N, P): odometry placed a sample d_k ahead (see labels.match_distances)
    within_recording: np.ndarray  # (N, P): the run goes on for d_k (see labels.within_recording)
    images: np.ndarray | None
    dropped: int  # anchors without a scan or odometry within the sync tolerance
    dropped_by_reason: dict[str, int]
    mount_yaw: float
    beams: int  # laser beams within the span, over all the bag's scans
    invalid_beams: dict[str, int]  # of those, the invalid ones by kind (labels.INVALID_KINDS)


def label_scan_odometry(contents: BagContents, settings: ExtractSettings) -> LabelledRun:
    """Labels with each scan as the anchor: the laser/odometry half of extraction, for bags with no
    camera (e.g. the real TurtleBot 4 bag)."""
    return _label(contents, settings, "scan", contents.scans.stamps)


def label_bag(contents: BagContents, settings: ExtractSettings) -> LabelledRun:
    """Labels for every camera frame that has a scan and odometry within the sync tolerance."""
    if contents.camera is None:
        raise ValueError("bag was read without images; use label_scan_odometry")
    return _label(contents, settings, "camera", contents.camera.stamps)


def _label(contents: BagContents, settings: ExtractSettings, anchor: str, anchor_stamps: np.ndarray
           ) -> LabelledRun:
    scans, odometry = contents.scans, contents.odometry
    tol = settings.sync_tolerance
    mount_yaw = settings.default_mount_yaw if contents.laser_mount_yaw is None else contents.laser_mount_yaw
    table = obstacle_table(scans.ranges, scans.beam_angles(mount_yaw), settings.edges, settings.threshold,
                           scans.range_min, scans.range_max, settings.min_valid_beam_fraction)
    samples, _ = time_table("scan", {"scan": scans.stamps, "odom": odometry.stamps}, tol)
    streams = {anchor: anchor_stamps, "scan": scans.stamps, "odom": odometry.stamps}
    anchors, dropped = time_table(anchor, streams, tol)

    progress = forward_progress(odometry.pose)
    anchor_odom, sample_odom = anchors["odom"].to_numpy(), samples["odom"].to_numpy()
    anchor_time = anchors.index.to_numpy()
    # Samples from the anchor's own moment on (its synchronised scan may be slightly earlier).
    first = np.searchsorted(samples.index.to_numpy(), anchor_time - tol, side="left")
    index, valid = match_distances(odometry.pose[anchor_odom], progress[anchor_odom], first,
                                   odometry.pose[sample_odom], progress[sample_odom], settings.distances,
                                   settings.tolerances)
    sample_scan = samples["scan"].to_numpy()
    labels, mask = gather_labels(table.obstacle[sample_scan], table.known[sample_scan], index, valid)
    reachable = within_recording(progress[anchor_odom], first, progress[sample_odom], settings.distances,
                                 settings.tolerances.forward)
    images = None
    if anchor == "camera" and contents.camera is not None:
        images = contents.camera.images[anchors["camera"].to_numpy()]
    return LabelledRun(stamps=anchor_time, pose=odometry.pose[anchor_odom], labels=labels, mask=mask,
                       placed=valid, within_recording=reachable, images=images,
                       dropped=len(anchor_stamps) - len(anchors), dropped_by_reason=dropped,
                       mount_yaw=mount_yaw, beams=table.beams, invalid_beams=table.invalid)


def assign_splits(families: list[str], heldout_family: str | None, val_fraction: float, seed: int
                  ) -> list[str]:
    """Split by bag: the held-out family is `test`; of the others a seeded `val_fraction` is `val`
    (at least one when there are two or more), the rest `train`."""
    splits = ["test" if heldout_family is not None and f == heldout_family else "train" for f in families]
    pool = [i for i, s in enumerate(splits) if s == "train"]
    n_val = round(val_fraction * len(pool))
    if len(pool) >= 2 and val_fraction > 0:
        n_val = min(max(n_val, 1), len(pool) - 1)
    for i in np.random.default_rng(seed).permutation(pool)[:n_val]:
        splits[int(i)] = "val"
    return splits


def bag_family(metadata: dict[str, str]) -> str:
    """The world family a bag was recorded in; bags from outside the simulator have no metadata."""
    return metadata.get("family", "unknown-family" if metadata else "real")


@dataclass
class _BagLedger:
    """Which bags were used, skipped (with the reason) or dropped as duplicates."""

    names: list[str] = field(default_factory=list)
    hashes: list[str] = field(default_factory=list)
    families: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    duplicates: dict[str, str] = field(default_factory=dict)  # bag -> the bag it duplicates
    by_hash: dict[str, str] = field(default_factory=dict)
    not_in_manifest: list[str] = field(default_factory=list)  # on disk, kept from an earlier plan, unused
    small_images: dict[str, dict[str, Any]] = field(default_factory=dict)  # bag -> topic, recorded size

    def skip(self, name: str, exc: BagError, write: Callable[[str], None]) -> None:
        """Record a bag that cannot be used, and say so in one line."""
        self.skipped[name] = exc.reason
        write(f"extract: skipping {exc}")

    def counts(self) -> dict[str, Any]:
        """The `bags` entries of the metrics that `_write_reports` does not write itself."""
        return {"not_in_manifest": len(self.not_in_manifest), "not_in_manifest_names": self.not_in_manifest,
                "small_images": self.small_images}

    def use(self, name: str, digest: str, family: str) -> None:
        self.names.append(name)
        self.hashes.append(digest)
        self.families.append(family)
        self.by_hash[digest] = name


class _Statistics:
    """Running counts for the metrics: known labels per distance, positives per cell, invalid beams."""

    def __init__(self, positions: int, ranges: int) -> None:
        self.frames = 0
        self.straight_frames = 0
        self.dropped_frames = 0
        self.known = np.zeros((positions, ranges), dtype=np.int64)
        self.positive = np.zeros((positions, ranges), dtype=np.int64)
        self.within_recording = np.zeros(positions, dtype=np.int64)
        self.placed = np.zeros(positions, dtype=np.int64)  # known among those within the recording
        self.dropped: dict[str, int] = {}
        self.duplicate_messages: dict[str, int] = {}
        self.beams = 0
        self.invalid_beams = dict.fromkeys(INVALID_KINDS, 0)
        self.masked_by_invalid_beams = 0  # placed labels left unknown: too few valid beams in the range
        self.invalid_beam_fraction: dict[str, float] = {}  # per bag name

    def add(self, run: LabelledRun, duplicates: dict[str, int], name: str, straight: bool) -> None:
        """`straight`: the bag drives straight runs, so a label it cannot place is an odometry or
        tolerance failure; a patrol's turns leave labels unplaced by design and are not counted.
        `name`: the bag's, for its invalid-beam fraction in the metrics."""
        self.frames += len(run.labels)
        self.dropped_frames += run.dropped
        self.known += run.mask.sum(axis=0)
        if straight:
            self.straight_frames += len(run.labels)
            self.within_recording += run.within_recording.sum(axis=0)
            self.placed += (run.within_recording & run.placed).sum(axis=0)
        self.positive += (run.labels.astype(bool) & run.mask).sum(axis=0)
        for key, value in run.dropped_by_reason.items():
            self.dropped[key] = self.dropped.get(key, 0) + value
        for key, value in duplicates.items():
            self.duplicate_messages[key] = self.duplicate_messages.get(key, 0) + value
        self.beams += run.beams
        for key, value in run.invalid_beams.items():
            self.invalid_beams[key] += value
        self.masked_by_invalid_beams += int((run.placed[:, :, None] & ~run.mask).sum())
        self.invalid_beam_fraction[name] = sum(run.invalid_beams.values()) / max(run.beams, 1)

    def summary(self) -> dict[str, Any]:
        with np.errstate(invalid="ignore", divide="ignore"):
            cell_rate = self.positive / self.known
            range_rate = self.positive.sum(axis=0) / self.known.sum(axis=0)
        unknown = 1.0 - self.known[:, 0] / max(self.frames, 1)
        beyond = 1.0 - self.within_recording / max(self.straight_frames, 1)
        # No frame whose run went on for d_k: nothing the odometry could have failed to place.
        placed = self.placed / np.maximum(self.within_recording, 1)
        invalid = sum(self.invalid_beams.values())
        unplaced = np.where(self.within_recording > 0, 1.0 - placed, 0.0)
        return {
            "unknown_fraction_per_distance": [round(float(u), 4) for u in unknown],
            # Of the straight runs' frames: the run had ended (structural), odometry failed the tolerances.
            "straight_run_frames": self.straight_frames,
            "beyond_recording_fraction_per_distance": [round(float(b), 4) for b in beyond],
            "unplaced_fraction_per_distance": [round(float(u), 4) for u in unplaced],
            "positive_rate_per_cell": _rounded(cell_rate),
            "positive_rate_per_range": _rounded(range_rate),
            "positive_rate": round(float(self.positive.sum() / max(self.known.sum(), 1)), 4),
            # Laser beams within the span that were NaN, below range_min or above range_max (REP 117).
            "invalid_beams": {**self.invalid_beams, "total": invalid, "beams": self.beams,
                              "fraction": round(invalid / max(self.beams, 1), 6),
                              "labels_masked": self.masked_by_invalid_beams},
        }

    def bags_with_invalid_beams(self) -> dict[str, float]:
        """Invalid-beam fraction of each bag that had any, worst first (a healthy run lists none)."""
        some = {name: f for name, f in self.invalid_beam_fraction.items() if f > 0}
        return {name: round(some[name], 6) for name in sorted(some, key=lambda n: -some[n])}


def _rounded(array: np.ndarray) -> Any:
    """Nested lists for JSON; None where the rate is undefined (no known label)."""
    if array.ndim == 1:
        return [None if math.isnan(v) else round(float(v), 4) for v in array]
    return [_rounded(row) for row in array]


def _preview_counts(n_bags: int, n_frames: int) -> np.ndarray:
    """How many preview frames to take from each bag: spread evenly over the bags."""
    if n_bags == 0 or n_frames <= 0:
        return np.zeros(n_bags, dtype=int)
    picks = np.linspace(0, n_bags - 1, n_frames).round().astype(int)
    return np.bincount(picks, minlength=n_bags)


def _read_and_label(path: Path, settings: ExtractSettings) -> tuple[BagContents, LabelledRun]:
    contents = read_bag(path, settings.topics, settings.frames, image_size=settings.image_size)
    labelled = label_bag(contents, settings)
    if len(labelled.labels) == 0:
        raise BagError(path, f"no camera frame has a scan and odometry within {settings.sync_tolerance} s")
    return contents, labelled


def _warn(line: str) -> None:
    print(line, file=sys.stderr)


def read_manifest(path: Path) -> tuple[list[str], int | None]:
    """The bag names an acquisition's `manifest.json` lists, and how many it planned (None when it does
    not say). Anything else than `{"bags": [{"name": ...}, ...], "planned": N, ...}` is an
    InputFileError naming the file and what is wrong: extraction never guesses which bags are meant."""
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, f"not valid JSON ({exc})") from None
    if not isinstance(manifest, dict):
        raise InputFileError(path, f"expected a JSON object, found {type(manifest).__name__}")
    entries = manifest.get("bags")
    if not isinstance(entries, list):
        raise InputFileError(path, "missing or not a list", field="bags")
    names: list[str] = []
    for i, entry in enumerate(entries):
        name = entry.get("name") if isinstance(entry, dict) else None
        if not isinstance(name, str) or not name or Path(name).name != name or name in (".", ".."):
            raise InputFileError(path, f"entry {i} has no bag folder name (got {entry!r:.80})",
                                 field=f"bags[{i}].name")
        if name in names:
            raise InputFileError(path, f"bag {name!r} is listed twice", field=f"bags[{i}].name")
        names.append(name)
    planned = manifest.get("planned")
    if planned is not None and (isinstance(planned, bool) or not isinstance(planned, int) or planned < 0):
        raise InputFileError(path, f"expected a count of bags, found {planned!r:.80}", field="planned")
    return names, planned


def _bags_to_read(input_dir: Path, ledger: _BagLedger) -> list[Path]:
    """The bags to extract. With the acquisition's manifest: exactly those it lists (a listed bag
    missing on disk is skipped with the reason; bags it does not list are kept from an earlier plan
    and counted, not used). Without one (a folder of real bags): every bag found, and each folder
    holding no bag is named and skipped."""
    for partial in sorted(input_dir.glob(f".*{PARTIAL_SUFFIX}")):
        ledger.skipped[partial.name] = "partial bag: its writer has not finished (or was killed)"
    found = find_bags(input_dir)
    manifest = input_dir / MANIFEST
    if not manifest.exists():
        for folder in find_empty_folders(input_dir):
            reason = "empty folder: no bag in it (no .bag, .mcap, .db3 or ROS 2 metadata.yaml)"
            ledger.skip(str(folder.relative_to(input_dir)), BagError(folder, reason), _warn)
        return found
    names, planned = read_manifest(manifest)
    if not names:
        raise NoUsableInputError(f"{manifest}: lists no bag; run the acquire stage first")
    if planned is not None and len(names) < planned:
        _warn(f"extract: warning: {manifest} lists {len(names)} of {planned} planned bags: the acquisition "
              "is unfinished; extracting the bags it lists")
    listed = [input_dir / name for name in names]
    unlisted = set(found) - set(listed)
    ledger.not_in_manifest = [str(p.relative_to(input_dir)) for p in found if p in unlisted]
    if unlisted:
        _warn(f"extract: {len(unlisted)} bags in {input_dir} are not listed in {manifest.name}: kept from an "
              "earlier plan, not used")
    present = []
    for path in listed:
        if path.exists():
            present.append(path)
        else:
            ledger.skip(path.name, BagError(path, f"listed in {manifest.name} but not on disk"), _warn)
    return present


def _check_image_size(name: str, path: Path, contents: BagContents, settings: ExtractSettings,
                      ledger: _BagLedger, write: Callable[[str], None]) -> None:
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


def run(cfg: DictConfig) -> None:
    settings = ExtractSettings.from_cfg(cfg)
    input_dir = Path(str(cfg.extract.input_dir))
    positions, ranges = len(settings.distances), len(settings.edges) - 1
    width, height = settings.image_size
    if not input_dir.is_dir():
        raise NoUsableInputError(f"{input_dir}: no such folder; run the acquire stage first")
    ledger = _BagLedger()
    bags = _bags_to_read(input_dir, ledger)
    if not bags:
        why = (f"{len(ledger.skipped)} skipped; reasons above" if ledger.skipped
               else "no .bag file, ROS 2 bag folder or loose .mcap/.db3 file in it")
        raise NoUsableInputError(f"{input_dir}: no bag to extract ({why})")
    stats = _Statistics(positions, ranges)
    preview: list[tuple[np.ndarray, np.ndarray, np.ndarray, str]] = []
    preview_counts = _preview_counts(len(bags), int(cfg.extract.preview_frames))
    with StageMonitor("extract") as monitor, \
            DatasetWriter(DATASET_PATH, (height, width), positions, ranges) as writer, \
            bar(len(bags), "extract", "bag") as progress:
        def write(line: str) -> None:
            progress.write(line, file=sys.stderr)

        for path, n_preview in zip(bags, preview_counts, strict=True):
            progress.update()
            name = str(path.relative_to(input_dir))
            try:
                digest = content_hash(path)
                if digest in ledger.by_hash:
                    ledger.duplicates[name] = ledger.by_hash[digest]
                    continue
                contents, labelled = _read_and_label(path, settings)
            except BagError as exc:
                ledger.skip(name, exc, write)
                continue
            _check_image_size(name, path, contents, settings, ledger, write)
            n = len(labelled.labels)
            assert labelled.images is not None
            writer.append(labelled.images, labelled.labels, labelled.mask,
                          np.full(n, len(ledger.names), dtype=np.int32), labelled.stamps, labelled.pose)
            for i in ((np.arange(n_preview) + 0.5) * n / max(n_preview, 1)).astype(int):  # mid-quantiles
                preview.append((labelled.images[i], labelled.labels[i], labelled.mask[i], name))
            stats.add(labelled, contents.duplicates, name, straight=contents.metadata.get("kind") != "patrol")
            _check_invalid_beams(name, path, stats.invalid_beam_fraction[name], settings, write)
            ledger.use(name, digest, bag_family(contents.metadata))
            elapsed = max(progress.format_dict["elapsed"], 1e-9)
            progress.set_postfix_str(f"{stats.frames / elapsed:.0f} frames/s", refresh=False)
        if not ledger.names:
            raise NoUsableInputError(f"{input_dir}: no usable bag ({len(ledger.skipped)} skipped, "
                                     f"{len(ledger.duplicates)} duplicates; reasons above)")
        heldout = OmegaConf.select(cfg, "acquire.heldout.family", default=None)
        splits = assign_splits(ledger.families, heldout, float(cfg.extract.val_fraction), int(cfg.seed))
        writer.finish(DatasetMeta(
            distances=settings.distances, range_edges=settings.edges, threshold=settings.threshold,
            tolerances=settings.tolerances.as_tuple(), params_hash=params_hash(cfg, ["extract", "robot"]),
            bag_names=ledger.names, bag_hashes=ledger.hashes, bag_families=ledger.families, bag_splits=splits,
        ))
        monitor.record(stats.frames, "frames")
    _write_reports(monitor, stats, ledger, splits, settings)
    write_preview(REPORT_DIR / "preview.png", preview, settings.distances, settings.edges)


def _write_reports(monitor: StageMonitor, stats: _Statistics, ledger: _BagLedger, splits: list[str],
                   settings: ExtractSettings) -> None:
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
        "labels": stats.summary(),
    }
    write_json(REPORT_DIR / "metrics.json", metrics)
    _write_cell_csv(REPORT_DIR / "positive_rate.csv", stats.positive / np.maximum(stats.known, 1), settings)
    _write_cell_csv(REPORT_DIR / "unknown_fraction.csv", 1.0 - stats.known / max(stats.frames, 1), settings)


def _write_cell_csv(path: Path, values: np.ndarray, settings: ExtractSettings) -> None:
    """One row per distance, one column per range (column 0 = leftmost)."""
    header = "distance_m," + ",".join(f"range_{r}" for r in range(values.shape[1]))
    rows = [f"{d:.4f}," + ",".join(f"{v:.4f}" for v in row) for d, row in zip(settings.distances, values,
                                                                              strict=True)]
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")


if __name__ == "__main__":
    run_stage("extract", run)
