"""Every benchmark under bench/ runs in its seconds-long `--smoke` mode and prints its ratio figures.

The benches are listed from the folder, so a new one without `--smoke` (or whose figures went missing)
fails here. Only that the figures are there is checked, never their values: a smoke run is too short to
measure anything, and timing depends on the machine.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "bench"
BENCHES = sorted(p.name for p in BENCH.iterdir() if p.is_file() and os.access(p, os.X_OK))


def ratio_figures(stdout: str) -> dict[str, float]:
    """The figure of each ratio line of a bench's output, keyed by the line: a line `ratio <what it
    compares> <figure> [...]` whose figure is the first word after `ratio` that reads as a number (NaN
    when none does: a ratio line without its figure)."""
    figures = {}
    for line in stdout.splitlines():
        words = line.split()
        if words and words[0].lower() == "ratio":
            figures[line.strip()] = next((float(w) for w in words[1:] if _is_number(w)), math.nan)
    return figures


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def test_ratio_lines_are_read_and_anything_else_ignored() -> None:
    out = ("ratio to the limit    0.70  (target >= 0.8)\nratios against the first row\n"
           "ratio camera step / inference alone   4.23\n  ratio of x  -\nframes/s 10\n")
    figures = ratio_figures(out)
    assert list(figures) == ["ratio to the limit    0.70  (target >= 0.8)",
                             "ratio camera step / inference alone   4.23", "ratio of x  -"]
    assert list(figures.values())[:2] == [0.70, 4.23]
    assert math.isnan(figures["ratio of x  -"])  # a ratio line without a figure fails the smoke test


def test_the_bench_folder_is_listed() -> None:
    assert BENCHES, f"no executable benchmark found in {BENCH}"


@pytest.mark.parametrize("name", BENCHES)
def test_a_bench_runs_as_a_command(name: str) -> None:
    """The docs run them as `bench/<name>`; without its interpreter line the shell would read the
    Python as a shell script (the smoke runs below start them with the interpreter, so they miss it)."""
    assert (BENCH / name).read_text().startswith("#!/usr/bin/env python\n")


@pytest.mark.parametrize("name", BENCHES)
def test_bench_smoke_run_prints_finite_positive_ratios(name: str) -> None:
    result = subprocess.run([sys.executable, str(BENCH / name), "--smoke"], cwd=ROOT, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, f"bench/{name} --smoke failed:\n{result.stderr[-3000:]}"
    figures = ratio_figures(result.stdout)
    assert figures, f"bench/{name} --smoke printed no `ratio <what> <figure>` line:\n{result.stdout}"
    for line, figure in figures.items():
        assert math.isfinite(figure) and figure > 0, f"bench/{name}: {line!r} is not a finite positive figure"
