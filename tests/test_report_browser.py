"""The report page in a real headless Chromium (Debian's package): it loads, every figure decodes,
and the console stays clean.

The browser is driven through the DevTools protocol over ``--remote-debugging-pipe`` (NUL-
separated JSON on file descriptors 3 and 4), so nothing beyond Chromium is needed. Console
calls (``Runtime.consoleAPICalled``), uncaught exceptions (``Runtime.exceptionThrown``) and
browser log entries such as failed resource loads (``Log.entryAdded``) are all collected.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import time
from pathlib import Path

import pytest

from test_reproduce_report import small_report

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--remote-debugging-pipe", "--window-size=1280,900", "--hide-scrollbars"]


class DevTools:
    """A minimal DevTools-protocol client over Chromium's debugging pipe."""

    def __init__(self, profile: Path) -> None:
        cmd_r, cmd_w = os.pipe()  # we write commands, Chromium reads them on its fd 3
        ev_r, ev_w = os.pipe()  # Chromium writes answers and events on its fd 4, we read
        # park the child's ends above 4 so that moving them onto 3 and 4 cannot clobber one another
        hi_r, hi_w = fcntl.fcntl(cmd_r, fcntl.F_DUPFD, 10), fcntl.fcntl(ev_w, fcntl.F_DUPFD, 10)
        os.close(cmd_r)
        os.close(ev_w)
        cmd_r, ev_w = hi_r, hi_w

        def child_fds() -> None:  # runs in the child before exec; 3 and 4 are kept open (pass_fds)
            os.dup2(cmd_r, 3)
            os.dup2(ev_w, 4)

        self.proc = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "about:blank"],
                                     pass_fds=(3, 4), preexec_fn=child_fds,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(cmd_r)
        os.close(ev_w)
        self.w = os.fdopen(cmd_w, "wb", buffering=0)
        self.r = os.fdopen(ev_r, "rb", buffering=0)
        self.buf = b""
        self.next_id = 0
        self.events: list[dict] = []
        self.session: str | None = None

    def _read(self, deadline: float) -> dict:
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.r], [], [], left)[0]:
                raise TimeoutError("no answer from Chromium")
            chunk = self.r.read(65536)
            if not chunk:
                raise RuntimeError("Chromium closed its debugging pipe")
            self.buf += chunk
        msg, _, self.buf = self.buf.partition(b"\0")
        return json.loads(msg)

    def call(self, method: str, timeout: float = 30.0, **params) -> dict:
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params}
        if self.session and not method.startswith("Target."):
            msg["sessionId"] = self.session
        self.w.write(json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self.next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def wait_event(self, method: str, timeout: float = 30.0) -> dict:
        deadline = time.monotonic() + timeout
        for ev in self.events:
            if ev.get("method") == method:
                return ev
        while True:
            ev = self._read(deadline)
            self.events.append(ev)
            if ev.get("method") == method:
                return ev

    def open(self, url: str) -> None:
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log"):
            self.call(f"{domain}.enable")
        self.call("Page.navigate", url=url)
        self.wait_event("Page.loadEventFired")

    def evaluate(self, expression: str):
        res = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        return res["result"].get("value")

    def problems(self) -> list[str]:
        out = []
        for ev in self.events:
            m, p = ev.get("method"), ev.get("params", {})
            if m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "warning", "assert"):
                out.append(f"console.{p['type']}: {[a.get('value') for a in p.get('args', [])]}")
            elif m == "Runtime.exceptionThrown":
                out.append(f"exception: {p.get('exceptionDetails', {}).get('text')}")
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") in ("error", "warning"):
                out.append(f"log {p['entry']['level']}: {p['entry'].get('text')} {p['entry'].get('url', '')}")
        return out

    def close(self) -> None:
        try:
            self.call("Browser.close", timeout=5)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self.w.close()
        self.r.close()


@pytest.fixture
def browser(tmp_path):
    if CHROMIUM is None:
        pytest.skip("chromium is not installed (scripts/setup.sh --browser installs Debian's package)")
    dt = DevTools(tmp_path / "profile")
    yield dt
    dt.close()


def test_report_loads_with_every_figure_and_a_clean_console(browser, tmp_path):
    out = small_report(tmp_path / "report")
    page = out / "report.html"
    html = page.read_text()
    assert "http://" not in html and "https://" not in html and "<script" not in html  # self-contained
    browser.open(page.as_uri())
    images = browser.evaluate(
        "Promise.all([...document.images].map(i => i.decode().then(() => [i.naturalWidth, i.naturalHeight],"
        " () => [0, 0])))")
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert len(images) == len(figures) == 6, (images, figures)
    assert all(w > 100 and h > 100 for w, h in images), images
    assert browser.evaluate("document.title") == "lefo reproduce: report"
    headings = browser.evaluate("[...document.querySelectorAll('h2')].map(h => h.textContent)")
    for expected in ("Summary", "Fig. 2", "Table 1", "Fig. 3 and Fig. 4", "baselines", "concealment", "Published"):
        assert any(expected in h for h in headings), (expected, headings)
    assert browser.evaluate("document.querySelectorAll('td.best').length") > 0  # best values marked
    shot = browser.call("Page.captureScreenshot", format="png")["data"]
    assert base64.b64decode(shot)[:8] == b"\x89PNG\r\n\x1a\n"
    assert browser.problems() == []


def test_console_check_catches_errors(browser, tmp_path):
    """The check above can fail: a broken image and a console error are both reported."""
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><title>x</title></head><body><img src="missing.png">'
                   '<script>console.error("boom")</script></body></html>')
    browser.open(bad.as_uri())
    assert browser.evaluate("document.images[0].naturalWidth") == 0
    problems = browser.problems()
    assert any("boom" in p for p in problems) and any("missing.png" in p or "ERR_FILE" in p for p in problems), problems
