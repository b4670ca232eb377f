"""Out-of-core training: a dataset over `train.max_dataset_mib` trains from its file chunks (shuffled chunk
order, an in-memory shuffle buffer), reproducibly, each train frame once per pass; damaged chunks are one
line naming the file and field; the in-memory path stays when the data fits; any HDF5 layout reads."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline.dataset.schema import DatasetReader, read_dataset
from pipeline.learning.model_io import MODEL_FILE, load_model
from pipeline.learning.streaming import StreamedSplit, StreamingBatches
from pipeline.runtime import config
from pipeline.runtime.errors import SchemaError
from pipeline.train import run
from testing.datasets import write_synthetic_dataset

CHUNK = 32  # rows per HDF5 chunk of the test datasets: several chunks per bag, so order and buffer matter


def tiny_cfg(out: Path, dataset: Path, **train: object) -> DictConfig:
    """The real composition with a LeNet and schedule that train the synthetic data in seconds."""
    cfg = config.compose(["model=lenet"])
    OmegaConf.update(cfg, "model", {"conv_channels": [8, 16], "dense_units": [32]}, merge=True)
    OmegaConf.update(cfg, "paths", {"dataset": str(dataset), "model": str(out / "model"),
                                    "reports": {"train": str(out / "reports")}}, merge=True)
    OmegaConf.update(cfg, "train", {"epochs": 2, "steps_per_epoch": 10, "batch_size": 32, "lr": 2e-3,
                                    "device": "cpu", "threads": 1, "shuffle_buffer_chunks": 3, **train},
                     merge=True)
    return cfg


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "dataset.h5", frames=480,
                                   chunk_frames=CHUNK)


def metrics_of(out: Path) -> dict[str, object]:
    return dict(json.loads((out / "reports" / "metrics.json").read_text()))


def test_a_dataset_over_the_limit_trains_by_streaming_and_the_same_seed_gives_the_same_weights(
        tmp_path: Path, dataset_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    limit = 0.05  # MiB: the 400 train and val frames of 40x32 need 1.5
    for run_name in ("a", "b"):
        run(tiny_cfg(tmp_path / run_name, dataset_path, max_dataset_mib=limit))
        assert metrics_of(tmp_path / run_name)["streamed"] is True
    notice = capsys.readouterr().err
    assert f"more than train.max_dataset_mib={limit:g}" in notice and f"chunks of {CHUNK} frames" in notice
    first, second = (load_model(tmp_path / r / "model" / MODEL_FILE).net.state_dict() for r in ("a", "b"))
    for key, value in first.items():
        assert torch.equal(value, second[key]), key
    assert (tmp_path / "a/reports/loss.csv").read_text() == (tmp_path / "b/reports/loss.csv").read_text()


def test_the_in_memory_path_is_used_when_the_data_fits_with_the_same_normalization(
        tmp_path: Path, dataset_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run(tiny_cfg(tmp_path / "memory", dataset_path, epochs=1, steps_per_epoch=2))
    assert metrics_of(tmp_path / "memory")["streamed"] is False
    assert "streaming" not in capsys.readouterr().err
    run(tiny_cfg(tmp_path / "stream", dataset_path, epochs=1, steps_per_epoch=2, stream="always"))
    assert metrics_of(tmp_path / "stream")["streamed"] is True
    memory, streamed = (load_model(tmp_path / r / "model" / MODEL_FILE) for r in ("memory", "stream"))
    np.testing.assert_allclose(streamed.mean, memory.mean, rtol=1e-12)
    np.testing.assert_allclose(streamed.std, memory.std, rtol=1e-12)


def numbered_dataset(path: Path, frames: int, chunk_frames: int) -> Path:
    """The synthetic dataset with each frame's file row written into its first pixel (low, high byte)."""
    write_synthetic_dataset(path, frames=frames, chunk_frames=chunk_frames)
    with h5py.File(path, "r+") as f:
        images = f["images"][()]
        rows = np.arange(frames)
        images[:, 0, 0, 0], images[:, 0, 0, 1] = rows % 256, rows // 256
        f["images"][()] = images
    return path


def drawn_rows(batches: StreamingBatches, count: int) -> np.ndarray:
    rows: list[np.ndarray] = []
    while sum(map(len, rows)) < count:
        images, _, _ = batches.next()
        rows.append(images[:, 0, 0, 0].long().numpy() + 256 * images[:, 0, 0, 1].long().numpy())
    return np.concatenate(rows)[:count]


