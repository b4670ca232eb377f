"""The registered networks from their conf/model options: output shape (N, P, R) at any camera size, the
residual network's batch norm in eval mode in the TorchScript export, and the export equal to eager mode."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from torch import nn

from pipeline.learning.model_io import TrainedModel, export_onnx, load_export, load_model, save_model
from pipeline.learning.models import MODELS, build_model, folded_for_inference, to_chw_float
from pipeline.runtime import config
from pipeline.runtime.errors import ConfigError

MEAN, STD = [100.0, 110.0, 120.0], [50.0, 55.0, 60.0]


@pytest.fixture(autouse=True)
def one_thread() -> Iterator[None]:
    """Small forward passes on one thread, like the drive stage's: on a loaded machine two threads wait on
    each other at every operation (a hundred times slower here), which only slows the tests."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def model_cfg(name: str, **changes: Any) -> dict[str, Any]:
    """The conf/model option `name`, as the train stage passes it."""
    return {**config.container(config.compose([f"model={name}"]).model), **changes}


BATCH_NORM_MODELS = [model_cfg("resnet"), model_cfg("resnet", block="separable"),
                     model_cfg("lenet", batch_norm=True)]


def frames(n: int, height: int = 64, width: int = 80, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, height, width, 3), dtype=np.uint8)


def trained(cfg: dict[str, Any], size: tuple[int, int] = (64, 80)) -> TrainedModel:
    """A network whose batch norms hold running statistics unlike their initial ones (a few train-mode
    passes on shifted frames), so eval and train mode give different outputs."""
    torch.manual_seed(0)
    net = build_model(cfg, 16, 5, size, MEAN, STD)
    net.train()
    with torch.no_grad():
        for seed in range(3):
            net(to_chw_float(torch.from_numpy(frames(8, *size, seed=seed) // 2)))
    return TrainedModel(net=net.eval(), model_config=cfg, image_size=size, mean=MEAN, std=STD,
                        distances=np.linspace(0.2, 3.0, 16), range_edges=np.linspace(0.5, -0.5, 6))


def test_every_conf_model_option_is_registered() -> None:
    options = {path.stem for path in (config.CONF_DIR / "model").glob("*.yaml")}
    assert {model_cfg(option)["name"] for option in options} <= set(MODELS)
    assert {"lenet", "resnet"} <= options


@pytest.mark.parametrize("cfg", BATCH_NORM_MODELS, ids=["resnet", "separable", "lenet-bn"])
def test_output_is_one_logit_per_cell_at_both_camera_sizes(cfg: dict[str, Any]) -> None:
    for height, width in ((64, 80), (128, 160)):
        net = build_model(cfg, 16, 5, (height, width), MEAN, STD).eval()
        assert net(to_chw_float(torch.from_numpy(frames(3, height, width)))).shape == (3, 16, 5)
    assert any(isinstance(module, nn.BatchNorm2d) for module in net.modules())


def test_resnet_head_is_the_same_at_any_resolution() -> None:
    # the feature map is averaged onto head_grid: a larger camera frame needs no new weights
    cfg = model_cfg("resnet")
    small, large = (build_model(cfg, 16, 5, size, MEAN, STD) for size in ((64, 80), (128, 160)))
    assert [p.shape for p in small.parameters()] == [p.shape for p in large.parameters()]


@pytest.mark.parametrize("cfg", BATCH_NORM_MODELS, ids=["resnet", "separable", "lenet-bn"])
def test_export_runs_batch_norm_in_eval_mode_and_equals_eager(tmp_path: Path, cfg: dict[str, Any]) -> None:
    model = trained(cfg)
    export_onnx(tmp_path / "model.onnx", model)
    export = load_export(tmp_path / "model.onnx")
    images = frames(6)
    with torch.inference_mode():
        eager = torch.sigmoid(model.net.eval()(to_chw_float(torch.from_numpy(images)))).numpy()
        train_mode = torch.sigmoid(model.net.train()(to_chw_float(torch.from_numpy(images)))).numpy()
    exported = export.predict(images)
    assert exported.shape == (6, 16, 5)
    np.testing.assert_allclose(exported, eager, atol=1e-5)
    assert not np.allclose(exported, train_mode, atol=1e-3)  # batch statistics would differ
    # one frame alone gives what it gives in a batch: no statistics of the batch are used
    np.testing.assert_allclose(export.predict(images[2]), exported[2], atol=1e-5)


@pytest.mark.parametrize("cfg", BATCH_NORM_MODELS, ids=["resnet", "separable", "lenet-bn"])
def test_folded_copy_is_the_eval_network_without_norms_and_leaves_it_training(cfg: dict[str, Any]) -> None:
    net = trained(cfg).net.train()
    before = {name: value.clone() for name, value in net.state_dict().items()}
    folded = folded_for_inference(net)
    images = to_chw_float(torch.from_numpy(frames(6)))
    with torch.inference_mode():
        expected = net.eval()(images)
        net.train()
        got = folded(images)
    assert not any(isinstance(module, nn.BatchNorm2d) for module in folded.modules())
    torch.testing.assert_close(got, expected, atol=1e-4, rtol=1e-4)
    assert net.training and any(isinstance(module, nn.BatchNorm2d) for module in net.modules())
    assert all(torch.equal(net.state_dict()[name], value) for name, value in before.items())


def test_resnet_model_file_round_trips_with_its_running_statistics(tmp_path: Path) -> None:
    model = trained(model_cfg("resnet"))
    save_model(tmp_path / "model.pt", model)
    loaded = load_model(tmp_path / "model.pt")
    images = to_chw_float(torch.from_numpy(frames(4)))
    with torch.inference_mode():
        torch.testing.assert_close(loaded.net(images), model.net.eval()(images))


def test_resnet_settings_are_checked_by_name() -> None:
    with pytest.raises(ConfigError, match=r"model\.block = 'inverted': expected one of 'basic', 'separable'"):
        build_model(model_cfg("resnet", block="inverted"), 16, 5, (64, 80), MEAN, STD)
    with pytest.raises(ConfigError, match=r"unknown keys \['model.conv_channels'\]"):
        build_model(model_cfg("resnet", conv_channels=[8]), 16, 5, (64, 80), MEAN, STD)
    with pytest.raises(ConfigError, match=r"model.stage_channels\[0\] = 0: expected an integer >= 1"):
        config.composed(["model=resnet", "model.stage_channels=[0,8]"])
