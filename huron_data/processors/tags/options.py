"""What ``huron-data tags`` is asked for: :class:`TagsOptions` (recorded in the manifest under ``derived.tags``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from huron_data.options import episodes_field, force_field, option, workers_field
from huron_data.processors.tags.families import TagFamilyError, family_name, family_size
from huron_data.stage import StageOptions, how

DEFAULT_FAMILY = "apriltag_36h11"


def parse_tag_sizes(values: tuple[str, ...] | list[str]) -> tuple[float | None, tuple[tuple[int, float], ...]]:
    """``--tag-size`` values: ``METRES`` (the default edge) or ``ID=METRES``; a bad value is a one-line error."""
    from huron_data.errors import UsageError

    default: float | None = None
    per_id: list[tuple[int, float]] = []
    for raw in values:
        text = str(raw).strip()
        key, sep, value = text.partition("=")
        try:
            if sep:
                per_id.append((int(key), float(value)))
            elif default is None:
                default = float(text)
            else:
                raise UsageError(f"--tag-size {text}: a default edge is already given ({default}); use ID=METRES")
        except ValueError:
            raise UsageError(f"--tag-size {text!r}: give METRES (e.g. 0.2) or ID=METRES (e.g. 7=0.1)") from None
    return default, tuple(per_id)


def tag_size_fields(values: tuple[str, ...] | list[str]) -> dict[str, Any]:
    """The ``tag_size`` and ``tag_sizes`` fields that the ``--tag-size`` values give (:func:`parse_tag_sizes`)."""
    default, per_id = parse_tag_sizes(values)
    return {"tag_size": default, "tag_sizes": per_id}


@dataclass(frozen=True)
class TagsOptions(StageOptions):
    """The camera, family and tag sizes of the tags stage; ``episodes``, ``force``, ``workers`` and ``threads``
    say how to run. Each tag's edge (the black square, metres) is ``tag_sizes[id]`` when given, else
    ``tag_size``; a tag with neither is counted in the summary (``unsized``) and not written."""

    camera: str = option("fisheye", help="Camera role whose images are searched.")
    family: str = option(
        DEFAULT_FAMILY,
        help="Tag family: apriltag_16h5, apriltag_25h9, apriltag_36h10, apriltag_36h11, "
        "aruco_<4-7>x<4-7>_<50|100|250|1000> (e.g. aruco_5x5_1000, aruco_detect's default), aruco_original, "
        "aruco_mip_36h12.",
    )
    # edge of the tags without their own size (m); the command line's --tag-size values give it and tag_sizes
    # (ID=METRES)
    tag_size: float | None = option(
        None,
        flag="--tag-size",
        multiple=True,
        required=True,
        parse=tag_size_fields,
        fills=("tag_sizes",),
        help="Edge of the tags' black square in metres (e.g. 0.2); ID=METRES for a tag of another size (repeatable).",
    )
    tag_sizes: tuple[tuple[int, float], ...] = ()  # (id, edge in m) of the tags of other sizes
    frame_step: int = option(1, minimum=1, help="Search every n-th frame.")
    upsample: int = option(
        1,
        minimum=1,
        maximum=4,
        help="Also search each image enlarged this many times: finds tags of 2-3 pixels per cell, costs ~n^2 time.",
    )
    second_pass: bool = True  # decode the quads OpenCV's detector rejected
    max_reprojection_px: float = option(
        3.0,
        flag="--max-reprojection",
        minimum=0.0,
        min_open=True,
        help="Drop a tag whose posed corners miss the found ones by more than this (RMS pixels).",
    )
    episodes: tuple[str, ...] = episodes_field()
    force: bool = force_field()
    workers: int = workers_field()
    threads: int | None = how(None)  # OpenCV threads per process (default: CPUs / workers)

    def validate(self) -> None:
        if not self.camera:
            self.fail("camera", "must name a camera (e.g. fisheye)")
        try:
            canonical = family_name(self.family)
        except TagFamilyError as e:
            self.fail("family", str(e))
        if canonical != self.family:
            object.__setattr__(self, "family", canonical)
        if self.tag_size is not None and not (self.tag_size > 0 and math.isfinite(self.tag_size)):
            self.fail("tag_size", f"must be an edge length > 0 m, got {self.tag_size}")
        seen: set[int] = set()
        n = family_size(self.family)
        for item in self.tag_sizes:
            if len(item) != 2:
                self.fail("tag_sizes", f"takes (id, metres) pairs, got {item!r}")
            tag_id, size = item
            if not 0 <= int(tag_id) < n:
                self.fail("tag_sizes", f"tag {tag_id}: family {self.family} has ids 0..{n - 1}")
            if not (float(size) > 0 and math.isfinite(float(size))):
                self.fail("tag_sizes", f"tag {tag_id}: the edge must be > 0 m, got {size}")
            if int(tag_id) in seen:
                self.fail("tag_sizes", f"tag {tag_id} is given two sizes")
            seen.add(int(tag_id))
        if self.tag_size is None and not self.tag_sizes:
            self.fail("tag_size", "give the tags' edge length in metres (the black square), e.g. 0.2, or per id 7=0.1")
        if self.frame_step < 1:
            self.fail("frame_step", f"must be at least 1, got {self.frame_step}")
        if not 1 <= self.upsample <= 4:
            self.fail("upsample", f"must be 1 (off) to 4, got {self.upsample}")
        if not self.max_reprojection_px > 0:
            self.fail("max_reprojection_px", f"must be > 0 px, got {self.max_reprojection_px}")
        if self.workers < 1:
            self.fail("workers", f"must be at least 1, got {self.workers}")
        if self.threads is not None and self.threads < 1:
            self.fail("threads", f"must be at least 1, got {self.threads}")

    def size_of(self, tag_id: int) -> float | None:
        """The edge length of tag ``tag_id`` (m), or None when neither ``tag_sizes`` nor ``tag_size`` gives one."""
        for i, size in self.tag_sizes:
            if int(i) == int(tag_id):
                return float(size)
        return self.tag_size


__all__ = ["DEFAULT_FAMILY", "TagsOptions", "parse_tag_sizes", "tag_size_fields"]
