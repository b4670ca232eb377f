"""The real dvc.yaml, run through DVC on the tiny profile in a scratch git copy of the project."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

PROJECT_ROOT = Path(__file__).resolve().parents[1]
STAGES = ("acquire", "extract", "train", "evaluate", "drive", "report")

pytestmark = pytest.mark.integration


def _project_files() -> list[str]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=PROJECT_ROOT, check=True, capture_output=True, text=True,
    ).stdout
    return [name for name in listed.split("\0") if name and (PROJECT_ROOT / name).is_file()]


def _run(cmd: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    assert result.returncode == 0, (
        f"{' '.join(cmd)} failed:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return result


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A clone-like copy of the project where `dvc exp run -S profile=tiny` has run."""
    repo = tmp_path_factory.mktemp("repo") / "project"
    for name in _project_files():
        target = repo / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PROJECT_ROOT / name, target)
    shared = PROJECT_ROOT.parent / "shared"
    if shared.exists():  # real bags and the thesis sit beside the project, as in a clone
        (repo.parent / "shared").symlink_to(shared)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env.update(GIT_AUTHOR_NAME="ci", GIT_AUTHOR_EMAIL="ci@example.invalid",
               GIT_COMMITTER_NAME="ci", GIT_COMMITTER_EMAIL="ci@example.invalid")
    _run(["git", "init", "-q"], repo, env)
    _run(["git", "add", "-A"], repo, env)
    _run(["git", "commit", "-qm", "scratch copy"], repo, env)
    _run(["dvc", "exp", "run", "-S", "profile=tiny", "--name", "tiny"], repo, env)
    return repo


def test_tiny_profile_runs_every_stage_through_dvc(tiny_run: Path) -> None:
    lock = yaml.safe_load((tiny_run / "dvc.lock").read_text())
    assert set(STAGES) <= set(lock["stages"])
    for stage in STAGES[:-1]:
        metrics = json.loads((tiny_run / "reports" / stage / "metrics.json").read_text())
        assert metrics["stage"]["wall_s"] > 0, stage


def test_params_yaml_was_composed_with_the_tiny_profile(tiny_run: Path) -> None:
    params = yaml.safe_load((tiny_run / "params.yaml").read_text())
    assert params["acquire"]["bags"] == 4


def test_stage_outputs_are_the_contracts(tiny_run: Path) -> None:
    from pipeline.dataset import read_dataset

    manifest = json.loads((tiny_run / "data" / "bags" / "manifest.json").read_text())
    # 4 training-family bags + 2 held-out + 1 patrol loop
    assert [bag["kind"] == "patrol" for bag in manifest["bags"]].count(True) == 1
    assert len(manifest["bags"]) == 7
    dataset = read_dataset(tiny_run / "data" / "dataset.h5")
    assert len(dataset) > 0 and len(dataset.split_indices("test")) > 0
    assert (tiny_run / "data" / "model" / "model.ts").exists()
    assert (tiny_run / "reports" / "report.md").read_text().strip()


def test_dvc_sees_the_experiment_metrics(tiny_run: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    shown = _run(["dvc", "exp", "show", "--json"], tiny_run, env).stdout
    assert "mean_auc_val" in shown and "tiny" in shown


def test_repro_after_the_run_is_up_to_date(tiny_run: Path) -> None:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    status = _run(["dvc", "status"], tiny_run, env).stdout
    assert "changed" not in status, status
