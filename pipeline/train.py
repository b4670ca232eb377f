"""Stage `train`: the dataset's train split -> the model file and its exports (`model.onnx`, `model.ts`) in
`paths.model`, loss curves and metrics in `paths.reports.train` (thesis 4.3, 4.4.2). Selection uses the val
split only. Train and val frames are held in memory up to `train.max_dataset_mib`; a larger dataset streams
its train split from the file (`train.stream`, `pipeline.learning.streaming`)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from omegaconf import DictConfig

from pipeline.dataset.schema import DatasetMeta, DatasetReader
from pipeline.learning.frames import STREAM_MODES, BatchSource, Frames, training_data
from pipeline.learning.losses import LOSSES
from pipeline.learning.lr_range import LRRange, lr_range_test
from pipeline.learning.model_io import (
    EXPORT_FILE,
    MODEL_FILE,
    ONNX_FILE,
    TrainedModel,
    export_onnx,
    export_torchscript,
    save_model,
)
from pipeline.learning.models import build_model
from pipeline.learning.training import (
    PRECISIONS,
    SCHEDULES,
    SELECTIONS,
    EpochRecord,
    FitResult,
    FitSettings,
    autocast_dtype,
    fit,
)
from pipeline.runtime.atomic import save_figure
from pipeline.runtime.cli import run_stage
from pipeline.runtime.config import build_settings, container
from pipeline.runtime.csvfile import write_csv
from pipeline.runtime.errors import ConfigError, NoUsableInputError
from pipeline.runtime.monitor import StageMonitor, write_json
from pipeline.runtime.progress import bar


def resolve_device(name: str) -> torch.device:
    """`auto` is CUDA when present, else CPU; asking for CUDA without one is a config error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train.device=cuda but no CUDA device is available; use auto or cpu")
    if name not in ("cpu", "cuda"):
        raise ConfigError(f"train.device={name!r}; expected auto, cpu or cuda")
    return torch.device(name)


@dataclass(frozen=True)
class LRRangeSettings:
    """`cfg.train.lr_range`: the rates the range test sweeps and its number of batches."""

    min_lr: float
    max_lr: float
    steps: int


@dataclass(frozen=True)
class TrainSettings(FitSettings):
    """`cfg.train`, typed: the loop's parameters (a FitSettings), the stage's device, threads and limits."""

    seed: int | None            # the network's and batches' seed; None: the top-level `seed`
    device: str
    threads: int
    max_dataset_mib: float
    stream: str                 # auto | always | never: stream the train split from the file (frames.streams)
    shuffle_buffer_chunks: int
    lr_range_test: bool
    lr_range: LRRangeSettings


def train_settings(tcfg: DictConfig) -> TrainSettings:
    """`cfg.train` built and checked: names from the known sets, counts at least one."""
    settings = build_settings(TrainSettings, tcfg, "train")
    for key, value, known in (("loss", settings.loss, LOSSES), ("select_on", settings.select_on, SELECTIONS),
                              ("lr_schedule", settings.lr_schedule, SCHEDULES)):
        if value not in known:
            raise ConfigError(f"train.{key}={value!r}; expected one of {known}")
    if settings.precision not in PRECISIONS:
        raise ConfigError(f"train.precision={settings.precision!r}; expected one of {PRECISIONS}")
    if settings.stream not in STREAM_MODES:
        raise ConfigError(f"train.stream={settings.stream!r}; expected one of {STREAM_MODES}")
    if settings.seed is not None and settings.seed < 0:
        raise ConfigError(f"train.seed must be >= 0 or null, got {settings.seed}")
    for key in ("batch_size", "epochs", "steps_per_epoch", "eval_batch_size", "shuffle_buffer_chunks"):
        if getattr(settings, key) < 1:
            raise ConfigError(f"train.{key} must be >= 1, got {getattr(settings, key)}")
    return settings


