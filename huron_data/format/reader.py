"""Reading a converted dataset.

::

    ds = Dataset("out")
    ds.episode_ids                       # complete episodes only
    ds.table("odometry", "episode_000")  # an Arrow table (empty, declared schema, when absent)
    ds.frames("episode_000", "spherical")
    ds.image("episode_000", "spherical", 42)               # JPEG bytes: one seek, one read
    ds.image("episode_000", "spherical", 42, decode=True)  # RGB uint8 array
    ds.image(..., size="small")                            # the training-size copy

The on-disk layout is drawn in :mod:`huron_data.format.layout` and
``docs/FORMAT.md``. File handles are opened lazily per process, so a Dataset
can be handed to forked or spawned data-loader workers.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from huron_data.errors import DatasetError, UsageError
from huron_data.format.io import write_parquet_atomic
from huron_data.format.layout import EPISODE_META, EPISODES_TABLE, episode_dir, table_path
from huron_data.format.manifest import manifest_transaction
from huron_data.format.meta import CameraMeta, EpisodeMeta, Extrinsics, Manifest
from huron_data.format.schema import check_table, empty_table


class Dataset:
    """A converted huron-data dataset (format v1), read-only except for processor outputs."""

    def __init__(self, root):
        self.root = Path(root)
        self.manifest = Manifest.load(self.root)
        self._handles: dict[tuple[int, str], Any] = {}
        self._meta: dict[str, EpisodeMeta] = {}

    # ------------------------------------------------------------------ episodes
    @property
    def format_version(self) -> int:
        return self.manifest.format_version

    @property
    def episode_ids(self) -> list[str]:
        return self.manifest.complete_ids

    @property
    def failed_episodes(self) -> dict[str, str]:
        return {eid: e.reason for eid, e in self.manifest.failed.items()}

    @cached_property
    def episodes(self) -> pa.Table:
        path = self.root / EPISODES_TABLE
        if not path.is_file():
            return empty_table("episodes")
        return pq.read_table(path)

    def _check_episode(self, episode: str) -> None:
        if not isinstance(self.manifest.episodes.get(episode), EpisodeMeta):
            shown = ", ".join(self.episode_ids[:10]) or "none"
            raise UsageError(f"dataset {self.root} has no complete episode {episode!r}; episodes: {shown}")

    def episode_dir(self, episode: str) -> Path:
        self._check_episode(episode)
        return episode_dir(self.root, episode)

    def episode_meta(self, episode: str) -> EpisodeMeta:
        """The episode's ``episode.json`` (sources, counts, roles, cameras, extrinsics, warnings)."""
        if episode not in self._meta:
            self._meta[episode] = EpisodeMeta.load(self.episode_dir(episode) / EPISODE_META)
        return self._meta[episode]

    def iter_episodes(self) -> Iterator[EpisodeMeta]:
        """The metadata of every complete episode, in id order."""
        for eid in self.episode_ids:
            yield self.episode_meta(eid)

    def cameras(self, episode: str | None = None) -> list[str]:
        """Camera roles recorded in ``episode`` (or in any episode)."""
        eps = [episode] if episode else self.episode_ids
        found = []
        for eid in eps:
            for cam in self.episode_meta(eid).cameras:
                if cam not in found:
                    found.append(cam)
        return found

    def camera_model(self, episode: str, camera: str) -> CameraMeta:
        cams = self.episode_meta(episode).cameras
        if camera not in cams:
            raise UsageError(f"episode {episode!r} has no camera {camera!r}; it has: {', '.join(cams) or 'none'}")
        return cams[camera]

    # ------------------------------------------------------------------ tables
    def has_table(self, name: str, episode: str | None = None) -> bool:
        return table_path(self.root, name, episode).is_file()

    def table(self, name: str, episode: str | None = None, columns: list[str] | None = None) -> pa.Table:
        """Table ``name`` of one episode; ``episode=None`` concatenates all episodes with an ``episode_id`` column.

        A stream the recording did not have reads as an empty table with the declared schema.
        """
        if episode is None:
            parts = []
            for eid in self.episode_ids:
                t = self.table(name, eid, columns)
                parts.append(t.append_column("episode_id", pa.array([eid] * t.num_rows, pa.string())))
            if not parts:
                return empty_table(name).append_column("episode_id", pa.array([], pa.string()))
            return pa.concat_tables(parts, promote_options="permissive")
        self._check_episode(episode)
        path = table_path(self.root, name, episode)
        if not path.is_file():
            t = empty_table(name)
            return t.select(columns) if columns else t
        return pq.read_table(path, columns=columns)

    def derived_table(self, name: str) -> pa.Table:
        """A dataset-level processor output (``derived/<name>.parquet``)."""
        path = table_path(self.root, name, None)
        if not path.is_file():
            raise DatasetError(f"dataset {self.root} has no {name!r} table yet; run the processor that makes it")
        return pq.read_table(path)

    def frames(self, episode: str, camera: str | None = None) -> pa.Table:
        t = self.table("frames", episode)
        if camera is not None:
            if camera not in self.episode_meta(episode).cameras:
                raise UsageError(
                    f"episode {episode!r} has no camera {camera!r}; "
                    f"it has: {', '.join(self.cameras(episode)) or 'none'}"
                )
            t = t.filter(pc.equal(t["camera"], camera))
        return t

    # ------------------------------------------------------------------ images
    def _fd(self, path: str) -> int:
        """A read-only descriptor per file and per process (data-loader workers reopen theirs)."""
        key = (os.getpid(), path)
        f = self._handles.get(key)
        if f is None:
            f = self._handles[key] = open(path, "rb")
        return f.fileno()

    def _locations(self, episode: str, camera: str, size: str):
        """(files, file index per frame, offsets, lengths) of one camera stream, cached."""
        key = (episode, camera, size)
        cache = self.__dict__.setdefault("_loc_cache", {})
        loc = cache.get(key)
        if loc is not None:
            return loc
        if size not in ("full", "small"):
            raise UsageError(f"size must be 'full' or 'small', not {size!r}")
        prefix = "image" if size == "full" else "small"
        t = self.frames(episode, camera).select([f"{prefix}_file", f"{prefix}_offset", f"{prefix}_length"])
        rel = t[f"{prefix}_file"].to_pylist()
        if size == "small" and (not rel or rel[0] is None):
            raise UsageError(
                f"episode {episode!r} camera {camera!r} has no training-size copies; "
                f"convert with `huron-data convert --image-size {camera}=WxH`"
            )
        edir = episode_dir(self.root, episode)
        files = sorted(set(rel))
        index = {f: i for i, f in enumerate(files)}
        loc = (
            [str(edir / f) for f in files],
            np.array([index[f] for f in rel], dtype=np.int32),
            t[f"{prefix}_offset"].to_numpy(zero_copy_only=False).astype(np.int64),
            t[f"{prefix}_length"].to_numpy(zero_copy_only=False).astype(np.int64),
        )
        cache[key] = loc
        return loc

    def image_location(self, episode: str, camera: str, frame_index: int, size: str = "full") -> tuple[Path, int, int]:
        """(file, offset, length) of one frame's encoded bytes."""
        files, file_idx, offsets, lengths = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(offsets):
            raise UsageError(f"episode {episode!r} camera {camera!r} has {len(offsets)} frames; no frame {frame_index}")
        return Path(files[file_idx[frame_index]]), int(offsets[frame_index]), int(lengths[frame_index])

    def image(self, episode: str, camera: str, frame_index: int, *, size: str = "full", decode: bool = False):
        """The encoded bytes of one frame, or with ``decode=True`` an RGB ``uint8`` array [H, W, 3]."""
        files, file_idx, offsets, lengths = self._locations(episode, camera, size)
        if not 0 <= frame_index < len(offsets):
            raise UsageError(f"episode {episode!r} camera {camera!r} has {len(offsets)} frames; no frame {frame_index}")
        path = files[file_idx[frame_index]]
        length = int(lengths[frame_index])
        data = os.pread(self._fd(path), length, int(offsets[frame_index]))
        if len(data) != length:
            raise DatasetError(f"{path}: short read at {offsets[frame_index]}; run `huron-data validate {self.root}`")
        if not decode:
            return data
        return decode_image(data, where=f"{episode}/{camera}/{frame_index}")

    def close(self) -> None:
        for f in self._handles.values():
            f.close()
        self._handles.clear()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_handles"] = {}
        return state

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------------ extrinsics
    def extrinsics(self, episode: str) -> Extrinsics:
        return self.episode_meta(episode).extrinsics

    def transform(self, episode: str, parent: str, child: str) -> np.ndarray:
        """T_parent_child (4x4) from the episode's static transforms."""
        from huron_data.format.extrinsics import TransformTree

        t = TransformTree(self.extrinsics(episode).edges).lookup(parent, child)
        if t is None:
            raise DatasetError(f"episode {episode!r} has no static transform between {parent!r} and {child!r}")
        return t

    # ------------------------------------------------------------------ processor outputs
    def write_table(self, name: str, table: pa.Table, episode: str | None = None) -> Path:
        """Atomically write a processor's declared table for one episode (or dataset-level)."""
        if episode is not None:
            self._check_episode(episode)
        check_table(table, name, where=episode or str(self.root))
        path = table_path(self.root, name, episode)
        write_parquet_atomic(path, table, compression="zstd")
        return path

    @contextmanager
    def manifest_transaction(self) -> Iterator[Manifest]:
        """Update the manifest (e.g. ``m.derived["pedestrians"] = DerivedEntry(...)``) under the dataset lock."""
        with manifest_transaction(self.root) as m:
            yield m
        self.manifest = m

    def __repr__(self) -> str:
        c = self.manifest.counts
        frames = ", ".join(f"{k}={v}" for k, v in c.frames.items()) or "none"
        return (
            f"Dataset(root={str(self.root)!r}, format=v{self.format_version}, episodes={len(self.episode_ids)}, "
            f"hours={c.hours:.3f}, km={c.km:.3f}, frames: {frames})"
        )


def decode_image(data: bytes, where: str = "") -> np.ndarray:
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise DatasetError(f"image {where} could not be decoded")
    return np.ascontiguousarray(img[:, :, ::-1])
