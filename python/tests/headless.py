"""A small DevTools-protocol driver of headless Chromium (Debian ``chromium``) for the replay
tests and benchmarks/bench_replay.py: open a local file, collect console errors and uncaught
exceptions, evaluate JavaScript, take a screenshot. Talks to the browser over a loopback
websocket (``websocket-client``); the browser's port comes from its DevToolsActivePort file.
"""
from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

CANDIDATES = ("chromium", "chromium-browser", "google-chrome")


def chromium_path() -> str | None:
    env = os.environ.get("SQAM_CHROMIUM")
    if env:
        return env
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


class Browser:
    """One headless Chromium with one page. Use as a context manager."""

    def __init__(self, width: int = 1400, height: int = 950, timeout: float = 60.0, inspect: bool = True):
        """inspect: enable the DevTools Runtime and Log domains (console errors, exceptions). A
        benchmark passes False: with them on, V8 collects source positions for every function
        it compiles (for stack traces), which a user's browser does not; it adds about a second
        to plotly.js's start-up here (docs/replay.md). Evaluating JavaScript works either way."""
        import websocket  # websocket-client

        exe = chromium_path()
        if exe is None:
            raise RuntimeError("no chromium on PATH (Debian package 'chromium'; scripts/setup_env.sh installs it)")
        self._dir = tempfile.mkdtemp(prefix="sqam-chromium-")
        self.proc = subprocess.Popen(
            [exe, "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--no-first-run", "--no-default-browser-check", "--disable-extensions",
             "--disable-background-networking", "--disable-dev-shm-usage", "--mute-audio",
             f"--window-size={width},{height}", "--remote-debugging-port=0", "--remote-debugging-address=127.0.0.1",
             f"--user-data-dir={self._dir}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        port_file = Path(self._dir) / "DevToolsActivePort"
        t0 = time.monotonic()
        while not (port_file.exists() and port_file.read_text().count("\n") >= 1):
            if self.proc.poll() is not None:
                raise RuntimeError(f"chromium exited ({self.proc.returncode}): {self.proc.stderr.read().decode()[-2000:]}")
            if time.monotonic() - t0 > timeout:
                self.close()
                raise RuntimeError("chromium did not open its DevTools port")
            time.sleep(0.05)
        port = int(port_file.read_text().splitlines()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=timeout) as r:
            targets = json.loads(r.read())
        page = next(t for t in targets if t.get("type") == "page")
        self.ws = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=timeout,
                                              suppress_origin=True)
        self._id = 0
        self.timeout = timeout
        self.events: list[dict] = []
        self.inspect = inspect
        for m in ("Runtime.enable", "Log.enable", "Page.enable") if inspect else ("Page.enable",):
            self.call(m)

    def call(self, method: str, **params) -> dict:
        self._id += 1
        my = self._id
        self.ws.send(json.dumps({"id": my, "method": method, "params": params}))
        t0 = time.monotonic()
        while True:
            msg = json.loads(self.ws.recv())
            if msg.get("id") == my:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            if "method" in msg:
                self.events.append(msg)
            if time.monotonic() - t0 > self.timeout:
                raise TimeoutError(method)

    def evaluate(self, expression: str, await_promise: bool = False):
        r = self.call("Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=await_promise)
        if "exceptionDetails" in r:
            raise RuntimeError(f"JS exception in {expression[:80]!r}: {r['exceptionDetails']}")
        return r["result"].get("value")

    def open(self, path, ready: str = "true", timeout: float | None = None) -> float:
        """Navigate to a local file and wait until `ready` (a JS expression) is truthy; returns
        the wall time [s] from the navigation request to then."""
        url = Path(path).resolve().as_uri()
        t0 = time.perf_counter()
        self.call("Page.navigate", url=url)
        limit = time.monotonic() + (timeout or self.timeout)
        while True:
            try:
                if self.evaluate(f"Boolean({ready})"):
                    return time.perf_counter() - t0
            except RuntimeError:
                pass  # the page's context is being replaced
            if time.monotonic() > limit:
                raise TimeoutError(f"{url}: {ready} not true after {timeout or self.timeout} s")
            time.sleep(0.02)

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and error log entries seen so far."""
        if not self.inspect:
            raise RuntimeError("errors() needs Browser(inspect=True)")
        self.call("Runtime.evaluate", expression="0")  # drain pending events
        out = []
        for e in self.events:
            m, p = e["method"], e.get("params", {})
            if m == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                out.append(f"exception: {d.get('text')} {d.get('exception', {}).get('description', '')}")
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console.error: " + " ".join(str(a.get("value", a.get("description"))) for a in p.get("args", [])))
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append(f"log: {p['entry'].get('text')} ({p['entry'].get('url', '')})")
        return out

    def requests_outside(self, prefix: str = "file://") -> list[str]:
        """URLs of network requests not starting with prefix (needs Network.enable before open)."""
        return [e["params"]["request"]["url"] for e in self.events
                if e["method"] == "Network.requestWillBeSent"
                and not e["params"]["request"]["url"].startswith((prefix, "data:", "blob:", "about:"))]

    def cpu_seconds(self) -> float:
        """User + system CPU time [s] used so far by the browser and all its processes (Linux
        /proc): on a loaded machine, a figure of the work done that the load does not inflate."""
        ticks = os.sysconf("SC_CLK_TCK")
        procs = {}
        for d in Path("/proc").iterdir():
            if d.name.isdigit():
                try:
                    f = (d / "stat").read_text().rsplit(")", 1)[1].split()
                except OSError:
                    continue
                procs[int(d.name)] = (int(f[1]), int(f[11]) + int(f[12]))  # ppid, utime + stime
        tree, todo = set(), [self.proc.pid]
        while todo:
            p = todo.pop()
            tree.add(p)
            todo += [c for c, (pp, _) in procs.items() if pp == p and c not in tree]
        return sum(procs[p][1] for p in tree if p in procs) / ticks

    def screenshot(self, path) -> Path:
        data = self.call("Page.captureScreenshot", format="png")["data"]
        Path(path).write_bytes(base64.b64decode(data))
        return Path(path)

    def close(self) -> None:
        try:
            self.ws.close()
        except Exception:  # noqa: BLE001
            pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
