"""Two drive runs compared loop by loop (`python -m pipeline.compare_loops`): the split of the loops only one
run closed, McNemar's exact p against an independent binomial test, loops of other seeds left out, and bad
input as one line naming the file and the field."""

from __future__ import annotations

import csv
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from scipy.stats import binomtest

from pipeline.compare_loops import compare
from pipeline.driving.paired import ALL, EPISODE_COLUMNS, mcnemar_exact, pair, paired_rows, read_episodes
from pipeline.runtime.errors import NoUsableInputError, SchemaError

Row = tuple[str, str, int, int, str, bool]  # set, family, loop, seed, arm, success


def write_run(folder: Path, rows: list[Row]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / "episodes.csv").open("w", newline="", encoding="utf-8") as stream:
        writer = csv.writer(stream)
        writer.writerow(EPISODE_COLUMNS)
        for loops, family, loop, seed, arm, success in rows:
            writer.writerow([loops, family, loop, seed, arm, str(success).lower(),
                             "" if success else "timeout", 12.5, 3])
    return folder


@pytest.mark.parametrize(("only_a", "only_b"), [(0, 0), (1, 0), (10, 0), (7, 3), (3, 7), (12, 5), (40, 40)])
def test_mcnemar_exact_is_the_two_sided_binomial_test_on_the_disagreeing_loops(only_a: int,
                                                                              only_b: int) -> None:
    expected = 1.0 if only_a + only_b == 0 else binomtest(only_a, only_a + only_b, 0.5).pvalue
    assert mcnemar_exact(only_a, only_b) == pytest.approx(expected, rel=1e-12)


def test_the_loops_only_one_run_closed_are_counted_per_family_and_over_the_set(tmp_path: Path) -> None:
    cam = "camera"
    a = write_run(tmp_path / "a", [("val", "dense", 0, 10, cam, True), ("val", "dense", 1, 11, cam, True),
                                   ("val", "novel", 0, 20, cam, False), ("val", "novel", 1, 21, cam, True),
                                   ("val", "novel", 2, 22, cam, True)])
    b = write_run(tmp_path / "b", [("val", "novel", 2, 22, cam, False), ("val", "dense", 1, 11, cam, False),
                                   ("val", "dense", 0, 10, cam, True), ("val", "novel", 0, 20, cam, True),
                                   ("val", "novel", 1, 99, cam, True),     # another seed: not the same loop
                                   ("test", "dense", 0, 30, cam, True)])  # A did not drive it
    runs = read_episodes(a), read_episodes(b)
    keys, differing = pair(*runs)
    assert differing == [("val", "novel", 1, "camera")]
    rows = {(row.set, row.arm, row.family): row for row in paired_rows(*runs, keys)}
    assert list(rows) == [("val", "camera", "dense"), ("val", "camera", "novel"), ("val", "camera", ALL)]
    dense, novel, every = rows.values()
    assert (dense.loops, dense.successes_a, dense.successes_b, dense.only_a, dense.only_b) == (2, 2, 1, 1, 0)
    assert (novel.loops, novel.successes_a, novel.successes_b, novel.only_a, novel.only_b) == (2, 1, 1, 1, 1)
    assert (every.loops, every.only_a, every.only_b) == (4, 2, 1)
    assert every.p_value == pytest.approx(1.0)
    table = compare(a, b)
    assert table.startswith("1 loops driven by both with other scenario seeds")
    assert "| val | camera | all | 4 | 3 | 2 | 2 | 1 | 1 |" in table


def test_runs_without_a_loop_in_common_are_refused(tmp_path: Path) -> None:
    a = write_run(tmp_path / "a", [("val", "dense", 0, 10, "camera", True)])
    b = write_run(tmp_path / "b", [("val", "dense", 0, 11, "camera", True)])
    with pytest.raises(NoUsableInputError, match="no loop in common"):
        compare(a, b)


@pytest.mark.parametrize(("edit", "field"), [
    (lambda text: text.replace("true", "yes", 1), "success"),
    (lambda text: text.replace(",10,", ",ten,", 1), "loop/seed"),
    (lambda text: text.replace("waypoints_reached", "reached"), "waypoints_reached"),
    (lambda text: text + text.splitlines()[1] + "\n", "loop"),
])
def test_a_damaged_episodes_file_is_named_with_its_field(tmp_path: Path, edit: Callable[[str], str],
                                                         field: str) -> None:
    folder = write_run(tmp_path / "a", [("val", "dense", 0, 10, "camera", True)])
    path = folder / "episodes.csv"
    path.write_text(edit(path.read_text()))
    with pytest.raises(SchemaError) as error:
        read_episodes(folder)
    assert error.value.field == field and error.value.path == path


def test_the_command_prints_one_line_for_a_folder_without_episodes(tmp_path: Path) -> None:
    good = write_run(tmp_path / "a", [("val", "dense", 0, 10, "camera", True)])
    command = [sys.executable, "-m", "pipeline.compare_loops", str(good)]
    result = subprocess.run([*command, str(tmp_path / "old")], capture_output=True, text=True, check=False)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.strip().splitlines() == [
        f"compare_loops: error: {tmp_path / 'old' / 'episodes.csv'}: missing: not a drive stage's folder, "
        f"or a run older than episodes.csv (run the drive stage again)"]
    ok = subprocess.run([*command, str(good)], capture_output=True, text=True, check=True)
    assert "| val | camera | dense | 1 | 1 | 1 | 0 | 0 | 1 |" in ok.stdout
