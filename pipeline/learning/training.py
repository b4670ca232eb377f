"""The training loop: masked-loss Adam steps on augmented random batches (from memory or streamed from
the file, a `BatchSource`), validation after each epoch past `validate_from`, and the weights of the best
validation epoch kept (the test split is never seen here)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from pipeline.evaluation.auc import mean_auc
from pipeline.learning.augment import Augmentation, Augmenter
from pipeline.learning.frames import BatchSource, Frames
from pipeline.learning.losses import masked_loss
from pipeline.learning.models import folded_for_inference, to_chw_float

SELECTIONS = ("val_loss", "val_auc")
SCHEDULES = ("constant", "cosine")
PRECISIONS = ("auto", "fp32", "bf16")


@dataclass(frozen=True)
class FitSettings:
    """The training parameters of `cfg.train` the loop needs."""

    loss: str
    lr: float
    lr_schedule: str           # constant, or cosine: from `lr` down to 0 over all the steps
    batch_size: int
    epochs: int
    steps_per_epoch: int
    select_on: str
    augment: Augmentation
    eval_batch_size: int
    precision: str             # auto | fp32 | bf16: the forward passes' (autocast_dtype)
    validate_from: float       # share of the epochs trained before the first validation (0: after each)

    def validates(self, epoch: int) -> bool:
        """Whether `epoch` (from 1) ends with a validation pass, and so may be the one kept: every epoch past
        the first `validate_from` share of them, and always the last."""
        return epoch > math.floor(self.validate_from * self.epochs) or epoch == self.epochs


@dataclass
class EpochRecord:
    """Mean training batch loss, whole-split validation loss and (when selecting on it) val AUC."""

    epoch: int
    train_loss: float
    val_loss: float
    val_auc: float

    @property
    def generalization_error(self) -> float:
        return self.val_loss - self.train_loss


@dataclass
class FitResult:
    """Per-epoch history, the chosen epoch and its weights, and how fast training ran."""

    history: list[EpochRecord]
    best_epoch: int
    best_state: dict[str, Tensor]
    frames_trained: int
    train_seconds: float

    @property
    def best(self) -> EpochRecord:
        return self.history[self.best_epoch - 1]


def lr_scheduler(optimizer: torch.optim.Optimizer, schedule: str,
                 total_steps: int) -> torch.optim.lr_scheduler.LRScheduler | None:
    """Stepped once per batch; None keeps the rate constant. Cosine lets a higher `lr` make fast early
    progress and still end on small steps, which a constant rate reaches only with many more epochs."""
    if schedule == "cosine":
        return torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=max(total_steps, 1))
    return None


def native_bf16(device: torch.device) -> bool:
    """Whether `device` computes bf16 in hardware: CUDA from Ampere on, a CPU with AMX or AVX-512 BF16.
    Elsewhere bf16 is emulated and slower than fp32."""
    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    checks = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")  # torch.cpu's, private but stable
    return any(bool(getattr(torch.cpu, check, lambda: False)()) for check in checks)


def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast type of the forward passes: bf16 when asked, or with `auto` where the device computes
    it natively (1.7x the fp32 training step on this project's AMX CPU, docs/performance.md); None:
    fp32. Weights, gradients, the optimizer and the loss stay fp32 either way."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r}; expected one of {PRECISIONS}")
    wanted = precision == "bf16" or (precision == "auto" and native_bf16(device))
    return torch.bfloat16 if wanted else None


def forward(net: nn.Module, images: Tensor, dtype: torch.dtype | None) -> Tensor:
    """`net(images)` under autocast to `dtype` (None: plain fp32), as fp32 logits."""
    if dtype is None:
        return net(images)
    with torch.autocast(images.device.type, dtype=dtype):
        return net(images).float()


def train_steps(net: nn.Module, optimizer: torch.optim.Optimizer, batches: BatchSource,
                augmenter: Augmenter, loss_kind: str, steps: int,
                on_step: Callable[[int], object] = lambda n: None,
                scheduler: torch.optim.lr_scheduler.LRScheduler | None = None,
                dtype: torch.dtype | None = None) -> float:
    """`steps` optimizer steps, the forward passes autocast to `dtype` (None: fp32); returns the mean batch
    loss (synchronized once, not per step)."""
    net.train()
    total = torch.zeros((), device=batches.device)
    for _ in range(steps):
        images, labels, mask = augmenter(*batches.next())
        loss = masked_loss(forward(net, images, dtype), labels, mask, loss_kind)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        total += loss.detach()
        on_step(len(labels))
    return float(total) / max(steps, 1)


def predict_logits(net: nn.Module, frames: Frames, indices: Tensor, batch_size: int,
                   dtype: torch.dtype | None = None) -> Tensor:
    """Logits (n, P, R) of the frames `indices`, without augmentation, from an eval-mode copy of `net` with
    its norms folded into the convolutions (`folded_for_inference`: 1.2x the rate on CPU)."""
    inference = folded_for_inference(net)
    with torch.inference_mode():
        starts = range(0, len(indices), batch_size)
        return torch.cat([forward(inference, to_chw_float(frames.images[indices[s:s + batch_size]]), dtype)
                          for s in starts])


def validate(net: nn.Module, frames: Frames, indices: Tensor, settings: FitSettings,
             want_auc: bool) -> tuple[float, float]:
    """Masked loss over the whole split (one mean over all its known labels), and its mean cell AUC."""
    logits = predict_logits(net, frames, indices, settings.eval_batch_size,
                            autocast_dtype(settings.precision, frames.images.device))
    labels, mask = frames.labels[indices], frames.mask[indices]
    loss = float(masked_loss(logits, labels, mask, settings.loss))
    if not want_auc:
        return loss, float("nan")
    return loss, mean_auc(logits.sigmoid().cpu().numpy(), labels.cpu().numpy(), mask.cpu().numpy())


def fit(net: nn.Module, batches: BatchSource, val_frames: Frames, val_idx: Tensor, settings: FitSettings,
        generator: torch.Generator, on_step: Callable[[int], object] = lambda n: None,
        on_epoch: Callable[[EpochRecord], None] = lambda r: None) -> FitResult:
    """Train for `epochs` x `steps_per_epoch` batches of `batches` (drawing from `generator`, as the
    augmentation does); keep the epoch best by `select_on` on the frames `val_idx` of `val_frames`
    among those validated (`FitSettings.validates`; the others record NaN validation figures; a NaN
    score, e.g. no val cell with both classes, never counts as an improvement)."""
    optimizer = torch.optim.Adam(net.parameters(), lr=settings.lr)
    scheduler = lr_scheduler(optimizer, settings.lr_schedule, settings.epochs * settings.steps_per_epoch)
    augmenter = Augmenter(settings.augment, batches.frame_shape, settings.batch_size, generator)
    by_auc = settings.select_on == "val_auc"
    dtype = autocast_dtype(settings.precision, batches.device)
    history: list[EpochRecord] = []
    best_score, best_epoch, best_state = -math.inf, 0, {}
    seconds = 0.0
    for epoch in range(1, settings.epochs + 1):
        start = time.perf_counter()
        train_loss = train_steps(net, optimizer, batches, augmenter, settings.loss,
                                 settings.steps_per_epoch, on_step, scheduler, dtype)
        seconds += time.perf_counter() - start
        val_loss, val_auc = (validate(net, val_frames, val_idx, settings, want_auc=by_auc)
                             if settings.validates(epoch) else (math.nan, math.nan))
        record = EpochRecord(epoch, train_loss, val_loss, val_auc)
        history.append(record)
        score = val_auc if by_auc else -val_loss
        improved = bool(np.isfinite(score) and score > best_score)
        if improved or best_epoch == 0:
            best_epoch, best_state = epoch, copy.deepcopy(net.state_dict())
            best_score = score if improved else best_score
        on_epoch(record)
    return FitResult(history, best_epoch, best_state,
                     frames_trained=settings.epochs * settings.steps_per_epoch * settings.batch_size,
                     train_seconds=seconds)
