"""A headless Chromium driven over the DevTools protocol (for tests/test_report.py).

Debian's ``chromium`` is started with ``--remote-debugging-port=0``; the port it
picked is read from ``DevToolsActivePort`` in its profile folder, and one page
target is driven over a websocket (``websocket-client``).  :meth:`Browser.load`
opens a file at a given viewport and returns what a person's browser would have
shown: console errors and uncaught exceptions, every network request, each
image's decoded size, the page's text, its scroll width and a full-page PNG
screenshot.  Every wait is bounded by a timeout.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
STARTUP_TIMEOUT_S = 60.0
LOAD_TIMEOUT_S = 60.0


def find_chromium() -> str | None:
    """Path of a Chromium executable on PATH, or None."""
    for name in CHROMIUM_NAMES:
        p = shutil.which(name)
        if p:
            return p
    return None


class BrowserError(RuntimeError):
    """Chromium did not start, or did not answer in time."""


class Browser:
    """One headless Chromium process with one page; use as a context manager."""

    def __init__(self, executable: str):
        self.executable = executable
        self.proc = None
        self.profile = None
        self.ws = None
        self.session = None
        self._id = 0
        self.events: list[dict] = []

    # -- process ---------------------------------------------------------------
    def __enter__(self):
        import websocket  # websocket-client (the `test` extra)

        self.profile = tempfile.mkdtemp(prefix="dynsys-chromium-")
        args = [self.executable, "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--disable-extensions", "--disable-default-apps", "--no-first-run", "--no-default-browser-check",
                "--hide-scrollbars", "--mute-audio", f"--user-data-dir={self.profile}",
                "--remote-debugging-port=0", "about:blank"]
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        port_file = os.path.join(self.profile, "DevToolsActivePort")
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        lines = []
        while time.monotonic() < deadline:  # bounded wait for the port file
            if self.proc.poll() is not None:
                raise BrowserError(f"chromium exited with status {self.proc.returncode} at start")
            if os.path.exists(port_file):
                with open(port_file, encoding="ascii") as f:
                    lines = f.read().split()
                if len(lines) >= 2:
                    break
            time.sleep(0.05)
        else:
            self.close()
            raise BrowserError(f"chromium wrote no DevToolsActivePort in {STARTUP_TIMEOUT_S} s")
        self.ws = websocket.create_connection(f"ws://127.0.0.1:{lines[0]}{lines[1]}", timeout=LOAD_TIMEOUT_S,
                                              suppress_origin=True)
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable")
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        if self.ws is not None:
            try:
                self.ws.close()
            except Exception:
                pass
            self.ws = None
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self.profile:
            shutil.rmtree(self.profile, ignore_errors=True)

    # -- protocol --------------------------------------------------------------
    def call(self, method: str, **params) -> dict:
        """Send one command (to the page session once attached) and wait for its answer."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if self.session and not method.startswith("Target."):
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < deadline:
            m = json.loads(self.ws.recv())
            if m.get("id") == self._id:
                if "error" in m:
                    raise BrowserError(f"{method}: {m['error']}")
                return m.get("result", {})
            if "method" in m:
                self.events.append(m)
        raise BrowserError(f"{method}: no answer in {LOAD_TIMEOUT_S} s")

    def _wait_event(self, name: str):
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < deadline:
            for e in self.events:
                if e["method"] == name:
                    return e
            m = json.loads(self.ws.recv())
            if "method" in m:
                self.events.append(m)
        raise BrowserError(f"no {name} in {LOAD_TIMEOUT_S} s")

    def evaluate(self, expression: str):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True)
        if "exceptionDetails" in r:
            raise BrowserError(f"script failed: {r['exceptionDetails']}")
        return r["result"].get("value")

    # -- one page load ---------------------------------------------------------
    def load(self, path: str, *, width: int, height: int = 900, mobile: bool = False, scale: float = 1.0,
             screenshot: str | None = None) -> dict:
        """Open ``path`` at a viewport of ``width`` x ``height`` CSS px and report what happened.

        Returns
        -------
        dict
            ``url``, ``errors`` (console errors, uncaught exceptions, error log
            entries such as CSP violations), ``requests`` (every URL requested),
            ``failed`` (URLs whose load failed), ``images`` (src prefix,
            complete, naturalWidth, naturalHeight, rendered width), ``text``
            (``document.body.innerText``), ``scroll_width`` and
            ``viewport_width`` (CSS px), ``screenshot`` (PNG bytes).
        """
        url = path if "://" in path else "file://" + os.path.abspath(path)
        self.navigate(url, width=width, height=height, mobile=mobile, scale=scale)
        images = self.images()
        text = self.evaluate("document.body ? document.body.innerText : ''")
        scroll_width = self.evaluate("document.documentElement.scrollWidth")
        vw = self.evaluate("window.innerWidth")
        png = self.screenshot(screenshot)
        errors, requests, failed = self.collect()
        return {"url": url, "errors": errors, "requests": requests, "failed": failed, "images": images,
                "text": text, "scroll_width": scroll_width, "viewport_width": vw, "screenshot": png}

    # -- the pieces of a load, and input (tests/test_explorer_browser.py drives a live page) ----
    def navigate(self, url: str, *, width: int, height: int = 900, mobile: bool = False, scale: float = 1.0):
        """Open ``url`` (``file://`` or ``http://``) at a viewport and wait for its load event."""
        self.events.clear()
        self.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=scale,
                  mobile=mobile)
        self.call("Page.navigate", url=url)
        self._wait_event("Page.loadEventFired")

    def images(self) -> list:
        """Each image's src prefix, completeness and decoded (natural) size, after decoding."""
        return self.evaluate(
            "Promise.all(Array.from(document.images).map(i => (i.decode ? i.decode().catch(() => null) : "
            "Promise.resolve()).then(() => ({src: i.src.slice(0, 40), complete: i.complete, "
            "w: i.naturalWidth, h: i.naturalHeight, shown: i.getBoundingClientRect().width}))))")

    def screenshot(self, path: str | None = None) -> bytes:
        """A full-page PNG (written to ``path`` when given)."""
        shot = self.call("Page.captureScreenshot", format="png", captureBeyondViewport=True)
        png = base64.b64decode(shot["data"])
        if path:
            with open(path, "wb") as f:
                f.write(png)
        return png

    def click(self, x: float, y: float) -> None:
        """A left click at CSS pixel (x, y) of the viewport, as the mouse would (press, release)."""
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left" if kind != "mouseMoved" else
                      "none", clickCount=1 if kind != "mouseMoved" else 0)

    def move(self, x: float, y: float) -> None:
        """The mouse moved to (x, y) (hover)."""
        self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y)

    def drag(self, points, pause: float = 0.15) -> None:
        """Press the left button at the first of ``points``, move through the others (``pause`` s apart)
        and release at the last."""
        (x0, y0), rest = points[0], points[1:]
        self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x0, y=y0)
        self.call("Input.dispatchMouseEvent", type="mousePressed", x=x0, y=y0, button="left", buttons=1, clickCount=1)
        for x, y in rest:
            time.sleep(pause)
            self.call("Input.dispatchMouseEvent", type="mouseMoved", x=x, y=y, button="left", buttons=1)
        x, y = points[-1]
        self.call("Input.dispatchMouseEvent", type="mouseReleased", x=x, y=y, button="left", buttons=0, clickCount=1)

    def wait_for(self, expression: str, timeout: float = LOAD_TIMEOUT_S, every: float = 0.1):
        """Evaluate ``expression`` until it is truthy (its value is returned), at most ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            value = self.evaluate(expression)
            if value:
                return value
            if time.monotonic() >= deadline:
                raise BrowserError(f"not true within {timeout} s: {expression}")
            time.sleep(every)

    def collect(self) -> tuple[list, list, list]:
        """(console errors and exceptions, every URL requested, failed loads) since the last navigation."""
        errors, requests, failed = [], [], []
        ids = {}
        for e in self.events:
            p = e.get("params", {})
            if e["method"] == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                errors.append("console: " + " ".join(str(a.get("value", a.get("description", "")))
                                                     for a in p.get("args", [])))
            elif e["method"] == "Runtime.exceptionThrown":
                errors.append("exception: " + str(p.get("exceptionDetails", {}).get("text", "")) + " "
                              + str(p.get("exceptionDetails", {}).get("exception", {}).get("description", "")))
            elif e["method"] == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                errors.append("log: " + str(p["entry"].get("text", "")) + " " + str(p["entry"].get("url", "")))
            elif e["method"] == "Network.requestWillBeSent":
                requests.append(p["request"]["url"])
                ids[p.get("requestId")] = p["request"]["url"]
            elif e["method"] == "Network.loadingFailed":
                failed.append(ids.get(p.get("requestId"), "?") + ": " + str(p.get("errorText", "")))
        return errors, requests, failed
