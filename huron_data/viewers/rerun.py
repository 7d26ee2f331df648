"""``huron-data view``: an episode in the Rerun viewer (desktop, ``.rrd`` file, or the web viewer on localhost).

Each episode is one Rerun recording (application ``huron-data``, recording id ``<dataset>/<episode>``) on one
timeline, ``t_ns``: the episode's log time, as a timestamp. What is logged where (``docs/VIEW.md``)::

    world                            odom frame, z up (REP-103)
      robot                          Transform3D per odometry message: T_odom_base
        body                         the robot's footprint (static box)
        frames/<sensor...>           the extrinsics, static (fisheye_link/fisheye_optical, laser, ...)
        scan                         Points3D per scan: valid beams in the base frame
        ar_detections                Boxes3D per AlvarMarkers message: tags in the base frame
      path/piece_<k>, path/head      the path so far: 5 s pieces, each logged when complete, and the open piece
      pedestrians/<track_id>         Points3D: the track's position, id label, its colour (red while interacting)
        trail                        LineStrips3D: the last ``trail_s`` seconds
      anchors                        the chain stage's AR anchors of the episode (static)
      graph/nodes, graph/edges       the topological graph (static)
      chain/...                      with ``chain``: both trajectories, the current frame, the subgoal (T_gt), the tag
    cameras/<camera>                 EncodedImage: the stored JPEG bytes (no decode, no re-encode), as recorded
                                     (a dual-fisheye camera: the raw two-lens image)
      detections                     Boxes2D per frame: the camera boxes of ``detections`` in those pixels, labelled
                                     with the track id
    panoramas/<camera>               with ``panorama``, per dual-fisheye camera: each frame as a 2:1 equirectangular
                                     panorama (EncodedImage, JPEG; bearing 0 at the centre column)
      detections                     Boxes2D: the camera's boxes mapped through its model (split at the seam)
    plots/robot/v, plots/robot/omega, plots/pedestrians/nearest_m, plots/bumper/left, plots/bumper/right

Every stream goes out as whole columns (``send_columns``), cut into batches of about a megabyte and sent in the order
of their first instant (:mod:`huron_data.viewers.rerun_columns`), so a viewer fills up roughly in time order and the
images are read one batch at a time; the static part is logged once. The default blueprint puts the cameras
on top, the 3D view below, the plots beside it.

Rerun is an optional dependency (``pip install 'huron-data[view]'``), imported only when a view runs.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar
from urllib.parse import quote

import numpy as np

from huron_data.errors import DiskFullError, HuronError, ProcessingError, UsageError
from huron_data.format.io import (
    caused_by_disk_full,
    commit_rename,
    disk_full_as_error,
    disk_full_error,
    fsync_dir,
    fsync_file,
    held_temp_beside,
    nearly_full,
    remove_dead_temps,
)
from huron_data.format.paths import check_output_dir, check_output_file
from huron_data.format.reader import Dataset
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, OptionError, StageReport, check_episodes
from huron_data.viewers.options import Sink, ViewOptions
from huron_data.viewers.rerun_columns import TIMELINE, EpisodeColumns
from huron_data.viewers.scene import EpisodeScene, chain_pair, check_scene

APPLICATION_ID = "huron-data"

if TYPE_CHECKING:
    from huron_data.stage import DatasetLike
LOOPBACK = "127.0.0.1"
INSTALL_HINT = "pip install 'huron-data[view]'"


# Rerun's own report of a failed .rrd write (its file-writer thread logs straight to stderr, and the write fails
# again at the flush): huron-data says it in one line of its own (a full disk: DiskFullError); everything else at
# Rerun's default level (warn). Set only while importing Rerun, and only when RUST_LOG does not say otherwise.
RUST_LOG_QUIET_FILE_SINK = "warn,re_log_encoding::rrd::file_sink=off,re_log_encoding::rrd::encoder=off"


def import_rerun() -> Any:
    """The ``rerun`` module, or one line saying how to install it."""
    try:
        if "rerun" not in sys.modules and "RUST_LOG" not in os.environ:
            os.environ["RUST_LOG"] = RUST_LOG_QUIET_FILE_SINK  # read once, when Rerun sets up its logging
            try:
                import rerun
            finally:
                os.environ.pop("RUST_LOG", None)  # not for the viewer processes it starts
        import rerun
    except ImportError as err:
        raise UsageError(f"huron-data view needs the Rerun SDK (rerun-sdk 0.41): {INSTALL_HINT}") from err
    return rerun


def default_sink(out: Path | None, web: bool, spawn: bool) -> Sink:
    """``save`` with an output, ``web`` when asked, else ``spawn`` where a display exists; one clear error else."""
    if sum([out is not None, web, spawn]) > 1:
        raise UsageError(
            "choose one of: save a recording (-o FILE.rrd), serve the web viewer (--web), "
            "or open a desktop viewer (--spawn)"
        )
    if out is not None:
        return Sink.SAVE
    if web:
        return Sink.WEB
    if spawn or has_display():
        return Sink.SPAWN
    raise UsageError(
        "no display to open a viewer on: save a recording with -o FILE.rrd "
        "(open it with `rerun FILE.rrd`), or serve the web viewer with --web"
    )


def has_display() -> bool:
    """Whether a desktop viewer can open here (X11 / Wayland, or macOS / Windows)."""
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# --------------------------------------------------------------------------- the viewer process


def rerun_binary() -> str:
    """The ``rerun`` executable shipped with the SDK's wheel."""
    import_rerun()
    import rerun_cli  # type: ignore[import-untyped]

    path = Path(rerun_cli.__file__).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    if not path.is_file():
        raise UsageError(f"the Rerun viewer binary is missing at {path}; reinstall it: {INSTALL_HINT}")
    return str(path)


