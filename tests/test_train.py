"""Training: masked loss, tiny runs that learn (LeNet and the residual network), reproducibly."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from pipeline.dataset.schema import read_dataset
from pipeline.evaluation.auc import mean_auc
from pipeline.learning.losses import masked_loss
from pipeline.learning.model_io import EXPORT_FILE, MODEL_FILE, load_export, load_model
from pipeline.learning.models import to_chw_float
from pipeline.learning.training import autocast_dtype, forward, lr_scheduler, native_bf16
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError
from pipeline.train import run, train_settings
from testing.datasets import write_synthetic_dataset

# per conf/model option, the sizes that learn the synthetic data in seconds
TINY_MODELS: dict[str, dict[str, object]] = {
    "lenet": {"conv_channels": [8, 16], "dense_units": [32]},
    "resnet": {"stem_channels": 8, "stage_channels": [8, 16], "blocks_per_stage": 1},
}


def tiny_cfg(tmp_path: Path, dataset: Path, model: str = "lenet", **train: object) -> DictConfig:
    """The real composition, shrunk to a model and schedule that learn the synthetic data in seconds."""
    cfg = config.compose([f"model={model}"])
    OmegaConf.update(cfg, "model", TINY_MODELS[model], merge=True)
    OmegaConf.update(cfg, "paths", {"dataset": str(dataset), "model": str(tmp_path / "model"),
                                    "reports": {"train": str(tmp_path / "reports")}}, merge=True)
    OmegaConf.update(cfg, "train", {
        "epochs": 3, "steps_per_epoch": 30, "batch_size": 32, "lr": 2e-3, "device": "cpu", **train,
    }, merge=True)
    return cfg


@pytest.fixture(scope="module")
def dataset_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "dataset.h5", frames=480)


def test_train_seed_alone_changes_the_weights_and_null_is_the_top_level_seed(tmp_path: Path,
                                                                              dataset_path: Path) -> None:
    short = {"epochs": 1, "steps_per_epoch": 3}
    run(tiny_cfg(tmp_path / "top", dataset_path, **short))
    run(tiny_cfg(tmp_path / "same", dataset_path, seed=int(config.compose().seed), **short))
    run(tiny_cfg(tmp_path / "other", dataset_path, seed=3, **short))
    top, same, other = (load_model(tmp_path / r / "model" / MODEL_FILE) for r in ("top", "same", "other"))
    def same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
        return all(torch.equal(value, b.state_dict()[key]) for key, value in a.state_dict().items())
    assert same_weights(top.net, same.net) and not same_weights(top.net, other.net)
    assert other.info["seed"] == 3
    with pytest.raises(ConfigError, match=r"train\.seed must be >= 0"):
        run(tiny_cfg(tmp_path / "bad", dataset_path, seed=-1, **short))


@pytest.mark.parametrize("kind", ["mse", "bce"])
def test_masked_target_changes_neither_loss_nor_gradient(kind: str) -> None:
    logits = torch.randn(4, 3, 2, requires_grad=True)
    labels = torch.randint(0, 2, (4, 3, 2), dtype=torch.uint8)
    mask = torch.rand(4, 3, 2) > 0.4
    mask[0, 0, 0] = False
    flipped = labels.clone()
    flipped[0, 0, 0] = 1 - flipped[0, 0, 0]
    loss_a = masked_loss(logits, labels, mask, kind)
    (grad_a,) = torch.autograd.grad(loss_a, logits)
    loss_b = masked_loss(logits, flipped, mask, kind)
    (grad_b,) = torch.autograd.grad(loss_b, logits)
    assert torch.equal(loss_a, loss_b)
    assert torch.equal(grad_a, grad_b)
    assert grad_a[0, 0, 0] == 0


def test_loss_is_averaged_over_known_labels_only() -> None:
    logits = torch.zeros(1, 2, 2)  # sigmoid 0.5 everywhere: squared error 0.25 per cell
    labels = torch.tensor([[[1, 0], [0, 0]]], dtype=torch.uint8)
    mask = torch.tensor([[[True, False], [False, False]]])
    assert masked_loss(logits, labels, mask, "mse").item() == pytest.approx(0.25)
    assert masked_loss(logits, labels, torch.zeros_like(mask), "mse").item() == 0.0


def test_tiny_run_learns_and_is_deterministic(tmp_path: Path, dataset_path: Path) -> None:
    """Two runs of one seed give the same weights, even when the second runs the lr range test first."""
    run(tiny_cfg(tmp_path / "a", dataset_path))
    run(tiny_cfg(tmp_path / "b", dataset_path, lr_range_test=True,
                 lr_range={"min_lr": 1e-5, "max_lr": 1.0, "steps": 20}))
    reports = tmp_path / "a" / "reports"
    assert (reports / "loss.csv").read_text() == (tmp_path / "b" / "reports" / "loss.csv").read_text()
    first, second = (load_model(tmp_path / r / "model" / MODEL_FILE) for r in ("a", "b"))
    for key, value in first.net.state_dict().items():
        assert torch.equal(value, second.net.state_dict()[key]), key
    dataset = read_dataset(dataset_path)
    val = dataset.split_indices("val")
    probs = load_export(tmp_path / "a" / "model" / EXPORT_FILE).predict(dataset.images[val])
    assert mean_auc(probs, dataset.labels[val], dataset.mask[val]) > 0.8
    metrics = json.loads((reports / "metrics.json").read_text())
    assert 1 <= metrics["best_epoch"] <= 3 and metrics["samples_per_s"] > 0
    assert set(metrics["stage"]) >= {"wall_s", "throughput", "peak_rss_mib"}
    header = (reports / "loss.csv").read_text().splitlines()[0]
    assert header == "epoch,train_loss,val_loss,generalization_error"
    assert (reports / "loss.png").exists() and (reports / "generalization.png").exists()
    lr_reports = tmp_path / "b" / "reports"
    assert json.loads((lr_reports / "metrics.json").read_text())["lr_range_suggested_lr"] > 0
    assert (lr_reports / "lr_range.png").exists()
    assert (lr_reports / "lr_range.csv").read_text().startswith("lr,loss,smoothed_loss")


def test_resnet_trains_and_exports_with_batch_norm_in_eval(tmp_path: Path, dataset_path: Path) -> None:
    """`model=resnet` through the whole stage: it learns, and the export equals the model file in eval."""
    # one thread: at its many small operations two threads wait on each other on a loaded machine
    run(tiny_cfg(tmp_path, dataset_path, model="resnet", threads=1))
    model = load_model(tmp_path / "model" / MODEL_FILE)
    assert model.model_config["name"] == "resnet"
    dataset = read_dataset(dataset_path)
    val = dataset.split_indices("val")
    probs = load_export(tmp_path / "model" / EXPORT_FILE).predict(dataset.images[val])
    assert mean_auc(probs, dataset.labels[val], dataset.mask[val]) > 0.8
    with torch.inference_mode():
        eager = torch.sigmoid(model.net(to_chw_float(torch.from_numpy(dataset.images[val])))).numpy()
    np.testing.assert_allclose(probs, eager, atol=1e-5)


def test_cosine_schedule_falls_from_lr_to_zero_over_all_steps() -> None:
    weight = torch.nn.Parameter(torch.zeros(1))
    optimizer = torch.optim.Adam([weight], lr=1e-3)
    scheduler = lr_scheduler(optimizer, "cosine", total_steps=10)
    rates = []
    for _ in range(10):
        rates.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert rates[0] == pytest.approx(1e-3) and all(np.diff(rates) < 0)
    assert optimizer.param_groups[0]["lr"] == pytest.approx(0.0, abs=1e-12)
    assert lr_scheduler(optimizer, "constant", total_steps=10) is None


def test_unknown_schedule_is_refused_by_name(tmp_path: Path, dataset_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"train\.lr_schedule='step'"):
        train_settings(tiny_cfg(tmp_path, dataset_path, lr_schedule="step").train)


def test_selection_on_val_auc(tmp_path: Path, dataset_path: Path) -> None:
    run(tiny_cfg(tmp_path, dataset_path, epochs=2, steps_per_epoch=10, select_on="val_auc"))
    metrics = json.loads((tmp_path / "reports" / "metrics.json").read_text())
    assert 0.5 < metrics["best_val_auc"] <= 1.0


def test_validating_later_epochs_only_trains_alike_and_keeps_the_best_of_them(tmp_path: Path,
                                                                              dataset_path: Path) -> None:
    every, later = (tmp_path / "every", tmp_path / "later")
    run(tiny_cfg(every, dataset_path, epochs=4, steps_per_epoch=10, select_on="val_loss", validate_from=0.0))
    run(tiny_cfg(later, dataset_path, epochs=4, steps_per_epoch=10, select_on="val_loss", validate_from=0.5))
    full, half = (np.genfromtxt(run_dir / "reports" / "loss.csv", delimiter=",", names=True)
                  for run_dir in (every, later))
    np.testing.assert_array_equal(half["train_loss"], full["train_loss"])  # validation changes no step
    assert np.isfinite(full["val_loss"]).all()                              # 0: every epoch validated
    assert np.isnan(half["val_loss"][:2]).all()
    np.testing.assert_array_equal(half["val_loss"][2:], full["val_loss"][2:])
    kept = json.loads((later / "reports" / "metrics.json").read_text())["best_epoch"]
    assert kept == 3 + int(np.argmin(full["val_loss"][2:]))
    # the last epoch always validates, however late the first pass would come
    assert train_settings(tiny_cfg(tmp_path, dataset_path, epochs=3, validate_from=0.9).train).validates(3)


@pytest.mark.parametrize("stream", ["never", "always"])
def test_training_never_reads_the_test_split(tmp_path: Path, dataset_path: Path, stream: str,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    from pipeline.dataset.schema import DatasetIndex, DatasetReader

    test_rows = read_dataset(dataset_path).split_indices("test")
    asked, rows_read = [], []
    split_indices, read = DatasetIndex.split_indices, DatasetReader.read

    def recording(self: DatasetIndex, split: str) -> np.ndarray:
        asked.append(split)
        return split_indices(self, split)

    def reading(self: DatasetReader, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows_read.append(np.asarray(rows))
        return read(self, rows)

    monkeypatch.setattr(DatasetIndex, "split_indices", recording)
    monkeypatch.setattr(DatasetReader, "read", reading)
    run(tiny_cfg(tmp_path, dataset_path, epochs=1, steps_per_epoch=2, stream=stream))
    assert "test" not in asked
    assert len(test_rows) and rows_read and not np.isin(np.concatenate(rows_read), test_rows).any()


def test_too_large_dataset_is_refused_with_the_limit_named_when_streaming_is_off(
        tmp_path: Path, dataset_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"max_dataset_mib=0\.1, and train\.stream=never"):
        run(tiny_cfg(tmp_path, dataset_path, max_dataset_mib=0.1, stream="never"))


def test_normalization_is_the_train_split_statistics(tmp_path: Path, dataset_path: Path) -> None:
    run(tiny_cfg(tmp_path, dataset_path, epochs=1, steps_per_epoch=1))
    model = load_model(tmp_path / "model" / MODEL_FILE)
    dataset = read_dataset(dataset_path)
    pixels = dataset.images[dataset.split_indices("train")].reshape(-1, 3).astype(np.float64)
    np.testing.assert_allclose(model.mean, pixels.mean(axis=0), rtol=1e-6)
    np.testing.assert_allclose(model.std, pixels.std(axis=0), rtol=1e-5)


def test_bf16_autocast_runs_the_convolutions_in_bf16_and_keeps_fp32_logits() -> None:
    """The bf16 path really is bf16 (its logits differ from fp32's by bf16's rounding, not by a bug) and
    hands fp32 logits to the loss."""
    torch.manual_seed(0)
    net = torch.nn.Sequential(torch.nn.Conv2d(3, 8, 3), torch.nn.ReLU(), torch.nn.Flatten(),
                              torch.nn.Linear(8 * 6 * 6, 4))
    images = torch.rand(4, 3, 8, 8) * 255
    exact = forward(net, images, None)
    halved = forward(net, images, torch.bfloat16)
    assert halved.dtype == torch.float32
    difference = (halved - exact).abs().max() / exact.abs().max()
    assert 0 < difference < 0.05  # bf16 keeps 8 bits of mantissa: about 0.4 % per operation


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_precision_is_applied_and_reported(tmp_path: Path, dataset_path: Path, precision: str) -> None:
    run(tiny_cfg(tmp_path, dataset_path, threads=1, precision=precision))
    metrics = json.loads((tmp_path / "reports" / "metrics.json").read_text())
    assert metrics["precision"] == precision
    dataset = read_dataset(dataset_path)
    val = dataset.split_indices("val")
    probs = load_export(tmp_path / "model" / EXPORT_FILE).predict(dataset.images[val])
    assert mean_auc(probs, dataset.labels[val], dataset.mask[val]) > 0.8  # bf16 learns as fp32 does


def test_auto_precision_is_fp32_where_bf16_is_not_native() -> None:
    cpu = torch.device("cpu")
    assert autocast_dtype("fp32", cpu) is None and autocast_dtype("bf16", cpu) is torch.bfloat16
    assert autocast_dtype("auto", cpu) is (torch.bfloat16 if native_bf16(cpu) else None)
    with pytest.raises(ValueError, match="precision 'fp16'"):
        autocast_dtype("fp16", cpu)


def test_unknown_precision_is_refused_by_name(tmp_path: Path, dataset_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"train\.precision='half'"):
        run(tiny_cfg(tmp_path, dataset_path, precision="half"))
