"""Camera messages into image bytes: raw images encoded as JPEG, training-size copies made on threads."""

from __future__ import annotations

from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from huron_data.errors import ConvertError
from huron_data.format.images import ImageFileWriter

_REDUCED = (8, 4, 2)  # JPEG's reduced-resolution decodes (cv2.IMREAD_REDUCED_COLOR_<factor>)
_IN_FLIGHT = 16  # training-size copies queued per camera before the oldest is waited for


def image_format(fmt: str) -> str:
    """``png`` or ``jpeg`` from a CompressedImage ``format`` string (``jpeg``, ``bgr8; jpeg compressed bgr8``, ...)."""
    return "png" if "png" in fmt.lower() else "jpeg"


def raw_image_to_bgr(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/Image`` (rgb8, bgr8, mono8, rgba8, bgra8) as an OpenCV BGR (or grey) array."""
    enc = msg.encoding.lower()
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in ("rgb8", "bgr8"):
        img = data.reshape(h, int(msg.step))[:, : w * 3].reshape(h, w, 3)
        return img[:, :, ::-1] if enc == "rgb8" else img
    if enc in ("mono8", "8uc1"):
        return data.reshape(h, int(msg.step))[:, :w]
    if enc in ("rgba8", "bgra8"):
        img = data.reshape(h, int(msg.step))[:, : w * 4].reshape(h, w, 4)[:, :, :3]
        return img[:, :, ::-1] if enc == "rgba8" else img
    raise ConvertError(
        f"image encoding {msg.encoding!r} is not supported; record CompressedImage or rgb8/bgr8/mono8 Image"
    )


def jpeg_size(data: bytes | memoryview) -> tuple[int, int] | None:
    """(width, height) from a JPEG's frame header, without decoding it (None if not found)."""
    mv = memoryview(data)
    n = len(mv)
    if n < 4 or mv[0] != 0xFF or mv[1] != 0xD8:
        return None
    i = 2
    while i + 9 < n:
        if mv[i] != 0xFF:
            return None
        marker = mv[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        length = (mv[i + 2] << 8) | mv[i + 3]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            h = (mv[i + 5] << 8) | mv[i + 6]
            w = (mv[i + 7] << 8) | mv[i + 8]
            return w, h
        i += 2 + length
    return None


def small_copy(payload: bytes | memoryview, size: tuple[int, int], quality: int) -> bytes:
    """Decode at reduced resolution where JPEG allows, area-resize, re-encode JPEG."""
    import cv2  # here, not at the top: a conversion that makes no copies never needs OpenCV (30 ms to import)

    buf = np.frombuffer(payload, dtype=np.uint8)
    w, h = size
    flag = cv2.IMREAD_COLOR
    dims = jpeg_size(payload)
    if dims is not None:
        for factor in _REDUCED:
            if dims[0] >= w * factor and dims[1] >= h * factor:
                flag = getattr(cv2, f"IMREAD_REDUCED_COLOR_{factor}")
                break
    img = cv2.imdecode(buf, flag)
    if img is None:
        raise ConvertError("an image could not be decoded for its training-size copy")
    small = img if img.shape[1] == w and img.shape[0] == h else cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    ok, out = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ConvertError("JPEG encoding of a training-size copy failed")
    return out.tobytes()


class SmallCopies:
    """Makes training-size copies on a thread pool (OpenCV releases the GIL) and adds them to their file in
    frame order."""

    def __init__(self, writer: ImageFileWriter, size: tuple[int, int], quality: int, pool: ThreadPoolExecutor):
        self.writer, self.size, self.quality, self.pool = writer, size, quality, pool
        self.pending: deque[tuple[int, int, Future[bytes]]] = deque()

    def add(self, t_ns: int, stamp_ns: int, payload: bytes | memoryview) -> None:
        self.pending.append((t_ns, stamp_ns, self.pool.submit(small_copy, payload, self.size, self.quality)))
        while len(self.pending) > _IN_FLIGHT:
            self._drain_one()

    def _drain_one(self) -> None:
        t_ns, stamp_ns, fut = self.pending.popleft()
        self.writer.add(t_ns, stamp_ns, "jpeg", fut.result())

    def finish(self) -> None:
        while self.pending:
            self._drain_one()


__all__ = ["SmallCopies", "image_format", "jpeg_size", "raw_image_to_bgr", "small_copy"]
