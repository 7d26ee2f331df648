"""A counting HTTP forwarder on 127.0.0.1: every request the client sends to the S3 server passes through it and
is counted by method, so the tests (and benchmarks/bench_storage.py) count requests on the wire, not in the
code that makes them."""

from __future__ import annotations

import socket
import threading
import time
from collections import Counter


class CountingProxy:
    """Forwards ``127.0.0.1:<port>`` to ``target`` (host, port); ``counts`` holds requests per method
    (``GET``, ``HEAD``, ``PUT``, ...), ``ranges`` the number of GETs that asked for a byte range and ``received``
    the bytes the server sent back (headers and bodies).

    ``delay`` (seconds) holds every request that long before it goes on, as a distant store's latency would;
    ``most_waiting`` is the most requests held at once (how many the client had in flight)."""

    def __init__(self, target: tuple[str, int], delay: float = 0.0) -> None:
        self.target = target
        self.delay = delay
        self.counts: Counter[str] = Counter()
        self.ranges = 0
        self.received = 0
        self.most_waiting = 0
        self._waiting = 0
        self._lock = threading.Lock()
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._stop = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def reset(self) -> None:
        with self._lock:
            self.counts.clear()
            self.ranges = 0
            self.received = 0
            self.most_waiting = 0

    def close(self) -> None:
        self._stop.set()
        self._listener.close()

    def __enter__(self) -> CountingProxy:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._listener.accept()
            except OSError:
                return
            server = socket.create_connection(self.target)
            threading.Thread(target=self._requests, args=(client, server), daemon=True).start()
            threading.Thread(target=self._pipe, args=(server, client), daemon=True).start()

    def _pipe(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(1 << 16):
                with self._lock:
                    self.received += len(data)
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass

    def _requests(self, client: socket.socket, server: socket.socket) -> None:
        buf = b""
        try:
            while True:
                while b"\r\n\r\n" not in buf:
                    data = client.recv(1 << 16)
                    if not data:
                        return
                    buf += data
                head, _, buf = buf.partition(b"\r\n\r\n")
                lines = head.split(b"\r\n")
                method = lines[0].split(b" ", 1)[0].decode()
                headers = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(b":") for ln in lines[1:])}
                length = int(headers.get(b"content-length", b"0"))
                with self._lock:
                    self.counts[method] += 1
                    self.ranges += method == "GET" and b"range" in headers
                if self.delay > 0:
                    with self._lock:
                        self._waiting += 1
                        self.most_waiting = max(self.most_waiting, self._waiting)
                    time.sleep(self.delay)
                    with self._lock:
                        self._waiting -= 1
                server.sendall(head + b"\r\n\r\n")
                while length > 0:
                    if not buf:
                        buf = client.recv(min(length, 1 << 16))
                        if not buf:
                            return
                    part, buf = buf[:length], buf[length:]
                    server.sendall(part)
                    length -= len(part)
        except OSError:
            pass
        finally:
            try:
                server.shutdown(socket.SHUT_WR)
            except OSError:
                pass
