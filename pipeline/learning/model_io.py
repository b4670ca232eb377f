"""The model contract between `train` and `evaluate`/`drive`: the model file (`model.pt`, weights and
everything needed to rebuild the network) and its exports, which run without this code: `model.onnx`
(ONNX, run by onnxruntime: the deployment format) and `model.ts` (TorchScript, written for one more
release, read with a deprecation line after that; docs/model-export.md).

Model file (schema `MODEL_SCHEMA_VERSION`, `torch.load(weights_only=True)` safe: tensors and primitives):
`schema_version`, `model_config` (the `cfg.model` group), `state_dict`, `image_size` [H, W],
`normalization` {mean, std} per RGB channel in 0..255 units, `positions` P, `ranges` R,
`distances` (P,) m, `range_edges` (R+1,) rad (column 0 = leftmost range), `info` (training summary).

Exports: uint8 frames (N, H, W, 3) RGB, already resized to `image_size` -> probabilities (N, P, R), any
N; the same metadata travels inside the file as `meta.json` (TorchScript: an extra file; ONNX: a
`metadata_props` entry). `load_export` reads either into one `ExportedModel`.
"""

from __future__ import annotations

import io
import json
import logging
import pickle
import re
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
ONNX_FILE = "model.onnx"  # the deployment export
EXPORT_FILE = "model.ts"  # the TorchScript export, retired after one more release (docs/model-export.md)
ONNX_INPUT, ONNX_OUTPUT = "images", "probabilities"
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
    """A loaded export with its metadata, whichever runtime runs it; `predict` is the one call the drive
    stage needs."""

    run: Callable[[np.ndarray], np.ndarray]  # contiguous uint8 (N, H, W, 3) -> float32 (N, P, R)
    image_size: tuple[int, int]
    distances: np.ndarray
    range_edges: np.ndarray
    runtime: str  # "onnxruntime" or "torchscript"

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
        probs = self.run(np.ascontiguousarray(batch))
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


def _cpu_predictor(model: TrainedModel) -> Predictor:
    """A fresh CPU copy of the network in eval mode, wrapped to take uint8 frames: what both exports run."""
    net = build_model(model.model_config, model.positions, model.ranges, model.image_size,
                      model.mean, model.std)
    net.load_state_dict({k: v.detach().cpu() for k, v in model.net.state_dict().items()})
    return Predictor(net.eval()).eval()


def export_torchscript(path: Path, model: TrainedModel) -> None:
    """Script the CPU predictor (uint8 frames in, probabilities out) with its metadata embedded."""
    extra = {EXPORT_META: json.dumps(model.metadata())}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", JIT_DEPRECATION, DeprecationWarning)
        scripted = torch.jit.script(_cpu_predictor(model))
        _atomic(path, lambda buffer: torch.jit.save(scripted, buffer, _extra_files=extra))


def export_onnx(path: Path, model: TrainedModel) -> None:
    """Export the CPU predictor to ONNX with a dynamic batch axis and the metadata as `metadata_props`.

    torch.export (`dynamo=True`) traces it: the legacy TorchScript-based exporter is deprecated in torch
    2.13 and refuses the residual network's AdaptiveAvgPool2d whenever the feature map is not a multiple
    of `head_grid` (a 40x32 frame), which torch.export lowers to plain ONNX ops."""
    import onnx  # the exporters' own dependencies: only the train stage needs them

    # two frames: torch.export specialises a dimension it sees as 1, the batch must stay symbolic
    example = torch.zeros((2, *model.image_size, 3), dtype=torch.uint8)
    with _quiet_onnx_exporter():
        program = torch.onnx.export(
            _cpu_predictor(model), (example,), dynamo=True, input_names=[ONNX_INPUT],
            output_names=[ONNX_OUTPUT], dynamic_shapes={"images": {0: torch.export.Dim("batch")}},
            verbose=False)
    if program is None:  # only the legacy exporter writes to a file and returns nothing
        raise RuntimeError("torch.onnx.export returned no program")
    proto = program.model_proto
    onnx.helper.set_model_props(proto, {EXPORT_META: json.dumps(model.metadata())})
    _atomic(path, lambda buffer: buffer.write(proto.SerializeToString()))


