"""The sections of the run report, each built from the stage outputs; a part without data says why.

One function per section, in the order the report shows them.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from typing import Any

from omegaconf import DictConfig

from pipeline.evaluation.intervals import wilson_interval
from pipeline.reporting.document import Block, Bullets, Figure, FileLink, Note, Paragraph, Section, Table, fmt
from pipeline.reporting.inputs import STAGES, RunOutputs, flatten, lookup
from pipeline.reporting.monitoring import Monitoring, stage_wall_times
from pipeline.runtime.config import container
from pipeline.runtime.errors import InputFileError

PARAMETER_GROUPS = (
    "world", "robot", "grid", "loop", "acquire", "extract", "model", "train", "evaluate", "controller",
    "drive", "report", "paths",
)
_INLINE_LIST_LENGTH = 6  # longer lists get their own table or are only counted
# The evaluation's split blocks and the headline mean AUC key of each (its interval: the key + `_ci95`).
_EVALUATION_SPLITS = {"val": "mean_auc_val", "test_unknown": "test_unknown_auc_mean"}
# The loop sets the drive stage drives: their names in prose and the arms that drive them.
DRIVE_SETS = {"test": ("test loops", ("camera", "oracle", "blind")),  # blind drives test loops only
              "small": ("small-obstacle loops (thin posts, low obstacles)", ("camera", "oracle")),
              "val": ("validation loops", ("camera", "oracle")),
              "val_small": ("small-obstacle validation loops", ("camera", "oracle"))}
# The drive metrics of one loop set and arm (`test_camera_success_rate_dense`); table.csv has them all.
_DRIVE_KEY = re.compile(rf"^({'|'.join(DRIVE_SETS)})_(camera|oracle|blind)_")
_SUCCESS_KEY = re.compile(rf"{_DRIVE_KEY.pattern}success_rate(_[a-z0-9]+)?$")


def parameters_section(cfg: DictConfig) -> Section:
    """Every parameter of the run, grouped as in params.yaml; top-level values (the seed) come first.
    The report's appendix: the results come before it."""
    params = container(cfg)
    top_level = {key: value for key, value in params.items() if not isinstance(value, dict)}
    groups = [g for g in PARAMETER_GROUPS if g in params] + sorted(
        key for key, value in params.items() if isinstance(value, dict) and key not in PARAMETER_GROUPS
    )
    blocks: list[Block] = [_key_value_table(top_level, "parameter")] if top_level else []
    subsections = [
        Section(group, [_key_value_table(flatten(params[group]), "parameter")]) for group in groups
    ]
    return Section("Appendix: parameters", blocks, subsections, new_page=True)


def dataset_section(outputs: RunOutputs) -> Section:
    acquisition = Section("Acquisition", _part(lambda: [_metrics_table(outputs.metrics("acquire"))]))
    extraction = Section("Extraction", [
        *_part(lambda: [_metrics_table(outputs.metrics("extract"))]),
        *_part(lambda: [_vector_table(
            outputs.value("extract", "labels.unknown_fraction_per_distance"), "distance index",
            "unknown fraction", "Unknown labels per intermediary distance",
        )]),
        *_part(lambda: [_vector_table(
            outputs.value("extract", "labels.positive_rate_per_range"), "range", "positive rate",
            "Positive labels per laser range",
        )]),
        *_part(lambda: [_matrix_table(
            outputs.value("extract", "labels.positive_rate_per_cell"),
            "Positive rate per cell (rows: distance index)",
        )]),
        _figure(outputs, "extract", "preview.png", "Sample frames with their labels"),
    ])
    return Section("Dataset", subsections=[acquisition, extraction])


def training_section(outputs: RunOutputs) -> Section:
    return Section("Training", [
        *_part(lambda: [_metrics_table(outputs.metrics("train"))]),
        _figure(outputs, "train", "loss.png", "Training and validation loss"),
        _figure(outputs, "train", "generalization.png", "Generalization error (validation - training loss)"),
        *_part(lambda: [_csv_table(outputs.csv_rows("train", "loss.csv"), "Loss per epoch")]),
    ])


def evaluation_section(outputs: RunOutputs) -> Section:
    """AUC of every (distance, range) cell on the validation split and on the unknown-obstacle test split."""
    return Section("Evaluation", [
        *_part(lambda: [_auc_summary(outputs.metrics("evaluate"))]),
        *_part(lambda: [_auc_per(outputs.metrics("evaluate"), "range")]),
        *_part(lambda: [_auc_per(outputs.metrics("evaluate"), "distance")]),
        _figure(outputs, "evaluate", "auc_heatmap.png", "AUC per distance and laser range"),
        *_part(lambda: _auc_cell_tables(outputs.csv_rows("evaluate", "auc.csv"))),
        _figure(outputs, "evaluate", "roc.png", "ROC curves of sample cells"),
        _figure(outputs, "evaluate", "predictions.png", "Predictions on sample frames"),
    ])