def run(cfg: DictConfig) -> None:
    settings = train_settings(cfg.train)
    torch.set_num_threads(settings.threads)
    device = resolve_device(settings.device)
    if device.type == "cuda":  # same seed, same weights: no autotuned or nondeterministic convolutions
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = False, True
    dataset_path, model_dir = Path(cfg.paths.dataset), Path(cfg.paths.model)
    reports = Path(cfg.paths.reports.train)
    with StageMonitor("train") as monitor, DatasetReader(dataset_path) as reader:
        dataset = reader.index  # attributes and small fields; frames are read as training needs them
        train_np, val_np = dataset.split_indices("train"), dataset.split_indices("val")
        if len(train_np) == 0 or len(val_np) == 0:
            raise NoUsableInputError(f"{dataset_path}: {len(train_np)} train and {len(val_np)} val frames; "
                                     "training needs both splits")
        data = training_data(reader, dataset.rows[train_np], dataset.rows[val_np], settings.batch_size,
                             settings.stream, settings.max_dataset_mib, settings.shuffle_buffer_chunks,
                             device, notify=lambda line: print(line, file=sys.stderr))
        mean, std = data.mean, data.std
        model_cfg = container(cfg.model)
        image_size = reader.frame_shape[:2]
        seed = int(cfg.seed) if settings.seed is None else settings.seed
        network = (seed, model_cfg, dataset.meta, image_size, mean, std, device)
        lr_range = None
        if settings.lr_range_test:
            sweep = settings.lr_range
            probe, probe_generator = seeded_network(*network)
            lr_range = lr_range_test(probe, probe_generator, data.batches(probe_generator), settings,
                                     sweep.min_lr, sweep.max_lr, sweep.steps)
            write_lr_range(reports, lr_range)
        net, generator = seeded_network(*network)
        result = train_with_progress(net, data.batches(generator), data.val, data.val_idx, settings,
                                     generator)
        net.load_state_dict(result.best_state)
        model = TrainedModel(
            net=net.eval(), model_config=model_cfg, image_size=image_size, mean=mean, std=std,
            distances=dataset.meta.distances, range_edges=dataset.meta.range_edges,
            info={"best_epoch": result.best_epoch, "select_on": settings.select_on,
                  "dataset_params_hash": dataset.meta.params_hash, "seed": seed},
        )
        save_model(model_dir / MODEL_FILE, model)
        export_onnx(model_dir / ONNX_FILE, model)  # the deployment export
        export_torchscript(model_dir / EXPORT_FILE, model)  # for one more release (docs/model-export.md)
        write_history(reports, result.history, result.best_epoch, settings.loss)
        monitor.record(result.frames_trained, "frames")
    metrics = training_metrics(result, settings, device, len(train_np), len(val_np), lr_range, monitor)
    metrics["streamed"] = data.streamed
    write_json(reports / "metrics.json", metrics)


def seeded_network(seed: int, model_cfg: dict[str, Any], meta: DatasetMeta, image_size: tuple[int, int],
                   mean: list[float], std: list[float],
                   device: torch.device) -> tuple[torch.nn.Module, torch.Generator]:
    """A fresh network and the generator of its batches and augmentation, identical for the same seed
    whatever ran before (so the lr range test leaves training unchanged)."""
    torch.manual_seed(seed)  # weight init and dropout
    net = build_model(model_cfg, meta.positions, meta.ranges, image_size, mean, std)
    # Module.to takes memory_format (documented), but torch's overloads leave it out.
    net = net.to(device, memory_format=torch.channels_last)  # type: ignore[call-overload]
    return net, torch.Generator(device).manual_seed(seed)


def train_with_progress(net: torch.nn.Module, batches: BatchSource, val: Frames, val_idx: torch.Tensor,
                        settings: FitSettings, generator: torch.Generator) -> FitResult:
    """`fit` behind a progress bar counting frames (rate and ETA), with the losses of the last epoch."""
    with bar(settings.epochs * settings.steps_per_epoch * settings.batch_size, "train", "frame") as progress:
        def show(record: EpochRecord) -> None:
            progress.set_postfix(epoch=record.epoch, train=f"{record.train_loss:.4f}",
                                 val=f"{record.val_loss:.4f}")
        return fit(net, batches, val, val_idx, settings, generator, on_step=progress.update,
                   on_epoch=show)


