"""bench/train runs end to end in a smoke mode (tiny steps) and reports each model and image size asked."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_bench_train_compares_models_and_image_sizes_side_by_side() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "train"), "--model", "lenet", "--model", "resnet",
         "--image-size", "40x32", "--image-size", "48x40", "--frames", "32", "--steps", "1", "--rounds", "1",
         "--latency-runs", "3", "train.batch_size=8", "train.threads=1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    rows = {" ".join(line.split()[:2]): line.split() for line in result.stdout.splitlines()
            if line.split()[:1] in (["lenet"], ["resnet"])}
    assert set(rows) == {"lenet 40x32", "lenet 48x40", "resnet 40x32", "resnet 48x40"}
    assert rows["lenet 40x32"][7] == "1.00"  # ratios are against the first case
    # bytes per frame: the raw image, plus the compressed labels and per-frame fields
    for size, pixels in (("40x32", 40 * 32 * 3), ("48x40", 48 * 40 * 3)):
        stored = float(rows[f"resnet {size}"][11])
        assert pixels < stored < pixels + 400


def test_bench_train_refuses_a_malformed_size_in_one_line() -> None:
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "train"), "--image-size", "80by64"],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and "--image-size '80by64': expected WxH" in result.stderr