def _end_with_parent() -> Callable[[], None] | None:
    """A ``preexec_fn`` that, on Linux, has the child sent SIGTERM when this process ends (PR_SET_PDEATHSIG);
    looked up here, in the parent, so the child only makes the system call."""
    if not sys.platform.startswith("linux"):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    sigterm = int(signal.SIGTERM)
    return lambda: prctl(1, sigterm)


def _listening(port: int) -> bool:
    with closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.settimeout(0.2)
        return s.connect_ex((LOOPBACK, port)) == 0


@dataclass
class ViewerServer:
    """A Rerun viewer (``native``) or web-viewer server (``web``) started on the loopback interface."""

    kind: str
    grpc_url: str
    web_url: str | None = None
    process: subprocess.Popen[bytes] | None = None
    log_path: Path | None = None

    def wait(self) -> None:
        """Until the viewer process ends (a web server: until it is stopped)."""
        if self.process is not None:
            self.process.wait()

    def stop(self) -> None:
        """End the process this run started (a desktop viewer that was already open is left alone)."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def start_viewer(
    kind: str,
    port: int,
    web_port: int | None = None,
    *,
    memory_limit: str = "1GiB",
    log_dir: Path | None = None,
    timeout_s: float = 30.0,
) -> ViewerServer:
    """Start ``rerun`` bound to 127.0.0.1: a desktop viewer (``native``, reused when one already listens on
    ``port``) or a gRPC + web-viewer server (``web``). Returns once its ports accept connections."""
    grpc_url = f"rerun+http://{LOOPBACK}:{port}/proxy"
    if kind == "native" and _listening(port):
        return ViewerServer(kind, grpc_url)
    for name, p in (("port", port), ("web_port", web_port)):
        if p is not None and _listening(p):
            raise OptionError(name, f"port {p} on {LOOPBACK} is in use; choose another", "ViewOptions")
    args = [rerun_binary(), "--bind", LOOPBACK, "--port", str(port), "--server-memory-limit", memory_limit]
    if kind == "web":
        args += ["--serve-web", "--web-viewer-port", str(web_port)]
    else:
        args += ["--expect-data-soon"]
    log_dir = Path(log_dir) if log_dir is not None else Path(tempfile.gettempdir())
    log_path = log_dir / f"huron-data-rerun-{os.getpid()}-{port}.log"
    with open(log_path, "wb") as log:
        # a desktop viewer outlives this process (like rr.spawn); a web server ends with it
        process = subprocess.Popen(
            args,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=kind == "native",
            preexec_fn=None if kind == "native" else _end_with_parent(),
        )
    web_url = None
    if kind == "web":
        web_url = f"http://{LOOPBACK}:{web_port}/?url={quote(grpc_url, safe='')}"
    server = ViewerServer(kind, grpc_url, web_url, process, log_path)
    deadline = time.monotonic() + timeout_s
    while not (_listening(port) and (web_port is None or kind != "web" or _listening(web_port))):
        if process.poll() is not None or time.monotonic() > deadline:
            server.stop()
            text = re.sub(r"\x1b\[[0-9;]*m", "", log_path.read_text(errors="replace"))
            tail = [line.strip() for line in text.strip().splitlines()[-1:]]
            what = "a display" if kind == "native" else "free ports"
            raise ProcessingError(
                f"the Rerun viewer did not start (needs {what}): {' | '.join(tail) or 'no output'}; "
                "save a recording with -o FILE.rrd instead"
            )
        time.sleep(0.1)
    return server


# --------------------------------------------------------------------------- logging one episode


def episode_blueprint(scene: EpisodeScene) -> Any:
    """Cameras on top, the 3D scene (following the robot) below, the plots beside it."""
    import rerun.blueprint as rrb

    cams = [c for c in scene.cameras if len(scene.frames(c))]
    widths = [scene.image_wh(c)[0] / scene.image_wh(c)[1] for c in cams]
    # top-down over the whole path (x right, y up, as a map); the view can follow the robot from its menu
    o = scene.odometry
    if len(o):
        cx, cy = (float(o["x"].min() + o["x"].max()) / 2, float(o["y"].min() + o["y"].max()) / 2)
        extent = max(float(np.ptp(o["x"])), float(np.ptp(o["y"])), 6.0)
    else:
        cx, cy, extent = 0.0, 0.0, 10.0
    scene3d = rrb.Spatial3DView(
        origin="world",
        name="scene (odom, top-down)",
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=[cx, cy - 0.05 * extent, 1.1 * extent],
            look_target=[cx, cy, 0.0],
            eye_up=[0.0, 0.0, 1.0],
        ),
    )
    plots = [rrb.TimeSeriesView(origin="plots/robot", name="v [m/s], omega [rad/s]")]
    if scene.tracks:
        plots.append(rrb.TimeSeriesView(origin="plots/pedestrians", name="nearest pedestrian [m]"))
    if len(scene.bumper):
        plots.append(rrb.TimeSeriesView(origin="plots/bumper", name="bumper pressed"))
    bottom = rrb.Horizontal(scene3d, rrb.Vertical(*plots), column_shares=[2, 1])
    if not cams:
        return rrb.Blueprint(bottom, rrb.TimePanel(timeline=TIMELINE, state="collapsed"), collapse_panels=True)
    views = [rrb.Spatial2DView(origin=f"cameras/{c}", name=c) for c in cams]
    for c in scene.panorama_cameras:
        w, h = scene.panorama_wh(c)
        views.append(rrb.Spatial2DView(origin=f"panoramas/{c}", name=f"{c} (panorama)"))
        widths.append(w / h)
    top = rrb.Horizontal(*views, column_shares=widths)
    return rrb.Blueprint(
        rrb.Vertical(top, bottom, row_shares=[2, 3]),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        collapse_panels=True,
    )


def log_episode(rec: Any, scene: EpisodeScene, *, progress: Callable[[float], None] | None = None) -> dict[str, int]:
    """Log ``scene`` into recording ``rec``: the static part once, then every stream as whole columns, batch by
    batch in time order (:mod:`huron_data.viewers.rerun_columns`); rows per entity path. ``progress`` is told the
    camera frames of each batch of images sent."""
    rr = import_rerun()
    episode = EpisodeColumns(rr, scene)
    counts: dict[str, int] = {}
    for path, archetypes in episode.static():
        rec.log(path, *archetypes, static=True)
        counts[path] = counts.get(path, 0) + 1
    for batch in episode.batches():
        rec.send_columns(batch.path, indexes=[batch.index], columns=batch.columns())
        if batch.counted:
            counts[batch.path] = counts.get(batch.path, 0) + len(batch)
        if progress is not None and batch.frames:
            progress(batch.frames)
    return counts


def recording_id(ds: Dataset, episode: str) -> str:
    return f"{Path(ds.root).resolve().name}/{episode}"


def _view_episode(
    root: str, episode: str, options: ViewOptions, target: str, progress: Callable[[float], None] | None = None
) -> dict[str, Any]:
    """One task: log ``episode`` into a new recording sent to ``target`` (``file:PATH`` or a gRPC url)."""
    rr = import_rerun()
    rr.set_strict_mode(True)  # a value Rerun cannot log is a bug here, not a warning in a log nobody reads
    ds = Dataset(root)
    scene = EpisodeScene(
        ds,
        episode,
        start_s=options.start_s,
        end_s=options.end_s,
        chain=options.chain,
        size=options.images,
        trail_s=options.trail_s,
        panorama=options.panorama,
    )
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(ds, episode), send_properties=True)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    blueprint = episode_blueprint(scene)
    if not target.startswith("file:"):
        rec.connect_grpc(target, default_blueprint=blueprint)
        counts = _log_recording(rr, rec, root, episode, options, scene, progress)
        return _result(target, scene, counts)
    final = Path(target[len("file:") :])
    what = f"the recording of episode {episode!r}"
    # the images are most of a recording (about 1.3 times their bytes with the rest of the episode)
    needed = int(1.3 * sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras))
    full: Exception | None = None
    with disk_full_as_error(final, needed, what=what):
        remove_dead_temps(final)  # what killed writers of this file left: temporary files no live process holds
        with held_temp_beside(final) as partial:  # .<name>.<random>.tmp, locked by this process while written
            try:
                rec.save(partial, default_blueprint=blueprint)  # Rerun writes it in place: the lock stays on it
                counts = _log_recording(
                    rr, rec, root, episode, options, scene, progress, quiet_failure=True, out_file=partial
                )
                fsync_file(partial)
                commit_rename(partial, final)
            except Exception as err:
                if isinstance(err, HuronError):
                    raise
                # Rerun's error says only that its file writer stopped: the disk tells whether it was full
                if not (caused_by_disk_full(err) or nearly_full(partial)):
                    if isinstance(err, OSError) or "writer" in str(err).lower():  # its own report is muted
                        raise ProcessingError(
                            f"saving {what} to {final} failed ({err}); check that {final.parent} can be written, "
                            "then re-run"
                        ) from err
                    raise
                full = err
                needed = max(needed, partial.stat().st_size if partial.exists() else 0)
                partial.unlink(missing_ok=True)  # before the free space is measured
        if full is None:
            fsync_dir(final.parent)
    if full is not None:
        raise disk_full_error(final, needed, what=what) from full
    return _result(str(final), scene, counts)


def _result(path: str, scene: EpisodeScene, counts: dict[str, int]) -> dict[str, Any]:
    frames = sum(len(scene.frames(c)) for c in scene.cameras)
    return {"path": path, "frames": frames, "counts": counts, "warnings": scene.warnings}


@contextlib.contextmanager
def _stderr_to_devnull() -> Any:
    """File descriptor 2 to /dev/null within the block (Rerun's Rust logging writes there, not to sys.stderr)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no stderr to keep quiet (closed)
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


FLUSH_WATCH_S = 5.0


def _flush(rec: Any, out_file: Path | None) -> None:
    """Flush ``rec`` into its sink. Into a file, the flush is watched: Rerun's file writer stops on a full disk
    and a plain flush would then wait forever, so every few seconds the file must have grown, or the disk be
    found full (an ENOSPC error for the caller to report), or Rerun's own error goes on."""
    if out_file is None:
        rec.flush()
        return
    last = -1
    while True:
        try:
            rec.flush(timeout_sec=FLUSH_WATCH_S)
            return
        except Exception as err:  # Rerun's timeout has no type of its own: classified here, else raised as is
            if nearly_full(out_file):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(out_file)) from err
            size = out_file.stat().st_size if out_file.exists() else 0
            if size == last:
                raise
            last = size


