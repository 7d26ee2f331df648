"""The ``export_lerobot`` stage: a converted dataset as a LeRobot v3.0 dataset (what LeRobot's loader reads).

:data:`LEROBOT` is its :class:`~huron_data.exports.target.ExportTarget`: the plan resamples every episode
(:mod:`~huron_data.exports.lerobot.plan`), the per-episode writer encodes its videos and writes its rows into a
piece kept in ``OUT/.cache`` (:mod:`~huron_data.exports.lerobot.episode`: a rerun reuses the piece of every
unchanged episode), and the finish assembles the chunked files from the pieces of every exported episode
(:mod:`~huron_data.exports.lerobot.assemble`). :func:`run_export_lerobot` runs it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from huron_data import __version__
from huron_data.errors import HuronError, ProcessingError, UsageError
from huron_data.exports.lerobot.assemble import ASSEMBLED, assemble
from huron_data.exports.lerobot.episode import piece_dir, read_done, write_episode
from huron_data.exports.lerobot.options import LeRobotExportOptions
from huron_data.exports.lerobot.plan import (
    CameraPlan,
    EpisodePlan,
    default_fps,
    plan_cameras,
    plan_episode,
    scan_beams,
)
from huron_data.exports.target import (
    CACHE_DIR,
    EpisodeEntry,
    EpisodeWork,
    ExportPlan,
    ExportReport,
    ExportTarget,
    Finish,
    Piece,
    key_of,
    run_export,
)
from huron_data.format.io import caused_by_disk_full, disk_full_error, remove_tree
from huron_data.format.layout import STAGING_DIR
from huron_data.runner import Executor
from huron_data.stage import EpisodeResult, check_episodes

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
    from huron_data.stage import DatasetLike


@dataclass
class LeRobotExportReport(ExportReport):
    """What an export wrote: per dataset episode ``done`` (``value``: its steps), ``skipped`` (``unchanged``: its
    piece was reused; else why it was left out) or ``failed``."""

    stage: ClassVar[str] = "export_lerobot"

    fps: int = 0
    cameras: list[str] = field(default_factory=list)
    features: list[str] = field(default_factory=list)
    frames: int = 0

    @property
    def reused(self) -> int:
        """Episodes whose piece an earlier run made (their videos were not encoded again)."""
        return len(self.unchanged)

    def lines(self) -> list[str]:
        return [
            f"{self.out}: LeRobot v3.0, {len(self.exported)} episodes ({len(self.done)} written, "
            f"{len(self.unchanged)} unchanged), {self.frames} frames at {self.fps} fps ({', '.join(self.cameras)}), "
            f"{self.seconds:.1f} s"
        ]


@dataclass
class LeRobotState:
    """What the finish needs of the plan: every planned episode, the cameras, the rate and the scan's beams."""

    plans: dict[str, EpisodePlan]
    cameras: list[CameraPlan]
    fps: int
    scan_beams: int | None


def _plan(ds: Dataset, options: LeRobotExportOptions, report: LeRobotExportReport) -> ExportPlan[LeRobotState]:
    root = Path(ds.root)
    episodes = check_episodes(ds, options.episodes)
    cams = list(options.cameras or ds.cameras())
    if not cams:
        raise UsageError(f"dataset {root} has no camera; LeRobot datasets need at least one (set the cameras option)")
    unknown = sorted(set(cams) - set(ds.cameras()))
    if unknown:
        raise UsageError(f"dataset {root} has no camera {', '.join(unknown)}; it has {', '.join(ds.cameras())}")
    fps = options.fps or default_fps(ds, episodes, cams[0])
    report.fps, report.cameras = fps, cams
    beams = scan_beams(ds, episodes, report.warnings)
    plans: dict[str, EpisodePlan] = {}
    for eid in episodes:
        planned = plan_episode(ds, eid, cams, fps, beams)
        if isinstance(planned, str):
            report.results.append(EpisodeResult(eid, "skipped", planned))
            continue
        plans[eid] = EpisodePlan(
            eid,
            planned["t_ns"],
            planned["frame_of"],
            planned["state"],
            planned["scan_rows"],
            task=planned["task"] or options.task,
            range_max=_range_max(ds, eid) if beams is not None else 0.0,
        )
    if not plans:
        raise ProcessingError(f"dataset {root}: no episode can be exported with cameras {', '.join(cams)}")
    cameras = plan_cameras(ds, list(plans), cams, report.warnings)
    options_key = key_of(
        {"fps": fps, "codec": options.codec, "gop": options.gop, "crf": options.crf},
        [c.key() for c in cameras],
        beams,
        __version__,
    )
    works = [_work(ds, p, cameras, fps, options, options_key) for p in plans.values()]
    return ExportPlan(
        works,
        options_key=options_key,
        options={**options.to_json(), "out": str(options.out), "fps": fps},
        state=LeRobotState(plans, cameras, fps, beams),
    )


