"""Renders a report `Document` as one self-contained HTML page: figures inlined as data: URIs, videos
played in place by `<video>` from their files beside the page, no script and nothing fetched from
elsewhere. Same content and order as the Markdown and LaTeX renderings.
"""

from __future__ import annotations

import base64
import mimetypes
from collections.abc import Callable
from html import escape
from pathlib import Path

from pipeline.reporting.document import (
    Block,
    Bullets,
    Document,
    Figure,
    FileLink,
    Note,
    Paragraph,
    Section,
    Table,
    render_section,
)

# What a browser plays in a <video> element; other linked files stay links.
_VIDEO_SUFFIXES = (".mp4", ".webm", ".ogv")
_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 72rem; margin: 2rem auto; padding: 0 1rem;
       line-height: 1.4; color: #1a1a1a; }
h1 { font-size: 1.7rem; } h2 { border-bottom: 1px solid #ccc; margin-top: 2.2rem; }
.table { overflow-x: auto; margin: 0.8rem 0; }
table { border-collapse: collapse; font-size: 0.85rem; }
caption { caption-side: top; text-align: left; font-style: italic; padding-bottom: 0.3rem; }
th, td { border: 1px solid #ccc; padding: 0.15rem 0.5rem; text-align: left; vertical-align: top; }
th { background: #f2f2f2; }
figure { margin: 1rem 0; }
figure img, figure video { max-width: 100%; height: auto; }
figcaption, .note { font-style: italic; color: #555; }
@media print { .new-page { break-before: page; } body { margin: 0; max-width: none; } }
"""


def render_html(document: Document, folder: Path) -> str:
    """The page for a report that lies in `folder`: figure and video paths are relative to it."""
    def block(item: Block) -> list[str]:
        return _block(item, folder)

    lines = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{escape(document.title)}</title>",
        f"<style>{_STYLE}</style>",
        "</head>",
        "<body>",
        f"<h1>{escape(document.title)}</h1>",
    ]
    for section in document.sections:
        lines += _section(section, block)
    lines += ["</body>", "</html>"]
    return "\n".join(lines) + "\n"


def _section(section: Section, block: Callable[[Block], list[str]]) -> list[str]:
    css = ' class="new-page"' if section.new_page else ""
    body = render_section(section, 0, _heading, block)
    return [f"<section{css}>", *(line for line in body if line), "</section>"]


def _heading(title: str, depth: int) -> str:
    level = min(depth + 2, 6)  # the document title is the only <h1>
    return f"<h{level}>{escape(title)}</h{level}>"


def _block(block: Block, folder: Path) -> list[str]:
    match block:
        case Paragraph(text):
            return [f"<p>{escape(text)}</p>"]
        case Note(text):
            return [f'<p class="note">{escape(text)}</p>']
        case Bullets(items):
            return ["<ul>", *(f"<li>{escape(item)}</li>" for item in items), "</ul>"]
        case Table(header, rows, caption):
            return _table(header, rows, caption)
        case Figure(path, caption):
            return _figure(folder, path, caption)
        case FileLink(path, text):
            link = f'<a href="{escape(path)}">{escape(text)}</a>'
            if Path(path).suffix.lower() in _VIDEO_SUFFIXES:
                return ["<figure>", f'<video src="{escape(path)}" controls preload="metadata"></video>',
                        f"<figcaption>{link}</figcaption>", "</figure>"]
            return [f"<p>{link}</p>"]
    raise TypeError(f"unknown report block {block!r}")


def _table(header: list[str], rows: list[list[str]], caption: str) -> list[str]:
    lines = ['<div class="table"><table>']
    if caption:
        lines.append(f"<caption>{escape(caption)}</caption>")
    lines.append("<thead><tr>" + "".join(f"<th>{escape(cell)}</th>" for cell in header) + "</tr></thead>")
    lines.append("<tbody>")
    lines += ["<tr>" + "".join(f"<td>{escape(cell)}</td>" for cell in row) + "</tr>" for row in rows]
    lines.append("</tbody></table></div>")
    return lines


def _figure(folder: Path, path: str, caption: str) -> list[str]:
    """The image inlined, so the page alone shows it; one that cannot be read is said, not linked."""
    kind = mimetypes.guess_type(path)[0]
    try:
        data = (folder / path).read_bytes()
    except OSError as exc:
        reason = escape(str(exc))
        return [f'<p class="note">{escape(caption)}: {escape(path)} could not be read ({reason})</p>']
    if kind is None or not kind.startswith("image/"):
        return [f'<p class="note">{escape(caption)}: {escape(path)} is no image a browser shows</p>']
    source = f"data:{kind};base64,{base64.b64encode(data).decode('ascii')}"
    return ["<figure>", f'<img src="{source}" alt="{escape(caption)}">',
            f"<figcaption>{escape(caption)}</figcaption>", "</figure>"]