def prototype_section(outputs: RunOutputs) -> Section:
    """The simulation prototype tests of thesis 4.4.3 (unknown obstacles, empty areas, distances, ranges)."""
    tests = _part(lambda: _prototype_tables(outputs.json("drive", "prototype.json")))
    return Section("Prototype tests", tests)


def controller_section(outputs: RunOutputs) -> Section:
    """Closed-loop success per family with its Wilson interval, on the test loops (camera, oracle, blind)
    and the validation loops (camera, oracle); the runs and their failure classes per loop set."""
    return Section("Controller", [
        *_part(lambda: _drive_success_tables(outputs.metrics("drive"))),
        *_part(lambda: _drive_run_tables(outputs.csv_rows("drive", "table.csv"))),
        *_part(lambda: [_drive_other_metrics(outputs.metrics("drive"))]),
        _file_link(outputs, "drive", "drive.mp4", "Video of the camera controller driving"),
        _file_link(outputs, "drive", "bag_predictions.mp4", "Video of the predictions along a bag"),
    ])


def timings_section(outputs: RunOutputs) -> Section:
    """Wall time, share of the run, CPU time (over the wall time: the cores the stage kept busy),
    throughput and peak memory of every stage (its `stage` block)."""
    total = sum(stage_wall_times(outputs).values())
    cpu_total = 0.0
    rows, missing = [], []
    for stage in STAGES:
        try:
            block = outputs.value(stage, "stage")
            share = f"{block['wall_s'] / total:.0%}" if total > 0 else "n/a"
            cpu = block.get("cpu_s")  # absent in metrics written before it was measured
            cpu_total += float(cpu or 0.0)
            rows.append([
                stage, fmt(block.get("wall_s")), share, fmt(cpu), fmt(block.get("throughput")),
                fmt(block.get("throughput_unit")), fmt(block.get("items")), fmt(block.get("peak_rss_mib")),
            ])
        except (InputFileError, AttributeError, KeyError, TypeError) as exc:
            missing.append(f"{stage}: {_reason(exc)}")
    rows.append(["total", fmt(total), "100%", fmt(cpu_total), "", "", "", ""])
    header = ["stage", "wall s", "share", "CPU s", "throughput", "unit", "items", "peak RSS MiB"]
    blocks: list[Block] = [Table(header, rows)]
    if missing:
        blocks.append(Note("No timing for " + "; ".join(missing)))
    return Section("Stage timings and throughput", blocks)


def monitoring_section(monitoring: Monitoring) -> Section:
    if monitoring.findings:
        blocks: list[Block] = [Bullets([str(finding) for finding in monitoring.findings])]
    elif monitoring.ran:
        blocks = [Paragraph(f"No bottleneck or anomaly found by the checks: {', '.join(monitoring.ran)}.")]
    else:
        blocks = [Note("No check had the data it needs.")]
    if monitoring.skipped:
        blocks += [Paragraph("Checks without data:"), Bullets(monitoring.skipped)]
    return Section("Monitoring warnings", blocks)


def _part(build: Callable[[], list[Block]]) -> list[Block]:
    """The blocks of one part of a section, or a note saying why its data is missing or unusable."""
    try:
        return build()
    except (InputFileError, AttributeError, KeyError, TypeError, ValueError, IndexError) as exc:
        return [Note(f"No data: {_reason(exc)}")]


def _reason(exc: Exception) -> str:
    return str(exc) if isinstance(exc, InputFileError) else f"unexpected value ({type(exc).__name__}: {exc})"


def _figure(outputs: RunOutputs, stage: str, name: str, caption: str) -> Block:
    if not outputs.exists(stage, name):
        return Note(f"{caption}: {outputs.shown(stage, name)} not found; has the {stage} stage run?")
    return Figure(outputs.link(stage, name), caption)


def _file_link(outputs: RunOutputs, stage: str, name: str, text: str) -> Block:
    if not outputs.exists(stage, name):
        return Note(f"{text}: {outputs.shown(stage, name)} not found")
    return FileLink(outputs.link(stage, name), f"{text} ({outputs.link(stage, name)})")


def _key_value_table(values: dict[str, Any], key_name: str) -> Table:
    return Table([key_name, "value"], [[key, fmt(value)] for key, value in values.items()])


def _metrics_table(metrics: dict[str, Any]) -> Table:
    """A stage's scalar metrics; the `stage` block goes to the timings, long lists to their own tables."""
    shown = {key: value for key, value in flatten(metrics).items() if not key.startswith("stage.")}
    return Table(["metric", "value"], [[key, _metric_cell(value)] for key, value in shown.items()])


