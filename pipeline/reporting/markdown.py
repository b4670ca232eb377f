"""Renders a report `Document` as GitHub-flavoured Markdown with figures linked relative to the file."""

from __future__ import annotations

import re

from pipeline.reporting.document import (
    Block,
    Bullets,
    Document,
    Figure,
    FileLink,
    Note,
    Paragraph,
    Table,
    render_section,
)

# Characters that would otherwise turn parameter names like `safe_d` into emphasis or break a table.
_MARKDOWN_SPECIAL = re.compile(r"([\\`*_\[\]<>|])")


def escape_markdown(text: str) -> str:
    return _MARKDOWN_SPECIAL.sub(r"\\\1", text)


def render_markdown(document: Document) -> str:
    lines = [f"# {escape_markdown(document.title)}", ""]
    for section in document.sections:
        lines += render_section(section, 0, _heading, _block)
    return "\n".join(lines).rstrip() + "\n"


def _heading(title: str, depth: int) -> str:
    return f"{'#' * (depth + 2)} {escape_markdown(title)}"  # the document title is the only `#`


def _block(block: Block) -> list[str]:
    match block:
        case Paragraph(text):
            return [escape_markdown(text)]
        case Note(text):
            return [f"*{escape_markdown(text)}*"]
        case Bullets(items):
            return [f"- {escape_markdown(item)}" for item in items]
        case Table(header, rows, caption):
            lines = [f"*{escape_markdown(caption)}*", ""] if caption else []
            lines.append(_row(header))
            lines.append("|" + "|".join(" --- " for _ in header) + "|")
            return lines + [_row(row) for row in rows]
        case Figure(path, caption):
            return [f"![{escape_markdown(caption)}]({path})", "", f"*{escape_markdown(caption)}*"]
        case FileLink(path, text):
            return [f"[{escape_markdown(text)}]({path})"]
    raise TypeError(f"unknown report block {block!r}")


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(escape_markdown(cell) for cell in cells) + " |"
