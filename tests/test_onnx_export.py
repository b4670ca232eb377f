"""The ONNX export (`model.onnx`, onnxruntime): the train stage writes it beside `model.ts`, it gives the
model's probabilities on real frames (the dataset's and the simulator camera's) at any batch size, carries
the model file's metadata, and the loader prefers it, reads old TorchScript-only folders with a
deprecation line and names a damaged or foreign file."""

from __future__ import annotations

import json
import math
import shutil
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from omegaconf import OmegaConf

from pipeline.dataset.schema import read_dataset
from pipeline.learning.export_bench import time_exports
from pipeline.learning.model_io import (
    EXPORT_FILE,
    EXPORT_META,
    MODEL_FILE,
    MODEL_SCHEMA_VERSION,
    ONNX_FILE,
    export_onnx,
    load_export,
    load_model,
)
from pipeline.learning.models import to_chw_float
from pipeline.runtime import config
from pipeline.runtime.errors import SchemaError
from pipeline.train import run
from sim.params import RobotParams, WorldSpec
from sim.rollout.scenarios import LoopParams, make_scenario
from sim.simulator import Simulator
from testing.datasets import write_synthetic_dataset

# float32 kernels of two libraries (oneDNN for torch, MLAS for onnxruntime) sum in different orders:
# ~1e-6 relative per logit; the sigmoid's slope is at most 1/4. 1e-4 leaves room for other CPUs while
# staying 5000 times below the 0.5 the controller thresholds at.
TOLERANCE = 1e-4


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """One thread, as the drive stage predicts (two threads on a loaded 2-core machine wait on each other)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The train stage on a tiny dataset at the simulator camera's 80x64: the residual network (batch norm,
    its feature map averaged onto head_grid), a few steps. Returns the model folder."""
    root = tmp_path_factory.mktemp("onnx")
    dataset = write_synthetic_dataset(root / "dataset.h5", frames=240, height=64, width=80, positions=16,
                                      ranges=5)
    cfg = config.compose(["model=resnet"])
    OmegaConf.update(cfg, "model", {"stem_channels": 8, "stage_channels": [8, 16], "blocks_per_stage": 1},
                     merge=True)
    OmegaConf.update(cfg, "paths", {"dataset": str(dataset), "model": str(root / "model"),
                                    "reports": {"train": str(root / "reports")}}, merge=True)
    OmegaConf.update(cfg, "train", {"epochs": 1, "steps_per_epoch": 8, "batch_size": 16, "device": "cpu",
                                    "threads": 1}, merge=True)
    run(cfg)
    return root / "model"


def camera_frames(n: int) -> np.ndarray:
    """Frames of the real simulator camera, turning in place in a dense test world."""
    cfg = config.compose()
    robot = RobotParams.from_dict(cfg.robot)
    base = WorldSpec.from_dict(cfg.world, 0)
    scenario = make_scenario("dense", 0, base, LoopParams(3.5, 0.8, 1.5, (1, 3), robot.radius))
    frames = []
    with Simulator(scenario.world(base), robot, 0, start=scenario.start,
                   extra_obstacles=scenario.obstacles) as sim:
        for _ in range(n):
            frames.append(sim.camera().rgb)
            sim.step(0.0, 1.0, 2 * math.pi / n)
    return np.stack(frames)


def eager(model_dir: Path, images: np.ndarray) -> np.ndarray:
    net = load_model(model_dir / MODEL_FILE).net
    with torch.inference_mode():
        return torch.sigmoid(net(to_chw_float(torch.from_numpy(images)))).numpy()


def test_onnx_gives_the_models_probabilities_on_real_frames_at_any_batch(trained: Path) -> None:
    dataset = read_dataset(trained.parent / "dataset.h5")
    images = np.concatenate([dataset.images[dataset.split_indices("val")][:40], camera_frames(8)])
    export = load_export(trained / ONNX_FILE)
    assert export.runtime == "onnxruntime"
    reference = eager(trained, images)
    batch = export.predict(images)
    assert batch.shape == (48, 16, 5) and batch.dtype == np.float32
    difference = float(np.abs(batch - reference).max())
    print(f"max |onnxruntime - torch| over {len(images)} frames: {difference:.2e}")
    assert difference <= TOLERANCE
    assert np.abs(batch - reference).max(axis=(1, 2)).std() < TOLERANCE  # no frame is off on its own
    assert batch.std() > 0.01  # the frames give different outputs: the comparison means something
    # the batch axis is dynamic: one frame, and batches of other sizes than the traced 2
    for n in (1, 3, 17):
        np.testing.assert_allclose(export.predict(images[:n]), batch[:n], atol=TOLERANCE)
    np.testing.assert_allclose(export.predict(images[5]), batch[5], atol=TOLERANCE)
    torchscript = load_export(trained / EXPORT_FILE)
    np.testing.assert_allclose(torchscript.predict(images), batch, atol=TOLERANCE)
    np.testing.assert_allclose(export.predict(images[:4], mirror_average=True),
                               torchscript.predict(images[:4], mirror_average=True), atol=TOLERANCE)


