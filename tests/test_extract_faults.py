"""The extract stage under faults, mostly through the real command (`python -m pipeline.extract` with
Hydra overrides, run in a scratch folder): a full disk, an input folder without bags, empty bag
folders, a bag packaged twice, two extracts at once, images far smaller than the model input and the
acquisition's manifest (bags it lists, bags it does not, malformed)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from pipeline.dataset.schema import read_dataset
from pipeline.dataset.writer import DatasetWriter
from pipeline.extract import run
from pipeline.extraction.manifest import read_manifest
from pipeline.extraction.preview import preview_counts
from pipeline.runtime import config
from pipeline.runtime.atomic import remove_stale_temps, temp_path
from pipeline.runtime.errors import InputFileError
from pipeline.runtime.monitor import write_json
from testing.bags import SyntheticRun, robot_names, write_synthetic_bag

pytestmark = pytest.mark.faults  # the fault and bad-input suite (docs/reliability.md)

REPO = Path(__file__).resolve().parents[1]
TOPICS, _ = robot_names()


def extract(cwd: Path, bags: Path, *overrides: str) -> subprocess.CompletedProcess[str]:
    """The stage as a user runs it; its outputs (data/, reports/) land in `cwd`. No progress bars, so
    stderr holds only what the stage says."""
    return subprocess.run([sys.executable, "-m", "pipeline.extract", f"extract.input_dir={bags}",
                           "extract.preview_frames=2", *overrides],
                          cwd=cwd, env=_env(), capture_output=True, text=True, timeout=120)


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "TQDM_DISABLE": "1"}


def write_bags(bags: Path, count: int, frames: int = 20, **run: object) -> list[Path]:
    return [write_synthetic_bag(bags, f"rec_{i:02d}", SyntheticRun(frames=frames, start=10.0 * i, **run),
                                metadata={"family": "dense", "world_seed": str(i)}) for i in range(count)]


def temp_files(folder: Path) -> list[Path]:
    return sorted(p for p in folder.glob(".*") if ".tmp" in p.name) if folder.exists() else []


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def dead_pid() -> int:
    """The id of a process that has finished (and been reaped): no process runs under it now."""
    finished = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True)
    return int(finished.stdout)


def one_error_line(result: subprocess.CompletedProcess[str]) -> str:
    assert "Traceback" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


def test_a_full_disk_is_one_line_and_keeps_the_finished_dataset(
        tmp_path: Path, small_disk: Callable[[int], Path]) -> None:
    # The output disk holds one finished dataset (one 256-frame image chunk, ~4 MB), not two.
    disk = small_disk(6 * 1024)
    first = write_bags(tmp_path / "first", 1, frames=5)[0].parent
    assert extract(disk, first).returncode == 0
    dataset = disk / "data/dataset.h5"
    before = sha256(dataset)

    result = extract(disk, write_bags(tmp_path / "bags", 3, frames=40)[0].parent)

    assert result.returncode == 1  # not 2 (a bug) nor 139 (HDF5 crashing at exit)
    assert one_error_line(result) == "extract: error: data/dataset.h5: No space left on device"
    assert temp_files(disk / "data") == []
    assert sha256(dataset) == before
    assert len(read_dataset(dataset)) == 5


def test_a_disk_filling_up_between_bags_is_an_oserror_naming_the_dataset(
        small_disk: Callable[[int], Path]) -> None:
    """More frames than one flush: the write fails inside `append`, long before `finish`."""
    dataset = small_disk(2 * 1024) / "data/dataset.h5"
    frames = DatasetWriter.FLUSH_FRAMES
    writer = DatasetWriter(dataset, (64, 80), 2, 1, chunk_frames=256)
    with pytest.raises(OSError, match="No space left") as raised, writer:
        writer.append(np.zeros((frames, 64, 80, 3), np.uint8), np.zeros((frames, 2, 1), np.uint8),
                      np.ones((frames, 2, 1), bool), np.zeros(frames, np.int32),
                      np.arange(frames, dtype=float), np.zeros((frames, 3)))
    assert raised.value.filename == str(dataset)
    assert temp_files(dataset.parent) == [] and not dataset.exists()


def test_a_full_disk_under_a_metrics_file_names_it_and_leaves_no_temporary_file(
        small_disk: Callable[[int], Path]) -> None:
    disk = small_disk(64)
    target = disk / "reports/metrics.json"
    with pytest.raises(OSError, match="No space left") as raised:
        write_json(target, {"blob": "x" * 200_000})
    assert raised.value.filename == str(target)
    assert not target.exists() and temp_files(target.parent) == []


def test_an_input_folder_without_bags_is_one_line(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    bags.mkdir()
    (bags / "notes.txt").write_text("no bag here")
    result = extract(tmp_path, bags)
    assert result.returncode == 1
    line = one_error_line(result)
    assert line.startswith(f"extract: error: {bags}: no bag to extract")
    assert not (tmp_path / "data/dataset.h5").exists() and temp_files(tmp_path / "data") == []


def test_preview_counts_of_no_bag_are_empty() -> None:
    assert preview_counts(0, 12).tolist() == []
    assert preview_counts(3, 0).tolist() == [0, 0, 0]
    assert preview_counts(3, 6).sum() == 6


def test_empty_bag_folders_are_named_and_counted(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    good = write_bags(bags, 1)[0]
    metadata_only = bags / "metadata_only"
    metadata_only.mkdir()
    shutil.copy(good / "metadata.yaml", metadata_only)
    (bags / "never_written").mkdir()
    (bags / "nested" / "also_empty").mkdir(parents=True)

    result = extract(tmp_path, bags)

    assert result.returncode == 0, result.stderr
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    reasons = metrics["bags"]["skipped_reasons"]
    assert set(reasons) == {"metadata_only", "never_written", "nested"}
    assert "no storage file" in reasons["metadata_only"]
    assert "empty folder" in reasons["never_written"] and "empty folder" in reasons["nested"]
    for name in reasons:
        assert sum(f"{bags / name}:" in line for line in result.stderr.splitlines()) == 1, name
    assert metrics["bags"]["used"] == 1


def test_a_loose_mcap_copy_of_a_bag_folder_is_a_duplicate(tmp_path: Path, stage_paths: list[str]) -> None:
    bags = tmp_path / "bags"
    folders = write_bags(bags, 4)
    shutil.copy(folders[0] / "rec_00.mcap", bags / "rec_00_loose.mcap")
    shutil.copytree(folders[1], bags / "renamed")

    run(config.compose([*stage_paths, f"extract.input_dir={bags}", "extract.val_fraction=0.5",
                        "extract.preview_frames=2"]))

    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert metrics["bags"]["duplicates"] == {"rec_00_loose.mcap": "rec_00", "renamed": "rec_01"}
    dataset = read_dataset(tmp_path / "data/dataset.h5")
    assert dataset.meta.bag_names == ["rec_00", "rec_01", "rec_02", "rec_03"]
    assert set(dataset.meta.bag_splits) == {"train", "val"}
    stamps = {split: set(dataset.stamp[dataset.split_indices(split)].tolist()) for split in ("train", "val")}
    assert not stamps["train"] & stamps["val"]  # no recorded frame in two splits
    assert len(dataset) == 4 * 20


def test_two_extracts_at_once_both_finish_with_a_valid_dataset(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_bags(bags, 8, frames=40)
    data = tmp_path / "data"
    data.mkdir()
    stale = data / f".dataset.h5.{dead_pid()}-00c0ffee.tmp"
    stale.write_bytes(b"left by a killed extract")
    legacy = data / ".dataset.h5.tmp"  # the shared name of earlier versions
    legacy.write_bytes(b"left by an old extract")

    command = [sys.executable, "-m", "pipeline.extract", f"extract.input_dir={bags}",
               "extract.preview_frames=2"]
    runs = [subprocess.Popen(command, cwd=tmp_path, env=_env(), stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    errors = [process.communicate(timeout=120)[1] for process in runs]

    assert [process.returncode for process in runs] == [0, 0], errors
    assert not any("Traceback" in err for err in errors)
    dataset = read_dataset(data / "dataset.h5")
    assert len(dataset.meta.bag_names) == 8 and len(dataset) == 8 * 40
    assert temp_files(data) == []
    assert temp_files(tmp_path / "reports/extract") == []


def test_an_extract_beside_a_live_writer_keeps_that_writer_s_file(tmp_path: Path) -> None:
    """Deterministic overlap: this test's own writer holds a temporary dataset open while the command
    runs; neither disturbs the other, and the later rename wins with a whole file."""
    bags = tmp_path / "bags"
    write_bags(bags, 2)
    dataset = tmp_path / "data/dataset.h5"
    assert extract(tmp_path, bags).returncode == 0
    reference = read_dataset(dataset)
    with DatasetWriter(dataset, (64, 80), reference.meta.positions, reference.meta.ranges,
                       chunk_frames=256) as writer:
        writer.append(reference.images[:3], reference.labels[:3], reference.mask[:3],
                      np.zeros(3, np.int32), reference.stamp[:3], reference.pose[:3])
        live = temp_files(dataset.parent)
        assert len(live) == 1
        result = extract(tmp_path, bags)
        assert result.returncode == 0, result.stderr
        assert temp_files(dataset.parent) == live  # the command removed only dead writers' files
        assert len(read_dataset(dataset)) == 2 * 20
        reference.meta.bag_names = reference.meta.bag_names[:1]
        for key in ("bag_hashes", "bag_families", "bag_splits", "bag_groups"):
            setattr(reference.meta, key, getattr(reference.meta, key)[:1])
        writer.finish(reference.meta)
    assert len(read_dataset(dataset)) == 3
    assert temp_files(dataset.parent) == []


def test_stale_temporary_files_of_dead_writers_are_removed_live_ones_kept(tmp_path: Path) -> None:
    target = tmp_path / "metrics.json"
    mine = temp_path(target)
    mine.write_text("being written by this process")
    dead = tmp_path / f".metrics.json.{dead_pid()}-0123abcd.tmp"
    dead.write_text("killed")
    other = tmp_path / ".metrics.json.bak.1-0123abcd.tmp"  # another file's (metrics.json.bak)
    other.write_text("not ours to judge")
    assert temp_path(target) != mine
    assert remove_stale_temps(target) == [dead]
    assert mine.exists() and other.exists()


def test_images_far_smaller_than_the_model_input_are_warned_once_per_bag(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_synthetic_bag(bags, "thumbnails", SyntheticRun(frames=20, image_size=(8, 4)))
    write_synthetic_bag(bags, "slightly_small", SyntheticRun(frames=20, image_size=(64, 48), start=10.0))

    result = extract(tmp_path, bags)

    assert result.returncode == 0, result.stderr
    warnings = [line for line in result.stderr.splitlines() if "far smaller" in line]
    assert len(warnings) == 1
    assert str(bags / "thumbnails") in warnings[0] and TOPICS.image in warnings[0]
    assert "8x4" in warnings[0] and "80x64" in warnings[0]
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert metrics["bags"]["small_images"] == {
        "thumbnails": {"topic": TOPICS.image, "recorded": [8, 4], "model": [80, 64]}}


def write_manifest(bags: Path, payload: object) -> Path:
    path = bags / "manifest.json"
    path.write_text(json.dumps(payload) if not isinstance(payload, str) else payload)
    return path


def test_the_manifest_chooses_the_bags(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_bags(bags, 4)
    write_manifest(bags, {"seed": 0, "planned": 4, "bags": [{"name": "rec_00"}, {"name": "rec_02"},
                                                              {"name": "rec_07"}]})

    result = extract(tmp_path, bags)

    assert result.returncode == 0, result.stderr
    metrics = json.loads((tmp_path / "reports/extract/metrics.json").read_text())
    assert read_dataset(tmp_path / "data/dataset.h5").meta.bag_names == ["rec_00", "rec_02"]
    assert metrics["bags"]["not_in_manifest"] == 2
    assert metrics["bags"]["skipped_reasons"] == {"rec_07": "listed in manifest.json but not on disk"}
    stderr = result.stderr.splitlines()
    assert sum("unfinished" in line and "3 of 4 planned" in line for line in stderr) == 1
    assert sum("2 bags" in line and "earlier plan" in line for line in stderr) == 1
    assert sum(str(bags / "rec_07") in line for line in stderr) == 1


def test_a_manifest_in_another_order_gives_the_same_dataset(tmp_path: Path) -> None:
    """The acquisition lists its bags in plan order; the dataset (bag order, and so the seeded split)
    must be the one the same folder gives without a manifest."""
    plain, listed = tmp_path / "plain", tmp_path / "listed"
    for folder in (plain, listed):
        write_bags(folder / "bags", 5, frames=12)
    write_manifest(listed / "bags", {"seed": 0, "planned": 5,
                                     "bags": [{"name": f"rec_{i:02d}"} for i in (3, 0, 4, 1, 2)]})
    for folder in (plain, listed):
        assert extract(folder, folder / "bags", "extract.val_fraction=0.4").returncode == 0
    plain_meta, listed_meta = (read_dataset(f / "data/dataset.h5").meta for f in (plain, listed))
    assert listed_meta.bag_names == plain_meta.bag_names == sorted(plain_meta.bag_names)
    assert listed_meta.bag_splits == plain_meta.bag_splits


@pytest.mark.parametrize(("payload", "words"), [
    ("{not json", "not valid JSON"),
    ([{"name": "rec_00"}], "expected a JSON object"),
    ({"seed": 0}, "[bags]: missing or not a list"),
    ({"bags": [{"name": "rec_00"}, {"file": "x"}]}, "[bags[1].name]: entry 1 has no bag folder name"),
    ({"bags": [{"name": "../elsewhere"}]}, "[bags[0].name]"),
    ({"bags": [{"name": "rec_00"}, {"name": "rec_00"}]}, "listed twice"),
    ({"bags": [], "planned": "four"}, "[planned]: expected a count of bags"),
])
def test_a_malformed_manifest_is_named_with_what_is_wrong(tmp_path: Path, payload: object, words: str
                                                           ) -> None:
    manifest = write_manifest(tmp_path, payload)
    with pytest.raises(InputFileError, match=str(manifest)) as raised:
        read_manifest(manifest)
    assert words in str(raised.value)


def test_a_manifest_listing_no_bag_stops_the_stage_in_one_line(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_bags(bags, 1)
    manifest = write_manifest(bags, {"seed": 0, "planned": 0, "bags": []})
    result = extract(tmp_path, bags)
    assert result.returncode == 1
    assert one_error_line(result) == f"extract: error: {manifest}: lists no bag; run the acquire stage first"


def test_a_malformed_manifest_stops_the_stage_in_one_line(tmp_path: Path) -> None:
    bags = tmp_path / "bags"
    write_bags(bags, 1)
    manifest = write_manifest(bags, {"seed": 0, "bags": {"rec_00": {}}})
    result = extract(tmp_path, bags)
    assert result.returncode == 1
    assert one_error_line(result) == f"extract: error: {manifest} [bags]: missing or not a list"
    assert not (tmp_path / "data/dataset.h5").exists()
