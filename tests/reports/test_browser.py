"""Every HTML page the project writes, opened in a real browser (headless Chromium).

For each page in ``PAGES``: the page makes no network request (every request the page's
target makes, seen through the DevTools protocol's Network events, is the page itself or a
``data:`` URI; networking is also pointed at a closed proxy), every figure decodes and is
drawn at a nonzero size (``img.decode()``, ``naturalWidth`` and ``clientWidth`` in the page,
with every ``<details>`` opened), the tables are there, and a screenshot of the page as it
opens is kept: under the test's ``tmp_path``, and copied to ``$FMS_BENCH_ARTEFACTS/browser/``
when that variable names a folder.

The browser is Debian's ``chromium`` (``.ci/run`` installs it when missing), driven over
``--remote-debugging-pipe``: newline-free JSON messages separated by NUL bytes on file
descriptors 3 (to the browser) and 4 (from it), so no client library is needed. Without a
browser the tests fail with a message saying how to get one: CI must run them.

To add a page the project writes, add a function that writes it to ``PAGES``.
"""

from __future__ import annotations

import base64
import contextlib
import fcntl
import io
import json
import os
import select
import shutil
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.image
import pytest

from fms.scenario import load_scenario, replace_in
from fms_bench.runner import RunSpec, execute
from fms_bench.workspace import to_json, write_atomic
from reports import build_report

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT_S = 60.0
"""Longest wait for one answer from the browser (the machine may be busy)."""


# --- the pages ----------------------------------------------------------------------------


def _report(folder: Path) -> Path:
    """A report of a small sweep: two rules x two seeds, smoothed learning curves (12
    windows per run) with the raw ones folded away, and a failed run."""
    scenario = replace_in(load_scenario("paper-slow"), **{"metrics.window_s": 150.0})
    for dispatcher in ("fcfs", "nsf"):
        for seed in (1, 2):
            spec = RunSpec(scenario=scenario, dispatcher=dispatcher, seed=seed, horizon_s=1800)
            assert execute(spec, folder)["status"] == "ok"
    write_atomic(
        folder / "paper-slow" / "boom-v0" / "seed-1" / "error.json",
        to_json({"scenario": "paper-slow", "dispatcher": "boom-v0", "seed": 1, "message": "x"}),
    )
    return build_report([folder], out=folder)


def _taxi_report(folder: Path) -> Path:
    """A report of taxi runs: the testbed's own measures, tables and curves."""
    import testbeds

    scenario = testbeds.load_scenario("taxi-rate20")
    for dispatcher in ("nearest-passenger", "selfish-hrl"):
        for seed in (1, 2):
            spec = RunSpec(scenario=scenario, dispatcher=dispatcher, seed=seed, horizon_s=15_000)
            assert execute(spec, folder)["status"] == "ok"
    return build_report([folder], out=folder)


def _trash_report(folder: Path) -> Path:
    """A report of trash runs: measures, the steps-per-episode curve, the policy figure."""
    import testbeds

    scenario = testbeds.load_scenario("trash")
    for dispatcher in ("coop-hrl", "nearest-can"):
        for seed in (1, 2):
            spec = RunSpec(scenario=scenario, dispatcher=dispatcher, seed=seed, horizon_s=8000)
            assert execute(spec, folder)["status"] == "ok"
    return build_report([folder], out=folder)


def _example_report(folder: Path) -> Path:
    """The example report committed under docs/, as a reader of the repository opens it."""
    return ROOT / "docs" / "example-report" / "report.html"


def _reproduction(folder: Path) -> Path:
    """A quick reproduction of three experiments: counts, and runs on the plant and on the
    taxi, each with its figures."""
    from fms_bench.cli import main

    out = folder / "reproduction"
    args = ["reproduce", "--only", "counts-agv", "--only", "fig13-taxi-four"]
    args += ["--only", "rules-no-room-check", "--quick", "--seeds", "2", "--workers", "1"]
    assert main([*args, "--quiet", "--out", str(out)]) == 0
    return out / "reproduction.html"


def _committed_reproduction(folder: Path) -> Path:
    """The full reproduction committed under docs/reproduction/."""
    return ROOT / "docs" / "reproduction" / "reproduction.html"


def _trash_example_report(folder: Path) -> Path:
    """The trash task's example report committed under docs/ (its 10-seed experiment)."""
    return ROOT / "docs" / "trash-report" / "report.html"


PAGES: dict[str, Callable[[Path], Path]] = {
    "report": _report,
    "taxi-report": _taxi_report,
    "trash-report": _trash_report,
    "example-report": _example_report,
    "reproduction": _reproduction,
    "committed-reproduction": _committed_reproduction,
    "trash-example-report": _trash_example_report,
}
"""Every kind of HTML page the project writes: name -> a function that writes one into the
given folder and returns its path."""


# --- a DevTools-protocol client over a pipe -----------------------------------------------


