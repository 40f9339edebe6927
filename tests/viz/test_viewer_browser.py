"""The viewer in a real browser: `python -m xr1_policy_node.viz --bag` on a short bag, its page
loaded in headless Chromium (Debian's `chromium`, software GL), driven over the DevTools
protocol. The camera panel must show a picture (not the empty viewer's background) that
changes while the bag plays. Skipped only where chromium is not installed.

`XR1_VIEWER_SCREENSHOT=PNG` also saves the last screenshot there, and `XR1_VIEWER_BAG=DIR`
shows that bag instead of the one made here (how docs/images/viewer.png is made, from a demo
recording: see README)."""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from xr1_policy_node.harness import Child, free_port

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
WINDOW = (1024, 640)
# Software GL: no GPU here. ANGLE on SwiftShader is the WebGL that headless Chromium has.
CHROME_FLAGS = ("--headless=new", "--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--no-first-run", "--disable-extensions",
                "--mute-audio", f"--window-size={WINDOW[0]},{WINDOW[1]}")


class Browser:
    """Headless Chromium and one page, over the DevTools protocol (a websocket)."""

    def __init__(self, log_dir: Path) -> None:
        from websockets.sync.client import connect

        self.port = free_port()
        self.profile = tempfile.mkdtemp(prefix="xr1_chromium_")
        self.proc = Child("chromium", [CHROMIUM, *CHROME_FLAGS,
                                       f"--remote-debugging-port={self.port}",
                                       f"--user-data-dir={self.profile}", "about:blank"],
                          log_dir)
        deadline = time.monotonic() + 30
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json") as r:
                    tabs = json.load(r)
                break
            except OSError:
                if time.monotonic() > deadline or not self.proc.alive():
                    raise RuntimeError(f"chromium did not start:\n{self.proc.tail()}") from None
                time.sleep(0.2)
        page = next(t for t in tabs if t["type"] == "page")
        self.ws = connect(page["webSocketDebuggerUrl"], max_size=64 << 20, open_timeout=30)
        self._id = 0
        self.events: list[str] = []  # DevTools events (method names) seen between replies

    def call(self, method: str, timeout: float = 60.0, **params) -> dict:
        self._id += 1
        self.ws.send(json.dumps({"id": self._id, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            m = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if m.get("id") == self._id:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            if "method" in m:
                self.events.append(m["method"])

    def wait_event(self, name: str, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while name not in self.events and time.monotonic() < deadline:
            try:
                m = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            except TimeoutError:
                break
            if "method" in m:
                self.events.append(m["method"])
        return name in self.events

    def open(self, url: str) -> None:
        self.url = url
        self.call("Page.enable")
        self.call("Inspector.enable")
        self.call("Page.navigate", url=url)
        # The navigation swaps the renderer (about:blank to a site of its own); until it has
        # loaded, the page answers "Not attached to an active page".
        self.wait_event("Page.loadEventFired", timeout=90)

    def screenshot(self, attempts: int = 10) -> np.ndarray:
        """A screenshot; through a renderer swap or crash (the page is detached for a while,
        or reloaded after a crash: Inspector.targetCrashed) it tries again, `attempts` times."""
        from PIL import Image

        for attempt in range(attempts):
            if "Inspector.targetCrashed" in self.events:
                self.events.clear()
                self.call("Page.reload")
                self.wait_event("Page.loadEventFired", timeout=90)
            try:
                data = base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])
                return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))
            except RuntimeError as e:
                if "Not attached" not in str(e) or attempt == attempts - 1:
                    raise
                time.sleep(2.0)
        raise AssertionError("unreachable")

    def close(self) -> None:
        try:
            self.ws.close()
        finally:
            self.proc.stop()
            shutil.rmtree(self.profile, ignore_errors=True)


def camera_panel(shot: np.ndarray) -> np.ndarray:
    """The ego camera's view: the left third of the camera row (the top of the layout, under
    the viewer's title bar)."""
    h, w, _ = shot.shape
    return shot[int(0.08 * h):int(0.36 * h), int(0.02 * w):int(0.31 * w)]


def picture_shown(panel: np.ndarray) -> bool:
    """A camera picture, not an empty view: the viewer's own pages (welcome, loading, "No data
    available") are grey, the cameras' pictures colourful (a fifth of the panel or more)."""
    p = panel.astype(int)
    colourful = (p.max(axis=2) - p.min(axis=2)) > 60
    return float(colourful.mean()) > 0.2 and float(panel.std()) > 20.0


def start_viewer(bag: Path, log_dir: Path) -> tuple[Child, str]:
    port, grpc = free_port(), free_port()
    viewer = Child("viz", [PY, "-m", "xr1_policy_node.viz", "--bag", str(bag), "--port",
                           str(port), "--grpc-port", str(grpc)], log_dir)
    deadline = time.monotonic() + 60
    while "messages on" not in viewer.log():  # the URL first, then the bag is read
        if time.monotonic() > deadline or not viewer.alive():
            raise AssertionError(f"viewer did not come up:\n{viewer.tail()}")
        time.sleep(0.2)
    url = next(line.split("open ", 1)[1].strip() for line in viewer.log().splitlines()
               if line.startswith("viz: open "))
    return viewer, url


def shots_until_picture(browser: Browser, timeout: float) -> np.ndarray:
    deadline = time.monotonic() + timeout
    while True:
        shot = browser.screenshot()
        if picture_shown(camera_panel(shot)) or time.monotonic() > deadline:
            return shot
        time.sleep(1.0)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed (apt-get install chromium)")
def test_viewer_page_shows_the_cameras_and_they_play(tmp_path):
    t0 = time.monotonic()
    bag = os.environ.get("XR1_VIEWER_BAG")
    if not bag:
        sys.path.insert(0, str(Path(__file__).parent))
        from viz_bag import write_bag

        bag = write_bag(tmp_path / "bag", seconds=5.0)
    viewer, url = start_viewer(Path(bag), tmp_path)
    assert url.startswith("http://localhost:") and "?url=rerun%2Bhttp" in url
    browser = Browser(tmp_path)
    try:
        browser.open(url)
        first = shots_until_picture(browser, timeout=90)
        assert picture_shown(camera_panel(first)), "the camera panel stayed empty"
        # The bag plays (the blueprint's time panel: playing, looping): another frame. A frame
        # the page is still decoding shows a spinner, not a picture: look again.
        deadline, second, diff = time.monotonic() + 60, first, 0.0
        while time.monotonic() < deadline:
            time.sleep(1.0)
            shot = browser.screenshot()
            if not picture_shown(camera_panel(shot)):
                continue
            second = shot
            diff = float(np.abs(camera_panel(first).astype(int)
                                - camera_panel(second).astype(int)).mean())
            if diff > 1.0:
                break
        assert diff > 1.0, "the camera panel did not change while the bag played"
        if out := os.environ.get("XR1_VIEWER_SCREENSHOT"):
            from PIL import Image

            Image.fromarray(second).save(out)
    finally:
        browser.close()
        viewer.stop()
    print(f"browser test: {time.monotonic() - t0:.1f} s")