def _log_recording(
    rr: Any,
    rec: Any,
    root: str,
    episode: str,
    options: ViewOptions,
    scene: EpisodeScene,
    progress: Callable[[float], None] | None,
    *,
    quiet_failure: bool = False,
    out_file: Path | None = None,
) -> dict[str, int]:
    """Log the episode into ``rec`` (connected to its sink), flush it and disconnect; the counts per entity. With
    ``quiet_failure`` (a file sink, whose failure the caller reports) Rerun's own report is kept off stderr;
    ``out_file``: the file a file sink writes, watched while the recording is flushed into it."""
    try:
        rec.send_recording_name(episode)
        rec.send_property(
            "huron",
            rr.AnyValues(
                dataset=str(Path(root).resolve()),
                episode=episode,
                start_s=float(options.start_s or 0.0),
                end_s=float(options.end_s if options.end_s is not None else -1.0),
            ),
        )
        counts = log_episode(rec, scene, progress=progress)
        _flush(rec, out_file)
        rec.disconnect()
    except BaseException:
        # a failed file sink is reported by Rerun once more (to fd 2, not sys.stderr) while it lets go of it; the
        # error itself is raised, and the caller says it in one line
        with _stderr_to_devnull() if quiet_failure else contextlib.nullcontext():
            _let_go(rr, rec)
        raise
    return counts


