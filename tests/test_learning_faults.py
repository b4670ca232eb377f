"""Bad datasets and models through the real train and evaluate commands: one line naming the file and
the reason, exit 1, no traceback; and a killed training leaves the finished model as it was."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import h5py
import pytest
import torch

from pipeline.learning.model_io import EXPORT_FILE, MODEL_FILE, ONNX_FILE, load_model
from pipeline.runtime.errors import SchemaError
from testing.datasets import write_synthetic_dataset

pytestmark = pytest.mark.faults  # the fault and bad-input suite (docs/reliability.md)

TINY_TRAIN = ["profile=tiny", "train.device=cpu", "train.threads=1"]


def stage(name: str, *overrides: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    # No progress bars: stderr then holds only what the stage says.
    return subprocess.run([sys.executable, "-m", f"pipeline.{name}", *overrides], cwd=cwd,
                          capture_output=True, text=True, timeout=300,
                          env={**os.environ, "TQDM_DISABLE": "1"})


def train_args(dataset: Path, out: Path, *extra: str) -> list[str]:
    return [*TINY_TRAIN, f"paths.dataset={dataset}", f"paths.model={out / 'model'}",
            f"paths.reports.train={out / 'reports'}", *extra]


def assert_one_line(result: subprocess.CompletedProcess[str], *names: str) -> str:
    """The stage failed with exit 1 and said why in one line, naming every one of `names`."""
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 1, result.stderr
    assert "Traceback" not in result.stderr
    assert len(lines) == 1, result.stderr
    for name in names:
        assert name in lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "dataset.h5", frames=240)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, dataset_path: Path) -> Path:
    out = tmp_path_factory.mktemp("trained")
    result = stage("train", *train_args(dataset_path, out), cwd=out)
    assert result.returncode == 0, result.stderr
    return out


def test_truncated_dataset_is_named_by_train_and_evaluate(tmp_path: Path, dataset_path: Path,
                                                          trained: Path) -> None:
    data = dataset_path.read_bytes()
    truncated = tmp_path / "truncated.h5"
    truncated.write_bytes(data[: len(data) // 2])
    line = assert_one_line(stage("train", *train_args(truncated, tmp_path), cwd=tmp_path), str(truncated))
    assert "truncated" in line or "not a readable HDF5" in line
    evaluate = stage("evaluate", "profile=tiny", f"paths.dataset={truncated}",
                     f"paths.model={trained / 'model'}", f"paths.reports.evaluate={tmp_path / 'ev'}",
                     cwd=tmp_path)
    assert_one_line(evaluate, str(truncated))
    assert not (tmp_path / "model").exists()  # nothing was written for a dataset that could not be read


def test_old_schema_and_wrong_shape_datasets_are_refused_by_name(tmp_path: Path, dataset_path: Path) -> None:
    old = tmp_path / "old.h5"
    old.write_bytes(dataset_path.read_bytes())
    with h5py.File(old, "r+") as f:
        f.attrs["schema_version"] = 0
    result = stage("train", *train_args(old, tmp_path), cwd=tmp_path)
    line = assert_one_line(result, str(old), "schema_version")
    assert "re-run the extract stage" in line

    shaped = tmp_path / "shape.h5"
    shaped.write_bytes(dataset_path.read_bytes())
    with h5py.File(shaped, "r+") as f:  # one more range in the grid than the labels have
        edges = f.attrs["range_edges"]
        f.attrs["range_edges"] = [*edges, edges[-1] - 0.1]
    assert_one_line(stage("train", *train_args(shaped, tmp_path), cwd=tmp_path), str(shaped), "labels")


def test_missing_dataset_says_which_stage_makes_it(tmp_path: Path) -> None:
    missing = tmp_path / "nowhere.h5"
    line = assert_one_line(stage("train", *train_args(missing, tmp_path), cwd=tmp_path), str(missing))
    assert "run the extract stage" in line


def test_malicious_model_file_is_refused_in_one_line_and_never_runs(tmp_path: Path) -> None:
    marker = tmp_path / "pwned"

    class Payload:
        def __reduce__(self) -> tuple[object, tuple[str]]:
            return os.system, (f"touch {marker}",)

    path = tmp_path / MODEL_FILE
    torch.save({"schema_version": 1, "state_dict": Payload()}, path)
    with pytest.raises(SchemaError) as refused:
        load_model(path)
    message = str(refused.value)
    assert not marker.exists()
    assert str(path) in message and "refused" in message and "system" in message
    assert "\n" not in message and "weights_only" not in message


@pytest.mark.parametrize("damage", ["truncated", "foreign"])
def test_damaged_export_is_named_by_evaluate(tmp_path: Path, dataset_path: Path, trained: Path,
                                             damage: str) -> None:
    model_dir = tmp_path / "model"
    model_dir.mkdir()
    good = (trained / "model" / ONNX_FILE).read_bytes()  # what evaluate scores: the deployed export
    (model_dir / ONNX_FILE).write_bytes(good[: len(good) // 3] if damage == "truncated" else b"\x00" * 64)
    result = stage("evaluate", "profile=tiny", f"paths.dataset={dataset_path}",
                   f"paths.model={model_dir}", f"paths.reports.evaluate={tmp_path / 'ev'}", cwd=tmp_path)
    assert "not a readable ONNX export" in assert_one_line(result, str(model_dir / ONNX_FILE))


def test_killed_training_leaves_the_finished_model_untouched(tmp_path: Path, dataset_path: Path,
                                                              trained: Path) -> None:
    """kill -9 while a retrain runs into the same model folder: the finished model stays byte for byte,
    and no temporary file takes its name."""
    out = tmp_path / "run"
    (out / "model").mkdir(parents=True)
    for name in (MODEL_FILE, ONNX_FILE, EXPORT_FILE):
        (out / "model" / name).write_bytes((trained / "model" / name).read_bytes())
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in (out / "model").iterdir()}
    log = tmp_path / "train.log"
    with log.open("w") as stderr:
        process = subprocess.Popen([sys.executable, "-m", "pipeline.train",
                                    *train_args(dataset_path, out, "train.epochs=5000")],
                                   cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=stderr)
        deadline = time.monotonic() + 120
        while "train" not in log.read_text() and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.2)  # the progress bar appears once training has started
        time.sleep(1.0)
        assert process.poll() is None, "training ended before it could be killed"
        process.send_signal(signal.SIGKILL)
        process.wait(timeout=30)
    after = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
             for p in (out / "model").iterdir() if not p.name.startswith(".")}
    assert after == before
    load_model(out / "model" / MODEL_FILE)  # still a valid model


def test_a_full_disk_under_the_model_folder_is_one_line(tmp_path: Path, dataset_path: Path,
                                                        small_disk: Callable[[int], Path]) -> None:
    """Training finishes, then its model does not fit: the OSError names the model file, no temp is left."""
    disk = small_disk(64)  # holds the reports' small files, not a model of ~200 KiB
    result = stage("train", *train_args(dataset_path, tmp_path, f"paths.model={disk / 'model'}"),
                   cwd=tmp_path)
    line = assert_one_line(result, str(disk / "model"))
    assert "No space left on device" in line
    assert not [p for p in (disk / "model").iterdir() if p.name.startswith(".")]
