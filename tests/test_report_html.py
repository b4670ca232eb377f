"""The HTML report (reports/report.html): the same sections in the same order as report.md, nothing
fetched from elsewhere, and, in a real headless Chromium (Debian's `chromium`, when installed), a page
that loads without a console error and shows every figure.

The browser is driven over the Chrome DevTools protocol on a pipe (`--remote-debugging-pipe`: JSON
messages ended by NUL on file descriptors 3 and 4), which reports console calls, uncaught exceptions
and failed loads (Log.entryAdded) as they happen.
"""

from __future__ import annotations

import json
import os
import re
import select
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from omegaconf import DictConfig

from pipeline import report
from pipeline.reporting.document import Document, Figure, Section
from pipeline.reporting.html import render_html
from pipeline.reporting.inputs import RunOutputs
from pipeline.reporting.summary import Baseline
from pipeline.runtime import config

CHROMIUM = Path("/usr/bin/chromium")
needs_chromium = pytest.mark.skipif(
    not CHROMIUM.exists(), reason="no /usr/bin/chromium (`apt-get install chromium`; .ci/run installs it)"
)
ReportOutputs = Callable[..., Path]  # the conftest fixture `report_outputs`
FIGURES = 6  # the fixture's figures: preview, loss, generalization, AUC heatmap, ROC, predictions
_IMAGES = "JSON.stringify(Array.from(document.images, i => [i.alt, i.complete, i.naturalWidth]))"


@pytest.fixture(scope="module")
def cfg() -> DictConfig:
    return config.compose()


def _write(cfg: DictConfig, reports: Path) -> tuple[str, str]:
    document = report.build_report(cfg, RunOutputs(reports), Baseline(missing="none in this test"))
    report.write_document(document, reports / "report.md", reports / "report.tex", reports / "report.html")
    return (reports / "report.md").read_text(), (reports / "report.html").read_text()


@dataclass
class PageLoad:
    errors: list[str]  # console errors, uncaught exceptions, failed loads
    images: list[tuple[str, bool, int]]  # alt, complete, naturalWidth of every <img>