DISCONNECT_WAIT_S = 5.0


def _let_go(rr: Any, rec: Any) -> None:
    """Disconnect ``rec`` after something failed, waiting at most :data:`DISCONNECT_WAIT_S`. Once Rerun's file
    writer has stopped (a full disk), a flush it was asked for may never be answered (rerun 0.41), and disconnecting
    flushes: past the wait the recording is left behind, and with it Rerun's flush of every recording at exit,
    which would wait on it the same way and keep the process from ending."""
    disconnect = threading.Thread(target=rec.disconnect, name="rerun-disconnect", daemon=True)
    disconnect.start()
    disconnect.join(DISCONNECT_WAIT_S)
    if disconnect.is_alive():
        rr.unregister_shutdown()


@dataclass
class ViewReport(StageReport):
    """What a view logged: per episode ``done`` (``value``: ``path``, ``frames``, ``counts`` per entity) or
    ``failed``; ``server`` is the web / desktop viewer process this run started (the CLI waits on a web one)."""

    stage: ClassVar[str] = "view"

    sink: Sink = Sink.SAVE
    files: list[Path] = field(default_factory=list)
    url: str = ""
    server: ViewerServer | None = None
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        return sum(int(r.value.get("frames", 0)) for r in self.done)

    def lines(self) -> list[str]:
        """The recordings saved, what was logged how fast, and where a desktop viewer got it."""
        out = [f"wrote {path} (open it with `rerun {path}`)" for path in self.files] if self.sink == Sink.SAVE else []
        out.append(
            f"{self.summary['episodes']} episode(s), {self.frames} camera frames logged in "
            f"{self.seconds:.1f} s ({self.summary['frames_per_s']:.0f} frames/s)"
        )
        if self.sink == Sink.SPAWN:
            out.append(f"sent to the Rerun viewer at {self.url}")
        return out


