"""The acquire stage under faults: bad counts, smaller plans, a kill mid-run, a full disk.

Finished bags are never lost: a refused parameter touches nothing, a smaller plan keeps what it does
not use, a killed run resumes from the manifest written as worlds finish, a full disk stops with one line.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from pipeline.acquire import acquire
from pipeline.bags.names import PARTIAL_SUFFIX
from pipeline.runtime.config import PROJECT_ROOT, compose
from pipeline.runtime.errors import ConfigError

pytestmark = pytest.mark.faults  # the fault and bad-input suite (docs/reliability.md)

# Eight one-bag worlds of short runs: a couple of seconds, long enough to be killed midway.
EIGHT = ["profile=tiny", "acquire.bags=8", "acquire.bags_per_world=1", "acquire.heldout.bags=0",
         "acquire.patrol.loops=0", "acquire.validation_family.bags=0",
         "acquire.recording_distance=1.0"]


def _files(directory: Path) -> dict[str, str]:
    """sha256 of every file under `directory` (bags and manifest), by relative path."""
    return {str(path.relative_to(directory)): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(directory.rglob("*")) if path.is_file()}


def _mcaps(directory: Path) -> dict[str, str]:
    return {name: digest for name, digest in _files(directory).items() if name.endswith(".mcap")}


def _manifest(directory: Path) -> dict:
    return json.loads((directory / "manifest.json").read_text())


def _partials(directory: Path) -> list[str]:
    return [path.name for path in directory.iterdir() if path.name.endswith(PARTIAL_SUFFIX)]


def _command(cwd: Path, overrides: list[str]) -> subprocess.Popen[str]:
    """`python -m pipeline.acquire` in `cwd`, whose data/bags is the bags folder."""
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    return subprocess.Popen([sys.executable, "-m", "pipeline.acquire", *overrides], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _message_lines(stderr: str) -> list[str]:
    """stderr without the progress bar's lines (its rate reads "bag/s", or "s/bag" below one bag a second)."""
    lines = [line.strip() for line in stderr.replace("\r", "\n").splitlines()]
    return [line for line in lines if line and not any(unit in line for unit in ("bag/s", "s/bag", "?bag"))]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An uninterrupted one-worker run of EIGHT: the bags every other run must match byte for byte."""
    root = tmp_path_factory.mktemp("reference")
    acquire(compose([*EIGHT, "acquire.workers=1"]), root / "bags", root / "report")
    return root / "bags"


@pytest.fixture
def earlier_run(reference: Path, tmp_path: Path) -> Path:
    """A working folder whose data/bags holds the reference run's bags."""
    shutil.copytree(reference, tmp_path / "data" / "bags")
    return tmp_path


@pytest.mark.parametrize("override, key", [
    ("acquire.bags=-3", "acquire.bags"),
    ("acquire.heldout.bags=-1", "acquire.heldout.bags"),
    ("+acquire.mixed.sparse={bags:-2}", "acquire.mixed.sparse.bags"),
    ("acquire.patrol.loops=-1", "acquire.patrol.loops"),
    ("acquire.bags_per_world=0", "acquire.bags_per_world"),
    ("acquire.workers=-1", "acquire.workers"),
    ("acquire.bags=2.5", "acquire.bags"),
])
def test_a_bad_count_is_refused_before_any_bag_is_touched(earlier_run: Path, override: str, key: str) -> None:
    bags = earlier_run / "data" / "bags"
    before = _files(bags)
    with pytest.raises(ConfigError, match=rf"^{key} = "):
        acquire(compose([*EIGHT, override]), bags, earlier_run / "report")
    assert _files(bags) == before


def test_the_command_refuses_a_negative_count_in_one_line(earlier_run: Path) -> None:
    bags = earlier_run / "data" / "bags"
    before = _files(bags)
    process = _command(earlier_run, ["profile=tiny", "acquire.bags=-3"])
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 1
    [line] = stderr.strip().splitlines()
    assert line.startswith("acquire: error:") and "acquire.bags" in line and "-3" in line
    assert _files(bags) == before


def test_a_smaller_plan_keeps_the_other_bags_and_the_plan_grown_back_reuses_them(
        reference: Path, earlier_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bags, report = earlier_run / "data" / "bags", earlier_run / "report"
    before = _mcaps(bags)
    smaller = acquire(compose([*EIGHT, "acquire.bags=3", "acquire.workers=1"]), bags, report)
    assert smaller["bags"] == smaller["bags_reused"] == 3 and smaller["bags_not_in_plan"] == 5
    assert f"acquire: 5 bags in {bags} are not in this plan" in capsys.readouterr().out
    assert _mcaps(bags) == before  # every bag still there, byte for byte
    manifest = _manifest(bags)
    assert manifest["bags"] == _manifest(reference)["bags"][:3] and manifest["planned"] == 3
    grown = acquire(compose([*EIGHT, "acquire.workers=1"]), bags, report)
    assert grown["bags_reused"] == 8 and grown["bags_recorded"] == 0 and grown["bags_not_in_plan"] == 0
    assert _mcaps(bags) == before
    assert len(_manifest(bags)["bags"]) == _manifest(bags)["planned"] == 8


def test_a_run_killed_midway_resumes_with_the_bags_it_finished(reference: Path, tmp_path: Path) -> None:
    bags = tmp_path / "data" / "bags"
    process = _command(tmp_path, [*EIGHT, "acquire.workers=2"])
    finished: list[str] = []
    while process.poll() is None and not finished:
        time.sleep(0.02)
        if (bags / "manifest.json").exists():  # written atomically: always whole
            finished = [entry["name"] for entry in _manifest(bags)["bags"]]
    process.send_signal(signal.SIGKILL)
    process.communicate(timeout=60)
    assert process.returncode == -signal.SIGKILL, "the run finished before it could be killed"
    assert 0 < len(finished) < 8, "the kill came before the first or after the last world"
    stamps = {name: (bags / name).stat().st_mtime_ns for name in finished}

    resumed = acquire(compose([*EIGHT, "acquire.workers=2"]), bags, tmp_path / "report")
    assert resumed["bags_reused"] >= len(finished)
    assert {name: (bags / name).stat().st_mtime_ns for name in finished} == stamps  # not written again
    assert _partials(bags) == []
    assert _mcaps(bags) == _mcaps(reference)
    assert _manifest(bags) == _manifest(reference)  # plan order, whatever the order worlds finished in


def test_a_full_disk_stops_with_one_line_and_keeps_the_finished_bags(
        reference: Path, tmp_path: Path, small_disk: Callable[[int], Path]) -> None:
    bag_size = sum((reference / name).stat().st_size for name in _mcaps(reference)) / 8
    disk = small_disk(int(2.5 * bag_size / 1024))  # two bags fit, the third does not
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "bags").symlink_to(disk)
    process = _command(tmp_path, [*EIGHT, "acquire.workers=2"])
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 1
    assert "Traceback" not in stderr
    [line] = _message_lines(stderr)
    assert line.startswith("acquire: error: data/bags/dense-w00") and "No space left on device" in line
    assert _partials(disk) == []
    on_disk = _mcaps(disk)
    assert on_disk.items() <= _mcaps(reference).items()  # every finished bag whole
    finished = {entry["name"] for entry in _manifest(disk)["bags"]}
    assert finished, "no bag fitted on the small disk"
    assert finished <= {name.split("/")[0] for name in on_disk}
