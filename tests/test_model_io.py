"""Model file and TorchScript export: same outputs, metadata round trip, clear errors on foreign files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.learning.model_io import (
    MODEL_SCHEMA_VERSION,
    TrainedModel,
    export_onnx,
    load_export,
    load_model,
    save_model,
)
from pipeline.learning.models import MODELS, build_model, to_chw_float
from pipeline.runtime.errors import ConfigError, SchemaError

MODEL_CFG = {"name": "lenet", "conv_channels": [4, 8], "kernel_size": 3, "dense_units": [16], "dropout": 0.2}


def trained_model() -> TrainedModel:
    torch.manual_seed(0)
    mean, std = [100.0, 110.0, 120.0], [50.0, 55.0, 60.0]
    net = build_model(MODEL_CFG, 4, 3, (16, 20), mean, std)
    return TrainedModel(net=net.eval(), model_config=MODEL_CFG, image_size=(16, 20), mean=mean, std=std,
                        distances=np.linspace(0.0, 3.0, 4), range_edges=np.linspace(0.5, -0.5, 4),
                        info={"best_epoch": 3})



def test_models_are_built_by_registered_name(monkeypatch: pytest.MonkeyPatch) -> None:
    mean, std = [100.0, 110.0, 120.0], [50.0, 55.0, 60.0]
    assert build_model(MODEL_CFG, 4, 3, (16, 20), mean, std)(torch.zeros(2, 3, 16, 20)).shape == (2, 4, 3)
    # A new entry in the registry is all a new architecture needs; its builder gets the grid's shape.
    monkeypatch.setitem(MODELS, "linear", lambda cfg, positions, ranges, image_size, mean, std:
                        torch.nn.Linear(int(cfg["inputs"]), positions * ranges))
    assert build_model({"name": "linear", "inputs": 7}, 4, 3, (16, 20), mean, std).out_features == 12
    with pytest.raises(ConfigError, match=r"unknown model 'vgg'; registered: lenet, linear, resnet"):
        build_model({**MODEL_CFG, "name": "vgg"}, 4, 3, (16, 20), mean, std)


def frames(n: int = 5) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (n, 16, 20, 3), dtype=np.uint8)


def test_model_file_and_export_give_the_same_probabilities(tmp_path: Path) -> None:
    model = trained_model()
    save_model(tmp_path / "model.pt", model)
    export_onnx(tmp_path / "model.onnx", model)
    loaded, export = load_model(tmp_path / "model.pt"), load_export(tmp_path / "model.onnx")
    with torch.inference_mode():
        from_file = torch.sigmoid(loaded.net(to_chw_float(torch.from_numpy(frames())))).numpy()
    from_export = export.predict(frames())
    assert from_export.shape == (5, 4, 3) and from_export.dtype == np.float32
    np.testing.assert_allclose(from_export, from_file, atol=1e-6)
    np.testing.assert_allclose(export.predict(frames()[0]), from_export[0], atol=1e-6)


def test_mirror_average_is_the_mean_of_a_frame_and_its_mirror(tmp_path: Path) -> None:
    export_onnx(tmp_path / "model.onnx", trained_model())
    export = load_export(tmp_path / "model.onnx")
    images = frames()
    plain, mirrored = export.predict(images), export.predict(np.ascontiguousarray(images[:, :, ::-1]))
    averaged = export.predict(images, mirror_average=True)
    np.testing.assert_allclose(averaged, (plain + mirrored[:, :, ::-1]) / 2, atol=1e-6)
    assert not np.allclose(averaged, plain, atol=1e-4)  # the mirror changed something
    # A mirrored frame gets the mirrored average: the option is symmetric by construction.
    np.testing.assert_allclose(export.predict(np.ascontiguousarray(images[:, :, ::-1]), mirror_average=True),
                               averaged[:, :, ::-1], atol=1e-6)
    np.testing.assert_allclose(export.predict(images[0], mirror_average=True), averaged[0], atol=1e-6)


def test_metadata_round_trips(tmp_path: Path) -> None:
    model = trained_model()
    save_model(tmp_path / "model.pt", model)
    export_onnx(tmp_path / "model.onnx", model)
    loaded, export = load_model(tmp_path / "model.pt"), load_export(tmp_path / "model.onnx")
    assert loaded.mean == model.mean and loaded.std == model.std and loaded.info == {"best_epoch": 3}
    assert (loaded.positions, loaded.ranges, loaded.image_size) == (4, 3, (16, 20))
    np.testing.assert_array_equal(export.distances, model.distances)
    np.testing.assert_array_equal(export.range_edges, model.range_edges)
    assert export.image_size == (16, 20)


def test_model_file_loads_with_weights_only(tmp_path: Path) -> None:
    save_model(tmp_path / "model.pt", trained_model())
    payload = torch.load(tmp_path / "model.pt", weights_only=True)
    assert payload["schema_version"] == MODEL_SCHEMA_VERSION


def test_wrong_schema_version_is_rejected_clearly(tmp_path: Path) -> None:
    save_model(tmp_path / "model.pt", trained_model())
    payload = torch.load(tmp_path / "model.pt", weights_only=True)
    payload["schema_version"] = MODEL_SCHEMA_VERSION + 1
    torch.save(payload, tmp_path / "model.pt")
    with pytest.raises(SchemaError, match=r"schema version 2, this code reads version 1; re-run the train"):
        load_model(tmp_path / "model.pt")


@pytest.mark.parametrize("content", [b"not a model", None])
def test_foreign_or_missing_files_are_schema_errors(tmp_path: Path, content: bytes | None) -> None:
    for name, loader in (("model.pt", load_model), ("model.ts", load_export)):
        if content is not None:
            (tmp_path / name).write_bytes(content)
        with pytest.raises(SchemaError, match=name):
            loader(tmp_path / name)


def test_export_rejects_frames_of_another_size(tmp_path: Path) -> None:
    export_onnx(tmp_path / "model.onnx", trained_model())
    with pytest.raises(ValueError, match=r"\(N, 16, 20, 3\)"):
        load_export(tmp_path / "model.onnx").predict(np.zeros((1, 32, 40, 3), np.uint8))
