"""The report stage: report.md/.tex from fixture outputs (the summary first, the parameters last), the
monitoring checks, the experiment table. The HTML page: tests/test_report_html.py."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from omegaconf import DictConfig

from pipeline import report
from pipeline.reporting import compare as comparison
from pipeline.reporting import sections
from pipeline.reporting.compare import Experiment, comparison_table, differing_parameters, parse_experiments
from pipeline.reporting.document import Document, Section, Table
from pipeline.reporting.inputs import RunOutputs
from pipeline.reporting.latex import escape_latex, render_latex
from pipeline.reporting.markdown import escape_markdown
from pipeline.reporting.monitoring import (
    acquisition_incidents,
    acquisition_speed,
    bottleneck,
    class_imbalance,
    monitor_run,
    overfitting,
    single_class_cells,
    underfitting,
    unknown_labels,
)
from pipeline.reporting.summary import Baseline
from pipeline.runtime import config
from pipeline.runtime.errors import PipelineError
from testing import reports as testing_reports
from testing.reports import healthy_metrics, write_reports

# Captured from a real `dvc exp show --json`: a baseline and two experiments on it.
EXP_SHOW_FIXTURE = Path(__file__).parent / "fixtures" / "dvc_exp_show.json"
# The top-level sections in their order: the answer first, the details, the parameters as appendix.
SECTIONS = (
    "Summary", "Dataset", "Training", "Evaluation", "Prototype tests", "Controller",
    "Stage timings and throughput", "Appendix: parameters",
)
NO_BASELINE = Baseline(missing="none in this test")
ReportOutputs = Callable[..., Path]  # the conftest fixture `report_outputs`
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
TEX_LINK = re.compile(r"\\(?:includegraphics(?:\[[^\]]*\])?|href)\{([^}]+)\}")


@pytest.fixture(scope="module")
def cfg() -> DictConfig:
    return config.compose()


def _build(cfg: DictConfig, reports: Path, baseline: Baseline = NO_BASELINE) -> tuple[str, str]:
    report.write_document(report.build_report(cfg, RunOutputs(reports), baseline), reports / "report.md",
                          reports / "report.tex")
    return (reports / "report.md").read_text(), (reports / "report.tex").read_text()


def _linked_files(md: str, tex: str) -> list[str]:
    return MD_LINK.findall(md) + TEX_LINK.findall(tex)


def test_report_from_fixture_outputs_has_every_section_and_no_dead_link(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    reports = report_outputs()
    md, tex = _build(cfg, reports)
    positions = [md.index(f"\n## {title}\n") for title in SECTIONS]
    assert positions == sorted(positions) and md.count("\n## ") == len(SECTIONS)
    latex_positions = [tex.index(f"\\section{{{escape_latex(title)}}}") for title in SECTIONS]
    assert latex_positions == sorted(latex_positions)
    assert "\n### Monitoring warnings\n" in md[:positions[1]]  # on the summary page
    # the details and the appendix start on their own pages
    assert tex.count("\\clearpage") == 2 and "\\clearpage\n\\section{Dataset}" in tex
    for group in sections.PARAMETER_GROUPS:
        assert f"\n### {group}\n" in md and f"\\subsection{{{group}}}" in tex
    links = _linked_files(md, tex)
    assert "train/loss.png" in links and "evaluate/auc_heatmap.png" in links and "drive/drive.mp4" in links
    for link in links:
        assert not link.startswith(("http:", "https:", "/")), link
        assert (reports / link).is_file(), link
    assert "No bottleneck or anomaly found by the checks: bottleneck, acquisition speed," in md
    assert "0.87 \\[0.84, 0.9\\]" in md  # the mean AUC with its interval
    assert "| val | novel | 0.81 \\[0.7, 0.9\\] | 3 | 70 |" in md  # each val family, in worlds and frames
    assert "0.84 \\[0.8, 0.88\\] at 3 m" in md  # the worst distance row, and where
    assert "steps\\_per\\_epoch" in tex and "steps_per_epoch" not in tex  # parameter names escaped
    assert "| unknown | false |" in md and "*distances: cases*" in md  # the prototype tests and their cases
    timings = md[md.index("\n## Stage timings"):md.index("\n## Appendix")]
    assert "| stage | wall s | share | CPU s |" in timings  # the cores each stage kept busy, beside its wall


def test_controller_section_gives_each_loop_sets_success_with_its_interval_and_the_failure_classes(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    md, tex = _build(cfg, report_outputs())
    controller = md[md.index("\n## Controller\n"):md.index("\n## Stage timings")]
    # test loops: camera 16 of 20 per family, oracle 20 of 20, blind 0 of 5, each [Wilson 95 %]
    assert "| unknown | 0.8 \\[0.584, 0.9193\\] | 1 \\[0.8389, 1\\] | 0 \\[0, 0.4345\\] |" in controller
    # validation loops (camera and oracle only), novel among them, unknown not
    validation = controller[controller.index("validation loops"):controller.index("Runs per loop set")]
    assert "| novel | 0.8 \\[0.4902, 0.9433\\] | 1 \\[0.7225, 1\\] |" in validation
    assert "unknown" not in validation and "blind" not in validation
    # the small-obstacle loops: camera and oracle, the test families
    small = controller[controller.index("small-obstacle loops"):controller.index("validation loops")]
    assert "| unknown | 0.3 \\[0.1078, 0.6032\\] | 1 \\[0.7225, 1\\] |" in small
    # the runs, their interval from the counts, and the failure classes
    assert "| test | camera | unknown | 16 / 20 \\[0.584, 0.9193\\] | 4 |" in controller
    assert "| test | camera | unknown | 4 | 2 | 0 | 2 | 0 | 0 |" in controller
    assert "test\\_camera\\_success" not in controller  # in the tables, not repeated as raw metrics
    assert "validation loops [95\\% interval]" in tex


def _baseline() -> Baseline:
    experiment = comparison.baseline_experiment(json.loads(EXP_SHOW_FIXTURE.read_text()))
    assert experiment is not None
    return Baseline.of(experiment)


def _summary(md: str) -> str:
    return md[md.index("\n## Summary\n"):md.index("\n## Dataset\n")]


def test_summary_sets_the_headline_figures_beside_the_baselines_and_the_thesis(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    reports = report_outputs(changes={"evaluate": {"val_auc_novel": 0.81, "val_auc_novel_ci95": [0.7, 0.9],
                                                   "test_families": ["unknown"]}})
    summary = _summary(_build(cfg, reports, _baseline())[0])
    assert "baseline master (33183fe)." in summary  # the baseline commit, named as dvc exp show names it
    # AUC with its interval, the baseline's (DVC leaves intervals out), the thesis' figure and its section
    assert "| val, new worlds | 0.87 \\[0.84, 0.9\\] | 0.72 | up to 0.95 (5.3.1) |" in summary
    assert "| val, novel | 0.81 \\[0.7, 0.9\\] | n/a |  |" in summary
    assert "| test, unknown (held out) | 0.71 \\[0.6, 0.8\\] | 0.616 | none (4.4.3) |" in summary
    # success per loop set, family and arm [Wilson], then the baseline's per arm
    dense = "| test | dense | 0.8 \\[0.584, 0.9193\\] | 1 \\[0.8389, 1\\] | 0 \\[0, 0.4345\\] | 0.66 | 1 |  |"
    assert dense in summary
    assert "| val | novel | 0.8 \\[0.4902, 0.9433\\] | 1 \\[0.7225, 1\\] |  |  |  |  |" in summary
    assert "Thesis: no closed-loop success rate" in summary
    # stage times: the baseline's where its metrics have them
    assert "| this run | 40 | 20 | 30 | 5 | 5 | 100 |" in summary
    assert "| baseline | n/a | 1.5 | n/a | 2 | n/a | 3.5 |" in summary
    assert "\n### Monitoring warnings\n\nNo bottleneck or anomaly found" in summary
    assert "headline figures are the baseline's" not in summary


def test_summary_without_baseline_figures_says_why(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    summary = _summary(_build(cfg, report_outputs())[0])
    assert "*No baseline figures: none in this test.*" in summary
    assert "| val, new worlds | 0.87 \\[0.84, 0.9\\] | n/a |" in summary and "\n| baseline |" not in summary
    uncached = Experiment("master", "33183fe6417a42a3657067bafd844e00881c241d", True, {}, {"evaluate": {}})
    assert "not in the DVC cache" in Baseline.of(uncached).missing
    assert Baseline.of(uncached).name == "master (33183fe)"


def test_summary_says_when_this_run_is_the_baseline(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    same = Baseline("main (0a050ff)", testing_reports.healthy_metrics())
    summary = _summary(_build(cfg, report_outputs(), same)[0])
    assert "Its headline figures are the baseline's" in summary
    changed = testing_reports.healthy_metrics()
    changed["drive"]["test_camera_success_rate_dense"] = 0.5
    assert "headline figures are the baseline's" not in _summary(_build(cfg, report_outputs(), Baseline(
        "main (0a050ff)", changed))[0])


def test_baseline_is_the_commit_not_the_workspace_or_an_experiment(tmp_path: Path) -> None:
    entries = json.loads(EXP_SHOW_FIXTURE.read_text())
    baseline = comparison.baseline_experiment(entries)
    assert baseline is not None and baseline.name == "master" and baseline.is_baseline
    assert comparison.baseline_experiment(entries[:1]) is None  # the workspace alone: no commit
    assert "dvc exp show --json` failed" in report.find_baseline(tmp_path).missing  # no DVC repository


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed")
def test_summary_fits_on_the_first_page(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    """With a baseline and three monitoring warnings the details still start on page 2."""
    val = {**healthy_metrics()["evaluate"]["val"], "nan_cells": 1, "nan_cell_list": [[0, 2]]}
    overfit = [(0.5, 0.45), (0.3, 0.3), (0.2, 0.3), (0.1, 0.32), (0.05, 0.35)]
    reports = report_outputs(changes={"acquire": {"collisions": 3}, "evaluate": {"val": val}}, losses=overfit)
    md, _ = _build(cfg, reports, _baseline())
    assert _summary(md).count("\n- ") == 3
    result = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "report.tex"],
                            cwd=reports, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stdout[-3000:]
    aux = (reports / "report.aux").read_text()
    assert "{\\numberline {2}Dataset}{2}" in aux, aux  # the summary took page 1 alone


def test_missing_figures_and_stages_are_explained_not_linked(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    reports = report_outputs(without=["evaluate/auc_heatmap.png", "train", "drive/drive.mp4"])
    md, tex = _build(cfg, reports)
    for link in _linked_files(md, tex):
        assert (reports / link).is_file(), link
    assert "reports/evaluate/auc\\_heatmap.png not found" in md
    assert "reports/train/metrics.json: not found" in md
    assert "overfitting: reports/train/loss.csv: not found" in md  # the check says why it did not run
    assert "reports/drive/drive.mp4 not found" in md


def test_empty_reports_folder_still_gives_a_report(cfg: DictConfig, tmp_path: Path) -> None:
    md, tex = _build(cfg, tmp_path / "reports")
    assert all(f"\n## {title}\n" in md for title in SECTIONS)
    assert "reports/evaluate/metrics.json: not found" in md[:md.index("\n## Dataset\n")]
    assert "*No check had the data it needs.*" in md
    assert _linked_files(md, tex) == []


def test_malformed_metrics_say_why(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    reports = report_outputs(changes={"extract": {"labels": {"unplaced_fraction_per_distance": 3}}})
    (reports / "acquire" / "metrics.json").write_text("{not json")
    md, _ = _build(cfg, reports)
    assert "reports/acquire/metrics.json: not valid JSON" in md
    assert "unknown labels: unexpected value" in md
    missing_key = "reports/extract/metrics.json \\[labels.positive\\_rate\\_per\\_range\\]: no such metric"
    assert f"class imbalance: {missing_key}" in md


def test_monitoring_warnings_reach_the_report(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    val = {**healthy_metrics()["evaluate"]["val"], "nan_cells": 1, "nan_cell_list": [[0, 2]]}
    reports = report_outputs(changes={"acquire": {"collisions": 3}, "evaluate": {"val": val}})
    md, _ = _build(cfg, reports)
    assert "3 collisions while recording" in md
    assert "1 cells of the val split have a NaN AUC (one class only): (0, 2)" in md
    overfit = [(0.5, 0.45), (0.3, 0.3), (0.2, 0.3), (0.1, 0.32), (0.05, 0.35)]
    md, _ = _build(cfg, report_outputs("overfit", losses=overfit))
    assert "overfitting: the generalization error rose from 0.1 to 0.3 over the last 3 epochs" in md


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex not installed")
def test_latex_report_compiles(cfg: DictConfig, report_outputs: ReportOutputs) -> None:
    reports = report_outputs(without=["evaluate/roc.png"])
    special = cfg.copy()
    special.report.title = r"Run #1: 50% of safe_d & {x} ~ ^ <a|b> \ é"
    _build(special, reports)
    result = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "report.tex"],
        cwd=reports, capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 0, result.stdout[-3000:]
    assert (reports / "report.pdf").stat().st_size > 0


def test_escape_latex_makes_every_special_character_literal() -> None:
    assert escape_latex("safe_d & 50% #1 $x {y}") == r"safe\_d \& 50\% \#1 \$x \{y\}"
    assert escape_latex("~^") == r"\textasciitilde{}\textasciicircum{}"
    assert escape_latex(r"a<b>c|d\e") == r"a$<$b$>$c$|$d$\backslash$e"
    assert escape_latex("é ° →") == "é ° ?"  # Latin-1 is set by pdflatex; other characters are not


def test_latex_tables_wrap_long_cells_instead_of_running_off_the_page() -> None:
    table = Table(["bag", "reason"], [["dense-w000-r01", "topic '/scan_raw' not found; " * 4]])
    tex = render_latex(Document("t", [Section("s", [table])]))
    assert r"\begin{longtable}{lp{0.4\linewidth}}" in tex


def test_escape_markdown_keeps_parameter_names_and_tables_intact() -> None:
    assert escape_markdown("safe_d | *x*") == r"safe\_d \| \*x\*"


def test_git_revision_outside_a_repository_is_unknown(tmp_path: Path) -> None:
    assert all(field.startswith("unknown") for field in report.git_head(tmp_path))


def test_revision_and_commit_date_name_the_checkout_not_the_clock(tmp_path: Path) -> None:
    """The report names its commit and that commit's date (UTC, whatever the local zone), so two
    reports of one checkout are the same bytes."""
    def git(*args: str, **env: str) -> str:
        return subprocess.run(["git", *args], cwd=tmp_path, capture_output=True, text=True, check=True,
                              env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path), **env}).stdout.strip()

    git("init", "-q")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "--allow-empty", "-m", "x",
        GIT_COMMITTER_DATE="2020-01-02T03:04:05+02:00", GIT_AUTHOR_DATE="2020-01-02T03:04:05+02:00")
    assert report.git_head(tmp_path) == (git("rev-parse", "HEAD"), "2020-01-02 01:04 UTC")


def test_experiment_name_comes_from_dvc(cfg: DictConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("DVC_EXP_NAME", "lr-high")
    assert ("experiment", "lr-high") in report.run_identity(cfg)
    monkeypatch.delenv("DVC_EXP_NAME")
    assert ("experiment", "workspace") in report.run_identity(cfg)


# --- monitoring checks: each with numbers that trigger it and numbers that do not ---

def test_bottleneck() -> None:
    (finding,) = bottleneck({"acquire": 80.0, "train": 20.0}, max_share=0.5)
    assert "acquire takes 80%" in finding.observed and "acquire.workers" in finding.advice
    assert bottleneck({"acquire": 40.0, "train": 35.0, "drive": 25.0}, max_share=0.5) == []
    assert bottleneck({}, max_share=0.5) == []


def test_acquisition_speed() -> None:
    (finding,) = acquisition_speed(5.0, 10.0, min_efficiency=0.7)
    assert "50% of its measured limit" in finding.observed
    assert acquisition_speed(8.0, 10.0, min_efficiency=0.7) == []
    assert acquisition_speed(float("nan"), 10.0, min_efficiency=0.7) == []


def test_acquisition_incidents() -> None:
    collisions, timeouts = acquisition_incidents(2, {"2": 3, "5": 2, "6": 0})
    assert "2 collisions" in collisions.observed
    assert "5 states ended by their timeout (state 2: 3, state 5: 2)" in timeouts.observed
    assert acquisition_incidents(0, {}) == [] and acquisition_incidents(0, {"2": 0}) == []


def test_unknown_labels() -> None:
    (finding,) = unknown_labels([0.1, 0.35, 0.6], max_fraction=0.3)
    assert "2 of 3 distances" in finding.observed and "60% at distance index 2" in finding.observed
    assert unknown_labels([0.1, 0.3], max_fraction=0.3) == []


def test_single_class_cells() -> None:
    (finding,) = single_class_cells("val", [[0, 4], [1, 4]])
    assert "2 cells of the val split have a NaN AUC (one class only): (0, 4), (1, 4)" in finding.observed
    many = single_class_cells("test_unknown", [[k, 4] for k in range(10)])[0].observed
    assert many.endswith("(3, 4) and 6 more")
    assert single_class_cells("val", []) == []


def test_class_imbalance() -> None:
    rare, common = class_imbalance([0.01, 0.2, 0.6], low=0.02, high=0.5)
    assert "range 0 is positive in 1.0%" in rare.observed
    assert "range 2 is positive in 60.0%" in common.observed
    assert class_imbalance([0.02, 0.2, 0.5, None], low=0.02, high=0.5) == []  # None: no known label


def test_overfitting() -> None:
    val = [0.3, 0.25, 0.24, 0.25, 0.27]
    rising = [0.0, 0.01, 0.02, 0.05, 0.08]
    (finding,) = overfitting(rising, val, epochs=3, min_rise=0.05)
    assert "rose from 0.02 to 0.08 over the last 3 epochs" in finding.observed
    assert overfitting([0.0, 0.01, 0.01, 0.011, 0.01], val, epochs=3, min_rise=0.05) == []  # levelled off
    assert overfitting(rising[:2], val[:2], epochs=3, min_rise=0.05) == []  # too few epochs to judge


def test_underfitting() -> None:
    (finding,) = underfitting([0.5, 0.4, 0.3, 0.2], epochs=3, min_drop=0.05)
    assert "still fell from 0.4 to 0.2" in finding.observed and "train.epochs" in finding.advice
    assert underfitting([0.5, 0.3, 0.3, 0.295], epochs=3, min_drop=0.05) == []
    assert underfitting([0.5, 0.4, float("nan")], epochs=3, min_drop=0.05) == []


def test_monitor_run_on_a_healthy_fixture_finds_nothing(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    monitoring = monitor_run(RunOutputs(report_outputs()), cfg.report.checks)
    assert monitoring.findings == [] and monitoring.skipped == [] and monitoring.ran
    # without the train stage's outputs its two checks are skipped with a reason, the others still run
    partial = monitor_run(RunOutputs(report_outputs("no_train", without=["train"])), cfg.report.checks)
    skipped = {line.split(":")[0] for line in partial.skipped}
    assert skipped == {"overfitting", "underfitting"}
    assert set(partial.ran) == set(monitoring.ran) - skipped


# --- experiment comparison ---

def test_parse_experiments_from_real_dvc_exp_show_output() -> None:
    experiments = parse_experiments(json.loads(EXP_SHOW_FIXTURE.read_text()))
    assert [e.name for e in experiments] == ["master", "positions-31", "lr-high"]
    assert [e.is_baseline for e in experiments] == [True, False, False]
    lr_high = experiments[2]
    assert lr_high.params["train.lr"] == 0.001 and lr_high.metric("extract", "frames.kept") == 1600
    assert lr_high.metric("evaluate", "mean_auc_val_ci95") is None  # DVC leaves list metrics out
    assert differing_parameters(experiments) == ["extract.positions", "train.lr"]


def test_comparison_table_sorts_by_mean_auc_and_marks_the_best() -> None:
    table = comparison_table(parse_experiments(json.loads(EXP_SHOW_FIXTURE.read_text())))
    assert table.header == [
        "experiment", "extract.positions", "train.lr", "frames kept", "mean AUC val", "mean AUC unknown",
        "val success", "test success dense",
    ]
    assert table.rows[0] == ["lr-high (best)", "16", "0.001", "1600", "0.8", "0.616", "0.7", "0.66"]
    assert table.rows[1][-2:] == ["n/a", "0.66"]  # master: no validation loops driven
    assert [row[0] for row in table.rows[1:]] == ["master", "positions-31"]


def test_experiments_without_auc_sort_last_and_are_never_best() -> None:
    def experiment(name: str, auc: float | None) -> Experiment:
        return Experiment(name, name, False, {"train.lr": len(name)}, {"evaluate": {"mean_auc_val": auc}})

    table = comparison_table([experiment("a", None), experiment("bb", float("nan")), experiment("ccc", 0.6)])
    assert [row[0] for row in table.rows] == ["ccc (best)", "a", "bb"]
    assert [row[0] for row in comparison_table([experiment("a", None)]).rows] == ["a"]


def test_workspace_is_listed_only_when_there_is_nothing_else() -> None:
    entries = json.loads(EXP_SHOW_FIXTURE.read_text())
    assert [e.name for e in parse_experiments(entries[:1])] == ["workspace"]
    failed = {**entries[1], "error": {"type": "ReproductionError", "msg": "failed"}, "experiments": None}
    assert parse_experiments([failed]) == []


def test_compare_command_writes_tables_and_takes_hydra_overrides(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stage_paths: list[str]
) -> None:
    monkeypatch.setattr(comparison, "dvc_exp_show", lambda root: json.loads(EXP_SHOW_FIXTURE.read_text()))
    # `compare` is no Hydra override
    report.main(["pipeline.report", "compare", *stage_paths, "report.title=Batch 6"])
    md = (tmp_path / "reports" / "compare.md").read_text()
    assert md.startswith("# Batch 6: experiments") and "| lr-high (best) |" in md
    assert "train.lr" in (tmp_path / "reports" / "compare.tex").read_text()


def test_dvc_exp_show_outside_a_dvc_repository_is_a_pipeline_error(tmp_path: Path) -> None:
    with pytest.raises(PipelineError, match=r"dvc exp show --json` failed"):
        comparison.dvc_exp_show(tmp_path)


def test_stage_command_runs_with_overrides(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           stage_paths: list[str]) -> None:
    reports = write_reports(tmp_path)  # tmp_path/reports/<stage>: where stage_paths puts them
    monkeypatch.setattr(sys, "argv", ["pipeline.report", *stage_paths, "report.title=Tiny run",
                                      "report.baseline=false"])
    report.main(sys.argv)
    md = (reports / "report.md").read_text()
    assert md.startswith("# Tiny run\n") and "](train/loss.png)" in md  # linked beside the report
    assert "No baseline figures: report.baseline is false." in md
    assert "<title>Tiny run</title>" in (reports / "report.html").read_text()


def test_stage_folders_are_linked_relative_to_the_report(tmp_path: Path) -> None:
    reports = write_reports(tmp_path)
    moved = tmp_path / "elsewhere" / "train"
    shutil.move(reports / "train", moved)
    outputs = RunOutputs(reports, {"train": moved})
    assert outputs.link("train", "loss.png") == "../elsewhere/train/loss.png"
    assert outputs.exists("train", "loss.png") and "epochs" in outputs.metrics("train")
    assert not RunOutputs(reports).exists("train", "loss.png")
