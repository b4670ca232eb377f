"""The report as data: sections of paragraphs, tables, figures and notes, rendered to Markdown, LaTeX
and HTML.

Building the content once and rendering it three times keeps report.md, .tex and .html saying the same
thing in the same order.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Paragraph:
    text: str


@dataclass(frozen=True)
class Note:
    """Why a part of the report has no data (a missing file, key or stage)."""

    text: str


@dataclass(frozen=True)
class Bullets:
    items: list[str]


@dataclass(frozen=True)
class Table:
    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """An image beside the report; `path` is relative to the reports folder (e.g. `train/loss.png`)."""

    path: str
    caption: str


@dataclass(frozen=True)
class FileLink:
    """A file beside the report that cannot be embedded (a video); `path` as for `Figure`."""

    path: str
    text: str


Block = Paragraph | Note | Bullets | Table | Figure | FileLink


@dataclass
class Section:
    title: str
    blocks: list[Block] = field(default_factory=list)
    subsections: list[Section] = field(default_factory=list)
    new_page: bool = False  # a top-level section printed from a new page (LaTeX, printed HTML)


def render_section(section: Section, depth: int, heading: Callable[[str, int], str],
                   block: Callable[[Block], list[str]]) -> list[str]:
    """The lines of `section` at `depth` (0 for a top-level section) and its subsections, in either
    format: `heading` writes a title at a depth, `block` one block; a blank line follows each."""
    lines = [heading(section.title, depth), ""]
    for item in section.blocks:
        lines += [*block(item), ""]
    for subsection in section.subsections:
        lines += render_section(subsection, depth + 1, heading, block)
    return lines


@dataclass
class Document:
    title: str
    sections: list[Section]


def fmt(value: object) -> str:
    """A metric or parameter as a table cell: floats to 4 significant digits, absent as `n/a`."""
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return "NaN" if math.isnan(value) else f"{value:.4g}"
    if isinstance(value, list):
        return "[" + ", ".join(fmt(item) for item in value) + "]"
    return str(value)
