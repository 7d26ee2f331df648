"""What a convert run is asked to do: :class:`ConvertOptions`."""

from __future__ import annotations

import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

from huron_data.options import key_values, option, workers_field
from huron_data.stage import StageOptions, how

# the sides of a training-size copy (``image_sizes``): beyond these, the resize cannot allocate or means nothing
MIN_IMAGE_SIDE = 8
MAX_IMAGE_SIDE = 8192

Inputs = Union[Sequence[Union[str, "os.PathLike[str]"]], str, "os.PathLike[str]"]
_SIZE = re.compile(r"^(\d+)x(\d+)$")


def parse_image_sizes(items: Iterable[str] | None) -> dict[str, tuple[int, int]]:
    """``--image-size`` values (``CAM=WxH``, several joined by commas) as ``image_sizes``; a ValueError names the
    flag and the part it cannot read."""
    sizes = {}
    for item in items or ():
        for part in item.split(","):
            cam, _, size = part.partition("=")
            m = _SIZE.match(size.strip())
            if not cam or not m:
                raise ValueError(f"--image-size expects CAMERA=WxH[,CAMERA=WxH], e.g. spherical=256x128, got {part!r}")
            sizes[cam.strip()] = (int(m.group(1)), int(m.group(2)))
    return sizes


@dataclass(frozen=True)
class ConvertOptions(StageOptions):
    """Options of ``run_convert``; each problem is an :class:`~huron_data.stage.OptionError` naming the field.

    ``image_sizes``, ``jpeg_quality``, the tolerances and ``recover`` are the
    conversion options of every episode (with the sources' bytes, the profile,
    ``topics`` and ``labels`` they make an episode's identity, its ``task_key``:
    changing one re-converts). ``inputs``, ``keep_going`` and ``group_splits`` say
    what to convert; the ``how`` fields (``fsync``, ``source_sha256``, ``workers``)
    only how.
    """

    inputs: tuple[str, ...] = ()  # files, directories (searched) and globs; a path or a list is kept as a tuple
    profile: str = option("huron", help="Topic profile: built-in name or YAML file.")
    topics: Mapping[str, str] = option(
        default_factory=dict,
        flag="--topic",
        multiple=True,
        parse=key_values("--topic"),
        metavar="ROLE=/name",
        help="Bind a role to a topic, overriding the profile.",
    )
    # labels of every episode (beside any sidecar's)
    labels: Mapping[str, str] = option(
        default_factory=dict,
        flag="--label",
        multiple=True,
        parse=key_values("--label"),
        metavar="KEY=VALUE",
        help="Label every episode (e.g. environment=hall, subset=naive).",
    )
    # camera -> (W, H) training copies
    image_sizes: Mapping[str, tuple[int, int]] = option(
        default_factory=dict,
        flag="--image-size",
        multiple=True,
        parse=parse_image_sizes,
        metavar="CAM=WxH",
        help="Also store training-size copies, e.g. spherical=256x128,fisheye=160x120.",
    )
    camera_models: Mapping[str, str] = option(
        default_factory=dict,
        flag="--camera-model",
        multiple=True,
        parse=key_values("--camera-model"),
        metavar="CAM=MODEL",
        help="Override a camera's model, e.g. spherical=equirectangular for stitched panoramas "
        "(dual_fisheye, equirectangular; docs/CAMERAS.md).",
    )
    jpeg_quality: int = 90  # raw Image messages stored as JPEG
    # the training-size copies: at 256x128 the JPEG artefacts of quality 90 are half of what separates the sacson
    # tensors from the released preprocessing of the real THETA frame (docs/TORCH.md), 95 costs ~30 % more bytes
    copy_jpeg_quality: int = 95
    pose_tolerance_ns: int = 500_000_000  # no pose interpolation across odometry gaps longer than this
    scan_tolerance_ns: int = 150_000_000  # nearest scan must be this close to a frame
    recover: bool = option(False, help="Read ROS 1 bags with a broken index by scanning their chunks.")
    # (else stop at the first failure)
    keep_going: bool = option(False, help="Record a bad recording as a failed episode and go on.")
    group_splits: bool = option(
        True,
        flag="--no-group-splits",
        help="Do not join <name>_<N>.bag files into one recording.",
    )
    # durable against power loss; atomic against crashes either way
    fsync: bool = how(
        True,
        flag="--no-fsync",
        help="Skip fsync (scratch outputs): still atomic against crashes, not against power loss.",
    )
    source_sha256: bool = how(
        True,
        flag="--no-sha256",
        help="Skip the sha256 provenance digest of the sources (resuming still checks their bytes, by xxh3-128).",
    )
    workers: int = workers_field()

    def __post_init__(self) -> None:
        if isinstance(self.inputs, (str, os.PathLike, Iterable)) and not isinstance(self.inputs, Mapping):
            try:
                object.__setattr__(self, "inputs", as_inputs(self.inputs))
            except TypeError as err:
                self.fail("inputs", f"must be paths (str or Path), got {self.inputs!r} ({err})")
        for name in ("topics", "labels", "camera_models"):
            value = getattr(self, name)
            if isinstance(value, Mapping):
                object.__setattr__(self, name, {str(k): str(v) for k, v in value.items()})
        super().__post_init__()
        object.__setattr__(self, "image_sizes", {cam: (int(w), int(h)) for cam, (w, h) in self.image_sizes.items()})

    def validate(self) -> None:
        """The values themselves (no I/O): what they mean for the profile is checked when the run is planned
        (:func:`huron_data.convert.plan.plan_convert`), with the profile loaded once."""
        if not isinstance(self.inputs, tuple) or not self.inputs:
            self.fail("inputs", "give at least one recording: a file, a directory or a glob")
        if not isinstance(self.profile, (str, os.PathLike)) or not str(self.profile):
            self.fail("profile", f"must be a built-in profile's name or a YAML file's path, got {self.profile!r}")
        for name in ("topics", "labels", "image_sizes", "camera_models"):
            if not isinstance(getattr(self, name), Mapping):
                self.fail(name, f"must be a mapping, not {type(getattr(self, name)).__name__}")
        from huron_data.cameras.models import MODELS

        for cam, model in self.camera_models.items():
            if model not in MODELS:
                self.fail("camera_models", f"the model of {cam!r} must be one of {', '.join(MODELS)}, got {model!r}")
        for cam, size in self.image_sizes.items():
            if not (isinstance(size, (tuple, list)) and len(size) == 2 and all(_positive_int(v) for v in size)):
                self.fail("image_sizes", f"the size of {cam!r} must be (width, height) in pixels, got {size!r}")
            if not all(MIN_IMAGE_SIDE <= v <= MAX_IMAGE_SIDE for v in size):
                self.fail(
                    "image_sizes",
                    f"the size of {cam!r} must be from {MIN_IMAGE_SIDE} to {MAX_IMAGE_SIDE} pixels a side "
                    f"(a training-size copy is usually smaller than the camera's images), got {size[0]}x{size[1]}",
                )
        for name in ("jpeg_quality", "copy_jpeg_quality"):
            value = getattr(self, name)
            if not (_positive_int(value) and value <= 100):
                self.fail(name, f"must be a whole number from 1 to 100, got {value!r}")
        for name in ("pose_tolerance_ns", "scan_tolerance_ns"):
            value = getattr(self, name)
            if not (_positive_int(value) or value == 0):
                self.fail(name, f"must be a whole number of nanoseconds >= 0, got {value!r}")
        if not _positive_int(self.workers):
            self.fail("workers", f"must be a whole number of at least 1, got {self.workers!r}")

    def episode_options(self) -> dict[str, Any]:
        """The conversion options of every episode: stored in ``episode.json`` and part of its ``task_key``."""
        return {
            "image_sizes": {k: list(v) for k, v in sorted(self.image_sizes.items())},
            **({"camera_models": dict(sorted(self.camera_models.items()))} if self.camera_models else {}),
            "jpeg_quality": self.jpeg_quality,
            "copy_jpeg_quality": self.copy_jpeg_quality,
            "pose_tolerance_ns": self.pose_tolerance_ns,
            "scan_tolerance_ns": self.scan_tolerance_ns,
            "recover": self.recover,
        }


def as_inputs(inputs: Inputs) -> tuple[str, ...]:
    """One path or several as the tuple of str that :attr:`ConvertOptions.inputs` holds."""
    if isinstance(inputs, (str, os.PathLike)):
        return (os.fspath(inputs),)
    return tuple(os.fspath(p) for p in inputs)


def _positive_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0


__all__ = ["ConvertOptions", "Inputs", "as_inputs"]
