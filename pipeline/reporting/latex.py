"""Renders a report `Document` as a standalone LaTeX article that pdflatex compiles beside its figures.

Only packages of texlive-latex-base and texlive-latex-recommended are used.
"""

from __future__ import annotations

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

# `<`, `>`, `|` and `\\` as math symbols: the text commands for them need the TS1 fonts, which pdflatex
# would generate as bitmaps with METAFONT on the first run.
_LATEX_SPECIAL = {
    "\\": r"$\backslash$",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "<": "$<$",
    ">": "$>$",
    "|": "$|$",
}
_SECTION_COMMANDS = ("section", "subsection", "subsubsection", "paragraph")
_WIDE_TABLE_COLUMNS = 7  # from this many columns on, a table is set smaller to fit the page
_WRAP_CHARACTERS = 50  # a column with a longer cell wraps its text instead of running off the page

_PREAMBLE = r"""% Written by the report stage. Compile twice: the long tables settle their column widths.
\documentclass[a4paper,10pt]{article}
\usepackage[margin=2cm]{geometry}
\usepackage{graphicx}
\usepackage{booktabs}
\usepackage{longtable}
\usepackage[hidelinks]{hyperref}
\renewcommand{\labelitemi}{$\bullet$}
"""


def escape_latex(text: str) -> str:
    """Text as LaTeX prints it literally; characters pdflatex cannot set without extra fonts become `?`."""
    return "".join(_LATEX_SPECIAL.get(char, char if ord(char) < 0x100 else "?") for char in text)


def render_latex(document: Document) -> str:
    lines = [
        _PREAMBLE,
        rf"\hypersetup{{pdftitle={{{escape_latex(document.title)}}}}}",
        r"\begin{document}",
        # a title line, not \maketitle's title block: the summary has to fit on the first page
        rf"\begin{{center}}\LARGE {escape_latex(document.title)}\end{{center}}",
        "",
    ]
    for section in document.sections:
        lines += [r"\clearpage"] if section.new_page else []
        lines += render_section(section, 0, _heading, _block)
    lines.append(r"\end{document}")
    return "\n".join(lines) + "\n"


def _heading(title: str, depth: int) -> str:
    command = _SECTION_COMMANDS[min(depth, len(_SECTION_COMMANDS) - 1)]
    return rf"\{command}{{{escape_latex(title)}}}"


def _block(block: Block) -> list[str]:
    match block:
        case Paragraph(text):
            return [escape_latex(text)]
        case Note(text):
            return [rf"\emph{{{escape_latex(text)}}}"]
        case Bullets(items):
            return [r"\begin{itemize}", *(rf"\item {escape_latex(item)}" for item in items), r"\end{itemize}"]
        case Table(header, rows, caption):
            return _table(header, rows, caption)
        case Figure(path, caption):
            return [
                r"\begin{center}",
                rf"\includegraphics[width=0.8\linewidth,height=0.4\textheight,keepaspectratio]{{{path}}}\\",
                rf"\emph{{{escape_latex(caption)}}}",
                r"\end{center}",
            ]
        case FileLink(path, text):
            target = path.replace("%", r"\%").replace("#", r"\#")
            return [rf"\href{{{target}}}{{{escape_latex(text)}}}"]
    raise TypeError(f"unknown report block {block!r}")


def _table(header: list[str], rows: list[list[str]], caption: str) -> list[str]:
    size = [r"\scriptsize"] if len(header) >= _WIDE_TABLE_COLUMNS else []
    head = " & ".join(escape_latex(cell) for cell in header) + r" \\"
    columns = "".join(
        r"p{0.4\linewidth}" if max(len(cell) for cell in column) > _WRAP_CHARACTERS else "l"
        for column in zip(header, *rows, strict=True)
    )
    lines = ["{", *size, rf"\begin{{longtable}}{{{columns}}}"]
    if caption:
        lines.append(rf"\caption*{{{escape_latex(caption)}}} \\")
    lines += [r"\toprule", head, r"\midrule", r"\endhead"]
    lines += [" & ".join(escape_latex(cell) for cell in row) + r" \\" for row in rows]
    lines += [r"\bottomrule", r"\end{longtable}", "}"]
    return lines
