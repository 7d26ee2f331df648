"""Camera roles (``spherical``, ``fisheye``): images into ``images/<camera>.mcap``, one frame stream each.

ROS 1 CompressedImage messages are copied byte for byte (parsed, not deserialized);
other encodings are deserialized, raw ``Image`` messages encoded as JPEG. An episode
dataset's images come as values: :class:`~huron_data.readers.values.Encoded` ones are
stored as a CompressedImage of their own header, :class:`~huron_data.readers.values.Rgb`
ones encoded as JPEG like a raw ``Image``. With ``image_sizes`` a training-size copy is
made of every frame on the episode's threads. The frames themselves become rows of the
``frames`` table once every role is written. The camera's model starts from the profile's
:class:`~huron_data.cameras.spec.CameraSpec` (switched by ``camera_models``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from huron_data.convert.frames import FrameStream
from huron_data.convert.images import SmallCopies, image_format, jpeg_size, raw_image_to_bgr
from huron_data.convert.roles.base import EpisodeContext, EpisodeParts, RoleWriter, stamp_ns
from huron_data.convert.roles.camera_info import apply_camera_info
from huron_data.errors import ConvertError
from huron_data.format.images import ImageFileWriter
from huron_data.format.layout import IMAGES_DIR
from huron_data.format.meta import CameraMeta
from huron_data.format.ros1_image import Ros1CompressedImage
from huron_data.readers.profile import RoleBinding, with_camera_model
from huron_data.readers.recording import Message
from huron_data.readers.values import Encoded, Rgb, Value

UNKNOWN_MODEL = "unknown"  # a camera the profile has no model for
# models declared without pixel units: the profile's width/height are nominal, the recorded images' size is stored
SCALE_FREE_MODELS = ("dual_fisheye", "equirectangular")


class CameraWriter(RoleWriter):
    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        super().__init__(ctx, binding)
        cam, topic = self.role, binding.topic
        spec = ctx.profile.cameras.get(cam)
        # the declaration this episode's camera metadata starts from ({} for a camera the profile does not declare)
        self.model: dict[str, Any] = spec.params() if spec is not None else {}
        override = ctx.options.camera_models.get(cam)
        if override:
            self.model = with_camera_model(self.model, override)
        self.frame_id = str(self.model.get("frame_id", cam))
        self.stream = FrameStream(cam, f"{IMAGES_DIR}/{cam}.mcap")
        self.images = ImageFileWriter(ctx.staging / self.stream.file, topic, self.frame_id)
        self.small_size = ctx.options.image_sizes.get(cam)
        self.small: ImageFileWriter | None = None
        self.copies: SmallCopies | None = None
        if self.small_size is not None:
            w, h = self.small_size
            self.stream.small_file = f"{IMAGES_DIR}/{cam}_{w}x{h}.mcap"
            self.small = ImageFileWriter(ctx.staging / self.stream.small_file, f"{topic}/{w}x{h}", self.frame_id)
            self.copies = SmallCopies(self.small, self.small_size, ctx.options.copy_jpeg_quality, ctx.threads())
        self.first_size: tuple[int, int] | None = None
        self.size_warning: str | None = None

    def identity(self, msg: Message) -> int:
        return len(msg.rawdata)  # hashing every image would cost more than it finds

    def add(self, msg: Message) -> int | None:
        payload: bytes | memoryview
        if msg.msgtype.endswith("CompressedImage") and msg.encoding == "ros1":
            image = Ros1CompressedImage.read(msg.rawdata)
            stamp, fmt = image.stamp_ns, image_format(image.format)
            raw = _immutable(msg.rawdata)  # kept until written
            self.images.add_raw_ros1(msg.t_ns, stamp, raw, image.data_offset, image.data_length)
            payload = memoryview(raw)[image.data_offset : image.data_offset + image.data_length]
        else:
            decoded = self.decode(msg)
            stamp = stamp_ns(decoded.header)
            if msg.msgtype.endswith("CompressedImage"):
                payload, fmt = np.asarray(decoded.data, dtype=np.uint8).tobytes(), image_format(decoded.format)
            else:
                payload, fmt = self._jpeg(raw_image_to_bgr(decoded)), "jpeg"
            self.images.add(msg.t_ns, stamp, fmt, payload)
        if self.first_size is None:
            self.first_size = self._size(fmt, payload)
        if self.copies is not None:
            self.copies.add(msg.t_ns, stamp, payload)
        self.stream.t_ns.append(msg.t_ns)
        self.stream.stamp_ns.append(stamp)
        self.stream.formats.append(fmt)
        return stamp

    def add_value(self, t_ns: int, value: Value) -> int | None:
        payload: bytes | memoryview
        if isinstance(value, Encoded):
            # stored as the CompressedImage it stands for, with its own header (as a recorded one is copied)
            fmt, payload = image_format(value.format), value.data
            seq = len(self.stream)
            raw, offset = Ros1CompressedImage.write(value.stamp_ns, value.frame_id, value.format, payload, seq)
            self.images.add_raw_ros1(t_ns, value.stamp_ns, raw, offset, len(payload))
        elif isinstance(value, Rgb):
            fmt, payload = "jpeg", self._jpeg(value.pixels[:, :, ::-1])
            self.images.add(t_ns, value.stamp_ns, fmt, payload)
        else:
            return super().add_value(t_ns, value)
        return self._frame(t_ns, value.stamp_ns, fmt, payload)

    def _jpeg(self, bgr: np.ndarray) -> bytes:
        """A raw image (BGR or grey) as JPEG of the ``jpeg_quality`` option."""
        import cv2  # only raw images need OpenCV here (30 ms to import)

        ok, enc = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, self.ctx.options.jpeg_quality])
        if not ok:
            raise ConvertError(f"{self.binding.topic}: JPEG encoding of a raw image failed")
        data: bytes = enc.tobytes()
        return data

    def _frame(self, t_ns: int, stamp: int, fmt: str, payload: bytes | memoryview) -> int:
        """Count a stored frame: its size (the first), its training-size copy, its row of the frames table (as
        :meth:`add` does inline: the ROS path spends no call on it)."""
        if self.first_size is None:
            self.first_size = self._size(fmt, payload)
        if self.copies is not None:
            self.copies.add(t_ns, stamp, payload)
        self.stream.t_ns.append(t_ns)
        self.stream.stamp_ns.append(stamp)
        self.stream.formats.append(fmt)
        return stamp

    def finish(self, parts: EpisodeParts) -> None:
        if self.copies is not None:
            self.copies.finish()
        self.stream.locations = self.images.close()
        parts.checksums[self.stream.file] = str(self.images.checksum)
        if self.small is not None and self.stream.small_file is not None:
            self.stream.small_locations = self.small.close()
            parts.checksums[self.stream.small_file] = str(self.small.checksum)
        cam = self.role
        parts.frames[cam] = self.stream
        parts.counts.frames[cam] = len(self.stream)
        model = self._model()
        info = parts.camera_info.get(cam)
        if self.size_warning and info is None:  # a recorded CameraInfo replaces the profile's intrinsics
            parts.warnings.append(self.size_warning)
        if info is not None:
            model = dict(model)
            parts.warnings += apply_camera_info(model, info, self.first_size)
        parts.cameras[cam] = CameraMeta.from_json(
            {
                **model,
                "topic": self.binding.topic,
                "file": self.stream.file,
                "small_size": list(self.small_size) if self.small_size else None,
            }
        )

    def _size(self, fmt: str, payload: bytes | memoryview) -> tuple[int, int] | None:
        """(W, H) of the first image: the JPEG header, else one decode (PNG, raw)."""
        if fmt == "jpeg":
            return jpeg_size(payload)
        import cv2  # PNG and raw images only

        img = cv2.imdecode(np.frombuffer(payload, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
        return None if img is None else (int(img.shape[1]), int(img.shape[0]))

    def _model(self) -> dict[str, object]:
        if "model" in self.model:
            if self.first_size is None or self.first_size == (self.model.get("width"), self.model.get("height")):
                return self.model
            width, height = self.first_size
            if self.model["model"] in SCALE_FREE_MODELS:
                # lens geometry in fractions / bearings per column: the recorded size is the camera's size
                return {**self.model, "width": width, "height": height}
            return self._scaled_intrinsics(width, height)
        width, height = self.first_size or (0, 0)
        return {"model": UNKNOWN_MODEL, "width": width, "height": height, "frame_id": self.frame_id, **self.model}

    def _scaled_intrinsics(self, width: int, height: int) -> dict[str, object]:
        """The profile's pixel intrinsics for images recorded at another size: scaled when the aspect ratio
        is the same (a downscaled stream), kept otherwise; either way the episode says so."""
        m = dict(self.model)
        w0, h0 = int(m["width"]), int(m["height"])
        topic = self.binding.topic
        if abs(width / w0 - height / h0) > 1e-3 * max(width / w0, height / h0):
            self.size_warning = (
                f"{topic}: images are {width}x{height}, the profile's {m['model']} intrinsics are for {w0}x{h0} "
                "(another aspect ratio): kept unscaled; declare this camera's intrinsics (docs/CAMERAS.md)"
            )
            return m
        s = width / w0
        for k in ("fx", "fy", "cx", "cy", "f"):
            if m.get(k) is not None:
                m[k] = float(m[k]) * s
        m.update(width=width, height=height)
        self.size_warning = (
            f"{topic}: images are {width}x{height}, the profile's {m['model']} intrinsics are for {w0}x{h0}: "
            f"scaled by {s:g}"
        )
        return m

    def abort(self) -> None:
        self.images.abort()
        if self.small is not None:
            self.small.abort()


def _immutable(raw: bytes | memoryview) -> bytes | memoryview:
    """``raw`` itself when its bytes cannot change while the image writer's queue holds it (``bytes``, or a view
    of ``bytes``: a ROS 1 chunk read by the indexed source), otherwise a copy (a view into a buffer its source
    may reuse)."""
    if isinstance(raw, bytes) or (isinstance(raw, memoryview) and isinstance(raw.obj, bytes)):
        return raw
    return bytes(raw)
