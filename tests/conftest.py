"""Fixtures shared by the test modules."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from testing.bags import SyntheticRun, write_synthetic_bag
from testing.datasets import write_synthetic_dataset
from testing.reports import write_reports


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Callable[[int], Path]]:
    """`small_disk(kib)` mounts a tmpfs of that size and returns its folder: a disk that fills up.

    Mounting needs root; elsewhere the test is skipped with the reason. Every mount is undone at the end.
    """
    mounts: list[Path] = []

    def mount(kib: int) -> Path:
        if os.geteuid() != 0:
            pytest.skip("a small full disk needs a tmpfs mount, and mounting needs root")
        folder = tmp_path / f"disk{len(mounts)}"
        folder.mkdir()
        result = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs", str(folder)],
                                capture_output=True, text=True)
        if result.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {result.stderr.strip()}")
        mounts.append(folder)
        return folder

    yield mount
    for folder in reversed(mounts):
        subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture
def make_bag(tmp_path: Path) -> Callable[..., Path]:
    """`make_bag(name, folder="bags", robot=, metadata=, **geometry)`: a synthetic bag (testing.bags) in
    `tmp_path/folder`; `geometry` holds the `SyntheticRun` fields that differ from the default run."""
    def make(name: str = "synthetic", *, folder: str = "bags", robot: str = "tiago",
             metadata: dict[str, str] | None = None, **geometry: Any) -> Path:
        return write_synthetic_bag(tmp_path / folder, name, SyntheticRun(**geometry), robot=robot,
                                   metadata=metadata)

    return make


@pytest.fixture
def make_dataset(tmp_path: Path) -> Callable[..., Path]:
    """`make_dataset(name="dataset.h5", frames=, height=, width=, positions=, ranges=, seed=)`: a synthetic
    dataset (testing.datasets) in `tmp_path/data`, whose labels a small CNN can learn."""
    def make(name: str = "dataset.h5", **content: Any) -> Path:
        return write_synthetic_dataset(tmp_path / "data" / name, **content)

    return make


@pytest.fixture
def report_outputs(tmp_path: Path) -> Callable[..., Path]:
    """`report_outputs(run="run", changes=, without=, losses=)`: the reports/ folder of a healthy run
    (testing.reports) under `tmp_path/run`, with the stated metrics changed and files left out."""
    def make(run: str = "run", **what: Any) -> Path:
        return write_reports(tmp_path / run, **what)

    return make


def _path_keys(tree: dict[str, Any], prefix: str = "paths") -> Iterator[tuple[str, str]]:
    for key, value in tree.items():
        if isinstance(value, dict):
            yield from _path_keys(value, f"{prefix}.{key}")
        else:
            yield f"{prefix}.{key}", str(value)


@pytest.fixture
def stage_paths(tmp_path: Path) -> list[str]:
    """Hydra overrides that move every path of the `paths` group under `tmp_path`, in the project's layout
    (`tmp_path/data/dataset.h5`, `tmp_path/reports/extract`, ...): a stage composed with them reads and
    writes nothing in the checkout. Use as `config.compose([*stage_paths, ...])` or as a command's
    arguments; `extract.input_dir` follows `paths.bags` unless set."""
    from omegaconf import OmegaConf

    from pipeline.runtime import config

    paths = OmegaConf.to_container(config.compose().paths, resolve=True)
    assert isinstance(paths, dict)
    return [f"{key}={tmp_path / value}" for key, value in _path_keys(paths)]
