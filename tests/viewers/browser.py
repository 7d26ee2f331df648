"""Headless Chromium driven over the DevTools protocol on a pipe (no websocket library, no network).

Chromium (the Debian package) is started with ``--remote-debugging-pipe``: commands go in on fd 3 and
answers and events come out on fd 4, as NUL-terminated JSON. Every host but 127.0.0.1 resolves to nothing,
so a page can load nothing from outside this machine.

    python -m tests.viewers.browser URL shot.png [seconds]
"""

from __future__ import annotations

import base64
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
FLAGS = [
    "--headless=new",
    "--no-sandbox",
    "--no-first-run",
    "--no-default-browser-check",
    "--disable-extensions",
    "--disable-sync",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-breakpad",
    "--disable-domain-reliability",
    "--metrics-recording-only",
    "--no-proxy-server",
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
    # WebGL through SwiftShader: the viewer renders without a GPU
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]


def chromium_path() -> str | None:
    return next((p for p in (shutil.which(n) for n in CHROMIUM_NAMES) if p), None)


@dataclass
class PageLoad:
    """What loading a page gave: console errors, uncaught exceptions, failed requests, a PNG screenshot."""

    url: str
    errors: list[str] = field(default_factory=list)
    exceptions: list[str] = field(default_factory=list)
    failed_requests: list[str] = field(default_factory=list)
    console: list[str] = field(default_factory=list)
    screenshot: bytes = b""
    title: str = ""
    webgl: str = ""


class Chromium:
    """One headless browser; :meth:`load` opens a page, waits, records what went wrong and takes a screenshot."""

    def __init__(self, executable: str, width: int = 1600, height: int = 1000):
        self.profile = tempfile.mkdtemp(prefix="huron-chromium-")
        cmd_r, self._cmd_w = os.pipe()  # we write commands, chromium reads fd 3
        self._out_r, out_w = os.pipe()  # chromium writes fd 4, we read
        args = [
            executable,
            *FLAGS,
            f"--user-data-dir={self.profile}",
            f"--window-size={width},{height}",
            "--remote-debugging-pipe",
            "about:blank",
        ]

        def fds() -> None:
            os.dup2(cmd_r, 3)
            os.dup2(out_w, 4)

        self.proc = subprocess.Popen(
            args,
            preexec_fn=fds,
            pass_fds=(3, 4),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        os.close(cmd_r)
        os.close(out_w)
        self._buf = b""
        self._next_id = 0
        self.events: list[dict[str, Any]] = []

    def _send(self, method: str, params: dict[str, Any] | None = None, session: str | None = None) -> int:
        self._next_id += 1
        msg: dict[str, Any] = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._cmd_w, json.dumps(msg).encode() + b"\0")
        return self._next_id

    def _read(self, timeout: float) -> dict[str, Any] | None:
        deadline = time.monotonic() + timeout
        while b"\0" not in self._buf:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            ready, _, _ = select.select([self._out_r], [], [], left)
            if not ready:
                return None
            chunk = os.read(self._out_r, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe")
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return json.loads(raw)

    def call(
        self, method: str, params: dict[str, Any] | None = None, session: str | None = None, timeout: float = 30.0
    ) -> dict[str, Any]:
        want = self._send(method, params, session)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self._read(deadline - time.monotonic())
            if msg is None:
                break
            if msg.get("id") == want:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                return msg.get("result", {})
            self.events.append(msg)
        raise TimeoutError(f"no answer to {method} in {timeout} s")

    def pump(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            msg = self._read(deadline - time.monotonic())
            if msg is not None:
                self.events.append(msg)

    def load(self, url: str, wait_s: float = 15.0, local_storage: dict[str, str] | None = None) -> PageLoad:
        """Open ``url`` (after setting ``local_storage`` items for its origin), wait ``wait_s`` seconds, and
        collect what went wrong and a screenshot."""
        targets = self.call("Target.getTargets")["targetInfos"]
        page = next(t for t in targets if t["type"] == "page")
        session = self.call("Target.attachToTarget", {"targetId": page["targetId"], "flatten": True})["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.call(f"{domain}.enable", session=session)
        if local_storage:
            origin = "/".join(url.split("/")[:3])
            self.call("Page.navigate", {"url": f"{origin}/huron-data-blank"}, session=session)
            self.pump(1.0)
            items = json.dumps(local_storage)
            self.call(
                "Runtime.evaluate",
                {"expression": f"Object.entries({items}).forEach(([k, v]) => localStorage.setItem(k, v))"},
                session=session,
            )
        self.events.clear()
        self.call("Page.navigate", {"url": url}, session=session)
        self.pump(wait_s)
        result = PageLoad(url)
        urls: dict[str, str] = {}
        for ev in self.events:
            method, params = ev.get("method", ""), ev.get("params", {})
            if method == "Runtime.exceptionThrown":
                d = params.get("exceptionDetails", {})
                result.exceptions.append(d.get("exception", {}).get("description") or d.get("text", ""))
            elif method == "Runtime.consoleAPICalled":
                text = " ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", []))
                result.console.append(f"{params.get('type')}: {text}")
                if params.get("type") == "error":
                    result.errors.append(text)
            elif method == "Log.entryAdded" and params.get("entry", {}).get("level") == "error":
                result.errors.append(params["entry"].get("text", ""))
            elif method == "Network.requestWillBeSent":
                urls[params.get("requestId", "")] = params.get("request", {}).get("url", "")
            elif method == "Network.loadingFailed" and not params.get("canceled"):
                url = urls.get(params.get("requestId", ""), "?")
                result.failed_requests.append(f"{url}: {params.get('errorText', '')}")
        probe = (
            "(() => { const c = document.createElement('canvas'); const g = c.getContext('webgl2');"
            " return g ? g.getParameter(g.VERSION) : ''; })()"
        )
        result.webgl = self.call("Runtime.evaluate", {"expression": probe, "returnByValue": True}, session=session)[
            "result"
        ].get("value", "")
        result.title = self.call(
            "Runtime.evaluate", {"expression": "document.title", "returnByValue": True}, session=session
        )["result"].get("value", "")
        shot = self.call("Page.captureScreenshot", {"format": "png"}, session=session)
        result.screenshot = base64.b64decode(shot["data"])
        return result

    def close(self) -> None:
        try:
            self._send("Browser.close")
            self.proc.wait(timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait()
        for fd in (self._cmd_w, self._out_r):
            try:
                os.close(fd)
            except OSError:
                pass
        shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Chromium:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str]) -> int:
    exe = chromium_path()
    if exe is None:
        print("no chromium on PATH (apt-get install -y chromium)", file=sys.stderr)
        return 1
    url, out = argv[0], Path(argv[1])
    wait = float(argv[2]) if len(argv) > 2 else 20.0
    with Chromium(exe) as browser:
        page = browser.load(url, wait_s=wait)
    out.write_bytes(page.screenshot)
    print(
        f"{out}: {len(page.screenshot)} bytes, webgl {page.webgl!r}, {len(page.errors)} console errors, "
        f"{len(page.exceptions)} exceptions, {len(page.failed_requests)} failed requests"
    )
    for line in page.errors + page.exceptions + page.failed_requests:
        print("  ", line[:200])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