def _check_save_path(out: Path, episodes: Sequence[str]) -> None:
    """Refuse, before any work, an output no recording can be saved to: one episode goes to a ``.rrd`` file (or
    into an existing directory), several into a directory; not under a file, ``/proc`` or ``/sys``."""
    if len(episodes) == 1 and not out.is_dir():
        if out.suffix != ".rrd":
            raise OptionError(
                "out",
                f"{out} is not a .rrd file: a Rerun recording is saved as FILE.rrd; "
                f"name it {out.with_suffix('.rrd').name}, or give an existing directory",
                "ViewOptions",
            )
        check_output_file(out, "output")
    else:
        check_output_dir(out, "output")


def _targets(ds: Dataset, episodes: Sequence[str], options: ViewOptions) -> dict[str, str]:
    out = options.out
    if out is None:
        return {}
    if len(episodes) == 1 and not out.is_dir():
        if out.exists() and (not out.is_file() or out.suffix != ".rrd"):
            raise UsageError(f"output {out} exists and is not a .rrd recording; choose a new .rrd file")
        if not out.parent.is_dir():
            raise UsageError(f"output {out}: the folder {out.parent} does not exist; create it first")
        return {episodes[0]: f"file:{out}"}
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} is a file; give a directory for the {len(episodes)} recordings")
    out.mkdir(parents=True, exist_ok=True)
    return {e: f"file:{out / (e + '.rrd')}" for e in episodes}


