"""The model contract between `train` and `evaluate`/`drive`: the model file (`model.pt`, weights and
everything needed to rebuild the network) and the TorchScript export (`model.ts`, runs without this code).

Model file (schema `MODEL_SCHEMA_VERSION`, `torch.load(weights_only=True)` safe: tensors and primitives):
`schema_version`, `model_config` (the `cfg.model` group), `state_dict`, `image_size` [H, W],
`normalization` {mean, std} per RGB channel in 0..255 units, `positions` P, `ranges` R,
`distances` (P,) m, `range_edges` (R+1,) rad (column 0 = leftmost range), `info` (training summary).

Export: uint8 frames (N, H, W, 3) RGB, already resized to `image_size` -> probabilities (N, P, R);
the same metadata travels as `meta.json` inside the file.
"""

from __future__ import annotations

import io
import json
import pickle
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from pipeline.learning.models import build_model, to_chw_float
from pipeline.runtime.atomic import atomic_path
from pipeline.runtime.errors import SchemaError
from sim.grid import GridShape

MODEL_SCHEMA_VERSION = 1
MODEL_FILE = "model.pt"   # names inside the model folder (data/model/)
EXPORT_FILE = "model.ts"
MODEL_FIELDS = ("schema_version", "model_config", "state_dict", "image_size", "normalization",
                "positions", "ranges", "distances", "range_edges")
EXPORT_META = "meta.json"
# TorchScript is the export contract (drive loads it with torch alone, no pipeline code); recent torch marks
# torch.jit deprecated, a warning that would only be noise in every stage log.
JIT_DEPRECATION = r"`torch\.jit\.\w+` is deprecated"


@dataclass
class TrainedModel(GridShape):
    """A network with what it needs to be used: input size, normalization and the label grid."""

    net: nn.Module
    model_config: dict[str, Any]
    image_size: tuple[int, int]
    mean: list[float]
    std: list[float]
    distances: np.ndarray
    range_edges: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    def metadata(self) -> dict[str, Any]:
        """Everything of the model file except the weights, as primitives."""
        return {
            "schema_version": MODEL_SCHEMA_VERSION,
            "model_config": self.model_config,
            "image_size": list(self.image_size),
            "normalization": {"mean": list(self.mean), "std": list(self.std)},
            "positions": self.positions,
            "ranges": self.ranges,
            "distances": [float(d) for d in self.distances],
            "range_edges": [float(e) for e in self.range_edges],
        }


class Predictor(nn.Module):
    """What the export runs: uint8 frames (N, H, W, 3) -> probabilities (N, P, R)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, images: Tensor) -> Tensor:
        return torch.sigmoid(self.net(to_chw_float(images)))


@dataclass
class ExportedModel(GridShape):
    """A loaded TorchScript export with its metadata; `predict` is the one call the drive stage needs."""

    module: torch.jit.ScriptModule
    image_size: tuple[int, int]
    distances: np.ndarray
    range_edges: np.ndarray

    def predict(self, images: np.ndarray, mirror_average: bool = False) -> np.ndarray:
        """uint8 RGB frames (N, H, W, 3) or one frame (H, W, 3), already at `image_size`, to
        probabilities float32 (N, P, R) (or (P, R) for one frame).

        `mirror_average` also predicts the left-right mirrored frames, in the same forward pass, and
        averages them with their range axis reversed back: the model was trained on mirrored frames,
        so both views are as valid, and their mean errs less (the near rows most)."""
        single = images.ndim == 3
        batch = images[None] if single else images
        if batch.dtype != np.uint8 or batch.shape[1:] != (*self.image_size, 3):
            raise ValueError(f"expected uint8 frames of shape (N, {self.image_size[0]}, "
                             f"{self.image_size[1]}, 3), got {batch.dtype} {batch.shape}")
        if mirror_average:
            batch = np.concatenate([batch, batch[:, :, ::-1]])
        with torch.inference_mode():
            probs = self.module(torch.from_numpy(np.ascontiguousarray(batch))).numpy()
        if mirror_average:
            half = len(probs) // 2
            probs = (probs[:half] + probs[half:, :, ::-1]) / 2
        return probs[0] if single else probs


def save_model(path: Path, model: TrainedModel) -> None:
    """Write the model file atomically (temporary name, then rename)."""
    payload = model.metadata()
    payload["state_dict"] = {k: v.detach().cpu() for k, v in model.net.state_dict().items()}
    payload["info"] = model.info
    _atomic(path, lambda buffer: torch.save(payload, buffer))


def load_model(path: Path, device: str | torch.device = "cpu") -> TrainedModel:
    """Read and validate a model file; another schema version or a missing field raises SchemaError."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(path, "model file not found; run the train stage first")
    try:
        payload = torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as exc:
        refused = re.search(r"GLOBAL (\S+)", str(exc))
        if refused:  # the safe unpickler met an object other than tensors and plain values
            raise SchemaError(path, f"refused: it asks to load {refused.group(1)}, a Python object that "
                              "could run code when unpickled; only model files written by pipeline.train "
                              "are read") from None
        raise SchemaError(path, "not a readable model file (not a PyTorch tensor archive)") from None
    except Exception as exc:  # torch raises several unrelated types for a broken or foreign file
        raise SchemaError(path, f"not a readable model file ({_first_line(exc)})") from exc
    meta = _validated(path, payload)
    net = build_model(meta["model_config"], meta["positions"], meta["ranges"], meta["image_size"],
                      meta["normalization"]["mean"], meta["normalization"]["std"])
    try:
        net.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise SchemaError(path, f"weights do not fit model_config ({exc})", field="state_dict") from exc
    return TrainedModel(
        net=net.to(device).eval(), model_config=meta["model_config"], image_size=tuple(meta["image_size"]),
        mean=meta["normalization"]["mean"], std=meta["normalization"]["std"],
        distances=np.asarray(meta["distances"]), range_edges=np.asarray(meta["range_edges"]),
        info=payload.get("info", {}),
    )


