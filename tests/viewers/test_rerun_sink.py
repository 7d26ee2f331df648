"""Letting go of a failed Rerun sink: a disconnect that never returns (Rerun's file writer stopped on a full disk
with a flush still owed) must not keep ``view -o`` from reporting the error and ending."""

from __future__ import annotations

import threading
import time

from huron_data.viewers import rerun as view


class _Rerun:
    def __init__(self) -> None:
        self.unregistered = False

    def unregister_shutdown(self) -> None:
        self.unregistered = True


class _Recording:
    def __init__(self, hangs: bool) -> None:
        self.hangs = hangs
        self.release = threading.Event()
        self.disconnected = False

    def disconnect(self) -> None:
        if self.hangs:
            self.release.wait()
        self.disconnected = True


def test_a_disconnect_that_returns_is_waited_for(monkeypatch):
    monkeypatch.setattr(view, "DISCONNECT_WAIT_S", 5.0)
    rr, rec = _Rerun(), _Recording(hangs=False)
    view._let_go(rr, rec)
    assert rec.disconnected and not rr.unregistered


def test_a_disconnect_that_hangs_is_left_behind_with_the_exit_flush(monkeypatch):
    monkeypatch.setattr(view, "DISCONNECT_WAIT_S", 0.2)
    rr, rec = _Rerun(), _Recording(hangs=True)
    started = time.monotonic()
    view._let_go(rr, rec)
    assert time.monotonic() - started < 2.0
    assert rr.unregistered and not rec.disconnected
    rec.release.set()  # the thread left behind ends with the test
