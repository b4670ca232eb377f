"""The CNNs that map a camera frame to obstacle probabilities per (distance, range) cell, built by name
from `cfg.model`: the LeNet of thesis 4.3 (Fig. 10) and a small residual network with batch norm."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import torch
from torch import Tensor, nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from pipeline.runtime.config import build_settings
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
    """Conv-ReLU-maxpool blocks (conv-BN-ReLU-maxpool with `batch_norm`), dense layers, one logit per
    (distance, range) cell.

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
        batch_norm: bool,
    ) -> None:
        super().__init__()
        self.positions, self.ranges = positions, ranges
        self.normalize = Normalize(mean, std)
        blocks: list[nn.Module] = []
        in_channels = 3
        height, width = image_size
        for channels in conv_channels:
            conv = nn.Conv2d(in_channels, channels, kernel_size, padding=kernel_size // 2,
                             bias=not batch_norm)  # a norm's shift replaces the bias
            norm: list[nn.Module] = [nn.BatchNorm2d(channels)] if batch_norm else []
            blocks += [conv, *norm, nn.ReLU(inplace=True), nn.MaxPool2d(2)]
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


class ConvNorm(nn.Sequential):
    """A 3x3 convolution and batch norm; `separable` makes it depthwise 3x3 then pointwise 1x1 (MobileNet):
    1/9 + 1/C of the multiply-adds, yet no faster on CPU here (depthwise convolutions are memory-bound;
    bench/train measures it). The convs have no bias: the norm's shift replaces it."""

    def __init__(self, in_channels: int, out_channels: int, stride: int, separable: bool) -> None:
        if separable:
            layers: list[nn.Module] = [
                nn.Conv2d(in_channels, in_channels, 3, stride, 1, groups=in_channels, bias=False),
                nn.BatchNorm2d(in_channels), nn.ReLU(inplace=True),
                nn.Conv2d(in_channels, out_channels, 1, bias=False)]
        else:
            layers = [nn.Conv2d(in_channels, out_channels, 3, stride, 1, bias=False)]
        super().__init__(*layers, nn.BatchNorm2d(out_channels))


class ResidualBlock(nn.Module):
    """The basic block of He et al. 2016: two ConvNorms with a ReLU between, the input added back (through
    a strided 1x1 conv and norm when the block changes the resolution or the width), then a ReLU."""

    def __init__(self, in_channels: int, out_channels: int, stride: int, separable: bool) -> None:
        super().__init__()
        self.first = ConvNorm(in_channels, out_channels, stride, separable)
        self.second = ConvNorm(out_channels, out_channels, 1, separable)
        last_norm = self.second[-1]
        assert isinstance(last_norm, nn.BatchNorm2d)
        nn.init.zeros_(last_norm.weight)  # each block starts as the identity: a stable deep start
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_channels != out_channels:
            self.shortcut = nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride, bias=False),
                                          nn.BatchNorm2d(out_channels))

    def forward(self, x: Tensor) -> Tensor:
        return torch.relu(self.second(torch.relu(self.first(x))) + self.shortcut(x))


class ResNet(nn.Module):
    """A small residual network: a strided conv stem, stages of residual blocks each halving the
    resolution, the feature map averaged onto a fixed `head_grid` (rows, columns), a dense head.

    The head keeps where things are: averaging to one vector (global pooling) would leave the range of an
    obstacle to the padding's faint position cue, while a rows x columns grid keeps left from right and
    near (low rows) from far. The grid is fixed, so the same head fits any camera resolution.
    Input: float (N, 3, H, W) in 0..255 units; output: logits (N, P, R), like LeNet's.
    """

    def __init__(self, positions: int, ranges: int, mean: Sequence[float], std: Sequence[float],
                 settings: ResNetSettings) -> None:
        super().__init__()
        self.positions, self.ranges = positions, ranges
        self.normalize = Normalize(mean, std)
        stem = settings.stem_channels
        self.stem = nn.Sequential(nn.Conv2d(3, stem, 3, 2, 1, bias=False), nn.BatchNorm2d(stem),
                                  nn.ReLU(inplace=True))
        separable = settings.block == "separable"
        blocks: list[nn.Module] = []
        in_channels = stem
        for channels in settings.stage_channels:
            for index in range(settings.blocks_per_stage):
                blocks.append(ResidualBlock(in_channels, channels, 2 if index == 0 else 1, separable))
                in_channels = channels
        self.stages = nn.Sequential(*blocks)
        self.pool = nn.AdaptiveAvgPool2d(settings.head_grid)
        dense: list[nn.Module] = [nn.Flatten()]
        in_units = in_channels * settings.head_grid[0] * settings.head_grid[1]
        for units in settings.dense_units:
            dense += [nn.Dropout(settings.dropout), nn.Linear(in_units, units), nn.ReLU(inplace=True)]
            in_units = units
        dense += [nn.Dropout(settings.dropout), nn.Linear(in_units, positions * ranges)]
        self.head = nn.Sequential(*dense)

    def forward(self, x: Tensor) -> Tensor:
        logits = self.head(self.pool(self.stages(self.stem(self.normalize(x)))))
        return logits.view(-1, self.positions, self.ranges)


