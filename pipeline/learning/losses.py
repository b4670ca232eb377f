"""Masked multi-label loss (thesis 4.3): unknown labels contribute nothing, the mean is over known ones."""

from __future__ import annotations

import torch.nn.functional as F
from torch import Tensor

LOSSES = ("mse", "bce")


def masked_loss(logits: Tensor, labels: Tensor, mask: Tensor, kind: str) -> Tensor:
    """Mean error over the known labels: sum(mask * err) / max(sum(mask), 1).

    `kind` is "mse" (on sigmoid probabilities, as the thesis) or "bce" (on logits, numerically stable).
    Multiplying by the mask zeroes both the value and the gradient of unknown cells.
    """
    targets = labels.float()
    if kind == "mse":
        err = (logits.sigmoid() - targets) ** 2
    elif kind == "bce":
        err = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    else:
        raise ValueError(f"unknown loss {kind!r}; expected one of {LOSSES}")
    known = mask.float()
    return (err * known).sum() / known.sum().clamp(min=1.0)
