"""The report stage: `paths.report.markdown`, `.latex` and `.html` (reports/report.md, .tex, .html) from
the stage outputs in `paths.reports.<stage>`. The report opens with a one-page summary beside the
baseline commit's figures (`report.baseline`); the parameters are its appendix.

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
from pipeline.reporting.html import render_html
from pipeline.reporting.inputs import RunOutputs
from pipeline.reporting.latex import render_latex
from pipeline.reporting.markdown import render_markdown
from pipeline.reporting.monitoring import monitor_run
from pipeline.reporting.sections import (
    controller_section,
    dataset_section,
    evaluation_section,
    parameters_section,
    prototype_section,
    timings_section,
    training_section,
)
from pipeline.reporting.summary import Baseline, summary_section
from pipeline.runtime import config
from pipeline.runtime.atomic import atomic_write_text
from pipeline.runtime.cli import run_stage
from pipeline.runtime.errors import ConfigError, PipelineError


def run(cfg: DictConfig) -> None:
    paths = cfg.paths
    markdown = Path(paths.report.markdown)
    # The report links each stage's files relative to its own folder.
    outputs = RunOutputs(markdown.parent, {stage: Path(folder) for stage, folder in paths.reports.items()})
    for key in ("latex", "html"):
        if Path(paths.report[key]).parent != markdown.parent:
            raise ConfigError(f"paths.report.{key} = {paths.report[key]!r}: must lie beside "
                              f"paths.report.markdown ({markdown.parent}/), whose links to the stage files "
                              "it shares")
    baseline = find_baseline(config.PROJECT_ROOT) if config.require(cfg, "report.baseline") else Baseline(
        missing="report.baseline is false")
    document = build_report(cfg, outputs, baseline)
    for path in write_document(document, markdown, Path(paths.report.latex), Path(paths.report.html)):
        print(f"wrote {path}")


def compare(cfg: DictConfig) -> None:
    document = comparison.comparison_document(comparison.dvc_exp_show(config.PROJECT_ROOT), cfg)
    for path in write_document(document, Path(cfg.paths.report.compare_markdown),
                               Path(cfg.paths.report.compare_latex)):
        print(f"wrote {path}")


def build_report(cfg: DictConfig, outputs: RunOutputs, baseline: Baseline) -> Document:
    """The summary page (figures beside `baseline`'s, monitoring warnings), the details from a new page,
    the parameters as the appendix."""
    monitoring = monitor_run(outputs, config.require(cfg, "report.checks"))
    details = dataset_section(outputs)
    details.new_page = True
    return Document(str(config.require(cfg, "report.title")), [
        summary_section(run_identity(cfg), outputs, baseline, monitoring),
        details,
        training_section(outputs),
        evaluation_section(outputs),
        prototype_section(outputs),
        controller_section(outputs),
        timings_section(outputs),
        parameters_section(cfg),
    ])


def find_baseline(root: Path) -> Baseline:
    """The baseline commit's figures from `dvc exp show`, or why there are none (no DVC repository,
    no commit, outputs not in the cache)."""
    try:
        experiment = comparison.baseline_experiment(comparison.dvc_exp_show(root))
    except PipelineError as exc:
        return Baseline(missing=str(exc).splitlines()[0])
    if experiment is None:
        return Baseline(missing="`dvc exp show` lists no commit with data")
    return Baseline.of(experiment)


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


def write_document(document: Document, markdown: Path, latex: Path, html: Path | None = None) -> list[Path]:
    """The document as Markdown, LaTeX and (given `html`) HTML, each file replaced atomically; the HTML
    page inlines the figures it finds beside itself."""
    renderings = [(markdown, render_markdown(document)), (latex, render_latex(document))]
    if html is not None:
        renderings.append((html, render_html(document, html.parent)))
    for path, text in renderings:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text)
    return [path for path, _ in renderings]


def main(argv: Sequence[str]) -> None:
    if list(argv[1:2]) == ["compare"]:
        # run_stage reads Hydra overrides from sys.argv: hand it what follows the subcommand.
        sys.argv = [argv[0], *argv[2:]]
        run_stage("report compare", compare)
    else:
        run_stage("report", run)


if __name__ == "__main__":
    main(sys.argv)