class DevTools:
    """One headless Chromium, driven over its DevTools pipe."""

    def __init__(self, profile: Path) -> None:
        to_browser, self._to_browser = os.pipe()
        self._from_browser, from_browser = os.pipe()
        args = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                f"--user-data-dir={profile}", "--remote-debugging-pipe", "about:blank"]
        # The protocol wants the pipe on descriptors 3 and 4 exactly: bash moves them there.
        self._process = subprocess.Popen(
            ["bash", "-c", f'exec "$0" "$@" 3<&{to_browser} 4>&{from_browser}', str(CHROMIUM), *args],
            pass_fds=(to_browser, from_browser), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buffer = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def call(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> Any:
        self._next_id += 1
        message: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        ident = self._next_id
        answer = self.wait(lambda m: m.get("id") == ident)
        assert "error" not in answer, f"{method}: {answer['error']}"
        return answer["result"]

    def wait(self, wanted: Callable[[dict[str, Any]], bool], timeout_s: float = 30.0) -> dict[str, Any]:
        """The first message `wanted` accepts; the others are kept in `events`."""
        deadline = time.monotonic() + timeout_s
        while True:
            while b"\0" in self._buffer:
                raw, self._buffer = self._buffer.split(b"\0", 1)
                message = json.loads(raw)
                if wanted(message):
                    return message
                self.events.append(message)
            ready, _, _ = select.select([self._from_browser], [], [], max(0.0, deadline - time.monotonic()))
            assert ready, "Chromium did not answer within the timeout"
            chunk = os.read(self._from_browser, 1 << 16)
            assert chunk, "Chromium closed its DevTools pipe"
            self._buffer += chunk

    def close(self) -> None:
        try:
            self.call("Browser.close")
            self._process.wait(timeout=10)
        finally:
            if self._process.poll() is None:
                self._process.kill()
                self._process.wait()
            os.close(self._to_browser)
            os.close(self._from_browser)


def open_page(page: Path, profile: Path) -> PageLoad:
    """Load `page` in a fresh browser, wait for its load event, read its images and every error."""
    browser = DevTools(profile)
    try:
        target = browser.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = browser.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            browser.call(f"{domain}.enable", session=session)
        browser.call("Page.navigate", {"url": page.resolve().as_uri()}, session=session)
        browser.wait(lambda m: m.get("method") == "Page.loadEventFired")
        result = browser.call("Runtime.evaluate", {"expression": _IMAGES, "returnByValue": True},
                              session=session)
        images = [(alt, complete, width) for alt, complete, width in json.loads(result["result"]["value"])]
    finally:
        browser.close()
    return PageLoad(_errors(browser.events), images)


def _errors(events: list[dict[str, Any]]) -> list[str]:
    errors = []
    for event in events:
        method, params = event.get("method"), event.get("params", {})
        if method == "Runtime.consoleAPICalled" and params.get("type") in ("error", "assert"):
            errors.append("console: " + " ".join(str(arg.get("value")) for arg in params.get("args", [])))
        elif method == "Runtime.exceptionThrown":
            errors.append("exception: " + params.get("exceptionDetails", {}).get("text", ""))
        elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
            entry = params["entry"]
            errors.append(f"{entry.get('source')}: {entry.get('text')} {entry.get('url', '')}")
    return errors


def test_html_has_the_markdowns_sections_in_order_and_fetches_nothing(
    cfg: DictConfig, report_outputs: ReportOutputs
) -> None:
    reports = report_outputs()
    md, html = _write(cfg, reports)
    headings = [re.sub(r"\\(.)", r"\1", line.lstrip("#").strip()) for line in md.splitlines()
                if line.startswith("## ") or line.startswith("### ")]
    html_headings = re.findall(r"<h[23]>([^<]*)</h[23]>", html)
    assert html_headings == headings and headings[0] == "Summary" and headings[-1] != "Summary"
    assert "<script" not in html and "http://" not in html and "https://" not in html
    sources = re.findall(r'<img src="([^"]+)"', html)
    assert len(sources) == FIGURES and all(src.startswith("data:image/png;base64,") for src in sources)
    videos = re.findall(r'<video src="([^"]+)" controls', html)
    assert videos == ["drive/drive.mp4", "drive/bag_predictions.mp4"]
    assert all((reports / video).is_file() for video in videos)  # played from beside the page
    assert "<td>0.87 [0.84, 0.9]</td>" in html  # the same cells as the Markdown, HTML-escaped
    assert 'class="new-page"' in html  # the details and the appendix print from new pages


def test_figure_that_cannot_be_read_is_said_not_inlined(tmp_path: Path) -> None:
    document = Document("t", [Section("s", [Figure("train/loss.png", "Loss <per> epoch")])])
    html = render_html(document, tmp_path)
    assert "<img" not in html and "Loss &lt;per&gt; epoch: train/loss.png could not be read" in html


@needs_chromium
def test_html_report_loads_in_chromium_without_error_and_shows_every_figure(
    cfg: DictConfig, report_outputs: ReportOutputs, tmp_path: Path
) -> None:
    reports = report_outputs()
    _write(cfg, reports)
    page = open_page(reports / "report.html", tmp_path / "profile")
    assert page.errors == []
    assert len(page.images) == FIGURES
    assert all(complete and width > 0 for _, complete, width in page.images), page.images


@needs_chromium
def test_the_browser_check_sees_a_broken_figure_and_a_missing_video(
    cfg: DictConfig, report_outputs: ReportOutputs, tmp_path: Path
) -> None:
    reports = report_outputs()
    (reports / "train" / "loss.png").write_bytes(b"not a png")
    _write(cfg, reports)
    (reports / "drive" / "drive.mp4").unlink()
    page = open_page(reports / "report.html", tmp_path / "profile")
    assert [alt for alt, _, width in page.images if width == 0] == ["Training and validation loss"]
    assert any("drive/drive.mp4" in error for error in page.errors), page.errors

