"""The tag detections chaining and the topological graph read: recorded (``ar_detections``), found in the
images by ``huron-data tags`` (``tag_detections``), or both.

Both tables share the pose columns of ``ar_detections``; :func:`episode_tag_detections` returns those
columns and a ``source`` column (``topic`` or ``image:<camera>:<family>``). ``auto`` takes the image-found
tags of an episode the tags stage has processed and the recorded ones otherwise. Only pyarrow: the chaining
imports this without OpenCV.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pyarrow as pa

from huron_data.errors import UsageError
from huron_data.options import Choice, option


class Detections(Choice):
    """Which tag detections chaining and the graph read: the recorded ones (the ``ar_detections`` topic), the
    ones ``huron-data tags`` found in the images, both, or ``auto``: the image-found ones of the episodes the
    tags stage processed, the recorded ones elsewhere."""

    AUTO = "auto"
    RECORDED = "recorded"
    IMAGE = "image"
    BOTH = "both"


SOURCES = Detections.values()

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
STAGE = "tags"


def detections_field() -> Any:
    """The ``detections`` field the chaining and the graph share (``--detections``, default ``auto``)."""
    return option(
        Detections.AUTO,
        help="Tag detections to use: recorded (the ar_detections topic), image (found by `huron-data tags`), "
        "both, or auto (image where `tags` processed the episode, else recorded).",
    )


_AR_COLUMNS = (
    "t_ns",
    "stamp_ns",
    "frame_id",
    "tag_id",
    "confidence",
    *("sx", "sy", "sz", "sqx", "sqy", "sqz", "sqw"),
    *("bx", "by", "bz", "bqx", "bqy", "bqz", "bqw"),
)


def tags_processed(ds: Dataset, episode: str) -> bool:
    """Whether ``huron-data tags`` has written this episode's ``tag_detections``."""
    entry = ds.manifest.derived.get(STAGE)
    return entry is not None and episode in entry.episodes and ds.has_table("tag_detections", episode)


def tags_state(ds: Dataset) -> str:
    """What the tags stage has done to the dataset (its options and episodes): stored chains made with image-found
    tags are stale when this changes."""
    entry = ds.manifest.derived.get(STAGE)
    if entry is None:
        return ""
    return f"{entry.options_key}:{','.join(sorted(entry.episodes))}"


def episode_tag_detections(ds: Dataset, episode: str, source: Detections | str = Detections.AUTO) -> pa.Table:
    """The tag detections of ``episode`` by ``source`` (:class:`Detections`), in time order, with ``source``."""
    try:
        source = Detections.parse(source)
    except ValueError as err:
        raise UsageError(f"detections {err}") from None
    parts = []
    image = source in ("image", "both") or (source == "auto" and tags_processed(ds, episode))
    if source in ("recorded", "both") or (source == "auto" and not image):
        t = ds.table("ar_detections", episode).select(list(_AR_COLUMNS))
        parts.append(t.append_column("source", pa.array(["topic"] * t.num_rows, pa.string())))
    if image:
        t = ds.table("tag_detections", episode)
        names = [f"image:{c}:{f}" for c, f in zip(t.column("camera").to_pylist(), t.column("family").to_pylist())]
        parts.append(t.select(list(_AR_COLUMNS)).append_column("source", pa.array(names, pa.string())))
    out = pa.concat_tables(parts) if len(parts) > 1 else parts[0]
    if out.num_rows:
        out = out.sort_by([("t_ns", "ascending")])
    return out


__all__ = ["SOURCES", "Detections", "detections_field", "episode_tag_detections", "tags_processed", "tags_state"]