def _chromium() -> str:
    named = os.environ.get("FMS_BENCH_CHROMIUM")
    found = named or next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser")) if p), None
    )
    if not found:
        pytest.fail(
            "no chromium found: the browser test needs Debian's chromium "
            "(apt-get install chromium; .ci/run installs it when missing), or "
            "FMS_BENCH_CHROMIUM set to a Chromium or Chrome binary",
            pytrace=False,
        )
    return found


class Browser:
    """Headless Chromium driven through the DevTools protocol on fds 3 and 4."""

    def __init__(self, executable: str, profile: Path) -> None:
        to_browser, self._write = os.pipe()
        self._read, from_browser = os.pipe()

        def wire_pipes() -> None:  # in the child: its fds 3 and 4 are the protocol's pipes
            high_in = fcntl.fcntl(to_browser, fcntl.F_DUPFD, 10)
            high_out = fcntl.fcntl(from_browser, fcntl.F_DUPFD, 10)
            os.dup2(high_in, 3)
            os.dup2(high_out, 4)

        self._process = subprocess.Popen(
            [
                executable,
                "--headless",
                "--remote-debugging-pipe",
                f"--user-data-dir={profile}",
                "--no-sandbox",  # CI runs as root, where Chromium's sandbox cannot start
                "--disable-gpu",
                "--no-first-run",
                "--no-default-browser-check",
                "--disable-extensions",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--hide-scrollbars",
                # Anything that does try the network meets a closed port and no DNS.
                "--proxy-server=127.0.0.1:9",
                "--host-resolver-rules=MAP * ~NOTFOUND",
                "about:blank",
            ],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            pass_fds=(3, 4),
            preexec_fn=wire_pipes,
        )
        os.close(to_browser)
        os.close(from_browser)
        self._buffer = b""
        self._next_id = 0
        self.events: list[tuple[str, dict[str, Any], str | None]] = []

    def _message(self, deadline: float) -> dict[str, Any]:
        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self._read], [], [], max(0.0, left))
            if not ready:
                raise TimeoutError("no answer from chromium")
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium exited (code {self._process.poll()})")
            self._buffer += chunk
        raw, self._buffer = self._buffer.split(b"\0", 1)
        message: dict[str, Any] = json.loads(raw)
        return message

    def call(self, method: str, session: str | None = None, **params: Any) -> dict[str, Any]:
        """Send one command and return its result; events meanwhile go to ``events``."""
        self._next_id += 1
        command: dict[str, Any] = {"id": self._next_id, "method": method, "params": params}
        if session is not None:
            command["sessionId"] = session
        os.write(self._write, json.dumps(command).encode() + b"\0")
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            message = self._message(deadline)
            if message.get("id") == self._next_id:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                result: dict[str, Any] = message.get("result", {})
                return result
            if "method" in message:
                self.events.append((message["method"], message["params"], message.get("sessionId")))

    def wait_for(self, method: str, session: str) -> dict[str, Any]:
        """The first event ``method`` of ``session`` (already seen or still to come)."""
        deadline = time.monotonic() + TIMEOUT_S
        seen = 0
        while True:
            for name, params, where in self.events[seen:]:
                if name == method and where == session:
                    return params
            seen = len(self.events)
            message = self._message(deadline)
            if "method" in message:
                self.events.append((message["method"], message["params"], message.get("sessionId")))

    def close(self) -> None:
        with contextlib.suppress(RuntimeError, TimeoutError, OSError):
            self.call("Browser.close")
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        os.close(self._read)
        os.close(self._write)


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Any:
    chromium = _chromium()
    opened = Browser(chromium, tmp_path_factory.mktemp("chromium-profile"))
    try:
        opened.call("Browser.getVersion")
    except (RuntimeError, TimeoutError) as error:
        opened.close()
        pytest.fail(f"{chromium} did not start: {error}", pytrace=False)
    yield opened
    opened.close()


# What the page holds, measured in the page, every folded <details> opened first.
_MEASURE = """
(async () => {
  document.querySelectorAll('details').forEach(d => { d.open = true; });
  const images = [...document.images];
  const decoded = await Promise.all(images.map(i => i.decode().then(() => true, () => false)));
  return JSON.stringify({
    title: document.title,
    images: images.map((i, k) => ({
      alt: i.alt, decoded: decoded[k], naturalWidth: i.naturalWidth,
      clientWidth: i.clientWidth, clientHeight: i.clientHeight,
      scheme: i.currentSrc.split(':', 1)[0],
    })),
    tables: [...document.querySelectorAll('table')].map(t => ({
      rows: t.rows.length, clientWidth: t.clientWidth,
    })),
    details: document.querySelectorAll('details').length,
  });
})()
"""