def _metric_cell(value: Any) -> str:
    if isinstance(value, list) and value and isinstance(value[0], list):
        return f"{len(value)} x {len(value[0])} values"
    if isinstance(value, list) and len(value) > _INLINE_LIST_LENGTH:
        return f"{len(value)} values"
    return fmt(value)


def _vector_table(values: Sequence[float | None], index_name: str, value_name: str, caption: str) -> Table:
    return Table([index_name, value_name], [[str(i), fmt(value)] for i, value in enumerate(values)], caption)


def _matrix_table(matrix: Sequence[Sequence[float | None]], caption: str) -> Table:
    width = len(matrix[0])
    header = ["", *(f"range {r}" for r in range(width))]
    return Table(header, [[str(k), *(fmt(v) for v in row)] for k, row in enumerate(matrix)], caption)


def _csv_table(rows: list[dict[str, str]], caption: str) -> Table:
    header = list(rows[0])
    return Table(header, [[_csv_cell(row[column]) for column in header] for row in rows], caption)


def _csv_cell(text: str | None) -> str:
    try:
        return fmt(float(text)) if text and not text.isdigit() else (text or "")
    except ValueError:
        return text or ""


def _auc_summary(metrics: dict[str, Any]) -> Table:
    """Each split's mean AUC, then each family within it: val holds new worlds of the training families
    and the validation family, test the held-out family; the worst distance row says where it fails."""
    rows = []
    for split, mean_key in _EVALUATION_SPLITS.items():
        if split not in _split_blocks(metrics):
            continue
        block = metrics[split]
        worst = with_interval(metrics.get(f"{split}_min_row_auc"), block.get("min_row_auc_ci95"))
        where = block.get("min_row_distance_m")
        rows.append([split, "all", with_interval(metrics.get(mean_key), metrics.get(f"{mean_key}_ci95")),
                     fmt(block.get("groups")), fmt(block.get("frames")),
                     f"{worst} at {fmt(where)} m" if where is not None else worst,
                     fmt(block.get("nan_cells"))])
        families = block.get("per_family") or {}
        if len(families) > 1:
            rows += [[split, family, with_interval(f.get("auc_mean"), f.get("auc_mean_ci95")),
                      fmt(f.get("groups")), fmt(f.get("frames")), "", ""]
                     for family, f in sorted(families.items())]
    header = ["split", "family", "mean AUC [95% interval]", "worlds", "frames", "worst distance row",
              "NaN cells"]
    return Table(header, rows, "Area under the ROC curve (intervals resample whole worlds)")


def _auc_per(metrics: dict[str, Any], axis: str) -> Table:
    """AUC with its bootstrap interval per laser range or per intermediary distance, one column per split."""
    splits = _split_blocks(metrics)
    per_split = {
        split: list(zip(
            lookup(metrics, f"{split}.auc_per_{axis}"), lookup(metrics, f"{split}.auc_per_{axis}_ci95"),
            strict=True,
        ))
        for split in splits
    }
    count = len(per_split[splits[0]])
    distances = metrics.get("distances") if axis == "distance" else None
    if isinstance(distances, list) and len(distances) == count:
        index_header = [f"{axis} index", "distance m"]
        index = [[str(i), fmt(distance)] for i, distance in enumerate(distances)]
    else:
        index_header, index = [f"{axis} index"], [[str(i)] for i in range(count)]
    header = [*index_header, *(f"AUC {split}" for split in splits)]
    rows = [[*index[i], *(with_interval(*per_split[split][i]) for split in splits)] for i in range(count)]
    return Table(header, rows, f"AUC per {axis} [95% interval]")


def _split_blocks(metrics: dict[str, Any]) -> list[str]:
    """The evaluation splits that have their block in the metrics (the test split is optional)."""
    splits = [split for split in _EVALUATION_SPLITS if split in metrics]
    if not splits:
        raise KeyError(f"no split block ({', '.join(_EVALUATION_SPLITS)}) in the evaluate metrics")
    return splits


def with_interval(value: Any, interval: Any) -> str:
    if isinstance(interval, list) and len(interval) == 2 and None not in interval:
        return f"{fmt(value)} [{fmt(interval[0])}, {fmt(interval[1])}]"
    return fmt(value)


def _auc_cell_tables(rows: list[dict[str, str]]) -> list[Block]:
    """auc.csv as one distance x range table per split, like thesis Fig. 13."""
    tables: list[Block] = []
    for split in dict.fromkeys(row["split"] for row in rows):
        cells = {(row["distance"], row["range"]): row["auc"] for row in rows if row["split"] == split}
        distances = sorted({d for d, _ in cells}, key=float)
        ranges = sorted({r for _, r in cells}, key=float)
        header = ["distance", *(f"range {r}" for r in ranges)]
        body = [[_csv_cell(d), *(_csv_cell(cells.get((d, r))) for r in ranges)] for d in distances]
        tables.append(Table(header, body, f"AUC per cell, {split} split"))
    return tables


