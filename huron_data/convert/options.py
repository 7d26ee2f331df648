"""What a convert run is asked to do: :class:`ConvertOptions`."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

from huron_data.errors import HuronError
from huron_data.stage import StageOptions, how

# the sides of a training-size copy (``image_sizes``): beyond these, the resize cannot allocate or means nothing
MIN_IMAGE_SIDE = 8
MAX_IMAGE_SIDE = 8192

Inputs = Union[Sequence[Union[str, "os.PathLike[str]"]], str, "os.PathLike[str]"]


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
    profile: str = "huron"  # built-in name or a YAML file
    topics: Mapping[str, str] = field(default_factory=dict)  # role -> topic, overriding the profile
    labels: Mapping[str, str] = field(default_factory=dict)  # labels of every episode (beside any sidecar's)
    image_sizes: Mapping[str, tuple[int, int]] = field(default_factory=dict)  # camera -> (W, H) training copies
    camera_models: Mapping[str, str] = field(default_factory=dict)  # camera -> model, overriding the profile
    jpeg_quality: int = 90  # raw Image messages stored as JPEG
    # the training-size copies: at 256x128 the JPEG artefacts of quality 90 are half of what separates the sacson
    # tensors from the released preprocessing of the real THETA frame (docs/TORCH.md), 95 costs ~30 % more bytes
    copy_jpeg_quality: int = 95
    pose_tolerance_ns: int = 500_000_000  # no pose interpolation across odometry gaps longer than this
    scan_tolerance_ns: int = 150_000_000  # nearest scan must be this close to a frame
    recover: bool = False  # read ROS 1 bags with a non-standard index by scanning their chunks
    keep_going: bool = False  # record a failed recording and go on (else stop at the first failure)
    group_splits: bool = True  # join <name>_<N>.bag files that follow each other into one recording
    fsync: bool = how(True)  # durable against power loss; atomic against crashes either way
    source_sha256: bool = how(True)  # provenance digest of the sources (identity uses xxh3-128 regardless)
    workers: int = how(1)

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
        if not isinstance(self.inputs, tuple) or not self.inputs:
            self.fail("inputs", "give at least one recording: a file, a directory or a glob")
        for name in ("topics", "labels", "image_sizes", "camera_models"):
            if not isinstance(getattr(self, name), Mapping):
                self.fail(name, f"must be a mapping, not {type(getattr(self, name)).__name__}")
        from huron_data.convert.roles.registry import camera_roles
        from huron_data.readers import load_profile

        try:
            profile = load_profile(self.profile)
        except HuronError as err:
            self.fail("profile", str(err))
        unknown = sorted(set(self.topics) - set(profile.roles))
        if unknown:
            self.fail(
                "topics",
                f"unknown role {unknown[0]!r}; roles of profile {self.profile!r}: {', '.join(sorted(profile.roles))}",
            )
        cameras = camera_roles(profile)
        from huron_data.cameras.models import MODELS

        for cam, model in self.camera_models.items():
            if cam not in cameras:
                self.fail(
                    "camera_models",
                    f"unknown camera {cam!r}; cameras of profile {self.profile!r}: {', '.join(cameras) or 'none'}",
                )
            if model not in MODELS:
                self.fail("camera_models", f"the model of {cam!r} must be one of {', '.join(MODELS)}, got {model!r}")
            if model in ("equidistant", "pinhole") and profile.cameras.get(cam, {}).get("model") != model:
                self.fail(
                    "camera_models",
                    f"{cam!r} as {model!r} needs intrinsics in pixels (fx, cx, cy): declare them in a profile "
                    "(--profile FILE, docs/CAMERAS.md) instead",
                )
        for cam, size in self.image_sizes.items():
            if cam not in cameras:
                self.fail(
                    "image_sizes",
                    f"unknown camera {cam!r}; cameras of profile {self.profile!r}: {', '.join(cameras) or 'none'}",
                )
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