def _range_max(ds: Dataset, eid: str) -> float:
    return float(np.max(ds.table("scan", eid, columns=["range_max"])["range_max"].to_numpy()))


def _work(
    ds: Dataset,
    plan: EpisodePlan,
    cameras: list[CameraPlan],
    fps: int,
    options: LeRobotExportOptions,
    options_key: str,
) -> EpisodeWork:
    """An episode's piece to write, keyed by its conversion and its grid, sources and states."""
    arrays = [plan.t_ns, plan.state, *(plan.frame_of[c.name] for c in cameras)]
    if plan.scan_rows is not None:
        arrays.append(plan.scan_rows)
    source_key = key_of(plan.episode_id, ds.episode_meta(plan.episode_id).task_key, arrays=arrays)
    keys = {"source_key": source_key, "options_key": options_key}
    args = (str(ds.root), plan, cameras, fps, options.codec, options.gop, options.crf, keys)
    return EpisodeWork(plan.episode_id, source_key, (Piece(args, weight=plan.length),))


def _present(out: Path, episode_id: str, entry: EpisodeEntry) -> bool:
    """The episode's piece is there, made with the keys the marker lists for it."""
    done = read_done(piece_dir(out, episode_id)) or {}
    return done.get("source_key") == entry.source_key and done.get("options_key") == entry.options_key


def _finish(f: Finish[LeRobotExportOptions, LeRobotExportReport, LeRobotState]) -> dict[str, Any]:
    """The chunked files of every exported episode (pieces no longer exported removed); the marker's counts."""
    out, report, state = f.out, f.report, f.state
    episodes = [state.plans[eid] for eid in f.exported]
    try:
        info = assemble(out, episodes, state.cameras, state.fps, state.scan_beams, f.options.codec, report.dataset)
    except Exception as err:
        if isinstance(err, HuronError) or not caused_by_disk_full(err):
            raise
        remove_tree(out / STAGING_DIR / ASSEMBLED)  # the half-written assembly
        needed = sum(_tree_bytes(piece_dir(out, p.episode_id)) for p in episodes)  # the files are the pieces'
        raise disk_full_error(out, needed, what="the assembled lerobot dataset") from err
    _remove_stale_pieces(out, set(f.exported))
    report.features = list(info["features"])
    report.frames = sum(p.length for p in episodes)
    report.summary = {
        "episodes": len(episodes),
        "frames": report.frames,
        "fps": state.fps,
        "tasks": info["total_tasks"],
    }
    return {"counts": report.summary}


def _remove_stale_pieces(out: Path, keep: set[str]) -> None:
    """The pieces of episodes the export no longer holds."""
    cache = out / CACHE_DIR
    if cache.is_dir():
        for piece in sorted(cache.iterdir()):
            if piece.name not in keep:
                remove_tree(piece)


def _tree_bytes(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) if path.is_dir() else 0


LEROBOT: ExportTarget[LeRobotExportOptions, LeRobotExportReport, LeRobotState] = ExportTarget(
    name="lerobot",
    plan=_plan,
    write=write_episode,
    finish=_finish,
    present=_present,
    unit="step",
)


def run_export_lerobot(
    dataset: DatasetLike, options: LeRobotExportOptions, *, executor: Executor | None = None, progress: bool = True
) -> LeRobotExportReport:
    """Export ``dataset`` (a path or a :class:`~huron_data.Dataset`) as a LeRobot v3.0 dataset at ``options.out``."""
    return run_export(LEROBOT, dataset, options, LeRobotExportReport(Path()), executor=executor, progress=progress)


__all__ = ["LEROBOT", "LeRobotExportReport", "LeRobotState", "run_export_lerobot"]
