"""The ``export_foxglove`` stage: one MCAP per episode with Foxglove's well-known schemas, and a layout.

:data:`FOXGLOVE` is its :class:`~huron_data.exports.target.ExportTarget`: the plan draws every episode's scene once
to raise every usage error (window, chain, image size, camera model) before the output is touched; the
per-episode writer is :func:`~.episode.write_episode_file`; the finish writes ``layout.json`` and the README and
removes the files of episodes the export no longer holds. :func:`run_export_foxglove` runs it.
"""

from __future__ import annotations

import hashlib
import json
import shlex
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

from huron_data import __version__
from huron_data.errors import UsageError
from huron_data.exports.foxglove.episode import episode_file, episode_scene, in_chain, write_episode_file
from huron_data.exports.foxglove.layout import foxglove_layout
from huron_data.exports.foxglove.options import EXPORT_FORMAT, LAYOUT, FoxgloveExportOptions, import_foxglove
from huron_data.exports.target import (
    EpisodeEntry,
    EpisodeWork,
    ExportPlan,
    ExportReport,
    ExportTarget,
    Finish,
    Piece,
    run_export,
)
from huron_data.format.io import write_bytes_atomic
from huron_data.runner import Executor
from huron_data.stage import check_episodes
from huron_data.viewers.panorama import PANORAMA_MODELS
from huron_data.viewers.scene import check_scene

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
    from huron_data.stage import DatasetLike


@dataclass
class FoxgloveExportReport(ExportReport):
    """What an export wrote: per episode ``done`` (``value``: ``file``, ``bytes``, ``image_bytes``, ``messages`` per
    topic), ``skipped`` (``unchanged``: already exported with the same options from the same source) or
    ``failed``."""

    stage: ClassVar[str] = "export_foxglove"

    files: list[Path] = field(default_factory=list)

    @property
    def bytes(self) -> int:
        """Bytes of the files written by this run."""
        return sum(int(r.value.get("bytes", 0)) for r in self.done)

    @property
    def image_bytes(self) -> int:
        """Bytes of the images copied into them."""
        return sum(int(r.value.get("image_bytes", 0)) for r in self.done)

    def lines(self) -> list[str]:
        return [
            f"{self.out}: {len(self.files)} MCAP files ({len(self.done)} written, {len(self.unchanged)} unchanged), "
            f"{self.bytes / 1e6:.1f} MB in {self.seconds:.1f} s; open them in Foxglove with {self.out}/{LAYOUT}"
        ]


def source_key(ds: Dataset, episode: str) -> str:
    """What an episode's file is made from: its conversion, the processor tables it draws, the chain tables."""
    meta = ds.episode_meta(episode)
    parts: list[Any] = [meta.task_key]
    edir = ds.episode_dir(episode)
    for name in ("pedestrians", "detections", "graph_nodes", "graph_edges"):
        p = edir / f"{name}.parquet"
        parts.append([name, p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else [name, None])
    for name in ("chain_anchors", "chain_matches", "chain_pairs"):
        p = Path(ds.root) / "derived" / f"{name}.parquet"
        parts.append([name, p.stat().st_size, p.stat().st_mtime_ns] if p.is_file() else [name, None])
    return hashlib.sha256(json.dumps(parts).encode()).hexdigest()[:16]


def equivalent_command(root: Path, options: FoxgloveExportOptions) -> str:
    """The ``huron-data export`` command line that makes the same export."""
    parts = ["huron-data", "export", str(root), "--format", EXPORT_FORMAT, "-o", str(options.out)]
    if options.episodes:
        parts += ["--episodes", ",".join(options.episodes)]
    for flag, value in (("--chain", options.chain), ("--start", options.start_s), ("--end", options.end_s)):
        if value is not None:
            parts += [flag, f"{value:g}"]
    if options.images == "small":
        parts.append("--small-images")
    if options.panorama:
        parts.append("--panorama")
    parts += ["--trail", f"{options.trail_s:g}", "--compression", options.compression]
    parts += ["--workers", str(options.workers)]
    return " ".join(shlex.quote(p) for p in parts)


def readme_text(root: Path, command: str, episodes: list[str]) -> str:
    """``README.md`` of an export: how it was made and how to open it."""
    return "\n".join(
        [
            "# Foxglove export of a huron-data dataset",
            "",
            f"Made by huron-data {__version__} from `{root.resolve()}` with",
            "",
            "```",
            command,
            "```",
            "",
            "- one MCAP per episode (`<episode>.mcap`), Foxglove well-known schemas (protobuf); scalars as JSON",
            f"- episodes: {', '.join(episodes)}",
            "- open a file in the Foxglove app (Open local file), then import `layout.json`"
            " (Layouts > Import from file)",
            "- topics and what they hold: docs/VIEW.md of huron-data",
            "",
        ]
    )


# --------------------------------------------------------------------------- plan, present, finish


def _plan(ds: Dataset, options: FoxgloveExportOptions, report: FoxgloveExportReport) -> ExportPlan[list[str]]:
    import_foxglove()
    episodes = check_episodes(ds, options.episodes or None)
    works = []
    for eid in episodes:  # every usage error (window, chain, image size) before the output is touched
        scene = episode_scene(ds, eid, options)
        report.warnings.extend(check_scene(scene, "exported"))
        weight = max(1, sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras))
        works.append(EpisodeWork(eid, source_key(ds, eid), (Piece((str(ds.root), eid, options), weight=weight),)))
    if options.chain is not None and not any(in_chain(ds, options.chain, e) for e in episodes):
        raise UsageError(f"chain {options.chain} pairs none of the exported episodes; add one of its episodes")
    return ExportPlan(
        works,
        options_key=options.episode_key,
        options=options.to_json(),
        state=episodes,
        command=equivalent_command(Path(ds.root), options),
    )