def export_torchscript(path: Path, model: TrainedModel) -> None:
    """Script the CPU predictor (uint8 frames in, probabilities out) with its metadata embedded."""
    net = build_model(model.model_config, model.positions, model.ranges, model.image_size,
                      model.mean, model.std)
    net.load_state_dict({k: v.detach().cpu() for k, v in model.net.state_dict().items()})
    extra = {EXPORT_META: json.dumps(model.metadata())}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", JIT_DEPRECATION, DeprecationWarning)
        scripted = torch.jit.script(Predictor(net.eval()))
        _atomic(path, lambda buffer: torch.jit.save(scripted, buffer, _extra_files=extra))


def load_export(path: Path) -> ExportedModel:
    """Load `model.ts` on CPU and validate its embedded metadata (schema version, label grid)."""
    path = Path(path)
    if not path.exists():
        raise SchemaError(path, "model export not found; run the train stage first")
    extra = {EXPORT_META: ""}
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", JIT_DEPRECATION, DeprecationWarning)
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except Exception as exc:  # TorchScript raises RuntimeError or ValueError depending on the damage
        raise SchemaError(path, f"not a readable TorchScript export ({_first_line(exc)})") from exc
    if not extra[EXPORT_META]:
        raise SchemaError(path, "no embedded metadata; not an export of pipeline.train", field=EXPORT_META)
    meta = _validated(path, json.loads(extra[EXPORT_META]), weights=False)
    return ExportedModel(module=module.eval(), image_size=tuple(meta["image_size"]),
                         distances=np.asarray(meta["distances"]), range_edges=np.asarray(meta["range_edges"]))


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's message: torch's run on for pages of advice."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _validated(path: Path, payload: Any, weights: bool = True) -> dict[str, Any]:
    if not isinstance(payload, dict) or "schema_version" not in payload:
        raise SchemaError(path, "no schema version; not a model written by pipeline.train",
                          field="schema_version")
    version = payload["schema_version"]
    if version != MODEL_SCHEMA_VERSION:
        raise SchemaError(path, f"model schema version {version}, this code reads version "
                          f"{MODEL_SCHEMA_VERSION}; re-run the train stage", field="schema_version")
    for name in MODEL_FIELDS:
        if name == "state_dict" and not weights:
            continue
        if name not in payload:
            raise SchemaError(path, "missing field", field=name)
    grid = (len(payload["distances"]), len(payload["range_edges"]) - 1)
    if grid != (payload["positions"], payload["ranges"]):
        raise SchemaError(path, "distances/range_edges do not match positions/ranges", field="distances")
    return payload


def _atomic(path: Path, serialize: Callable[[io.BytesIO], None]) -> None:
    """Serialize into memory, then write the bytes atomically: torch's own writers turn a full disk
    into an opaque RuntimeError, a plain write gives the OSError that names the file."""
    buffer = io.BytesIO()
    serialize(buffer)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getbuffer())
