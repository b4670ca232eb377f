"""Batched training-time augmentation: a left-right flip that mirrors the range axis of the labels,
per-channel colour gain and pixel noise, vectorized over the batch and fused with the uint8 -> float
conversion so it costs a few memory passes per batch, not a Python loop per sample."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

NOISE_BANK_BATCHES = 4  # the noise bank holds this many batches of N(0, 1) pixels


@dataclass(frozen=True)
class Augmentation:
    """Switches of `cfg.train.augment`; a zero gain or noise turns that part off."""

    flip: bool
    color_gain: float
    noise_std: float


def flip_horizontal(images: Tensor, labels: Tensor, mask: Tensor,
                    which: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Mirror the frames (N, H, W, 3) selected by `which` (N,) bool: image columns and label ranges
    (N, P, R) both reverse, because column 0 of the labels is the leftmost range."""
    pick_image, pick_cells = which.view(-1, 1, 1, 1), which.view(-1, 1, 1)
    return (torch.where(pick_image, images.flip(2), images),
            torch.where(pick_cells, labels.flip(-1), labels),
            torch.where(pick_cells, mask.flip(-1), mask))


class Augmenter:
    """uint8 batches (N, H, W, 3) -> augmented float (N, 3, H, W) in 0..255 units, channels-last memory.

    Noise comes from a bank of Gaussian pixels drawn once: each batch adds a randomly offset contiguous
    slice of it, because drawing a million normals per batch costs as much as a third of the step.
    """

    def __init__(self, aug: Augmentation, frame_shape: tuple[int, int, int], batch_size: int,
                 generator: torch.Generator) -> None:
        self.aug, self.generator = aug, generator
        self.frame_size = frame_shape[0] * frame_shape[1] * frame_shape[2]
        self.noise_bank = torch.empty(0, device=generator.device)
        if aug.noise_std > 0:
            size = NOISE_BANK_BATCHES * batch_size * self.frame_size
            self.noise_bank = torch.randn(size, device=generator.device, generator=generator)

    def __call__(self, images: Tensor, labels: Tensor, mask: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        n, device = images.shape[0], images.device
        if self.aug.flip:
            which = torch.rand(n, device=device, generator=self.generator) < 0.5
            images, labels, mask = flip_horizontal(images, labels, mask, which)
        if self.aug.color_gain > 0:
            spread = 2.0 * torch.rand(n, 1, 1, 3, device=device, generator=self.generator) - 1.0
            out = images * (1.0 + self.aug.color_gain * spread)  # uint8 * float: converts in the same pass
        else:
            out = images.float()
        if self.aug.noise_std > 0:
            out = out.add_(self._noise(n).view_as(out), alpha=self.aug.noise_std)
        if self.aug.color_gain > 0 or self.aug.noise_std > 0:
            out = out.clamp_(0.0, 255.0)
        return out.permute(0, 3, 1, 2), labels, mask

    def _noise(self, n: int) -> Tensor:
        length = n * self.frame_size
        if length > len(self.noise_bank):  # a batch larger than the bank's: draw it fresh
            return torch.randn(length, device=self.noise_bank.device, generator=self.generator)
        high = len(self.noise_bank) - length + 1
        offset = int(torch.randint(high, (1,), device=self.noise_bank.device, generator=self.generator))
        return self.noise_bank[offset:offset + length]
