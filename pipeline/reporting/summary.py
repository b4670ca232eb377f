"""The report's first page: the answer before the details. This run's headline figures (validation and
held-out-family AUC, closed-loop success per loop set, arm and family, stage wall times) beside its
baseline's and the thesis' own, then the monitoring warnings.

The baseline is the commit the run starts from, as `dvc exp show` lists it (what `dvc exp diff`
compares against): for an experiment its parent commit, for a workspace run the last committed run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pipeline.reporting.compare import Experiment
from pipeline.reporting.document import Block, Note, Paragraph, Section, Table, fmt
from pipeline.reporting.inputs import STAGES, RunOutputs, lookup
from pipeline.reporting.monitoring import Monitoring
from pipeline.reporting.sections import DRIVE_SETS, drive_success_rates, monitoring_section, with_interval
from pipeline.runtime.errors import InputFileError

# The thesis' own figures (its text: ../shared/reference/thesis.md), each with the section giving it:
# a short cell for the table, and what it means below the table.
THESIS_VAL_AUC = "up to 0.95 (5.3.1)"
THESIS_HELDOUT_AUC = "none (4.4.3)"
THESIS_AUC_NOTE = (
    "Thesis: its best models (Model 49, Batch 6) reach an AUC of up to 0.95 on the inner ranges of its "
    "validation set (5.3.1); unknown obstacles get no AUC there, only the by-eye simulation prototype "
    "test (4.4.3), and pretraining found their distances not recognised (5.2.1)."
)
THESIS_SUCCESS = ("Thesis: no closed-loop success rate; its controller (4.5) is described, and shown "
                  "driving in a video of Model 49 (5.3), not scored.")
_ARMS = ("camera", "oracle", "blind")

Metrics = Mapping[str, Mapping[str, Any]]  # per stage, as its metrics.json


@dataclass(frozen=True)
class Baseline:
    """The run the summary sets beside this one: its name and figures, or why there are none."""

    name: str = ""  # e.g. `master (0a050ff)`; empty when there is no baseline
    metrics: dict[str, dict[str, Any]] = field(default_factory=dict)  # DVC leaves list metrics out
    missing: str = ""  # why there is no baseline, or why its figures are absent

    @classmethod
    def of(cls, experiment: Experiment) -> Baseline:
        short = experiment.rev[:7]
        name = experiment.name if experiment.name == short else f"{experiment.name} ({short})"
        if not any(experiment.metrics.values()):
            return cls(name, {}, f"the metrics of {name} are not in the DVC cache (`dvc pull` them, or "
                                 "reproduce that commit)")
        return cls(name, experiment.metrics)


def summary_section(identity: Sequence[tuple[str, str]], outputs: RunOutputs, baseline: Baseline,
                    monitoring: Monitoring) -> Section:
    current, missing = _run_metrics(outputs)
    named = "; ".join(f"{name} {value}" for name, value in [*identity, ("baseline", baseline.name or "none")])
    blocks: list[Block] = [Paragraph(f"This run: {named}.")]
    if baseline.missing:
        blocks.append(Note(f"No baseline figures: {baseline.missing}."))
    elif _same_figures(current, baseline.metrics):
        blocks.append(Paragraph("Its headline figures are the baseline's: its stage outputs are those of "
                                "the baseline commit."))
    blocks += [
        _auc_table(current, baseline),
        Paragraph(THESIS_AUC_NOTE),
        *_success_blocks(current, baseline),
        _wall_time_table(current, baseline),
    ]
    if missing:
        blocks.append(Note("Not in this run: " + "; ".join(missing)))
    return Section("Summary", blocks, [monitoring_section(monitoring)])


def _run_metrics(outputs: RunOutputs) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Every stage's metrics.json that can be read, and why the others cannot."""
    metrics, missing = {}, []
    for stage in STAGES:
        try:
            metrics[stage] = outputs.metrics(stage)
        except InputFileError as exc:
            missing.append(str(exc))
    return metrics, missing


def _value(metrics: Metrics, stage: str, key: str) -> Any:
    """A metric by stage and dotted key; None where absent or not a number (NaN stays NaN)."""
    try:
        value = lookup(dict(metrics.get(stage) or {}), key)
    except KeyError:
        return None
    return value if isinstance(value, int | float) and not isinstance(value, bool) else None