def test_streaming_draws_every_train_frame_once_per_pass(tmp_path: Path) -> None:
    path = numbered_dataset(tmp_path / "numbered.h5", frames=600, chunk_frames=16)
    with DatasetReader(path) as reader:
        train = reader.index.rows[reader.index.split_indices("train")]
        split = StreamedSplit(reader, train, torch.device("cpu"))
        # a batch of 7 does not divide the 400 train frames, so batches span the passes
        batches = StreamingBatches(split, 7, 2, torch.Generator().manual_seed(3))
        rows = drawn_rows(batches, 3 * len(train))
        again = drawn_rows(StreamingBatches(split, 7, 2, torch.Generator().manual_seed(3)), len(train))
        other = drawn_rows(StreamingBatches(split, 7, 2, torch.Generator().manual_seed(4)), len(train))
    for one_pass in rows.reshape(3, len(train)):
        np.testing.assert_array_equal(np.sort(one_pass), train)  # each once, and no val or test frame
    assert not np.array_equal(rows[:len(train)], rows[len(train):2 * len(train)])  # a new order per pass
    np.testing.assert_array_equal(again, rows[:len(train)])  # seeded
    assert not np.array_equal(other, again)
    # the first batches come from at most the buffer's 2 chunks of 16, not from the whole split
    assert len(np.unique(rows[:28] // 16)) <= 2 + 2  # two more chunks once the refills begin


def damage_labels_chunk(path: Path, row: int) -> None:
    """Overwrite the middle of the stored (gzip) chunk of `labels` holding `row` with garbage: it no
    longer inflates."""
    with h5py.File(path, "r") as f:
        info = f["labels"].id.get_chunk_info_by_coord((row, 0, 0))
    with open(path, "r+b") as raw:
        raw.seek(info.byte_offset + info.size // 4)
        raw.write(b"\xff" * (info.size // 2))


@pytest.mark.parametrize("damage", ["garbled chunk", "label out of range"])
def test_a_damaged_chunk_is_one_line_naming_the_file_and_field(tmp_path: Path, dataset_path: Path,
                                                                damage: str) -> None:
    path = tmp_path / "damaged.h5"
    path.write_bytes(dataset_path.read_bytes())
    if damage == "garbled chunk":
        damage_labels_chunk(path, row=160)  # its chunk, rows 160..191, is of a train bag
        reason = "rows 160..191 cannot be read, the file is truncated or damaged"
    else:
        with h5py.File(path, "r+") as f:
            f["labels"][170, 0, 0] = 2
        reason = "labels must be 0 or 1 (row 170 is not)"
    with pytest.raises(SchemaError) as caught:
        run(tiny_cfg(tmp_path / "out", path, stream="always"))
    message = str(caught.value)
    assert "\n" not in message and message.startswith(f"{path} [labels]: {reason}")
    assert not (tmp_path / "out" / "model").exists()  # refused before any training


def test_a_contiguous_file_of_another_writer_reads_and_streams(tmp_path: Path, dataset_path: Path) -> None:
    """The layout is no part of the schema: the same frames stored without chunks read the same, and
    stream in blocks of the reader's default size."""
    contiguous = tmp_path / "contiguous.h5"
    with h5py.File(dataset_path, "r") as src, h5py.File(contiguous, "w") as dst:
        for name, value in src.attrs.items():
            dst.attrs[name] = value
        for name in src:
            dst.create_dataset(name, data=src[name][()])  # no chunks, no compression
    with h5py.File(dataset_path, "r") as f:
        assert f["images"].chunks[0] == CHUNK  # the writer's layout, as asked
    chunked, plain = read_dataset(dataset_path), read_dataset(contiguous)
    for field in ("images", "labels", "mask", "bag_index", "stamp", "pose"):
        np.testing.assert_array_equal(getattr(plain, field), getattr(chunked, field), err_msg=field)
    with DatasetReader(contiguous) as reader:
        assert reader.chunk_frames == DatasetReader.CONTIGUOUS_BLOCK_FRAMES
    run(tiny_cfg(tmp_path / "out", contiguous, epochs=1, steps_per_epoch=2, stream="always"))
    assert metrics_of(tmp_path / "out")["streamed"] is True


def test_evaluate_reads_only_the_frames_of_its_splits(dataset_path: Path) -> None:
    whole, some = read_dataset(dataset_path), read_dataset(dataset_path, splits=("val", "test"))
    rows = np.sort(np.concatenate([whole.split_indices("val"), whole.split_indices("test")]))
    np.testing.assert_array_equal(some.rows, rows)
    np.testing.assert_array_equal(some.images, whole.images[rows])
    np.testing.assert_array_equal(some.rows[some.split_indices("val")], whole.split_indices("val"))
    assert len(some.split_indices("train")) == 0
