"""One recording into one episode directory: read the messages once, dispatch them to the role writers.

:func:`write_episode` makes a writer per bound role (``ROLE_WRITERS``), feeds each
its messages in time order (dropping duplicates and counting header stamps that go
backwards), settles the extrinsics, lets every writer finish, then builds the frames
table and the episode's :class:`~huron_data.format.meta.EpisodeMeta`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from huron_data.convert.frames import build_frames, distance_m, read_aligned_tables
from huron_data.convert.roles.base import BASE_FRAME, EpisodeContext, EpisodeParts, RoleWriter
from huron_data.convert.roles.registry import ROLE_WRITERS
from huron_data.errors import SchemaError
from huron_data.format.extrinsics import TransformTree
from huron_data.format.io import write_parquet_atomic
from huron_data.format.meta import EpisodeMeta, Extrinsics, RoleMeta
from huron_data.format.schema import check_table, parquet_problems
from huron_data.readers.profile import Profile, RoleBinding
from huron_data.readers.recording import Recording

if TYPE_CHECKING:
    from huron_data.convert.options import ConvertOptions

FractionFn = Callable[[float], None]
"""Called with the fraction of the recording's time span read so far."""


@dataclass
class _StreamState:
    """Per-topic bookkeeping: duplicates dropped, stamps out of order."""

    last_t: int | None = None
    last_identity: int | None = None
    last_stamp: int | None = None
    duplicates: int = 0
    stamp_regressions: int = 0

    def note_stamp(self, stamp: int | None) -> None:
        if stamp is None:
            return
        if self.last_stamp is not None and stamp < self.last_stamp:
            self.stamp_regressions += 1
        self.last_stamp = stamp


def write_episode(
    staging: Path,
    episode_id: str,
    rec: Recording,
    profile: Profile,
    bindings: Mapping[str, RoleBinding],
    options: ConvertOptions,
    labels: Mapping[str, str],
    progress: FractionFn | None = None,
) -> tuple[EpisodeMeta, dict[str, str]]:
    """Write the episode's tables and image files into ``staging``.

    Returns its metadata (without sources, task key and file inventory, which the
    task adds) and the checksums of the files already hashed while writing.
    """
    ctx = EpisodeContext(episode_id, staging, rec, profile, options)
    writers: list[RoleWriter] = []
    try:
        for role, writer_class in ROLE_WRITERS.items():
            if role in bindings:
                writers.append(writer_class(ctx, bindings[role]))
        states = _read_messages(rec, writers, progress)
        source, transforms = _extrinsics(ctx.static_edges, profile)
        parts = EpisodeParts(transforms)
        for writer in writers:
            writer.finish(parts)
        ctx.close_threads()
    except BaseException:
        for writer in writers:
            writer.abort()
        ctx.close_threads(cancel=True)
        raise

    for name in parts.tables:  # every declared table is written, empty ones too, so episodes have the same files
        problems = parquet_problems(staging / f"{name}.parquet", name, where=episode_id)
        if problems:
            raise SchemaError("; ".join(problems))
    aligned = read_aligned_tables(staging, parts.counts.tables)
    frames = build_frames(list(parts.frames.values()), aligned, options.pose_tolerance_ns, options.scan_tolerance_ns)
    check_table(frames, "frames", where=episode_id)
    write_parquet_atomic(staging / "frames.parquet", frames, compression="zstd", write_page_checksum=True)

    warnings = list(rec.warnings)
    for topic, st in states.items():
        if st.duplicates:
            warnings.append(f"{topic}: dropped {st.duplicates} duplicate messages (same log time and content)")
        if st.stamp_regressions:
            warnings.append(
                f"{topic}: {st.stamp_regressions} header stamps go backwards (kept; alignment uses log time)"
            )
    warnings += parts.warnings
    meta = EpisodeMeta(
        episode_id=episode_id,
        kind=rec.kind,
        start_ns=int(rec.start_ns),
        end_ns=int(rec.end_ns),
        distance_m=distance_m(aligned.get("odometry")),
        roles={role: RoleMeta(b.topic, b.msgtype, b.how) for role, b in bindings.items()},
        counts=parts.counts,
        cameras=parts.cameras,
        tables=sorted(["frames", *parts.tables]),
        extrinsics=Extrinsics(source, BASE_FRAME, transforms.edges),
        options=options.episode_options(),
        labels={**rec.labels, **labels},
        warnings=warnings,
        times_derived_hz=rec.times_derived_hz,
    )
    return meta, parts.checksums


def _read_messages(rec: Recording, writers: list[RoleWriter], progress: FractionFn | None) -> dict[str, _StreamState]:
    """Feed every message of the writers' topics to its writer, once; returns the per-topic bookkeeping."""
    by_topic = {w.binding.topic: w for w in writers}
    if rec.decoded:
        return _read_values(rec, by_topic, progress)
    states: dict[str, _StreamState] = {}
    span = max(1, rec.end_ns - rec.start_ns)
    last_progress = 0.0
    count = 0
    for msg in rec.iter_messages(list(by_topic)):
        writer = by_topic[msg.topic]
        st = states.setdefault(msg.topic, _StreamState())
        identity = writer.identity(msg)
        if st.last_t == msg.t_ns and st.last_identity == identity:
            st.duplicates += 1
            continue
        st.last_t, st.last_identity = msg.t_ns, identity
        count += 1
        if progress is not None and count % 256 == 0:
            frac = (msg.t_ns - rec.start_ns) / span
            if frac - last_progress > 0.01:
                progress(frac)
                last_progress = frac
        st.note_stamp(writer.add(msg))
    return states


def _read_values(
    rec: Recording, by_topic: dict[str, RoleWriter], progress: FractionFn | None
) -> dict[str, _StreamState]:
    """Hand every value of a decoded recording (an episode dataset's steps) to its writer: one per step and
    topic, so none is a duplicate of another; stamps are still counted when they go backwards."""
    states: dict[str, _StreamState] = {}
    span = max(1, rec.end_ns - rec.start_ns)
    last_progress = 0.0
    count = 0
    for t_ns, topic, value in rec.iter_values(list(by_topic)):
        st = states.get(topic)
        if st is None:
            st = states[topic] = _StreamState()
        count += 1
        if progress is not None and count % 256 == 0:
            frac = (t_ns - rec.start_ns) / span
            if frac - last_progress > 0.01:
                progress(frac)
                last_progress = frac
        st.note_stamp(by_topic[topic].add_value(t_ns, value))
    return states


def _extrinsics(static_edges: list[dict[str, Any]], profile: Profile) -> tuple[str, TransformTree]:
    """The episode's static transforms: ``/tf_static`` wins, the profile fills in what it lacks."""
    profile_edges = [e.edge() for e in profile.extrinsics]
    if not static_edges:
        return "profile", TransformTree(profile_edges)
    have = {(e["parent"].lstrip("/"), e["child"].lstrip("/")) for e in static_edges}
    return "tf_static", TransformTree(
        static_edges + [e for e in profile_edges if (e["parent"], e["child"]) not in have]
    )


__all__ = ["FractionFn", "write_episode"]
