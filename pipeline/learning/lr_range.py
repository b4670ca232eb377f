"""Learning-rate range test (Smith 2018): train a throw-away network with an exponentially growing rate
and record the smoothed loss, to see where learning starts and where it diverges."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pipeline.learning.augment import Augmenter
from pipeline.learning.frames import BatchSource
from pipeline.learning.training import FitSettings, autocast_dtype, train_steps

SMOOTHING = 0.98  # exponential moving average of the batch loss, bias-corrected
DIVERGED = 4.0    # stop once the smoothed loss exceeds this multiple of its minimum


@dataclass
class LRRange:
    """Learning rate, batch loss and smoothed loss of each step of the test."""

    lr: np.ndarray
    loss: np.ndarray
    smoothed: np.ndarray

    @property
    def suggested_lr(self) -> float:
        """The rate of steepest descent of the smoothed loss against log lr."""
        if len(self.lr) < 3:
            return float(self.lr[0]) if len(self.lr) else float("nan")
        return float(self.lr[int(np.argmin(np.gradient(self.smoothed, np.log(self.lr))))])


def lr_range_test(probe: nn.Module, generator: torch.Generator, batches: BatchSource,
                  settings: FitSettings, min_lr: float, max_lr: float, steps: int) -> LRRange:
    """Train the throw-away network `probe` for up to `steps` batches at growing rates (it is spoilt)."""
    optimizer = torch.optim.Adam(probe.parameters(), lr=min_lr)
    augmenter = Augmenter(settings.augment, batches.frame_shape, settings.batch_size, generator)
    dtype = autocast_dtype(settings.precision, batches.device)
    growth = (max_lr / min_lr) ** (1.0 / max(steps - 1, 1))
    lrs, losses, smoothed = [], [], []
    average, best = 0.0, math.inf
    for step in range(steps):
        lr = min_lr * growth**step
        for group in optimizer.param_groups:
            group["lr"] = lr
        loss = train_steps(probe, optimizer, batches, augmenter, settings.loss, steps=1, dtype=dtype)
        average = SMOOTHING * average + (1 - SMOOTHING) * loss
        value = average / (1 - SMOOTHING ** (step + 1))
        lrs.append(lr)
        losses.append(loss)
        smoothed.append(value)
        best = min(best, value)
        if not math.isfinite(value) or value > DIVERGED * best:
            break
    return LRRange(np.array(lrs), np.array(losses), np.array(smoothed))
