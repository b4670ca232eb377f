"""The one CSV writer: the bytes the stages' tables have always had, and no half file on failure."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.runtime.csvfile import LF, write_csv


def test_rows_are_written_as_the_csv_module_writes_them(tmp_path: Path) -> None:
    path = tmp_path / "reports" / "table.csv"
    write_csv(path, ["arm", "rate"], [["camera", 0.5], ["a, b", 1]])
    assert path.read_bytes() == b'arm,rate\r\ncamera,0.5\r\n"a, b",1\r\n'
    write_csv(path, ["d"], [["0.2000"]], line_end=LF)
    assert path.read_bytes() == b"d\n0.2000\n"


def test_a_failing_row_leaves_the_previous_file_and_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "table.csv"
    write_csv(path, ["x"], [[1]])

    def rows() -> object:
        yield [2]
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        write_csv(path, ["x"], rows())
    assert path.read_bytes() == b"x\r\n1\r\n" and sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]
