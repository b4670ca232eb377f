"""What every parameter must be: its type, taken from conf/ itself, and a small declared table of ranges.

The types have one source of truth, conf/: a key must have the type its value has in the default
composition or in any option file of its group (conf/<group>/<option>.yaml, e.g. `controller=v1`'s
keys), so a key added to conf/ is checked without an edit here. A float key accepts an int; a null
in conf accepts anything; list items are checked like keys (`drive.families[]`). Keys conf/ does not
have (a `+` override's, e.g. `acquire.mixed.<family>`) are left to the stage that reads them; only
their ranges apply here. The ranges are declared below, keyed by dotted names with wildcards.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path
from typing import Any

import yaml

# Version of the rules, written by the `params` stage into its marker (reports/params/valid.json).
CHECK_SCHEMA = 1
ANY = "any"  # conf/ holds a null here: anything goes

Schema = Mapping[str, frozenset[str]]  # dotted key ("[]" for a list's items) -> accepted kinds


@dataclass(frozen=True)
class Range:
    """Bounds of a number; `low_open`/`high_open` exclude the bound itself."""

    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False

    def admits(self, value: float) -> bool:
        if math.isnan(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def describe(self) -> str:
        if self.low is not None and self.high is not None:
            opening, closing = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"in {opening}{self.low:g}, {self.high:g}{closing}"
        if self.low is not None:
            return f"{'>' if self.low_open else '>='} {self.low:g}"
        return f"{'<' if self.high_open else '<='} {self.high:g}"


COUNT = Range(0)                          # how many; 0 allowed (none, or "one per core")
AT_LEAST_ONE = Range(1)
POSITIVE = Range(0, low_open=True)        # rates, sizes, durations, speeds
NON_NEGATIVE = Range(0)                   # noise, margins, tolerances
PROBABILITY = Range(0, 1)                 # probabilities, fractions, thresholds on the grid's [0, 1]
FRACTION_BELOW_ONE = Range(0, 1, high_open=True)

# First matching pattern wins (fnmatch: `*` also spans dots), so specific names come before wildcards.
RANGES: dict[str, Range] = {
    "seed": COUNT,
    "train.seed": COUNT,                  # null (the top-level seed) passes as any kind
    "evaluate.near_miss_rows": AT_LEAST_ONE,
    "grid.threshold": POSITIVE,           # metres, not a probability like the other thresholds
    "grid.positions": Range(2),
    "grid.ranges": AT_LEAST_ONE,
    "extract.val_fraction": FRACTION_BELOW_ONE,
    "train.validate_from": FRACTION_BELOW_ONE,
    "model.dropout": FRACTION_BELOW_ONE,
    "acquire.bags_per_world": AT_LEAST_ONE,
    "acquire.empty_every": COUNT,         # 0: no empty runs
    "drive.loops.*": COUNT,               # loops per family; 0: none of that set
    "drive.oracle_loops.*": COUNT,        # the first loops of each set the oracle drives too
    "drive.loop_obstacles.*.*": PROBABILITY,  # shares of posts and low obstacles (their sum checked by plan)
    "drive.failures.head_on_deg": Range(0, 180),
    "drive.failures.near_m": POSITIVE,
    "drive.failures.free_below": PROBABILITY,
    "drive.failures.stuck_progress_m": NON_NEGATIVE,
    "drive.pair_every": AT_LEAST_ONE,
    "drive.prototype.*_frames": AT_LEAST_ONE,  # views of the empty-area and empty-floor tests
    "drive.prototype.floor_limit": PROBABILITY,  # a share of views
    "executor.ray.num_cpus": POSITIVE,    # CPUs per Ray task (fractions allowed)
    "executor.ray.max_retries": COUNT,
    "world.obstacles.prism_sides[]": Range(3),
    "world.obstacles.*[]": POSITIVE,     # metres: radii, sides, heights ([lo, hi]; WorldSpec checks lo <= hi)
    "*fov_deg": Range(0, 360, low_open=True),
    "*span_deg": Range(0, 360, low_open=True),
    "*turn_step_deg": POSITIVE,
    "*_deg": Range(-360, 360),
    "*.turn_deg[]": Range(-360, 360),
    "*.bags": COUNT,
    "*.loops": COUNT,
    "*workers": COUNT,
    "*max_collisions": COUNT,
    "extract.chunk_frames": AT_LEAST_ONE,
    "*frames": COUNT,
    "*.obstacle_count[]": COUNT,
    "*.distractors.*[]": COUNT,
    "*.rows[]": COUNT,
    "*.roc_cells[][]": COUNT,
    "*.bootstrap": COUNT,
    "*.rows": AT_LEAST_ONE,
    "*.epochs": AT_LEAST_ONE,
    "*_epochs": AT_LEAST_ONE,
    "*steps*": AT_LEAST_ONE,
    "*batch_size": AT_LEAST_ONE,
    "*threads": AT_LEAST_ONE,
    "*.beams": AT_LEAST_ONE,
    "*width": AT_LEAST_ONE,
    "*height": POSITIVE,
    "*.fps": AT_LEAST_ONE,
    "model.conv_channels[]": AT_LEAST_ONE,
    "model.dense_units[]": AT_LEAST_ONE,
    "model.kernel_size": AT_LEAST_ONE,
    "model.stem_channels": AT_LEAST_ONE,
    "model.stage_channels[]": AT_LEAST_ONE,
    "model.blocks_per_stage": AT_LEAST_ONE,
    "model.head_grid[]": AT_LEAST_ONE,
    "train.augment.contrast": FRACTION_BELOW_ONE,
    "train.augment.scale": FRACTION_BELOW_ONE,
    "train.augment.blur": PROBABILITY,
    "train.augment.*": NON_NEGATIVE,
    "*threshold": PROBABILITY,
    "*free_level": PROBABILITY,
    "*fraction*": PROBABILITY,
    "*share": PROBABILITY,
    "*pass_auc": PROBABILITY,
    "*positive_rate[]": PROBABILITY,
    "*lr": POSITIVE,
    "*_hz": POSITIVE,
    "*_s": POSITIVE,
    "*speed": POSITIVE,
    "*max_linear": POSITIVE,
    "*max_angular": POSITIVE,
    "*distance": POSITIVE,
    "*distances[]": POSITIVE,
    "*diameter": POSITIVE,
    "*arena_size": POSITIVE,
    "*.cell": POSITIVE,
    "*.extent": POSITIVE,
    "*.horizon": POSITIVE,
    "*.side": POSITIVE,
    "*gain": NON_NEGATIVE,
    "*.far": POSITIVE,
    "*.near": POSITIVE,
    "*_mib": POSITIVE,
    "*noise*": NON_NEGATIVE,
    "*drift": NON_NEGATIVE,
    "*tolerance*": NON_NEGATIVE,
    "*clearance": NON_NEGATIVE,
    "*margin": NON_NEGATIVE,
    "*gap": NON_NEGATIVE,
    "*slack": NON_NEGATIVE,
    "*.progress": NON_NEGATIVE,
    "*.rate": NON_NEGATIVE,
    "*range_min": NON_NEGATIVE,
    "*height_m": NON_NEGATIVE,
    "*range_max": POSITIVE,
}

_KIND_NAMES = {"bool": "true or false", "int": "an integer", "float": "a number", "str": "a string",
               "list": "a list", "dict": "a mapping"}


def kind_of(value: Any) -> str:
    """The schema's name for a value's type (bool is not an int here)."""
    if value is None:
        return "null"
    for kind, types in (("bool", bool), ("int", int), ("float", float), ("str", str),
                        ("list", (list, tuple)), ("dict", Mapping)):
        if isinstance(value, types):
            return kind
    return type(value).__name__


def _leaves(value: Any, key: str) -> Iterator[tuple[str, Any]]:
    """(schema key, value) of a tree and every node below it; list items share the key `<list>[]`."""
    yield key, value
    if isinstance(value, Mapping):
        for name, child in value.items():
            yield from _leaves(child, f"{key}.{name}" if key else str(name))
    elif isinstance(value, list):
        for item in value:
            yield from _leaves(item, f"{key}[]")


def _option_files(conf_dir: Path) -> Iterator[tuple[str, dict[str, Any]]]:
    """(package, content) of every group option file of conf/, as Hydra mounts it by default."""
    for path in sorted(conf_dir.rglob("*.yaml")):
        if path.parent == conf_dir:
            continue  # the root config.yaml: its keys are in the default composition
        text = path.read_text(encoding="utf-8")
        content = yaml.safe_load(text) or {}
        if not isinstance(content, dict):
            continue
        content.pop("defaults", None)
        header = next((line for line in text.splitlines() if line.startswith("# @package")), "")
        package = header.split()[-1] if header else ".".join(path.parent.relative_to(conf_dir).parts)
        yield ("" if package == "_global_" else package), content


def build_schema(default_composition: Mapping[str, Any], conf_dir: Path) -> Schema:
    """The kinds each key of conf/ accepts: from the resolved default composition and every option file."""
    kinds: dict[str, set[str]] = {}
    sources = [("", default_composition), *_option_files(conf_dir)]
    for package, tree in sources:
        for key, value in _leaves(tree, package):
            if isinstance(value, str) and "${" in value:
                continue  # an interpolation in an option file: its type is its target's
            kinds.setdefault(key, set()).add(ANY if value is None else kind_of(value))
    return {key: frozenset(found) for key, found in kinds.items()}


def _literal_items(pattern: str) -> str:
    return pattern.replace("[]", "[[][]]")  # fnmatch reads `[` as a set: `[[]` and `[]]` are the brackets


_RANGE_PATTERNS = [(_literal_items(pattern), bound) for pattern, bound in RANGES.items()]


def range_of(key: str) -> Range | None:
    """The declared range of a schema key (`[]` for list items): the first pattern that matches."""
    return next((bound for pattern, bound in _RANGE_PATTERNS if fnmatchcase(key, pattern)), None)


def _admits(kinds: frozenset[str], value: Any) -> bool:
    kind = kind_of(value)
    return ANY in kinds or kind in kinds or (kind == "int" and "float" in kinds)


def _expected(kinds: frozenset[str]) -> str:
    return " or ".join(_KIND_NAMES.get(kind, kind) for kind in sorted(kinds))


def problems(values: Mapping[str, Any], schema: Schema) -> list[str]:
    """`key = value: expected ...` for every value of the wrong kind or out of its range."""
    found: list[str] = []

    def visit(value: Any, key: str, shown: str) -> None:
        kinds = schema.get(key)
        if kinds is not None and not _admits(kinds, value):
            found.append(f"{shown} = {value!r}: expected {_expected(kinds)}")
            return
        if kind_of(value) in ("int", "float"):
            bound = range_of(key)
            if bound is not None and not bound.admits(value):
                what = _expected(kinds) if kinds and ANY not in kinds else "a number"
                found.append(f"{shown} = {value!r}: expected {what} {bound.describe()}")
        elif isinstance(value, Mapping):
            for name, child in value.items():
                visit(child, f"{key}.{name}" if key else str(name), f"{shown}.{name}" if shown else str(name))
        elif isinstance(value, list):
            for index, item in enumerate(value):
                visit(item, f"{key}[]", f"{shown}[{index}]")

    visit(values, "", "")
    return found