def test_onnx_carries_the_model_files_metadata(trained: Path) -> None:
    model = load_model(trained / MODEL_FILE)
    props = {p.key: p.value for p in onnx.load(str(trained / ONNX_FILE)).metadata_props}
    meta = json.loads(props[EXPORT_META])
    assert meta == json.loads(json.dumps(model.metadata()))
    assert meta["schema_version"] == MODEL_SCHEMA_VERSION
    export = load_export(trained / ONNX_FILE)
    assert export.image_size == model.image_size == (64, 80)
    np.testing.assert_array_equal(export.distances, model.distances)
    np.testing.assert_array_equal(export.range_edges, model.range_edges)


def test_the_export_is_the_same_bytes_for_the_same_model(trained: Path, tmp_path: Path) -> None:
    export_onnx(tmp_path / ONNX_FILE, load_model(trained / MODEL_FILE))
    assert (tmp_path / ONNX_FILE).read_bytes() == (trained / ONNX_FILE).read_bytes()


def test_the_folder_loads_onnx_and_an_old_torchscript_folder_with_a_deprecation_line(
        trained: Path, tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a current folder loads silently, either file
        assert load_export(trained).runtime == "onnxruntime"
        assert load_export(trained / EXPORT_FILE).runtime == "torchscript"
    old = tmp_path / "model"
    old.mkdir()
    shutil.copy(trained / EXPORT_FILE, old / EXPORT_FILE)  # a folder written before model.onnx
    with pytest.warns(FutureWarning, match=r"model\.ts: a TorchScript export from a release before ONNX.*"
                                           r"re-run the train stage to write model\.onnx"):
        export = load_export(old)
    assert export.runtime == "torchscript"
    with pytest.raises(SchemaError, match=r"model\.ts.*model export not found"):
        load_export(tmp_path)


@pytest.mark.faults  # in the fault and bad-input suite (docs/reliability.md)
def test_damaged_or_foreign_onnx_files_are_named(trained: Path, tmp_path: Path) -> None:
    (tmp_path / ONNX_FILE).write_bytes((trained / ONNX_FILE).read_bytes()[:500])
    with pytest.raises(SchemaError, match=r"model\.onnx: not a readable ONNX export"):
        load_export(tmp_path / ONNX_FILE)
    foreign = onnx.load(str(trained / ONNX_FILE))
    del foreign.metadata_props[:]
    onnx.save(foreign, str(tmp_path / ONNX_FILE))
    with pytest.raises(SchemaError, match=r"model\.onnx \[meta\.json\]: no embedded metadata"):
        load_export(tmp_path / ONNX_FILE)
    props = {p.key: p.value for p in onnx.load(str(trained / ONNX_FILE)).metadata_props}
    meta = json.loads(props[EXPORT_META])
    meta["image_size"] = [32, 40]  # metadata that does not describe the graph
    onnx.helper.set_model_props(foreign, {EXPORT_META: json.dumps(meta)})
    onnx.save(foreign, str(tmp_path / ONNX_FILE))
    with pytest.raises(SchemaError, match=r"model\.onnx \[graph\]: .*not uint8 \(N, 32, 40, 3\)"):
        load_export(tmp_path / ONNX_FILE)


def test_export_timing_reports_both_runtimes(trained: Path) -> None:
    timings = time_exports(load_model(trained / MODEL_FILE), camera_frames(4), latency_runs=5, batch_size=8,
                           batch_runs=2, warmup=2)
    assert [t.runtime for t in timings] == ["onnxruntime", "torchscript"]
    assert all(0 < t.latency_ms <= t.latency_p95_ms and t.batch_frames_per_s > 0 for t in timings)
    assert torch.get_num_threads() == 1  # restored
