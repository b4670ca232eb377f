"""Two drive runs compared loop by loop: which loops only one of them closed, and whether that split could
be chance (McNemar's exact test).

Two models (or controller settings) driven on the same loops are far easier to tell apart paired than by
their success rates: most loops are closed or failed by both, and only the loops they disagree on carry
the difference. Each run's `episodes.csv` (the drive stage's one line per episode) is the input; a loop is
the same loop in both runs when its set, family, number, arm and scenario seed agree.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from pipeline.runtime.errors import InputFileError, SchemaError

EPISODES_FILE = "episodes.csv"
EPISODE_COLUMNS = ("set", "family", "loop", "seed", "arm", "success", "class", "time_s", "waypoints_reached")
ALL = "all"  # the row over every family of a set

LoopKey = tuple[str, str, int, str]  # set, family, loop number, arm


@dataclass(frozen=True)
class Episode:
    seed: int
    success: bool


@dataclass(frozen=True)
class PairedRow:
    """One set, arm and family (or ALL): loops driven in both runs, and how their outcomes split."""

    set: str
    arm: str
    family: str
    loops: int
    successes_a: int
    successes_b: int
    only_a: int  # closed by run A alone
    only_b: int

    @property
    def p_value(self) -> float:
        return mcnemar_exact(self.only_a, self.only_b)


def mcnemar_exact(only_a: int, only_b: int) -> float:
    """Two-sided exact McNemar p-value: the chance, were both runs equally good, of a split of the
    discordant loops at least this uneven (a binomial test at 1/2 on `only_a` of `only_a + only_b`)."""
    discordant = only_a + only_b
    if discordant == 0:
        return 1.0
    tail = sum(math.comb(discordant, k) for k in range(min(only_a, only_b) + 1)) / 2.0 ** discordant
    return min(1.0, 2.0 * tail)


def read_episodes(folder: Path) -> dict[LoopKey, Episode]:
    """The episodes of a drive run's folder, checked: a missing file, column or unreadable value is one
    `InputFileError`/`SchemaError` naming the file, the field and the line."""
    path = folder / EPISODES_FILE
    if not path.is_file():
        raise InputFileError(path, "missing: not a drive stage's folder, or a run older than episodes.csv "
                                   "(run the drive stage again)")
    with path.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    if not rows:
        raise SchemaError(path, "no episodes")
    missing = [column for column in EPISODE_COLUMNS if column not in rows[0]]
    if missing:
        raise SchemaError(path, "missing column", field=missing[0])
    episodes = {}
    for line, row in enumerate(rows, start=2):
        try:
            key = (row["set"], row["family"], int(row["loop"]), row["arm"])
            seed = int(row["seed"])
        except ValueError as exc:
            raise SchemaError(path, f"line {line}: not an integer ({exc})", field="loop/seed") from None
        if row["success"] not in ("true", "false"):
            raise SchemaError(path, f"line {line}: {row['success']!r}, expected true or false",
                              field="success")
        if key in episodes:
            raise SchemaError(path, f"line {line}: episode {key} listed twice", field="loop")
        episodes[key] = Episode(seed, row["success"] == "true")
    return episodes


def pair(a: Mapping[LoopKey, Episode], b: Mapping[LoopKey, Episode]) -> tuple[list[LoopKey], list[LoopKey]]:
    """(the loops both runs drove, in A's order; those whose scenario seeds differ, which are not the same
    loop and are left out)."""
    shared = [key for key in a if key in b]
    return [key for key in shared if a[key].seed == b[key].seed], [key for key in shared
                                                                  if a[key].seed != b[key].seed]


def paired_rows(a: Mapping[LoopKey, Episode], b: Mapping[LoopKey, Episode], keys: Iterable[LoopKey]
                ) -> list[PairedRow]:
    """Per set and arm (in the order the loops come), a row for each family and one over all of them."""
    groups: dict[tuple[str, str], dict[str, list[LoopKey]]] = {}
    for key in keys:
        loops, family, _, arm = key
        groups.setdefault((loops, arm), {}).setdefault(family, []).append(key)
    rows = []
    for (loops, arm), families in groups.items():
        every = [key for members in families.values() for key in members]
        for family, members in [*families.items(), (ALL, every)]:
            won = [(a[key].success, b[key].success) for key in members]
            rows.append(PairedRow(loops, arm, family, len(won), sum(x for x, _ in won),
                                  sum(y for _, y in won), sum(x and not y for x, y in won),
                                  sum(y and not x for x, y in won)))
    return rows


def format_rows(rows: Iterable[PairedRow], name_a: str, name_b: str) -> str:
    """A Markdown table: per row the loops, each run's successes, the loops only one closed, and p."""
    lines = [f"| set | arm | family | loops | A: {name_a} | B: {name_b} | only A | only B | McNemar p |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        lines.append(f"| {row.set} | {row.arm} | {row.family} | {row.loops} | {row.successes_a} | "
                     f"{row.successes_b} | {row.only_a} | {row.only_b} | {row.p_value:.3g} |")
    return "\n".join(lines)
