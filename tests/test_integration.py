"""The real dvc.yaml, run through DVC on the tiny profile in a scratch git copy of the project.

The copy starts as a fresh clone does: the committed dvc.lock names outputs that its empty cache
lacks. One module-scoped fixture runs, in order, a single stage, the whole pipeline and an
experiment with a bad value, and the tests read what each left.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

PROJECT_ROOT = Path(__file__).resolve().parents[1]
STAGES = ("params", "acquire", "extract", "train", "evaluate", "drive", "report")

pytestmark = pytest.mark.integration


def _project_files() -> list[str]:
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=PROJECT_ROOT, check=True, capture_output=True, text=True,
    ).stdout
    return [name for name in listed.split("\0") if name and (PROJECT_ROOT / name).is_file()]


def _env() -> dict[str, str]:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env.update(GIT_AUTHOR_NAME="ci", GIT_AUTHOR_EMAIL="ci@example.invalid",
               GIT_COMMITTER_NAME="ci", GIT_COMMITTER_EMAIL="ci@example.invalid")
    return env


def _run(cmd: list[str], cwd: Path, env: dict[str, str], ok: bool = True) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    assert (result.returncode == 0) == ok, (
        f"{' '.join(cmd)} exited {result.returncode}:\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}")
    return result


def _outputs(repo: Path) -> dict[str, str]:
    """Content hash of every file the stages wrote."""
    files = [path for folder in ("data", "reports") for path in sorted((repo / folder).rglob("*"))]
    return {str(path.relative_to(repo)): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in files if path.is_file()}


@dataclass(frozen=True)
class TinyRun:
    repo: Path
    single_stage: subprocess.CompletedProcess[str]  # `dvc exp run -S profile=tiny acquire`, fresh-clone state
    bad_value: subprocess.CompletedProcess[str]     # `dvc exp run -S train.lr=oops` after the whole run
    outputs_before_bad_value: dict[str, str]
    outputs_after_bad_value: dict[str, str]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> TinyRun:
    """A clone-like copy of the project where `dvc exp run -S profile=tiny` has run."""
    repo = tmp_path_factory.mktemp("repo") / "project"
    for name in _project_files():
        target = repo / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(PROJECT_ROOT / name, target)
    shared = PROJECT_ROOT.parent / "shared"
    if shared.exists():  # real bags and the thesis sit beside the project, as in a clone
        (repo.parent / "shared").symlink_to(shared)
    env = _env()
    _run(["git", "init", "-q"], repo, env)
    _run(["git", "add", "-A"], repo, env)
    _run(["git", "commit", "-qm", "scratch copy"], repo, env)
    # A fresh clone: dvc.lock names every stage's outputs, the cache holds none of them (issue 13.10)
    single = _run(["dvc", "exp", "run", "-S", "profile=tiny", "acquire", "--name", "tiny-acquire"], repo, env)
    _run(["dvc", "exp", "run", "-S", "profile=tiny", "--name", "tiny"], repo, env)
    before = _outputs(repo)
    bad = _run(["dvc", "exp", "run", "-S", "profile=tiny", "-S", "train.lr=oops"], repo, env, ok=False)
    after = _outputs(repo)
    # a failed `dvc exp run` leaves its values in params.yaml: restore them as the README says
    _run([sys.executable, "-m", "pipeline.params", "profile=tiny"], repo, env)
    return TinyRun(repo, single, bad, before, after)


@pytest.mark.faults
def test_one_stage_runs_through_dvc_exp_in_a_fresh_clone(tiny_run: TinyRun) -> None:
    out = tiny_run.single_stage.stdout
    assert "Running stage 'acquire'" in out and "Running stage 'extract'" not in out, out
    assert out.index("Running stage 'params'") < out.index("Running stage 'acquire'"), out


@pytest.mark.faults
def test_bad_value_fails_in_the_params_stage_and_keeps_every_output(tiny_run: TinyRun) -> None:
    failed = tiny_run.bad_value
    errors = [line for line in failed.stderr.splitlines() if line.startswith("params: error:")]
    assert len(errors) == 1 and "train.lr = 'oops'" in errors[0] and "expected a number" in errors[0], (
        failed.stdout + failed.stderr)
    assert "Traceback" not in failed.stdout + failed.stderr
    assert "Running stage 'acquire'" not in failed.stdout and "Running stage 'train'" not in failed.stdout
    assert "data/model/model.ts" in tiny_run.outputs_before_bad_value
    assert tiny_run.outputs_after_bad_value == tiny_run.outputs_before_bad_value


def test_tiny_profile_runs_every_stage_through_dvc(tiny_run: TinyRun) -> None:
    lock = yaml.safe_load((tiny_run.repo / "dvc.lock").read_text())
    assert set(STAGES) <= set(lock["stages"])
    for stage in STAGES[1:-1]:
        metrics = json.loads((tiny_run.repo / "reports" / stage / "metrics.json").read_text())
        assert metrics["stage"]["wall_s"] > 0, stage


def test_params_yaml_was_composed_with_the_tiny_profile(tiny_run: TinyRun) -> None:
    params = yaml.safe_load((tiny_run.repo / "params.yaml").read_text())
    profile = yaml.safe_load((PROJECT_ROOT / "conf" / "profile" / "tiny.yaml").read_text())

    def assert_within(delta: dict, composed: dict, where: str) -> None:
        for key, value in delta.items():
            if isinstance(value, dict):
                assert_within(value, composed[key], f"{where}{key}.")
            else:
                assert composed[key] == value, f"{where}{key}"

    assert_within(profile, params, "")  # every value the profile sets is the one the stages read


def test_stage_outputs_are_the_contracts(tiny_run: TinyRun) -> None:
    from pipeline.dataset.schema import read_dataset

    repo = tiny_run.repo
    manifest = json.loads((repo / "data" / "bags" / "manifest.json").read_text())
    acquire = yaml.safe_load((repo / "params.yaml").read_text())["acquire"]
    patrols = acquire["patrol"]["loops"] * len(acquire["patrol"]["families"])
    # every planned recording is there: training-family bags, held-out and validation bags, patrol loops
    assert [bag["kind"] == "patrol" for bag in manifest["bags"]].count(True) == patrols > 0
    recorded_apart = acquire["heldout"]["bags"] + acquire["validation_family"]["bags"]
    assert len(manifest["bags"]) == acquire["bags"] + recorded_apart + patrols
    dataset = read_dataset(repo / "data" / "dataset.h5")
    assert len(dataset) > 0 and len(dataset.split_indices("test")) > 0
    assert (repo / "data" / "model" / "model.ts").exists()
    assert (repo / "reports" / "report.md").read_text().strip()


def test_dvc_sees_the_experiment_metrics(tiny_run: TinyRun) -> None:
    shown = _run(["dvc", "exp", "show", "--json"], tiny_run.repo, _env()).stdout
    assert "mean_auc_val" in shown and "tiny" in shown and "tiny-acquire" in shown


def test_dvc_plots_show_draws_the_named_plots(tiny_run: TinyRun) -> None:
    shown = json.loads(_run(["dvc", "plots", "show", "--json"], tiny_run.repo, _env()).stdout)
    errors = {error["name"]: error["type"] for error in shown.get("errors") or []}
    for plot in ("loss", "auc_per_distance"):
        assert shown["data"][plot] and plot not in errors, errors
    assert set(errors.values()) <= {"FieldNotFoundError"}, errors  # tiny's roc.csv lacks one-class cells
    # the HTML page DVC writes, and the same plots of the experiment by its name (README cookbook)
    _run(["dvc", "plots", "show", "-o", "dvc_plots"], tiny_run.repo, _env())
    assert (tiny_run.repo / "dvc_plots" / "index.html").stat().st_size > 0
    diff = json.loads(_run(["dvc", "plots", "diff", "tiny", "--json"], tiny_run.repo, _env()).stdout)
    revisions = {rev for entry in diff["data"]["auc_per_distance"] for rev in entry.get("revisions", [])}
    assert "tiny" in revisions, revisions


def test_report_stage_wrote_the_summary_and_the_html_page(tiny_run: TinyRun) -> None:
    reports = tiny_run.repo / "reports"
    md = (reports / "report.md").read_text()
    assert md.index("\n## Summary\n") < md.index("\n## Dataset\n") < md.index("\n## Appendix: parameters\n")
    # `dvc exp show` ran inside `dvc exp run`: the scratch commit's outputs are in no cache, which it says
    assert "dvc exp show --json` failed" not in md
    assert "No baseline figures:" in md
    html = (reports / "report.html").read_text()
    assert html.count("<img src=\"data:image/png;base64,") >= 5 and "<script" not in html


def test_repro_after_the_run_is_up_to_date(tiny_run: TinyRun) -> None:
    status = _run(["dvc", "status"], tiny_run.repo, _env()).stdout
    assert "changed" not in status, status
