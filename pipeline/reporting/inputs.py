"""Read access to the stage outputs: each stage's folder (`paths.reports.<stage>`), its metrics.json and
the files beside it.

Every absence (stage not run, file or key missing, unreadable JSON) is an `InputFileError` naming the
file, so the report can say why a section has no data instead of crashing.
"""

from __future__ import annotations

import csv
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.runtime.errors import InputFileError, SchemaError

STAGES = ("acquire", "extract", "train", "evaluate", "drive")


class RunOutputs:
    """The files the stages of one run wrote, one folder per stage: `folders[stage]`, by default
    `reports_dir/<stage>`. `reports_dir` is where the report lies: its links are relative to it."""

    def __init__(self, reports_dir: Path, folders: Mapping[str, Path] | None = None) -> None:
        self.reports_dir = reports_dir
        self.folders = {stage: reports_dir / stage for stage in STAGES} | dict(folders or {})

    def path(self, stage: str, name: str) -> Path:
        return self.folders[stage] / name

    def link(self, stage: str, name: str) -> str:
        """The path of a stage file relative to the report's folder, as the report links it."""
        return Path(os.path.relpath(self.path(stage, name), self.reports_dir)).as_posix()

    def exists(self, stage: str, name: str) -> bool:
        return self.path(stage, name).is_file()

    def shown(self, stage: str, name: str) -> Path:
        """The path as the report prints it (`reports/train/loss.csv`), the same on every machine."""
        return Path(self.reports_dir.name, self.link(stage, name))

    def json(self, stage: str, name: str) -> Any:
        text = self._text(stage, name)
        try:
            return json.loads(text)
        except json.JSONDecodeError as exc:
            raise SchemaError(self.shown(stage, name), f"not valid JSON ({exc})") from exc

    def metrics(self, stage: str) -> dict[str, Any]:
        metrics = self.json(stage, "metrics.json")
        if not isinstance(metrics, dict):
            raise SchemaError(self.shown(stage, "metrics.json"), "expected a JSON object")
        return metrics

    def value(self, stage: str, key: str) -> Any:
        """One metric of a stage by its dotted key (`labels.positive_rate_per_range`); missing is an error."""
        try:
            return lookup(self.metrics(stage), key)
        except KeyError:
            raise InputFileError(self.shown(stage, "metrics.json"), "no such metric", field=key) from None

    def csv_rows(self, stage: str, name: str) -> list[dict[str, str]]:
        rows = list(csv.DictReader(self._text(stage, name).splitlines()))
        if not rows:
            raise SchemaError(self.shown(stage, name), "no data rows")
        return rows

    def csv_column(self, stage: str, name: str, column: str) -> list[float]:
        rows = self.csv_rows(stage, name)
        if column not in rows[0]:
            raise SchemaError(self.shown(stage, name), "no such column", field=column)
        try:
            return [float(row[column]) for row in rows]
        except (TypeError, ValueError) as exc:
            raise SchemaError(self.shown(stage, name), f"not a number ({exc})", field=column) from exc

    def _text(self, stage: str, name: str) -> str:
        path = self.path(stage, name)
        if not path.is_file():
            raise InputFileError(self.shown(stage, name), f"not found; has the {stage} stage run?")
        return path.read_text(encoding="utf-8")


def lookup(mapping: dict[str, Any], key: str) -> Any:
    """The value at a dotted key of nested metrics; KeyError when any part is missing."""
    value: Any = mapping
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            raise KeyError(key)
        value = value[part]
    return value


def flatten(mapping: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested parameters or metrics as one level of dotted keys (`tolerance.forward`), in their order."""
    flat: dict[str, Any] = {}
    for key, value in mapping.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten(value, f"{name}."))
        else:
            flat[name] = value
    return flat