@dataclass(frozen=True)
class ResNetSettings:
    """`cfg.model` of `name: resnet`, typed (conf/model/resnet.yaml documents each key)."""

    stem_channels: int
    stage_channels: tuple[int, ...]
    blocks_per_stage: int
    block: Literal["basic", "separable"]
    head_grid: tuple[int, int]
    dense_units: tuple[int, ...]
    dropout: float


class ModelBuilder(Protocol):
    """Builds one registered network from its `cfg.model` dict, the label grid's shape, the input image
    size (height, width) and the train split's per-channel mean and std."""

    def __call__(self, cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
                 mean: Sequence[float], std: Sequence[float]) -> nn.Module: ...


def _lenet(cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
           mean: Sequence[float], std: Sequence[float]) -> nn.Module:
    # .get: model files written before these keys existed (kernel 3, no batch norm) still load
    return LeNet(positions, ranges, image_size, mean, std, conv_channels=cfg["conv_channels"],
                 kernel_size=int(cfg.get("kernel_size", 3)), dense_units=cfg["dense_units"],
                 dropout=float(cfg["dropout"]), batch_norm=bool(cfg.get("batch_norm", False)))


def _resnet(cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
            mean: Sequence[float], std: Sequence[float]) -> nn.Module:
    # typed and checked here; the sizes' ranges are conf's (pipeline/runtime/config_schema.py)
    return ResNet(positions, ranges, mean, std,
                  build_settings(ResNetSettings, cfg, "model", ignore=frozenset({"name"})))


# The registry: `model.name` -> builder. A new architecture is one builder and one entry here.
MODELS: dict[str, ModelBuilder] = {"lenet": _lenet, "resnet": _resnet}


def build_model(cfg: dict[str, Any], positions: int, ranges: int, image_size: Sequence[int],
                mean: Sequence[float], std: Sequence[float]) -> nn.Module:
    """The network registered in `MODELS` under `cfg["name"]` (the `cfg.model` group as a plain dict);
    an unknown name is a ConfigError listing the registered names."""
    name = cfg.get("name")
    builder = MODELS.get(name) if isinstance(name, str) else None
    if builder is None:
        raise ConfigError(f"model.name: unknown model {name!r}; registered: {', '.join(sorted(MODELS))}")
    return builder(cfg, positions, ranges, image_size, mean, std)


def folded_for_inference(net: nn.Module) -> nn.Module:
    """An eval-mode copy of `net` in which each convolution followed by a batch norm in one `nn.Sequential`
    (every conv-norm pair of both networks) is one convolution: in eval mode a norm is a fixed affine map per
    channel, so folding it into the conv's weights and bias computes the same function (up to float rounding)
    with one pass over the activations fewer per norm. `net` itself is left as it is (training goes on)."""
    folded = copy.deepcopy(net).eval()
    for module in list(folded.modules()):
        if not isinstance(module, nn.Sequential):
            continue
        for index in range(len(module) - 1):
            conv, norm = module[index], module[index + 1]
            if isinstance(conv, nn.Conv2d) and isinstance(norm, nn.BatchNorm2d):
                module[index], module[index + 1] = fuse_conv_bn_eval(conv, norm), nn.Identity()
    return folded