def _prototype_tables(tests: Any) -> list[Block]:
    """prototype.json: which tests passed, then each test's scores and its cases (one row per scene)."""
    if not isinstance(tests, dict) or not all(isinstance(result, dict) for result in tests.values()):
        raise TypeError("expected an object of test results, each an object")
    blocks: list[Block] = [
        Table(["test", "passed"], [[name, fmt(result.get("passed"))] for name, result in tests.items()])
    ]
    for name, result in tests.items():
        flat = flatten(result)
        scores = {key: value for key, value in flat.items() if key != "passed" and not _is_records(value)}
        blocks.append(Table(["score", "value"], [[k, fmt(v)] for k, v in scores.items()], f"{name}: scores"))
        cases = {key: value for key, value in flat.items() if _is_records(value)}
        blocks += [_records_table(records, f"{name}: {key}") for key, records in cases.items()]
    return blocks


def _is_records(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(item, dict) for item in value)


def _records_table(records: list[dict[str, Any]], caption: str) -> Table:
    rows = [flatten(record) for record in records]
    header = list(dict.fromkeys(key for row in rows for key in row))
    return Table(header, [[fmt(row.get(key)) for key in header] for row in rows], caption)


def drive_success_rates(metrics: dict[str, Any]) -> dict[tuple[str, str, str], tuple[Any, Any]]:
    """(loop set, arm, family or `all`) -> (closed-loop success rate, its 95 % interval or None), from
    the drive metrics (`test_camera_success_rate_dense` and its `_ci95`)."""
    rates = {}
    for key, value in metrics.items():
        match = _SUCCESS_KEY.match(key)
        if match and match.group(3) != "_ci95":
            loops, arm, family = match.group(1), match.group(2), (match.group(3) or "_all")[1:]
            rates[(loops, arm, family)] = (value, metrics.get(f"{key}_ci95"))
    return rates


def _drive_success_tables(metrics: dict[str, Any]) -> list[Block]:
    """Per loop set: one row per family (and all), one column per arm, each success rate [95% interval]."""
    rates = {group: with_interval(*rate) for group, rate in drive_success_rates(metrics).items()}
    if not rates:
        raise KeyError("no `<set>_<arm>_success_rate_<family>` metric in the drive metrics")
    tables: list[Block] = []
    for loops, (name, arms) in DRIVE_SETS.items():
        families = [f for f in dict.fromkeys(f for (s, _, f) in rates if s == loops) if f != "all"]
        if not families:
            tables.append(Note(f"No {name} were driven."))
            continue
        rows = [[family, *(rates.get((loops, arm, family), "n/a") for arm in arms)]
                for family in [*families, "all"]]
        caption = f"Loops closed without a collision, {name} [95% interval]"
        tables.append(Table(["family", *arms], rows, caption))
    return tables


def _drive_run_tables(rows: list[dict[str, str]]) -> list[Block]:
    """table.csv in two tables: the runs' figures, then how many failed in which way (failures.csv).
    The failure counts are table.csv's columns after the figures (the classes of pipeline.driving.failures
    and `stuck`), so the report names no class of its own."""
    figures = ["collisions", "waypoints_reached", "time_s", "path_over_shortest", "min_clearance_m"]
    columns = list(rows[0]) if rows else figures
    classes = columns[columns.index(figures[-1]) + 1:]
    runs = Table(
        ["set", "arm", "family", "closed / episodes [95% interval]", *figures],
        [[row["set"], row["arm"], row["family"], _closed_loops(int(row["successes"]), int(row["episodes"])),
          *(_csv_cell(row[column]) for column in figures)] for row in rows],
        "Runs per loop set, controller and family (time and path: closed loops only)",
    )
    failures = Table(
        ["set", "arm", "family", "failed", *classes],
        [[row["set"], row["arm"], row["family"], str(int(row["episodes"]) - int(row["successes"])),
          *(row[kind] for kind in classes)] for row in rows],
        "Failed episodes by class (reports/drive/failures.csv lists each; misjudged: the laser saw the "
        "obstacle the camera called free; stuck: timeouts without progress)",
    )
    return [runs, failures]


def _closed_loops(successes: int, episodes: int) -> str:
    low, high = wilson_interval(successes, episodes)
    return f"{successes} / {episodes} [{fmt(low)}, {fmt(high)}]"


def _drive_other_metrics(metrics: dict[str, Any]) -> Table:
    """The drive metrics that are no loop set's figure: control step latency, episodes, prototype tests."""
    return _metrics_table({key: value for key, value in metrics.items() if not _DRIVE_KEY.match(key)})
