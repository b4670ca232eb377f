"""The report stage: `paths.report.markdown` and `.latex` (reports/report.md, .tex) from the stage
outputs in `paths.reports.<stage>`.

`python -m pipeline.report` builds the run report; `python -m pipeline.report compare` builds the
comparison of all DVC experiments (`paths.report.compare_markdown`, `.compare_latex`).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from pipeline.reporting import compare as comparison
from pipeline.reporting.document import Document
from pipeline.reporting.inputs import RunOutputs
from pipeline.reporting.latex import render_latex
from pipeline.reporting.markdown import render_markdown
from pipeline.reporting.monitoring import monitor_run
from pipeline.reporting.sections import (
    controller_section,
    dataset_section,
    evaluation_section,
    identity_section,
    monitoring_section,
    parameters_section,
    prototype_section,
    timings_section,
    training_section,
)
from pipeline.runtime import config
from pipeline.runtime.atomic import atomic_write_text
from pipeline.runtime.cli import run_stage


def run(cfg: DictConfig) -> None:
    paths = cfg.paths
    markdown = Path(paths.report.markdown)
    # The report links each stage's files relative to its own folder.
    outputs = RunOutputs(markdown.parent, {stage: Path(folder) for stage, folder in paths.reports.items()})
    for path in write_document(build_report(cfg, outputs), markdown, Path(paths.report.latex)):
        print(f"wrote {path}")


def compare(cfg: DictConfig) -> None:
    document = comparison.comparison_document(comparison.dvc_exp_show(config.PROJECT_ROOT), cfg)
    for path in write_document(document, Path(cfg.paths.report.compare_markdown),
                               Path(cfg.paths.report.compare_latex)):
        print(f"wrote {path}")


def build_report(cfg: DictConfig, outputs: RunOutputs) -> Document:
    monitoring = monitor_run(outputs, config.require(cfg, "report.checks"))
    return Document(str(config.require(cfg, "report.title")), [
        identity_section(run_identity(cfg)),
        monitoring_section(monitoring),
        parameters_section(cfg),
        dataset_section(outputs),
        training_section(outputs),
        evaluation_section(outputs),
        prototype_section(outputs),
        controller_section(outputs),
        timings_section(outputs),
    ])


def run_identity(cfg: DictConfig) -> list[tuple[str, str]]:
    """What names this run: experiment, git revision and its commit date, parameter hash. No clock
    time: the same checkout and parameters give the same report, byte for byte."""
    revision, commit_date = git_head(config.PROJECT_ROOT)
    return [
        # DVC sets DVC_EXP_NAME while `dvc exp run` executes the stages.
        ("experiment", os.environ.get("DVC_EXP_NAME", "workspace")),
        ("git revision", revision),
        ("commit date", commit_date),
        # params_hash selects groups; nesting the whole config under one key also covers the top-level seed.
        ("parameter hash", config.params_hash(OmegaConf.create({"params": cfg}), ["params"])),
    ]


def git_head(root: Path) -> tuple[str, str]:
    """HEAD's hash and commit date (UTC), or the reason they are unknown, twice."""
    try:
        result = subprocess.run(
            ["git", "log", "-1", "--format=%H%n%cd", "--date=format-local:%Y-%m-%d %H:%M UTC"], cwd=root,
            env={**os.environ, "TZ": "UTC"}, capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        reason = f"unknown (git not usable: {exc})"
        return reason, reason
    if result.returncode != 0:
        reason = "unknown (not a git repository, or no commit yet)"
        return reason, reason
    revision, commit_date = result.stdout.split("\n")[:2]
    return revision, commit_date


def write_document(document: Document, markdown: Path, latex: Path) -> list[Path]:
    """The document as Markdown and as LaTeX, each file replaced atomically."""
    for path, text in ((markdown, render_markdown(document)), (latex, render_latex(document))):
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    return [markdown, latex]


def main(argv: Sequence[str]) -> None:
    if list(argv[1:2]) == ["compare"]:
        # run_stage reads Hydra overrides from sys.argv: hand it what follows the subcommand.
        sys.argv = [argv[0], *argv[2:]]
        run_stage("report compare", compare)
    else:
        run_stage("report", run)


if __name__ == "__main__":
    main(sys.argv)