def _same_figures(current: Metrics, before: Metrics) -> bool:
    """Whether every headline figure (the AUC means, success rates, stage times) is the same in both."""
    keys = [("evaluate", "mean_auc_val"), ("evaluate", "test_unknown_auc_mean"),
            *((stage, "stage.wall_s") for stage in STAGES)]
    figures = [(_value(current, stage, key), _value(before, stage, key)) for stage, key in keys]

    def success(metrics: Metrics) -> dict[tuple[str, str, str], Any]:
        rates = drive_success_rates(dict(metrics.get("drive") or {}))
        return {group: rate for group, (rate, _) in rates.items()}

    return (any(now is not None for now, _ in figures) and all(now == then for now, then in figures)
            and success(current) == success(before))


def _auc_table(current: Metrics, baseline: Baseline) -> Table:
    evaluate = current.get("evaluate") or {}
    val_families = sorted(key.removeprefix("val_auc_") for key in evaluate
                          if key.startswith("val_auc_") and not key.endswith("_ci95"))
    held_out = evaluate.get("test_families")
    held_out_name = "held out"
    if isinstance(held_out, list) and held_out:
        held_out_name = f"{', '.join(map(str, held_out))} (held out)"
    rows = [("val, new worlds", "mean_auc_val", THESIS_VAL_AUC),
            *((f"val, {family}", f"val_auc_{family}", "") for family in val_families),
            (f"test, {held_out_name}", "test_unknown_auc_mean", THESIS_HELDOUT_AUC)]
    return Table(
        ["split", "AUC [95% interval]", "baseline", "thesis"],
        [[label, with_interval(_value(current, "evaluate", key), evaluate.get(f"{key}_ci95")),
          _baseline_cell(baseline, "evaluate", key), thesis] for label, key, thesis in rows],
        "Mean AUC over the label grid's cells [95% interval, resampling whole worlds]; val: new worlds of "
        "the trained families and the validation family",
    )


def _success_blocks(current: Metrics, baseline: Baseline) -> list[Block]:
    """One table, a row per loop set and family, a column per arm for this run and for the baseline."""
    rates = drive_success_rates(dict(current.get("drive") or {}))
    before = drive_success_rates(baseline.metrics.get("drive") or {})
    arms = [arm for arm in _ARMS if any(a == arm for _, a, _ in [*rates, *before])]
    rows = []
    for loops in DRIVE_SETS:
        families = dict.fromkeys(f for (s, _, f) in [*rates, *before] if s == loops and f != "all")
        for family in [*families, "all"] if families else []:
            rows.append([loops, family,
                         *(with_interval(*rates[(loops, arm, family)]) if (loops, arm, family) in rates
                           else "" for arm in arms),
                         *(fmt(before[(loops, arm, family)][0]) if (loops, arm, family) in before
                           else "" for arm in arms)])
    if not rows:
        return [Note("No closed-loop success rate: the drive stage's metrics have none."),
                Paragraph(THESIS_SUCCESS)]
    header = ["loops", "family", *arms, *(f"{arm}, base" for arm in arms)]
    caption = ("Loops closed without a collision [Wilson 95% interval], then the baseline's (base); "
               + "; ".join(f"{loops}: {name}" for loops, (name, _) in DRIVE_SETS.items())
               + "; camera: the model steers, oracle: the laser, blind: no perception")
    return [Table(header, rows, caption), Paragraph(THESIS_SUCCESS)]


def _wall_time_table(current: Metrics, baseline: Baseline) -> Table:
    def row(name: str, metrics: Metrics) -> list[str]:
        times = [_value(metrics, stage, "stage.wall_s") for stage in STAGES]
        known = [t for t in times if t is not None and math.isfinite(t)]
        return [name, *(fmt(t) for t in times), fmt(float(sum(known))) if known else "n/a"]

    rows = [row("this run", current)]
    if baseline.metrics:
        rows.append(row("baseline", baseline.metrics))
    return Table(["wall time s", *STAGES, "total"], rows,
                 "Stage wall times (a stage reused from the cache keeps the time of the run that made it)")


def _baseline_cell(baseline: Baseline, stage: str, key: str) -> str:
    return fmt(_value(baseline.metrics, stage, key)) if baseline.metrics else "n/a"
