"""What a GNM export is asked for: :class:`GnmExportOptions`, checked on construction."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from huron_data.exports.fields import output_field
from huron_data.exports.gnm.view import DEFAULT_HFOV_DEG, DEFAULT_VIEW_SIZES, View
from huron_data.exports.gnm.write import JPEG_QUALITY
from huron_data.options import option, workers_field
from huron_data.stage import StageOptions

# their process_data_utils IMAGE_SIZE (160, 120), 4:3 like the fisheye; a raw spherical frame keeps its 2:1
# aspect at the paper's policy size (their loader centre-crops to 4:3); the views of a 360 camera have their own
# (view.DEFAULT_VIEW_SIZES: front 160x120, front_lens 128x128)
DEFAULT_IMAGE_SIZES = {"fisheye": (160, 120), "spherical": (256, 128)}
# 15 samples give one training sample in every released config: ViNT/GNM need
# context 5 + horizon 5 + end_slack 3 + 1, NoMaD context 3 + horizon 8 + end_slack 3 + 1
DEFAULT_MIN_LENGTH = 15
# the default sampling rate: the camera's frame rate, at most this (Hz)
DEFAULT_MAX_RATE = 4.0


@dataclass(frozen=True)
class GnmExportOptions(StageOptions):
    """What to export and where: ``out`` (new, empty, or an earlier gnm export), the ``camera`` role sampled at
    ``rate`` Hz (default: the camera's frame rate in the dataset, at most 4 Hz), as ``view`` (what of a 360
    degree camera each image is, :mod:`~huron_data.exports.gnm.view`: ``auto`` = ``front`` for a dual-fisheye
    camera, a perspective view ``hfov_deg`` wide looking forward; ``raw`` = the stored frame, the default for every
    other camera; ``front_lens`` = the forward lens's circle), at ``image_size`` (W, H) or "WxH" (default 160x120
    fisheye and front view, 256x128 raw spherical, 128x128 front lens).

    ``split`` is the training share of episodes (shuffled with ``seed``); segments shorter than ``min_length``
    samples are dropped; a step slower than ``stop_speed`` m/s cuts a segment; ``tolerance_s`` is the largest gap
    between a sample time and its frame (default half a period); ``name`` is the dataset key in their configs
    (``sacson`` is already in them); ``quality`` the JPEG quality of resized images.
    """

    out: Path = output_field()
    camera: str = option("fisheye", help="Camera role to export (fisheye, spherical).")
    rate: float | None = option(
        None,
        minimum=0.0,
        min_open=True,
        help="Sampling rate by time, Hz.",
        default_help="the camera's frame rate, at most 4",
    )
    image_size: tuple[int, int] | None = option(
        None,
        metavar="WxH",
        help="Image size.",
        default_help="160x120 fisheye and --view front, 256x128 raw spherical, 128x128 front_lens",
    )
    split: float = option(0.8, minimum=0.0, maximum=1.0, help="Share of episodes in the train split.")
    seed: int = option(0, help="Seed of the episode shuffle (numpy Generator).")
    min_length: int = option(DEFAULT_MIN_LENGTH, minimum=1, help="Drop segments shorter than this many samples.")
    stop_speed: float = option(0.05, minimum=0.0, help="Cut where the speed over a sample interval is below this, m/s.")
    tolerance_s: float | None = option(
        None,
        flag="--tolerance",
        minimum=0.0,
        help="Largest gap between a sample time and its frame, s.",
        default_help="half a period",
    )
    name: str = option("sacson", help="Dataset key in the training configs and the split folder name.")
    quality: int = JPEG_QUALITY
    view: View = option(
        View.AUTO,
        help="What each image of a 360 camera is: front = an undistorted forward perspective view through the "
        "camera model, raw = the stored frame, front_lens = the forward lens's circle; auto = front for a "
        "dual-fisheye camera, raw otherwise.",
    )
    hfov_deg: float = option(
        DEFAULT_HFOV_DEG,
        flag="--hfov",
        minimum=10.0,
        maximum=160.0,
        help="Horizontal field of view of --view front, degrees.",
    )
    workers: int = workers_field()

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        size: Any = self.image_size
        if isinstance(size, str):
            w, sep, h = size.lower().partition("x")
            if not sep or not w.isdigit() or not h.isdigit():
                self.fail("image_size", f"must be WxH, e.g. 160x120, not {size!r}")
            size = (int(w), int(h))
        if isinstance(size, list):
            size = tuple(size)
        object.__setattr__(self, "image_size", size)
        super().__post_init__()

    def validate(self) -> None:
        self._validate_sampling()
        size = self.image_size
        if size is not None and not (
            isinstance(size, tuple) and len(size) == 2 and all(_whole(v) and v >= 1 for v in size)
        ):
            self.fail("image_size", f"must be (W, H) or WxH with positive W and H, e.g. 160x120, not {size!r}")
        if not _number(self.split) or not 0.0 <= self.split <= 1.0:
            self.fail("split", f"must lie in [0, 1] (the training share of episodes), not {self.split!r}")
        if not _whole(self.seed):
            self.fail("seed", f"must be a whole number, not {self.seed!r}")
        if not isinstance(self.name, str) or not self.name or "/" in self.name or self.name.startswith("."):
            self.fail("name", f"{self.name!r} must be a plain dataset name such as sacson")
        if not _whole(self.quality) or not 1 <= self.quality <= 100:
            self.fail("quality", f"must be a JPEG quality in 1..100, not {self.quality!r}")
        if not _number(self.hfov_deg) or not 10.0 <= self.hfov_deg <= 160.0:
            self.fail("hfov_deg", f"must lie in [10, 160] degrees (a perspective view), not {self.hfov_deg!r}")
        if not _whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")

    def _validate_sampling(self) -> None:
        if not isinstance(self.camera, str) or not self.camera:
            self.fail("camera", f"must be a camera role such as fisheye, not {self.camera!r}")
        if self.rate is not None and (not _number(self.rate) or not self.rate > 0):
            self.fail("rate", f"must be positive (Hz), not {self.rate!r}")
        if not _whole(self.min_length) or self.min_length < 1:
            self.fail("min_length", f"must be at least 1 sample, not {self.min_length!r}")
        if not _number(self.stop_speed) or not self.stop_speed >= 0:
            self.fail("stop_speed", f"must be >= 0 m/s, not {self.stop_speed!r}")
        if self.tolerance_s is not None and (not _number(self.tolerance_s) or not self.tolerance_s >= 0):
            self.fail("tolerance_s", f"must be >= 0 s, not {self.tolerance_s!r}")

    @property
    def size(self) -> tuple[int, int]:
        """The export image size (W, H): ``image_size`` or the camera's default."""
        if self.image_size is not None:
            return (int(self.image_size[0]), int(self.image_size[1]))
        if self.view in DEFAULT_VIEW_SIZES:
            return DEFAULT_VIEW_SIZES[self.view]
        return DEFAULT_IMAGE_SIZES.get(self.camera, (160, 120))

    @property
    def rate_hz(self) -> float:
        """``rate``, which :func:`~huron_data.exports.gnm.run_export_gnm` sets from the camera before it plans
        (4 Hz until then)."""
        return DEFAULT_MAX_RATE if self.rate is None else float(self.rate)

    @property
    def tolerance_ns(self) -> int:
        """``tolerance_s`` in ns; half a sample period by default."""
        if self.tolerance_s is None:
            return int(round(1e9 / self.rate_hz)) // 2
        return int(round(self.tolerance_s * 1e9))

    def marker_options(self) -> dict[str, Any]:
        """The options as the marker records them (resolved: the rate, the size, the tolerance, the view)."""
        return {
            "camera": self.camera,
            "rate_hz": self.rate_hz,
            "image_size": list(self.size),
            "split": self.split,
            "seed": self.seed,
            "min_length": self.min_length,
            "stop_speed": self.stop_speed,
            "tolerance_s": self.tolerance_ns / 1e9,
            "name": self.name,
            "jpeg_quality": self.quality,
            "view": self.view,
            **({"hfov_deg": self.hfov_deg} if self.view == "front" else {}),
        }


def _whole(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


__all__ = ["DEFAULT_IMAGE_SIZES", "DEFAULT_MAX_RATE", "DEFAULT_MIN_LENGTH", "GnmExportOptions"]
