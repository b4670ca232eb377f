"""The stages' entry point: expected failures as one line and exit 1, bugs as a traceback that says so."""

from __future__ import annotations

import errno
import multiprocessing
import sys
from pathlib import Path

import pytest
from omegaconf import DictConfig

from pipeline.runtime.cli import run_stage
from pipeline.runtime.errors import InputFileError, MissingTopicError

pytestmark = pytest.mark.faults  # the fault and bad-input suite (docs/reliability.md)

Capture = pytest.CaptureFixture[str]


def run(stage_fn: object, monkeypatch: pytest.MonkeyPatch, capsys: Capture) -> tuple[int, str]:
    monkeypatch.setattr(sys, "argv", ["stage", "profile=tiny"])
    with pytest.raises(SystemExit) as exited:
        run_stage("demo", stage_fn)  # type: ignore[arg-type]
    return int(exited.value.code), capsys.readouterr().err


def test_disk_full_is_one_line_naming_the_file(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    target = tmp_path / "bag.mcap"

    def full(cfg: DictConfig) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(target))

    code, err = run(full, monkeypatch, capsys)
    assert code == 1
    assert err.strip() == f"demo: error: {target}: No space left on device"


def test_failed_rename_names_both_files(monkeypatch: pytest.MonkeyPatch, capsys: Capture) -> None:
    def denied(cfg: DictConfig) -> None:
        raise PermissionError(errno.EACCES, "Permission denied", "/a/.tmp", None, "/a/final")

    code, err = run(denied, monkeypatch, capsys)
    assert code == 1 and err.strip() == "demo: error: /a/.tmp -> /a/final: Permission denied"


def test_bad_input_is_one_line(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    def bad(cfg: DictConfig) -> None:
        raise InputFileError("data/x.h5", "missing attribute", field="distances")

    code, err = run(bad, monkeypatch, capsys)
    assert code == 1 and err.strip() == "demo: error: data/x.h5 [distances]: missing attribute"


def test_a_bug_keeps_its_traceback_and_says_it_is_one(monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    def buggy(cfg: DictConfig) -> None:
        raise KeyError("oops")

    code, err = run(buggy, monkeypatch, capsys)
    assert code == 2
    assert "Traceback" in err and "KeyError: 'oops'" in err
    assert err.strip().splitlines()[-1].startswith("demo: internal error: this is a bug")


def test_errors_raised_in_a_worker_process_reach_the_parent_whole() -> None:
    """A pool pickles a worker's exception to the parent; errors whose __init__ takes other arguments than
    their message must survive that, or the pool's result thread fails and the stage hangs."""
    with multiprocessing.get_context("fork").Pool(1) as pool, pytest.raises(MissingTopicError) as raised:
        pool.apply_async(_raise_missing_topic).get(timeout=30)  # without the fix: unpickling fails, it hangs
    assert raised.value.topic == "/scan" and raised.value.path == Path("run.bag")
    assert str(raised.value) == "run.bag [/scan]: topic '/scan' not found; topics in the bag: /odom"


def _raise_missing_topic() -> None:
    raise MissingTopicError("run.bag", "/scan", ["/odom"])
