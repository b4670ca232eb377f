"""An untrained model exported by the real export code: what the drive tests give the camera arm."""

from __future__ import annotations

from pathlib import Path

import torch

from pipeline.learning.model_io import ONNX_FILE, TrainedModel, export_onnx
from pipeline.learning.models import build_model
from sim.grid import LabelGrid

TINY_LENET = {"name": "lenet", "conv_channels": [4, 8], "kernel_size": 3, "dense_units": [16], "dropout": 0.0}


def write_untrained_export(folder: Path, grid: LabelGrid, image_size: tuple[int, int] = (64, 80)) -> Path:
    """`folder/model.onnx`: a small LeNet for `grid`, seeded, at the camera's `image_size` (H, W)."""
    torch.manual_seed(0)
    net = build_model(TINY_LENET, len(grid.distances), len(grid.range_edges) - 1, image_size,
                      [120.0] * 3, [60.0] * 3)
    model = TrainedModel(net=net.eval(), model_config=dict(TINY_LENET), image_size=image_size,
                         mean=[120.0] * 3, std=[60.0] * 3, distances=grid.distances,
                         range_edges=grid.range_edges)
    path = Path(folder) / ONNX_FILE
    export_onnx(path, model)
    return path