def open_page(browser: Browser, page: Path, screenshot: Path) -> dict[str, Any]:
    """Load ``page`` in a fresh tab; return what ``_MEASURE`` found and every URL the tab
    requested, after saving a full-page screenshot of the page as it opens."""
    target = browser.call("Target.createTarget", url="about:blank")["targetId"]
    session = browser.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
    try:
        browser.call("Network.enable", session)
        browser.call("Page.enable", session)
        browser.call(
            "Emulation.setDeviceMetricsOverride",
            session,
            width=1280,
            height=900,
            deviceScaleFactor=1,
            mobile=False,
        )
        start = len(browser.events)
        url = page.resolve().as_uri()
        browser.call("Page.navigate", session, url=url)
        browser.wait_for("Page.loadEventFired", session)
        size = browser.call("Page.getLayoutMetrics", session)["cssContentSize"]
        shot = browser.call(
            "Page.captureScreenshot",
            session,
            format="png",
            captureBeyondViewport=True,
            clip={"x": 0, "y": 0, "width": size["width"], "height": size["height"], "scale": 1},
        )
        screenshot.write_bytes(base64.b64decode(shot["data"]))
        found = browser.call(
            "Runtime.evaluate", session, expression=_MEASURE, awaitPromise=True, returnByValue=True
        )
        measured: dict[str, Any] = json.loads(found["result"]["value"])
        measured["requests"] = [
            params["request"]["url"]
            for name, params, where in browser.events[start:]
            if name == "Network.requestWillBeSent" and where == session
        ]
        measured["url"] = url
        return measured
    finally:
        browser.call("Target.closeTarget", targetId=target)


def _keep(screenshot: Path, name: str) -> None:
    folder = os.environ.get("FMS_BENCH_ARTEFACTS")
    if folder:
        kept = Path(folder) / "browser"
        kept.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(screenshot, kept / f"{name}.png")


def _outside(measured: dict[str, Any]) -> list[str]:
    return [u for u in measured["requests"] if u != measured["url"] and not u.startswith("data:")]


# --- the tests ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each page of ``PAGES``, written once for the module."""
    return {name: write(tmp_path_factory.mktemp(name)) for name, write in PAGES.items()}


@pytest.mark.parametrize("name", sorted(PAGES))
def test_the_page_opens_offline_with_every_figure_and_table(
    name: str, browser: Browser, written: dict[str, Path], tmp_path: Path
) -> None:
    page = written[name]
    screenshot = tmp_path / f"{name}.png"
    measured = open_page(browser, page, screenshot)
    _keep(screenshot, name)

    assert measured["requests"] and measured["requests"][0] == measured["url"]
    assert _outside(measured) == []
    source = page.read_text(encoding="utf-8")
    images = measured["images"]
    assert len(images) == source.count("<img ") > 0
    for image in images:
        assert image["scheme"] == "data", image["alt"]
        assert image["decoded"] and image["naturalWidth"] > 0, f"{image['alt']} does not decode"
        assert image["clientWidth"] > 0 and image["clientHeight"] > 0, f"{image['alt']} not drawn"
    tables = measured["tables"]
    assert len(tables) == source.count("<table>") > 0
    for table in tables:
        assert table["rows"] >= 2 and table["clientWidth"] > 0
    title = "fms-bench reproduction of the paper" if "reproduction" in name else "fms-bench report"
    assert measured["title"] == title
    # The screenshot shows the page: a tall picture, not one colour.
    pixels = matplotlib.image.imread(io.BytesIO(screenshot.read_bytes()), format="png")
    assert pixels.shape[0] > 900 and pixels.shape[1] == 1280
    assert float(pixels.std()) > 0.05


def test_the_report_page_folds_the_raw_learning_curves(
    browser: Browser, written: dict[str, Path], tmp_path: Path
) -> None:
    measured = open_page(browser, written["report"], tmp_path / "report.png")
    alts = [image["alt"] for image in measured["images"]]
    assert alts == [
        "paper-slow-learning-curves",
        "paper-slow-learning-curves-raw",
        "paper-slow-welch",
        "paper-slow-plant",
    ]
    assert measured["details"] == 1


def test_the_checks_see_requests_and_broken_figures(browser: Browser, tmp_path: Path) -> None:
    # A page that breaks each rule: an image from the network, a stylesheet from the
    # network, a file beside it, and an image whose data is not a picture.
    page = tmp_path / "bad.html"
    page.write_text(
        "<!DOCTYPE html><html><head><title>bad</title>"
        '<link rel="stylesheet" href="https://example.invalid/style.css"></head><body>'
        '<img alt="remote" src="http://example.invalid/figure.png">'
        '<img alt="beside" src="figure.png">'
        '<img alt="broken" src="data:image/png;base64,bm90IGEgcGljdHVyZQ==">'
        "</body></html>",
        encoding="utf-8",
    )
    measured = open_page(browser, page, tmp_path / "bad.png")
    outside = _outside(measured)
    assert "https://example.invalid/style.css" in outside
    assert "http://example.invalid/figure.png" in outside
    assert (tmp_path / "figure.png").as_uri() in outside
    broken = {image["alt"]: image for image in measured["images"]}
    assert not broken["broken"]["decoded"] and broken["broken"]["naturalWidth"] == 0
    assert not broken["remote"]["decoded"]
