"""The experiment comparison: a table of all DVC experiments, like the batch tables of the thesis appendix.

`parse_experiments` and `comparison_table` are pure functions of the `dvc exp show --json` output.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from pipeline.reporting.document import Block, Document, Note, Paragraph, Section, Table, fmt
from pipeline.reporting.inputs import flatten, lookup
from pipeline.runtime.errors import PipelineError

_PARAMS_FILE = "params.yaml"
_TEST_SUCCESS = "test_camera_success_rate_"  # + family: the camera's share of test loops closed


@dataclass(frozen=True)
class Experiment:
    name: str
    rev: str
    is_baseline: bool  # a commit, as opposed to an experiment run on top of one
    params: dict[str, Any]  # dotted parameter names, e.g. `train.lr`
    metrics: dict[str, dict[str, Any]]  # per stage (the folder of its metrics.json), as the stage wrote them

    def metric(self, stage: str, key: str) -> Any:
        """A metric by its dotted key, None where the stage did not write it."""
        try:
            return lookup(self.metrics.get(stage, {}), key)
        except KeyError:
            return None

    @property
    def mean_auc_val(self) -> float | None:
        value = self.metric("evaluate", "mean_auc_val")
        return value if isinstance(value, int | float) and not math.isnan(value) else None


def dvc_exp_show(root: Path) -> list[dict[str, Any]]:
    """The experiments of the current baseline, as `dvc exp show --json` lists them."""
    command = [sys.executable, "-m", "dvc", "exp", "show", "--json"]
    result = subprocess.run(command, cwd=root, capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise PipelineError(f"`dvc exp show --json` failed in {root}: {result.stderr.strip()[-2000:]}")
    try:
        return json.loads(result.stdout)  # DVC writes NaN metrics as bare NaN, which json accepts
    except json.JSONDecodeError as exc:
        raise PipelineError(f"`dvc exp show --json` gave no JSON ({exc}): {result.stdout[:200]!r}") from exc


def parse_experiments(exp_show: list[dict[str, Any]]) -> list[Experiment]:
    """Every baseline commit and every experiment on top of it; the workspace only when it is alone.

    The workspace is left out otherwise because it repeats the last experiment run or holds
    uncommitted changes that no experiment name refers to. Failed or queued experiments have no data.
    """
    experiments: list[Experiment] = []
    workspace: list[Experiment] = []
    for entry in exp_show:
        parsed = _experiment(entry, is_baseline=True)
        if entry.get("rev") == "workspace":
            workspace += parsed
            continue
        experiments += parsed
        for run in entry.get("experiments") or []:
            for rev in run.get("revs") or []:
                experiments += _experiment(rev, is_baseline=False)
    return experiments or workspace


def baseline_experiment(exp_show: list[dict[str, Any]]) -> Experiment | None:
    """The commit the workspace and its experiments start from (HEAD), as `dvc exp diff` compares
    against; None when there is no commit with data."""
    return next((e for e in parse_experiments(exp_show) if e.is_baseline and e.rev != "workspace"), None)


def _experiment(entry: dict[str, Any], is_baseline: bool) -> list[Experiment]:
    data = entry.get("data")
    if not data or entry.get("error"):
        return []
    params: dict[str, Any] = {}
    for file, content in (data.get("params") or {}).items():
        prefix = "" if file == _PARAMS_FILE else f"{file}:"
        params.update(flatten((content or {}).get("data") or {}, prefix))
    metrics = {
        Path(file).parent.name: (content or {}).get("data") or {}
        for file, content in (data.get("metrics") or {}).items()
    }
    rev = str(entry.get("rev", ""))
    short = rev[:7] if len(rev) == 40 else rev  # a commit hash, shortened as git does; or `workspace`
    return [Experiment(entry.get("name") or short, rev, is_baseline, params, metrics)]


def differing_parameters(experiments: list[Experiment]) -> list[str]:
    """The parameters whose value is not the same in all experiments (absent counts as a value)."""
    names = dict.fromkeys(name for experiment in experiments for name in experiment.params)
    return [
        name for name in names
        if len({json.dumps(experiment.params.get(name), sort_keys=True) for experiment in experiments}) > 1
    ]


def comparison_table(experiments: list[Experiment]) -> Table:
    """Rows sorted by validation mean AUC (best first, marked); columns: differing parameters, results."""
    ranked = sorted(experiments, key=lambda e: (e.mean_auc_val is None, -(e.mean_auc_val or 0.0)))
    parameters = differing_parameters(experiments)
    families = sorted({
        key.removeprefix(_TEST_SUCCESS)
        for experiment in experiments for key in experiment.metrics.get("drive", {})
        if key.startswith(_TEST_SUCCESS) and not key.endswith("_ci95")
    })
    header = [
        "experiment", *parameters, "frames kept", "mean AUC val", "mean AUC unknown", "val success",
        *(f"test success {family}" for family in families),
    ]
    rows = []
    for index, experiment in enumerate(ranked):
        best = index == 0 and experiment.mean_auc_val is not None
        rows.append([
            experiment.name + (" (best)" if best else ""),
            *(fmt(experiment.params.get(name)) for name in parameters),
            fmt(experiment.metric("extract", "frames.kept")),
            fmt(experiment.metric("evaluate", "mean_auc_val")),
            fmt(experiment.metric("evaluate", "test_unknown_auc_mean")),
            fmt(experiment.metric("drive", "val_camera_success_rate")),
            *(fmt(experiment.metric("drive", f"{_TEST_SUCCESS}{family}")) for family in families),
        ])
    return Table(header, rows, "Experiments, best validation mean AUC first")


def comparison_document(exp_show: list[dict[str, Any]], cfg: DictConfig) -> Document:
    experiments = parse_experiments(exp_show)
    title = f"{cfg.report.title}: experiments"
    if not experiments:
        note = Note("dvc exp show lists no experiment with data.")
        return Document(title, [Section("Experiments", [note])])
    blocks: list[Block] = [
        Paragraph(
            f"{len(experiments)} run{'' if len(experiments) == 1 else 's'}. Only the parameters that differ "
            "between them are shown; frames kept is the dataset size after extraction, the success rates "
            "are those of the camera controller: on the validation loops of all their families (what "
            "to choose by, beside the validation AUC), and per family on the test loops."
        ),
        comparison_table(experiments),
    ]
    if not differing_parameters(experiments):
        blocks.insert(1, Note("All runs have the same parameters."))
    return Document(title, [Section("Experiments", blocks)])
