"""bench/train runs end to end with tiny steps and reports each model and image size asked, the streaming
loop beside the in-memory one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_bench_train_compares_models_and_image_sizes_side_by_side() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "train"), "--model", "lenet", "--model", "resnet",
         "--image-size", "40x32", "--image-size", "48x40", "--frames", "32", "--steps", "1", "--rounds", "1",
         "--latency-runs", "3", "train.batch_size=8", "train.threads=1", "train.precision=fp32"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {" ".join(line.split()[:2]): line.split() for line in result.stdout.splitlines()
            if line.split()[:1] in (["lenet"], ["resnet"])}
    assert set(rows) == {"lenet 40x32", "lenet 48x40", "resnet 40x32", "resnet 48x40"}
    # a row: model, size, precision, then the figures
    assert {row[2] for row in rows.values()} == {"fp32"}  # train.precision=fp32 asked
    assert rows["lenet 40x32"][8] == "1.00"  # ratios are against the first case
    for row in rows.values():  # the streaming loop ran beside the in-memory one: its rate and their ratio
        stream_rate, stream_ratio, loop_rate = float(row[14]), float(row[15]), float(row[4])
        # the rates print as integers, the ratio to 3 decimals
        rounding = stream_rate / loop_rate * (0.5 / stream_rate + 0.5 / loop_rate) + 0.0005
        assert stream_rate > 0 and stream_ratio == pytest.approx(stream_rate / loop_rate, abs=rounding)
    # bytes per frame: the raw image, plus the compressed labels and per-frame fields
    for size, pixels in (("40x32", 40 * 32 * 3), ("48x40", 48 * 40 * 3)):
        stored = float(rows[f"resnet {size}"][12])
        assert pixels < stored < pixels + 400


def test_bench_train_refuses_a_malformed_size_in_one_line() -> None:
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "train"), "--image-size", "80by64"],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--image-size '80by64': expected WxH" in result.stderr


def test_bench_train_sets_bf16_beside_fp32_and_the_onnx_export_beside_torchscript() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "train"), "--smoke",
         "--precision", "fp32", "--precision", "bf16"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    cases = [line.split()[2] for line in result.stdout.splitlines() if line.split()[:1] == ["resnet"]]
    assert cases == ["fp32", "bf16"]
    ratios = [line for line in result.stdout.splitlines() if line.startswith("ratio ")]
    assert any("bf16 / fp32 loop rate" in line for line in ratios)
    assert sum("TorchScript / ONNX single-frame latency" in line for line in ratios) == 2
    runtimes = [line.split()[0] for line in result.stdout.splitlines()
                if line.split()[:1] in (["onnxruntime"], ["torchscript"])]
    assert runtimes == ["onnxruntime", "torchscript"]
