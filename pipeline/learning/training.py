"""The training loop: masked-loss Adam steps on augmented random batches, validation after every epoch,
and the weights of the best validation epoch kept (the test split is never seen here)."""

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
from pipeline.learning.frames import BatchSampler, Frames
from pipeline.learning.losses import masked_loss
from pipeline.learning.models import to_chw_float

SELECTIONS = ("val_loss", "val_auc")
SCHEDULES = ("constant", "cosine")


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


def train_steps(net: nn.Module, optimizer: torch.optim.Optimizer, frames: Frames, sampler: BatchSampler,
                augmenter: Augmenter, loss_kind: str, steps: int,
                on_step: Callable[[int], object] = lambda n: None,
                scheduler: torch.optim.lr_scheduler.LRScheduler | None = None) -> float:
    """`steps` optimizer steps; returns the mean batch loss (synchronized once, not per step)."""
    net.train()
    total = torch.zeros((), device=frames.images.device)
    for _ in range(steps):
        images, labels, mask = augmenter(*frames.batch(sampler.next()))
        loss = masked_loss(net(images), labels, mask, loss_kind)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        if scheduler is not None:
            scheduler.step()
        total += loss.detach()
        on_step(len(labels))
    return float(total) / max(steps, 1)


def predict_logits(net: nn.Module, frames: Frames, indices: Tensor, batch_size: int) -> Tensor:
    """Logits (n, P, R) of the frames `indices`, in eval mode, without augmentation."""
    net.eval()
    with torch.inference_mode():
        starts = range(0, len(indices), batch_size)
        return torch.cat([net(to_chw_float(frames.images[indices[s:s + batch_size]])) for s in starts])


def validate(net: nn.Module, frames: Frames, indices: Tensor, settings: FitSettings,
             want_auc: bool) -> tuple[float, float]:
    """Masked loss over the whole split (one mean over all its known labels), and its mean cell AUC."""
    logits = predict_logits(net, frames, indices, settings.eval_batch_size)
    labels, mask = frames.labels[indices], frames.mask[indices]
    loss = float(masked_loss(logits, labels, mask, settings.loss))
    if not want_auc:
        return loss, float("nan")
    return loss, mean_auc(logits.sigmoid().cpu().numpy(), labels.cpu().numpy(), mask.cpu().numpy())


def fit(net: nn.Module, frames: Frames, train_idx: Tensor, val_idx: Tensor, settings: FitSettings,
        generator: torch.Generator, on_step: Callable[[int], object] = lambda n: None,
        on_epoch: Callable[[EpochRecord], None] = lambda r: None) -> FitResult:
    """Train for `epochs` x `steps_per_epoch` batches; keep the epoch best by `select_on` on val
    (a NaN score, e.g. no val cell with both classes, never counts as an improvement)."""
    optimizer = torch.optim.Adam(net.parameters(), lr=settings.lr)
    scheduler = lr_scheduler(optimizer, settings.lr_schedule, settings.epochs * settings.steps_per_epoch)
    sampler = BatchSampler(train_idx, settings.batch_size, generator)
    augmenter = Augmenter(settings.augment, frames.frame_shape, settings.batch_size,
                          generator)
    by_auc = settings.select_on == "val_auc"
    history: list[EpochRecord] = []
    best_score, best_epoch, best_state = -math.inf, 0, {}
    seconds = 0.0
    for epoch in range(1, settings.epochs + 1):
        start = time.perf_counter()
        train_loss = train_steps(net, optimizer, frames, sampler, augmenter, settings.loss,
                                 settings.steps_per_epoch, on_step, scheduler)
        seconds += time.perf_counter() - start
        val_loss, val_auc = validate(net, frames, val_idx, settings, want_auc=by_auc)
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
