"""``huron-data view --web``: the web viewer, served on 127.0.0.1 only, loads in headless Chromium (the Debian
package) without errors, and the test takes a screenshot.

The browser resolves no host but 127.0.0.1: the viewer page asks for a web font, the latest release on GitHub, an
examples manifest and its own usage analytics (tel.rerun.io), and all of those fail here by design. WebGL comes
from SwiftShader; where it is missing, the load checks still run and only the picture check is skipped.
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import time
from contextlib import closing

import cv2
import numpy as np
import pytest

from tests.viewers.browser import Chromium, chromium_path

pytest.importorskip("rerun", reason="the viewer tests need the [view] extra: pip install 'huron-data[view]'")

EP = "episode_000"
LOOPBACK = ("http://127.0.0.1", "ws://127.0.0.1", "rerun+http://127.0.0.1")
# what the page fetches from outside, refused by the browser's host rules (never by this machine's network)
EXTERNAL = ("fonts.googleapis.com", "api.github.com", "app.rerun.io", "tel.rerun.io")


def free_port() -> int:
    with closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int, host: str = "127.0.0.1") -> bool:
    with closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.settimeout(0.5)
        return s.connect_ex((host, port)) == 0


def other_address() -> str | None:
    """An address of this machine that is not loopback (None when it has none)."""
    with closing(socket.socket(socket.AF_INET, socket.SOCK_DGRAM)) as s:
        try:
            s.connect(("10.255.255.255", 1))  # no packet is sent: this only picks the outgoing interface
            addr = s.getsockname()[0]
        except OSError:
            return None
    return None if addr.startswith("127.") else addr


def read_url(proc: subprocess.Popen[bytes], timeout: float) -> str:
    """The URL the CLI prints (``web viewer: URL``), read straight from the pipe (no buffered readline)."""
    deadline = time.monotonic() + timeout
    buf = b""
    fd = proc.stdout.fileno()
    while time.monotonic() < deadline:
        for line in buf.decode(errors="replace").splitlines():
            if line.startswith("web viewer: "):
                return line.split(": ", 1)[1].strip()
        ready, _, _ = select.select([fd], [], [], 0.5)
        if ready:
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            buf += chunk
        elif proc.poll() is not None:
            break
    raise AssertionError(f"no web viewer URL in {timeout} s: {buf.decode(errors='replace')}")


@pytest.fixture
def web_view(viewer_world, tmp_path):
    grpc, web = free_port(), free_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from cli.main import main; main(sys.argv[1:])",
            "view",
            str(viewer_world["dataset"]),
            "--episode",
            EP,
            "--chain",
            "0",
            "--web",
            "--port",
            str(grpc),
            "--web-port",
            str(web),
            "-q",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "DISPLAY": ""},
    )
    try:
        url = read_url(proc, 180)
        yield {"url": url, "grpc": grpc, "web": web, "proc": proc}
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def test_web_viewer_is_served_on_loopback_only(web_view):
    assert web_view["url"].startswith(f"http://127.0.0.1:{web_view['web']}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1")
    assert listening(web_view["web"]) and listening(web_view["grpc"])
    addr = other_address()
    if addr is not None:
        assert not listening(web_view["web"], addr) and not listening(web_view["grpc"], addr)


def test_headless_chromium_loads_the_viewer_and_takes_a_screenshot(web_view, tmp_path):
    exe = chromium_path()
    if exe is None:
        pytest.skip("no chromium here: apt-get install -y chromium (.ci/setup does)")
    with Chromium(exe, width=1600, height=1000) as browser:
        page = browser.load(web_view["url"], wait_s=25.0)
    shot = tmp_path / "rerun_web.png"
    shot.write_bytes(page.screenshot)
    assert not page.exceptions, page.exceptions
    assert not [e for e in page.errors if "crash" in e.lower() or "panic" in e.lower()], page.errors
    failed_local = [u for u in page.failed_requests if u.startswith(LOOPBACK)]
    assert not failed_local, failed_local
    assert all(any(h in u for h in EXTERNAL) for u in page.failed_requests), page.failed_requests
    unexpected = [e for e in page.errors if "ERR_NAME_NOT_RESOLVED" not in e and "Failed to fetch" not in e]
    assert not unexpected, unexpected
    img = cv2.imdecode(np.frombuffer(page.screenshot, np.uint8), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[1] == 1600
    if not page.webgl:
        pytest.skip(f"no WebGL in this headless Chromium: the page loaded without errors; screenshot {shot}")
    colours = len(np.unique(img.reshape(-1, 3), axis=0))
    assert colours > 500, f"the viewer drew nothing: {colours} colours in {shot}"


def test_ctrl_c_twice_still_ends_cleanly(web_view):
    """A second Ctrl-C while the viewer is being stopped does not turn the clean stop into an interrupt."""
    proc = web_view["proc"]
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 0
    deadline = time.monotonic() + 10
    while listening(web_view["web"]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listening(web_view["web"]) and not listening(web_view["grpc"])


def test_ctrl_c_stops_the_web_viewer(web_view):
    proc = web_view["proc"]
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=30) == 0
    deadline = time.monotonic() + 10
    while listening(web_view["web"]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listening(web_view["web"]) and not listening(web_view["grpc"])
