"""CSV tables, written atomically (`pipeline.runtime.atomic`): the one writer of every stage's CSV."""

from __future__ import annotations

import csv
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from pipeline.runtime.atomic import atomic_path

CRLF = "\r\n"  # the csv module's default line end (RFC 4180)
LF = "\n"


def write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]], line_end: str = CRLF) -> None:
    """A header line, then one line per row; values as `csv.writer` writes them (str of each, quoted only
    where needed). `line_end`: extract's per-cell tables have always ended lines in LF, the others in
    CRLF, and a CSV's bytes are part of its stage's outputs."""
    with atomic_path(path) as tmp, tmp.open("w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream, lineterminator=line_end)
        writer.writerow(header)
        writer.writerows(rows)