@contextmanager
def _quiet_onnx_exporter() -> Iterator[None]:
    """The exporter logs a warning per torchvision operator it cannot register (torchvision is not a
    dependency) and torch.export a FutureWarning of its own internals: noise in the train log."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", r".*LeafSpec", FutureWarning)
            yield
    finally:
        logger.setLevel(level)


def load_export(path: Path, threads: int | None = None) -> ExportedModel:
    """Load an export on CPU and validate its embedded metadata (schema version, label grid).

    `path` is `model.onnx`, `model.ts`, or the model folder (then `model.onnx`, else `model.ts`). A
    TorchScript export with no `model.onnx` beside it comes from a release before ONNX and is read with
    a FutureWarning: the next releases stop writing it. `threads` (onnxruntime's) defaults to torch's
    current count, so a stage's `torch.set_num_threads` governs both runtimes alike."""
    path = Path(path)
    if path.is_dir():
        path = path / ONNX_FILE if (path / ONNX_FILE).exists() else path / EXPORT_FILE
    if not path.exists():
        raise SchemaError(path, "model export not found; run the train stage first")
    if path.suffix == ".onnx":
        return _load_onnx(path, torch.get_num_threads() if threads is None else threads)
    export = _load_torchscript(path)  # a damaged file is one error line, not a warning and an error
    if not (path.parent / ONNX_FILE).exists():
        warnings.warn(f"{path}: a TorchScript export from a release before ONNX; it is read for now, but "
                      f"TorchScript support ends (docs/model-export.md): re-run the train stage to write "
                      f"{ONNX_FILE}", FutureWarning, stacklevel=2)
    return export


def _load_torchscript(path: Path) -> ExportedModel:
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
    module.eval()

    def run(batch: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            return module(torch.from_numpy(batch)).numpy()

    return _exported(meta, run, "torchscript")


def _load_onnx(path: Path, threads: int) -> ExportedModel:
    import onnxruntime as ort  # imported on use: the TorchScript path and the model file need none of it

    options = ort.SessionOptions()
    options.intra_op_num_threads, options.inter_op_num_threads = max(1, threads), 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.use_deterministic_compute = True  # the same frames, the same probabilities, run after run
    options.log_severity_level = 3  # errors only: its warnings name graph internals, not the user's file
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own Fail/InvalidProtobuf/... for a damaged file
        raise SchemaError(path, f"not a readable ONNX export ({_first_line(exc)})") from exc
    text = session.get_modelmeta().custom_metadata_map.get(EXPORT_META)
    if not text:
        raise SchemaError(path, "no embedded metadata; not an export of pipeline.train", field=EXPORT_META)
    meta = _validated(path, json.loads(text), weights=False)
    inputs, outputs = session.get_inputs(), session.get_outputs()
    height, width = meta["image_size"]
    if (len(inputs) != 1 or inputs[0].type != "tensor(uint8)" or inputs[0].shape[1:] != [height, width, 3]
            or len(outputs) != 1 or outputs[0].shape[1:] != [meta["positions"], meta["ranges"]]):
        raise SchemaError(path, f"the graph takes {[(i.type, i.shape) for i in inputs]} and gives "
                          f"{[o.shape for o in outputs]}, not uint8 (N, {height}, {width}, 3) -> "
                          f"(N, {meta['positions']}, {meta['ranges']}) as its metadata says", field="graph")
    name = inputs[0].name

    def run(batch: np.ndarray) -> np.ndarray:
        return session.run(None, {name: batch})[0]

    return _exported(meta, run, "onnxruntime")


def _exported(meta: dict[str, Any], run: Callable[[np.ndarray], np.ndarray], runtime: str) -> ExportedModel:
    return ExportedModel(run=run, image_size=tuple(meta["image_size"]),
                         distances=np.asarray(meta["distances"]), range_edges=np.asarray(meta["range_edges"]),
                         runtime=runtime)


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


def _atomic(path: Path, serialize: Callable[[io.BytesIO], object]) -> None:
    """Serialize into memory, then write the bytes atomically: torch's own writers turn a full disk
    into an opaque RuntimeError, a plain write gives the OSError that names the file."""
    buffer = io.BytesIO()
    serialize(buffer)
    with atomic_path(path) as tmp:
        tmp.write_bytes(buffer.getbuffer())
