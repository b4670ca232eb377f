"""The bottleneck and anomaly checks of the run report (thesis 4.4), each finding with its number and advice.

The checks are pure functions of the numbers the stages recorded; `monitor_run` feeds them from reports/.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from pipeline.reporting.inputs import STAGES, RunOutputs
from pipeline.runtime.config import build_settings
from pipeline.runtime.errors import InputFileError

_CELLS_NAMED = 4  # a finding names this many NaN cells, then counts the rest

# What usually shortens each stage when it dominates the run.
_SPEEDUPS = {
    "acquire": "raise acquire.workers, record fewer bags, or reuse the cached bags of an earlier run",
    "extract": "lower grid.positions or the image size; extraction is per frame and per position",
    "train": "lower train.steps_per_epoch or train.epochs, or train on a GPU (train.device)",
    "evaluate": "lower evaluate.bootstrap, the resamples behind the AUC intervals",
    "drive": "lower drive.loops or drive.oracle_loops, drive only some drive.arms, or use executor=ray",
}


@dataclass(frozen=True)
class Finding:
    check: str
    observed: str  # what was measured, with the number behind it
    advice: str  # what to try

    def __str__(self) -> str:
        return f"{self.check}: {self.observed}. Try: {self.advice}."


@dataclass(frozen=True)
class Monitoring:
    findings: list[Finding]
    ran: list[str]  # the checks that had their data
    skipped: list[str]  # the checks that had no data, each with the reason


def bottleneck(stage_wall_s: Mapping[str, float], *, max_share: float) -> list[Finding]:
    """The slowest stage, when it takes more than `max_share` of the summed stage wall time."""
    total = sum(stage_wall_s.values())
    if total <= 0:
        return []
    slowest = max(stage_wall_s, key=lambda stage: stage_wall_s[stage])
    share = stage_wall_s[slowest] / total
    if share <= max_share:
        return []
    observed = f"{slowest} takes {share:.0%} of the run ({stage_wall_s[slowest]:.1f} s of {total:.1f} s)"
    return [Finding("bottleneck", observed, _SPEEDUPS.get(slowest, "profile this stage"))]


def acquisition_speed(
    frames_per_s: float, limit_frames_per_s: float | None, *, min_efficiency: float
) -> list[Finding]:
    """Acquisition well below the rate the cores could render and scan at (no limit: every bag reused)."""
    if not limit_frames_per_s or limit_frames_per_s <= 0:
        return []
    efficiency = frames_per_s / limit_frames_per_s
    if not efficiency < min_efficiency:  # written so that a NaN rate flags nothing
        return []
    observed = (
        f"acquisition ran at {frames_per_s:.1f} frames/s, {efficiency:.0%} of its measured limit "
        f"{limit_frames_per_s:.1f} frames/s"
    )
    advice = "check that acquire.workers uses every core and that bags_per_world amortises world generation"
    return [Finding("slow acquisition", observed, advice)]


def acquisition_incidents(collisions: int, state_timeouts: Mapping[str, int]) -> list[Finding]:
    """Collisions and state-machine timeouts (count per state) while recording (thesis 5.2, batches 2-3)."""
    findings = []
    if collisions > 0:
        findings.append(Finding(
            "collisions during acquisition", f"{collisions} collisions while recording",
            "raise acquire.safe_d or acquire.margin, or lower acquire.speed",
        ))
    timeouts = {state: count for state, count in state_timeouts.items() if count > 0}
    if timeouts:
        per_state = ", ".join(f"state {state}: {count}" for state, count in timeouts.items())
        findings.append(Finding(
            "state timeouts during acquisition",
            f"{sum(timeouts.values())} states ended by their timeout ({per_state})",
            "raise acquire.timeout_s, or use a sparser world where the robot gets stuck less",
        ))
    return findings


def unknown_labels(unplaced_fraction_per_distance: Sequence[float], *, max_fraction: float) -> list[Finding]:
    """Intermediary distances where odometry often failed to place a sample (thesis 4.2.3).

    Counted only where the recording went on for d_k: labels past the end of a run are unknown by
    construction and say nothing about the odometry or the tolerances.
    """
    high = [(k, f) for k, f in enumerate(unplaced_fraction_per_distance) if f > max_fraction]
    if not high:
        return []
    worst_k, worst = max(high, key=lambda item: item[1])
    observed = (
        f"{len(high)} of {len(unplaced_fraction_per_distance)} distances have more than {max_fraction:.0%} "
        f"unknown labels where the recording went on, worst {worst:.0%} at distance index {worst_k}"
    )
    advice = "loosen extract.tolerance or extract.sync_tolerance_s, or lower grid.positions"
    return [Finding("unknown labels", observed, advice)]


def invalid_beams(invalid_beam_fraction: Mapping[str, float], *, max_fraction: float) -> list[Finding]:
    """Bags whose laser read NaN or outside [range_min, range_max] on more than `max_fraction` of the
    beams within the span (REP 117). Their ranges are unknown where too few beams were valid, so a dead
    laser costs labels instead of turning into free space; the finding names the worst bag."""
    high = {bag: float(f) for bag, f in invalid_beam_fraction.items() if float(f) > max_fraction}
    if not high:
        return []
    worst = max(high, key=lambda bag: high[bag])
    others = len(high) - 1
    observed = (
        f"bag {worst} has {high[worst]:.1%} invalid laser beams (NaN or outside [range_min, range_max]), "
        f"above {max_fraction:.0%}" + (f"; {others} other bag{'s' * (others > 1)} too" if others else "")
    )
    advice = ("check the laser driver and its cable (NaN, 0.0 or over-range readings), and that the scans' "
              "range_min and range_max match the sensor; extract.min_valid_beam_fraction sets when a range "
              "with few valid beams is left unknown")
    return [Finding("invalid laser beams", observed, advice)]


def single_class_cells(split: str, nan_cells: Sequence[Sequence[int]]) -> list[Finding]:
    """(distance index, range) cells whose AUC is undefined because the split holds one class only there."""
    if not nan_cells:
        return []
    shown = ", ".join(f"({p}, {r})" for p, r in nan_cells[:_CELLS_NAMED])
    more = f" and {len(nan_cells) - _CELLS_NAMED} more" if len(nan_cells) > _CELLS_NAMED else ""
    observed = f"{len(nan_cells)} cells of the {split} split have a NaN AUC (one class only): {shown}{more}"
    advice = "record more bags, or use a denser world so that the outer ranges see obstacles"
    return [Finding("single-class cells", observed, advice)]


def class_imbalance(
    positive_rate_per_range: Sequence[float | None], *, low: float, high: float
) -> list[Finding]:
    """Laser ranges where obstacles are almost never or too often present (None: no known label)."""
    findings = []
    for r, rate in enumerate(positive_rate_per_range):
        if rate is None:
            continue
        if rate < low:
            findings.append(Finding(
                "class imbalance", f"range {r} is positive in {rate:.1%} of the labels (below {low:.0%})",
                "lower acquire.safe_d or use a denser world so the range sees obstacles (thesis Fig. 24)",
            ))
        elif rate > high:
            findings.append(Finding(
                "class imbalance", f"range {r} is positive in {rate:.1%} of the labels (above {high:.0%})",
                "lower grid.threshold or use a sparser world",
            ))
    return findings


def overfitting(
    generalization_error: Sequence[float], val_loss: Sequence[float], *, epochs: int, min_rise: float
) -> list[Finding]:
    """The generalization error (val - train loss) rising over the last `epochs` epochs (thesis 4.4.2)."""
    if len(generalization_error) < epochs or len(val_loss) == 0 or epochs < 2:
        return []
    start, end = generalization_error[-epochs], generalization_error[-1]
    rise = end - start
    if not rise > min_rise * abs(val_loss[-1]):  # NaN losses flag nothing
        return []
    observed = (
        f"the generalization error rose from {start:.4g} to {end:.4g} over the last {epochs} epochs "
        f"({rise / abs(val_loss[-1]):.0%} of the final validation loss)"
    )
    advice = "record more bags, raise model.dropout or the augmentation, or select an earlier epoch"
    return [Finding("overfitting", observed, advice)]


def underfitting(val_loss: Sequence[float], *, epochs: int, min_drop: float) -> list[Finding]:
    """The validation loss still falling at the end instead of levelling off (thesis 4.4.2, [Smi18])."""
    if len(val_loss) < epochs or epochs < 2:
        return []
    start, end = val_loss[-epochs], val_loss[-1]
    if not (start > 0 and start - end > min_drop * start):  # NaN losses flag nothing
        return []
    observed = (
        f"the validation loss still fell from {start:.4g} to {end:.4g} over the last {epochs} epochs "
        f"({(start - end) / start:.0%})"
    )
    return [Finding("underfitting", observed, "raise train.epochs or train.steps_per_epoch, or train.lr")]


def stage_wall_times(outputs: RunOutputs) -> dict[str, float]:
    """Wall time of every stage that recorded its `stage` block; stages without one are left out."""
    times = {}
    for stage in STAGES:
        try:
            times[stage] = float(outputs.value(stage, "stage")["wall_s"])
        except (InputFileError, KeyError, TypeError, ValueError):
            continue
    return times


def _recorded_wall_times(outputs: RunOutputs) -> dict[str, float]:
    times = stage_wall_times(outputs)
    if not times:
        raise InputFileError(outputs.reports_dir.name, "no stage recorded its wall time in its metrics.json")
    return times


@dataclass(frozen=True)
class Checks:
    """The thresholds of `report.checks` (conf/report)."""

    bottleneck_share: float
    acquisition_efficiency: float
    unknown_fraction: float
    invalid_beam_fraction: float
    positive_rate: tuple[float, float]
    trend_epochs: int
    overfit_rise: float
    underfit_drop: float


def monitor_run(outputs: RunOutputs, group: Mapping[str, Any]) -> Monitoring:
    """Every check on the run's outputs, with the thresholds of the `report.checks` group."""
    checks = build_settings(Checks, group, "report.checks")
    epochs = checks.trend_epochs
    low, high = checks.positive_rate

    def loss_column(column: str) -> list[float]:
        return outputs.csv_column("train", "loss.csv", column)

    runs: dict[str, Callable[[], list[Finding]]] = {
        "bottleneck": lambda: bottleneck(_recorded_wall_times(outputs), max_share=checks.bottleneck_share),
        "acquisition speed": lambda: acquisition_speed(
            outputs.value("acquire", "frames_per_s"), outputs.value("acquire", "limit_frames_per_s"),
            min_efficiency=checks.acquisition_efficiency,
        ),
        "acquisition incidents": lambda: acquisition_incidents(
            outputs.value("acquire", "collisions"), outputs.value("acquire", "state_timeouts")
        ),
        "unknown labels": lambda: unknown_labels(
            outputs.value("extract", "labels.unplaced_fraction_per_distance"),
            max_fraction=checks.unknown_fraction,
        ),
        "invalid laser beams": lambda: invalid_beams(
            outputs.value("extract", "bags.invalid_beam_fraction"),
            max_fraction=checks.invalid_beam_fraction,
        ),
        "single-class cells (val)": lambda: single_class_cells(
            "val", outputs.value("evaluate", "val.nan_cell_list")
        ),
        "single-class cells (test_unknown)": lambda: single_class_cells(
            "test_unknown", outputs.value("evaluate", "test_unknown.nan_cell_list")
        ),
        "class imbalance": lambda: class_imbalance(
            outputs.value("extract", "labels.positive_rate_per_range"), low=low, high=high
        ),
        "overfitting": lambda: overfitting(
            loss_column("generalization_error"), loss_column("val_loss"),
            epochs=epochs, min_rise=checks.overfit_rise,
        ),
        "underfitting": lambda: underfitting(
            loss_column("val_loss"), epochs=epochs, min_drop=checks.underfit_drop
        ),
    }
    findings: list[Finding] = []
    ran: list[str] = []
    skipped: list[str] = []
    for name, run_check in runs.items():
        try:
            findings += run_check()
            ran.append(name)
        except InputFileError as exc:
            skipped.append(f"{name}: {exc}")
        except (AttributeError, TypeError, ValueError) as exc:  # a metric of an unexpected shape
            skipped.append(f"{name}: unexpected value ({exc})")
    return Monitoring(findings, ran, skipped)