def write_history(reports: Path, history: list[EpochRecord], best_epoch: int, loss: str) -> None:
    """loss.csv (the DVC plot), loss.png (train vs val, chosen epoch marked) and generalization.png
    (val - train; thesis Fig. 14 left, Fig. 26)."""
    reports.mkdir(parents=True, exist_ok=True)
    write_csv(reports / "loss.csv", ["epoch", "train_loss", "val_loss", "generalization_error"],
              [[r.epoch, *(f"{v:.6f}" for v in (r.train_loss, r.val_loss, r.generalization_error))]
               for r in history])
    epochs = [r.epoch for r in history]
    fig = Figure(figsize=(6, 4), layout="tight")
    ax = fig.subplots()
    ax.plot(epochs, [r.train_loss for r in history], marker="o", label="training")
    ax.plot(epochs, [r.val_loss for r in history], marker="o", label="validation")
    ax.axvline(best_epoch, color="tab:green", ls="--", lw=0.8, label=f"kept: epoch {best_epoch}")
    ax.set(xlabel="epoch", ylabel=f"masked {loss} loss", title="Training vs validation loss")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, reports / "loss.png", dpi=120)
    fig = Figure(figsize=(6, 4), layout="tight")
    ax = fig.subplots()
    ax.plot(epochs, [r.generalization_error for r in history], marker="o", color="tab:red")
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set(xlabel="epoch", ylabel="validation - training loss", title="Generalization error")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3)
    save_figure(fig, reports / "generalization.png", dpi=120)


def write_lr_range(reports: Path, result: LRRange) -> None:
    """lr_range.csv and lr_range.png: smoothed loss against the (log) learning rate."""
    reports.mkdir(parents=True, exist_ok=True)
    write_csv(reports / "lr_range.csv", ["lr", "loss", "smoothed_loss"],
              zip(result.lr.tolist(), result.loss.tolist(), result.smoothed.tolist(), strict=True))
    fig = Figure(figsize=(6, 4), layout="tight")
    ax = fig.subplots()
    ax.semilogx(result.lr, result.loss, alpha=0.3, label="batch loss")
    ax.semilogx(result.lr, result.smoothed, label="smoothed")
    ax.axvline(result.suggested_lr, color="tab:green", ls="--", label=f"steepest: {result.suggested_lr:.1e}")
    ax.set(xlabel="learning rate", ylabel="masked loss", title="Learning-rate range test")
    ax.legend()
    ax.grid(alpha=0.3)
    save_figure(fig, reports / "lr_range.png", dpi=120)


def training_metrics(result: FitResult, settings: FitSettings, device: torch.device, n_train: int, n_val: int,
                     lr_range: LRRange | None, monitor: StageMonitor) -> dict[str, Any]:
    last = result.history[-1]
    metrics = {
        "best_epoch": result.best_epoch,
        "select_on": settings.select_on,
        "best_val_loss": result.best.val_loss,
        "best_train_loss": result.best.train_loss,
        "final_train_loss": last.train_loss,
        "final_val_loss": last.val_loss,
        "final_generalization_error": last.generalization_error,
        "epochs": settings.epochs,
        "steps_per_epoch": settings.steps_per_epoch,
        "batch_size": settings.batch_size,
        "loss": settings.loss,
        "train_frames": n_train,
        "val_frames": n_val,
        "device": device.type,
        "precision": "fp32" if autocast_dtype(settings.precision, device) is None else "bf16",
        "samples_per_s": round(result.frames_trained / max(result.train_seconds, 1e-9), 1),
        "stage": monitor.summary(),
    }
    if settings.select_on == "val_auc":
        metrics["best_val_auc"] = _finite_or_none(result.best.val_auc)
    if lr_range is not None:
        metrics["lr_range_suggested_lr"] = _finite_or_none(lr_range.suggested_lr)
    return metrics


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


if __name__ == "__main__":
    run_stage("train", run)
