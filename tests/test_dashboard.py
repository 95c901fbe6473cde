"""The instructor dashboard: driven without a browser, then served by Voilà and driven in headless Chromium."""
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = next((shutil.which(n) for n in ("chromium", "chromium-browser") if shutil.which(n)), None)


@pytest.fixture(scope="module")
def dash():
    pytest.importorskip("ipywidgets")
    from cgm_lite.view.dashboard import Dashboard
    return Dashboard(size=3000)


def test_the_page_has_the_explorers_of_the_dataset(dash):
    assert dash.status.value == "hopper-medium-replay: ready" and dash.progress.value == dash.progress.max == 5
    assert "3,000 transitions" in dash.card.value and "Hopper-v5" in dash.card.value
    assert [dash.tabs.get_title(i) for i in range(4)] == ["λ: GAE labels (Eq. 6)", "σ: the expectile (Eq. 4)",
                                                         "σ2: the predictor c(s) (Eq. 7)", "agents: a rollout"]
    before = dash.lam._image.value
    dash.lam.sliders["lam"].value = 0.5
    assert dash.lam._image.value != before  # the live figure redrew


def test_the_rollout_panel_offers_an_agent_of_the_chosen_dataset(dash):
    from cgm_lite.view.dashboard import agent_for
    labels = ["antmaze-umaze-diverse / cgm", "hopper-medium-replay / act", "hopper-medium-replay / cgm",
              "pointmaze-umaze / dt"]
    assert agent_for("hopper-medium-replay", labels) == "hopper-medium-replay / cgm"  # CGM first
    assert agent_for("pointmaze-umaze", labels) == "pointmaze-umaze / dt"  # else the dataset's first
    assert agent_for("walker2d-medium", labels) is None  # none shipped: the choice stays
    assert dash.agent_choice.value == "hopper-medium-replay / cgm"  # the page's own, after its first load


def test_one_action_at_a_time_and_a_mismatched_agent_is_refused(dash):
    import threading
    gate = threading.Event()
    assert dash.start(gate.wait)
    assert not dash.start(dash.run_episode)  # a second click while one runs is ignored, and said
    assert dash.status.value.startswith("busy: the current action is still running")
    assert dash.datasets.disabled and dash.run_button.disabled  # the controls are off meanwhile
    gate.set()
    dash.thread.join(10)
    assert not dash.datasets.disabled and not dash.busy.locked()
    real = dash.ds
    try:
        dash.ds = type("D", (), {"env_id": "Walker2d-v5"})()  # as if a walker2d dataset were loaded
        dash.agent_choice.value = "hopper-medium-replay / bc"
        dash.run_episode()
    finally:
        dash.ds = real
    assert "acts in Hopper-v5, the chosen dataset" in dash.status.value and "Walker2d-v5" in dash.status.value


def test_an_error_shows_in_the_page_and_frees_it(dash):
    def broken():
        raise ValueError("no such thing")
    assert dash.start(broken)
    dash.thread.join(10)
    assert dash.status.value == "<b>error</b>: no such thing" and not dash.busy.locked()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Page:
    """The smallest Chrome DevTools Protocol client: evaluate JavaScript in one page, send input."""

    def __init__(self, port: int):
        import websocket
        deadline = time.time() + 30
        while True:
            try:
                targets = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2))
                url = next(t["webSocketDebuggerUrl"] for t in targets if t["type"] == "page")
                break
            except (OSError, StopIteration):
                if time.time() > deadline:
                    raise
                time.sleep(0.3)
        self.ws, self.n = websocket.create_connection(url, timeout=60), 0

    def send(self, method: str, **params):
        self.n += 1
        self.ws.send(json.dumps({"id": self.n, "method": method, "params": params}))
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == self.n:
                return msg.get("result", {})

    def js(self, expr: str):
        r = self.send("Runtime.evaluate", expression=expr, returnByValue=True)
        return r.get("result", {}).get("value")

    def wait(self, expr: str, timeout: float, what: str):
        deadline = time.time() + timeout
        while time.time() < deadline:
            v = self.js(expr)
            if v:
                return v
            time.sleep(0.25)
        raise AssertionError(f"timed out waiting for {what}; page text: {self.js('document.body.innerText')!r:.2000}")


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (Debian: apt-get install chromium)")
def test_voila_serves_the_page_and_a_browser_drives_it(tmp_path):
    port, debug = free_port(), free_port()
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    log = (tmp_path / "voila.log").open("w")
    server = subprocess.Popen([sys.executable, "-m", "voila", str(ROOT / "notebooks" / "dashboard.ipynb"),
                               "--no-browser", "--Voila.ip=127.0.0.1", f"--port={port}"],
                              stdout=log, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
    browser = None
    try:
        deadline, url = time.time() + 60, None
        while url is None:  # Voilà says where it listens (the next free port if ours was taken meanwhile)
            text = (tmp_path / "voila.log").read_text()
            found = re.search(r"is running at:\s*(http://127\.0\.0\.1:\d+/)", text)
            url = found.group(1) if found else None
            assert server.poll() is None and time.time() < deadline, text[-3000:]
            time.sleep(0.2)
        browser = subprocess.Popen([CHROMIUM, "--headless=new", "--no-sandbox", "--disable-gpu",
                                    f"--remote-debugging-port={debug}", f"--user-data-dir={tmp_path / 'profile'}",
                                    "--window-size=1280,800", "about:blank"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        page = Page(debug)
        page.send("Page.navigate", url=url)
        page.wait("document.querySelectorAll('.noUi-handle').length >= 1 && document.querySelectorAll('img').length >= 1",
                  150, "the dashboard's sliders and first figure")
        src = page.js("document.querySelector('.widget-image').src")
        # move the λ slider with the keyboard, as a user would: focus its handle, press the right arrow
        page.js("document.querySelector('.noUi-handle').focus()")
        for kind in ("keyDown", "keyUp"):
            page.send("Input.dispatchKeyEvent", type=kind, key="ArrowRight", code="ArrowRight",
                      windowsVirtualKeyCode=39)
        page.wait(f"document.querySelector('.widget-image').src !== {json.dumps(src)}", 30,
                  "the λ figure to change after the slider moved")
        # open the agents tab with a real mouse click (Lumino's tab bar listens to pointer events)
        x, y = page.js("(() => { const r = [...document.querySelectorAll('.lm-TabBar-tab')]"
                       ".find(t => t.textContent.includes('agents')).getBoundingClientRect();"
                       " return [r.x + r.width / 2, r.y + r.height / 2]; })()")
        for kind in ("mousePressed", "mouseReleased"):
            page.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)
        page.wait("document.body.innerText.includes('Run one episode')", 10, "the agents tab to open")
        page.js("[...document.querySelectorAll('button')].find(b => b.innerText.includes('Run one episode')).click()")
        page.wait("(document.querySelector('video source') || {}).src?.startsWith('data:video/mp4') "
                  "|| document.body.innerText.includes('video unavailable here')", 90, "the rollout's video")
        page.wait("document.body.innerText.includes(': done')", 60, "the 3-D view to finish")
        text = page.js("document.body.innerText")
        assert "normalised score" in text and "Traceback" not in text, text[-2000:]
        assert "<b>error</b>" not in page.js("document.body.innerHTML") and "error:" not in text, text[-2000:]
    finally:
        if browser is not None:
            browser.kill()
        server.terminate()  # stop the server by its PID
        log.close()
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            server.kill()