def _present(out: Path, episode_id: str, entry: EpisodeEntry) -> bool:
    path = episode_file(out, episode_id)
    return path.is_file() and path.stat().st_size == entry.value.get("bytes")


def _finish(f: Finish[FoxgloveExportOptions, FoxgloveExportReport, list[str]]) -> dict[str, Any]:
    """The files of episodes no longer exported removed; the layout (of the first episode's cameras) and the
    README; the marker's ``layout``."""
    ds, out, options, report, episodes = f.ds, f.out, f.options, f.report, f.state
    for path in sorted(out.glob("*.mcap")):
        if path.stem not in f.exported:
            path.unlink(missing_ok=True)
    meta0 = ds.episode_meta(episodes[0])
    sizes = {
        c: (m.small_size if options.images == "small" and m.small_size else (m.width, m.height))
        for c, m in meta0.cameras.items()
    }
    layout = foxglove_layout(
        [c for c in meta0.cameras],
        tracks=any(ds.has_table("pedestrians", e) for e in episodes),
        bumper=any(ds.episode_meta(e).counts.rows("bumper") for e in episodes),
        base_frame=meta0.extrinsics.base_frame,
        aspects={c: w / h for c, (w, h) in sizes.items() if w and h},
        panoramas=[c for c, m in meta0.cameras.items() if options.panorama and m.model in PANORAMA_MODELS],
    )
    write_bytes_atomic(out / LAYOUT, layout.encode())
    write_bytes_atomic(out / "README.md", readme_text(Path(ds.root), f.plan.command, episodes).encode())
    report.files = [episode_file(out, e) for e in f.exported]
    report.summary = {"episodes": len(f.exported), "bytes": report.bytes, "image_bytes": report.image_bytes}
    return {"layout": LAYOUT}


FOXGLOVE: ExportTarget[FoxgloveExportOptions, FoxgloveExportReport, list[str]] = ExportTarget(
    name=EXPORT_FORMAT,
    plan=_plan,
    write=write_episode_file,
    finish=_finish,
    present=_present,
    unit="B",
    unit_scale=True,
    reports_progress=True,
)


def run_export_foxglove(
    dataset: DatasetLike, options: FoxgloveExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> FoxgloveExportReport:
    """Export the episodes of ``dataset`` (a path or a :class:`~huron_data.Dataset`) as Foxglove MCAPs into
    ``options.out``; see :mod:`huron_data.exports.foxglove`. Usage errors come before anything is written."""
    report = run_export(FOXGLOVE, dataset, options, FoxgloveExportReport(Path()), executor=executor, progress=progress)
    report.summary["seconds"] = report.seconds
    return report


__all__ = [
    "FOXGLOVE",
    "FoxgloveExportReport",
    "equivalent_command",
    "readme_text",
    "run_export_foxglove",
    "source_key",
]