def run_view(
    dataset: DatasetLike, options: ViewOptions, *, executor: Executor | None = None, progress: bool = True
) -> ViewReport:
    """Log the chosen episodes of ``dataset`` (a path or a :class:`~huron_data.Dataset`) as Rerun recordings to
    ``options.sink``; see the module docstring. Usage errors (unknown episode, chain, window) come before any
    viewer starts or file is written."""
    started = time.perf_counter()
    import_rerun()
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    episodes = list(options.episodes)
    if not episodes:
        episodes = [chain_pair(ds, int(options.chain or 0))["current_episode_id"]]
    episodes = check_episodes(ds, episodes)
    if options.sink == Sink.SAVE and options.out is not None:
        _check_save_path(options.out, episodes)
    report = ViewReport(dataset=Path(ds.root), sink=options.sink)
    weights: dict[str, int] = {}
    image_bytes = 0
    for eid in episodes:
        scene = EpisodeScene(
            ds,
            eid,
            start_s=options.start_s,
            end_s=options.end_s,
            chain=options.chain,
            size=options.images,
            trail_s=options.trail_s,
            panorama=options.panorama,
        )
        report.warnings.extend(check_scene(scene, "shown"))
        weights[eid] = max(1, sum(len(scene.frames(c)) for c in scene.cameras))
        image_bytes += sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras)
    server = None
    if options.sink == Sink.SAVE:
        targets = _targets(ds, episodes, options)
    else:
        limit = f"{max(1, int(np.ceil(2 * image_bytes / 2**30)))}GiB"
        server = start_viewer(
            "web" if options.sink == Sink.WEB else "native", options.port, options.web_port, memory_limit=limit
        )
        targets = {e: server.grpc_url for e in episodes}
    report.server = server
    report.url = (server.web_url or server.grpc_url) if server is not None else ""
    tasks = [
        Task(e, _view_episode, (str(ds.root), e, options, targets[e]), weight=weights[e], reports_progress=True)
        for e in episodes
    ]
    try:
        with closing(
            run_tasks(
                tasks, executor or make_executor("local", options.workers), desc="view", unit="frame", progress=progress
            )
        ) as outcomes:
            for out in outcomes:
                if isinstance(out.error, DiskFullError):
                    raise out.error  # one line; the recordings saved so far are whole, the rest are not begun
                if out.error is not None:
                    report.results.append(EpisodeResult(out.key, "failed", str(out.error), out.seconds))
                    continue
                report.results.append(EpisodeResult(out.key, "done", seconds=out.seconds, value=out.value))
                report.warnings.extend(out.value.pop("warnings", []))
                if out.value["path"].endswith(".rrd"):
                    report.files.append(Path(out.value["path"]))
    except BaseException:
        if server is not None and server.kind == "web":
            server.stop()
        raise
    report.seconds = time.perf_counter() - started
    report.summary = {
        "episodes": len(report.done),
        "frames": report.frames,
        "seconds": report.seconds,
        "frames_per_s": report.frames / report.seconds if report.seconds > 0 else 0.0,
    }
    return report


__all__ = [
    "APPLICATION_ID",
    "TIMELINE",
    "ViewOptions",
    "ViewReport",
    "ViewerServer",
    "default_sink",
    "episode_blueprint",
    "has_display",
    "import_rerun",
    "log_episode",
    "recording_id",
    "run_view",
    "start_viewer",
]
