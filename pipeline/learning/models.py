"""The CNNs that map a camera frame to obstacle probabilities per (distance, range) cell, built by name
from `cfg.model` (thesis 4.3, Fig. 10)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import torch
from torch import Tensor, nn

from pipeline.runtime.errors import ConfigError


def to_chw_float(images: Tensor) -> Tensor:
    """uint8 frames (N, H, W, 3) as float32 (N, 3, H, W) in 0..255 units."""
    return images.permute(0, 3, 1, 2).float()


class Normalize(nn.Module):
    """Per-channel (x - mean) / std with the train split's statistics, kept inside the network so the
    model file and the export cannot disagree about them."""

    def __init__(self, mean: Sequence[float], std: Sequence[float]) -> None:
        super().__init__()
        self.mean: Tensor  # the buffers' type for mypy; in the class body TorchScript would read it
        self.std: Tensor   # not persistent: stored once, as the model file's `normalization`
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std, dtype=torch.float).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std


class LeNet(nn.Module):
    """Conv-ReLU-maxpool blocks, dense layers, one logit per (distance, range) cell.

    Input: float (N, 3, H, W) in 0..255 units; output: logits (N, P, R). The sigmoid is left to the
    loss (stable BCE) and to the export, which returns probabilities.
    """

    def __init__(
        self,
        positions: int,
        ranges: int,
        image_size: Sequence[int],
        mean: Sequence[float],
        std: Sequence[float],
        conv_channels: Sequence[int],
        kernel_size: int,
        dense_units: Sequence[int],
        dropout: float,
    ) -> None:
        super().__init__()
        self.positions, self.ranges = positions, ranges
        self.normalize = Normalize(mean, std)
        blocks: list[nn.Module] = []
        in_channels = 3
        height, width = image_size
        for channels in conv_channels:
            blocks += [nn.Conv2d(in_channels, channels, kernel_size, padding=kernel_size // 2),
                       nn.ReLU(inplace=True), nn.MaxPool2d(2)]
            in_channels, height, width = channels, height // 2, width // 2
        if height < 1 or width < 1:
            raise ConfigError(f"image {tuple(image_size)} too small for {len(conv_channels)} pooling blocks")
        self.features = nn.Sequential(*blocks)
        dense: list[nn.Module] = [nn.Flatten()]
        in_units = in_channels * height * width
        for units in dense_units:
            dense += [nn.Linear(in_units, units), nn.ReLU(inplace=True), nn.Dropout(dropout)]
            in_units = units
        dense.append(nn.Linear(in_units, positions * ranges))
        self.head = nn.Sequential(*dense)

    def forward(self, x: Tensor) -> Tensor:
        logits = self.head(self.features(self.normalize(x)))
        return logits.view(-1, self.positions, self.ranges)


class ModelBuilder(Protocol):
    """Builds one registered network from its `cfg.model` dict, the label grid's shape, the input image
    size (height, width) and the train split's per-channel mean and std."""

    def __call__(self, cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
                 mean: Sequence[float], std: Sequence[float]) -> nn.Module: ...


def _lenet(cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
           mean: Sequence[float], std: Sequence[float]) -> nn.Module:
    return LeNet(positions, ranges, image_size, mean, std, conv_channels=cfg["conv_channels"],
                 kernel_size=int(cfg.get("kernel_size", 3)), dense_units=cfg["dense_units"],
                 dropout=float(cfg["dropout"]))


# The registry: `model.name` -> builder. A new architecture is one builder and one entry here.
MODELS: dict[str, ModelBuilder] = {"lenet": _lenet}


def build_model(cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
                mean: Sequence[float], std: Sequence[float]) -> nn.Module:
    """The network registered in `MODELS` under `cfg["name"]` (the `cfg.model` group as a plain dict);
    an unknown name is a ConfigError listing the registered names."""
    name = cfg.get("name")
    builder = MODELS.get(name) if isinstance(name, str) else None
    if builder is None:
        raise ConfigError(f"model.name: unknown model {name!r}; registered: {', '.join(sorted(MODELS))}")
    return builder(cfg, positions, ranges, image_size, mean, std)
