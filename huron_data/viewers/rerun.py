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

Data go out in windows of :data:`WINDOW_S` seconds, every stream at once, so a viewer fills up in time order while
the episode is logged and no more than one window of images is in memory. The default blueprint puts the cameras on
top, the 3D view below, the plots beside it.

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
import time
from collections.abc import Callable, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar
from urllib.parse import quote

import numpy as np
import pyarrow as pa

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
from huron_data.geometry import matrix_to_quat
from huron_data.runner import Executor, Task, make_executor, run_tasks
from huron_data.stage import EpisodeResult, OptionError, StageOptions, StageReport, check_episodes, how
from huron_data.viewers.scene import (
    INTERACTION_COLOR,
    EpisodeScene,
    chain_pair,
    check_scene_window,
    is_whole,
    panorama_warning,
    track_color,
)

APPLICATION_ID = "huron-data"
TIMELINE = "t_ns"
WINDOW_S = 5.0
PATH_PIECE_S = 5.0
PATH_HEAD_S = 0.5
HOLD_S = 0.5  # a pedestrian or tag detection stays drawn this long after its last sample
TAG_HALF_SIZES = (0.1, 0.1, 0.005)  # AR tag boxes in the tag frame (the tag plane is its x-y plane)
PEDESTRIAN_RADIUS_M = 0.25
SINKS = ("spawn", "save", "web")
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


@dataclass(frozen=True)
class ViewOptions(StageOptions):
    """What to show: ``episodes`` (default: the current episode of ``chain``), cut to ``[start_s, end_s)`` seconds
    from each episode's start, ``images`` ``full`` or ``small`` (the training-size copies), pedestrian trails of
    ``trail_s`` seconds, the chained pair ``chain``, and with ``panorama`` each dual-fisheye camera also as a 2:1
    equirectangular panorama with its boxes mapped into it.

    How: ``sink`` ``spawn`` (a desktop viewer on ``port``), ``save`` (``out``: a ``.rrd`` file for one episode,
    a directory of ``<episode>.rrd`` for several) or ``web`` (the web viewer on ``web_port``, data on ``port``,
    loopback only); ``workers`` episodes at once."""

    episodes: tuple[str, ...] = ()
    chain: int | None = None
    start_s: float | None = None
    end_s: float | None = None
    images: str = "full"
    trail_s: float = 2.0
    panorama: bool = False
    sink: str = how("save")
    out: Path | None = how(None)
    port: int = how(9876)
    web_port: int = how(9090)
    workers: int = how(1)

    def __post_init__(self) -> None:
        if isinstance(self.episodes, str):
            object.__setattr__(self, "episodes", (self.episodes,))
        object.__setattr__(self, "episodes", tuple(self.episodes))
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))
        super().__post_init__()

    def validate(self) -> None:
        if not all(isinstance(e, str) and e for e in self.episodes):
            self.fail("episodes", f"must be episode ids, not {self.episodes!r}")
        if not self.episodes and self.chain is None:
            self.fail("episodes", "name at least one episode to view (or a chain, whose current episode is shown)")
        check_scene_window(self)
        if self.sink not in SINKS:
            self.fail("sink", f"must be one of {', '.join(SINKS)}, not {self.sink!r}")
        if self.sink == "save" and self.out is None:
            self.fail("out", "saving needs a .rrd file (one episode) or a directory (several episodes)")
        if self.sink == "save" and len(self.episodes) > 1 and self.out is not None and self.out.suffix == ".rrd":
            self.fail(
                "out",
                f"{len(self.episodes)} episodes are saved one .rrd each into a directory; "
                f"give a directory, not {self.out}",
            )
        for name in ("port", "web_port"):
            value = getattr(self, name)
            if not is_whole(value) or not 1 <= value <= 65535:
                self.fail(name, f"must be a TCP port in 1..65535, not {value!r}")
        if self.sink == "web" and self.port == self.web_port:
            self.fail("web_port", f"must differ from port ({self.port}): one serves the page, the other the data")
        if not is_whole(self.workers) or self.workers < 1:
            self.fail("workers", f"must be a whole number of at least 1, not {self.workers!r}")


def default_sink(out: Path | None, web: bool, spawn: bool) -> str:
    """``save`` with an output, ``web`` when asked, else ``spawn`` where a display exists; one clear error else."""
    if sum([out is not None, web, spawn]) > 1:
        raise UsageError(
            "choose one of: save a recording (-o FILE.rrd), serve the web viewer (--web), "
            "or open a desktop viewer (--spawn)"
        )
    if out is not None:
        return "save"
    if web:
        return "web"
    if spawn or has_display():
        return "spawn"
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


def _times(rr: Any, t_ns: np.ndarray) -> list[Any]:
    return [rr.TimeColumn(TIMELINE, timestamp=np.asarray(t_ns, dtype=np.int64).astype("datetime64[ns]"))]


def _xyz(xy: np.ndarray, z: float | np.ndarray = 0.0) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([xy, np.broadcast_to(z, (len(xy),))]).astype(np.float32)


def _strips(rr: Any, points: np.ndarray, lengths: Sequence[int]) -> pa.Array:
    """Line strips as one Arrow array (points [P, 3] float32, cut into ``lengths``): no per-strip conversion."""
    dtype = rr.components.LineStrip3DBatch([]).as_arrow_array().type
    inner = pa.FixedSizeListArray.from_arrays(
        pa.array(np.ascontiguousarray(points, np.float32).reshape(-1)), type=dtype.value_type
    )
    offsets = pa.array(np.r_[0, np.cumsum(lengths)].astype(np.int32))
    return pa.ListArray.from_arrays(offsets, inner, type=dtype)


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


class EpisodeLogger:
    """Logs one :class:`EpisodeScene` into a Rerun recording, window by window; ``counts`` says how many rows
    went to each entity (what the tests and the report read)."""

    def __init__(self, rr: Any, rec: Any, scene: EpisodeScene):
        self.rr = rr
        self.rec = rec
        self.scene = scene
        self.counts: dict[str, int] = {}
        self.hold_ns = int(HOLD_S * 1e9)
        self._ar_next: dict[int, int | None] | None = None

    def _send(self, path: str, t_ns: np.ndarray, columns: Any) -> None:
        if len(t_ns):
            self.rec.send_columns(path, indexes=_times(self.rr, t_ns), columns=columns)
            self.counts[path] = self.counts.get(path, 0) + len(t_ns)

    def _static(self, path: str, *archetypes: Any) -> None:
        self.rec.log(path, *archetypes, static=True)
        self.counts[path] = self.counts.get(path, 0) + 1

    # ---------------------------------------------------------------- static
    def log_static(self) -> None:
        rr, s = self.rr, self.scene
        self._static("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        self._static(
            "world/robot/body",
            rr.Boxes3D(
                centers=[[0.0, 0.0, 0.15]], half_sizes=[[0.2, 0.18, 0.15]], colors=[(90, 90, 90)], labels=[s.base_frame]
            ),
        )
        for f in s.sensor_frames:
            self._static(
                "world/robot/frames/" + "/".join(f.path),
                rr.Transform3D(translation=f.xyz, quaternion=f.quat),
                rr.TransformAxes3D(0.15, show_frame=False),
            )
        self._static("plots/robot/v", rr.SeriesLines(names="v [m/s]", colors=[(31, 119, 180)]))
        self._static("plots/robot/omega", rr.SeriesLines(names="omega [rad/s]", colors=[(255, 127, 14)]))
        if s.tracks:
            self._static("plots/pedestrians/nearest_m", rr.SeriesLines(names="nearest pedestrian [m]"))
        for side, color in (("left", (214, 39, 40)), ("right", (44, 160, 44))):
            if len(s.bumper):
                self._static(f"plots/bumper/{side}", rr.SeriesLines(names=f"bumper {side}", colors=[color]))
        if s.anchors:
            T = np.stack([a["T_odom_tag"] for a in s.anchors])
            self._static(
                "world/anchors",
                rr.Boxes3D(
                    centers=T[:, :3, 3],
                    quaternions=matrix_to_quat(T[:, :3, :3]),
                    half_sizes=[TAG_HALF_SIZES] * len(T),
                    colors=[(250, 200, 0)] * len(T),
                    labels=[f"anchor tag {a['tag_id']} pass {a['pass_index']}" for a in s.anchors],
                ),
            )
        g = s.graph
        if g is not None and len(g["node"]):
            self._static(
                "world/graph/nodes",
                rr.Points3D(
                    _xyz(g["xy"]),
                    radii=0.08,
                    colors=[(120, 120, 220)],
                    labels=[str(n) for n in g["node"]],
                    show_labels=False,
                ),
            )
            if len(g["edges"]):
                pos = {int(n): g["xy"][i] for i, n in enumerate(g["node"])}
                strips = [_xyz(np.stack([pos[int(a)], pos[int(b)]])) for a, b in g["edges"]]
                self._static("world/graph/edges", rr.LineStrips3D(strips, radii=0.02, colors=[(120, 120, 220)]))
        c = s.chain
        if c is not None:
            # the trajectories are named by their entities (current_path: s_c, goal_path: s_g), unlabelled in 3D
            self._static(
                "world/chain/current_path",
                rr.LineStrips3D([_xyz(c.current_path[:, :2])], radii=0.03, colors=[(31, 119, 180)]),
            )
            self._static(
                "world/chain/goal_path",
                rr.LineStrips3D([_xyz(c.goal_path[:, :2])], radii=0.03, colors=[(255, 127, 14)]),
            )
            self._static(
                "world/chain/tag",
                rr.Points3D(_xyz(c.tag_xy[None]), radii=0.12, colors=[(250, 200, 0)], labels=[f"tag {c.tag_id}"]),
            )
            for name, pose, color in (
                ("current", c.current_pose, (44, 160, 44)),
                ("subgoal", c.subgoal_pose, (214, 39, 40)),
            ):
                self._static(
                    f"world/chain/{name}",
                    rr.Arrows3D(
                        origins=_xyz(pose[None, :2]),
                        vectors=[[0.6 * np.cos(pose[2]), 0.6 * np.sin(pose[2]), 0.0]],
                        colors=[color],
                        radii=0.04,
                        labels=[
                            f"subgoal: T_gt {c.T_gt[0]:.2f}, {c.T_gt[1]:.2f} m, {np.degrees(c.T_gt[2]):.0f} deg"
                            if name == "subgoal"
                            else f"chain {c.pair_id}: current"
                        ],
                    ),
                )

    # ---------------------------------------------------------------- temporal
    def log_window(self, lo: int, hi: int) -> int:
        """Log every stream's rows in ``[lo, hi)``; returns the camera frames logged."""
        self._robot(lo, hi)
        self._scan(lo, hi)
        self._ar(lo, hi)
        self._pedestrians(lo, hi)
        self._plots(lo, hi)
        return self._cameras(lo, hi)

    def _robot(self, lo: int, hi: int) -> None:
        rr, o = self.rr, self.scene.odometry
        r = o.rows(lo, hi)
        if r.start == r.stop:
            return
        xyz = np.column_stack([o["x"][r], o["y"][r], o["z"][r]])
        self._send("world/robot", o.t_ns[r], rr.Transform3D.columns(translation=xyz, quaternion=o["quat"][r]))
        t0 = self.scene.lo_ns
        piece = (o.t_ns - t0) // int(PATH_PIECE_S * 1e9)
        # complete pieces end in this window: the last row of piece k is followed by a row of piece k + 1
        ends = np.flatnonzero(piece[1:] != piece[:-1])
        ends = ends[(o.t_ns[ends] >= lo) & (o.t_ns[ends] < hi)]
        for e in ends:
            a = int(np.searchsorted(piece, piece[e], side="left"))
            pts = np.column_stack([o["x"][a : e + 2], o["y"][a : e + 2], o["z"][a : e + 2]]).astype(np.float32)
            self._send(
                f"world/path/piece_{int(piece[e]):04d}",
                o.t_ns[e : e + 1],
                rr.LineStrips3D.columns(strips=[pts], colors=[(60, 60, 60)], radii=[0.02]),
            )
        head = (o.t_ns - t0) // int(PATH_HEAD_S * 1e9)
        rows = [i for i in range(r.start, r.stop) if i == 0 or head[i] != head[i - 1] or i == len(o) - 1]
        if rows:
            starts = np.searchsorted(piece, piece[rows], side="left")
            idx = np.concatenate([np.arange(a, i + 1) for a, i in zip(starts, rows)])
            pts = np.column_stack([o["x"][idx], o["y"][idx], o["z"][idx]]).astype(np.float32)
            self._send(
                "world/path/head",
                o.t_ns[rows],
                rr.LineStrips3D.columns(
                    strips=_strips(rr, pts, [i + 1 - a for a, i in zip(starts, rows)]),
                    colors=[(60, 60, 60)] * len(rows),
                    radii=[0.02] * len(rows),
                ),
            )

    def _scan(self, lo: int, hi: int) -> None:
        s = self.scene.scan
        r = s.rows(lo, hi)
        if r.start == r.stop:
            return
        pts, lengths = self.scene.scan_points(r)
        self._send(
            "world/robot/scan",
            s.t_ns[r],
            self.rr.Points3D.columns(
                positions=pts,
                colors=np.tile(np.array([[0, 170, 255]], np.uint8), (len(pts), 1)),
                radii=np.full(len(pts), 0.03, np.float32),
            ).partition(lengths),
        )

    def _ar(self, lo: int, hi: int) -> None:
        ar = self.scene.ar_detections
        groups = self.scene.ar_groups_in(lo, hi)
        if not groups:
            return
        if self._ar_next is None:
            every = self.scene.ar_groups
            self._ar_next = {t: (every[k + 1][0] if k + 1 < len(every) else None) for k, (t, _) in enumerate(every)}
        next_t = self._ar_next
        times: list[int] = []
        lengths: list[int] = []
        idx: list[int] = []
        for t, rows in groups:
            times.append(t)
            lengths.append(rows.stop - rows.start)
            idx.extend(range(rows.start, rows.stop))
            nxt = next_t[t]
            if (nxt is None or nxt - t > self.hold_ns) and t + self.hold_ns < self.scene.hi_ns:
                times.append(t + self.hold_ns)
                lengths.append(0)
        idx_a = np.asarray(idx, dtype=np.int64)
        tags = ar["tag_id"][idx_a]
        self._send(
            "world/robot/ar_detections",
            np.asarray(times, np.int64),
            self.rr.Boxes3D.columns(
                centers=ar["xyz"][idx_a],
                quaternions=ar["quat"][idx_a],
                half_sizes=np.tile(np.array([TAG_HALF_SIZES], np.float32), (len(idx_a), 1)),
                colors=np.tile(np.array([[250, 120, 0]], np.uint8), (len(idx_a), 1)),
                labels=[f"tag {int(k)}" for k in tags],
            ).partition(lengths),
        )

    def _pedestrians(self, lo: int, hi: int) -> None:
        rr = self.rr
        for tr in self.scene.tracks:
            if tr.t_ns[0] >= hi or tr.t_ns[-1] < lo:
                continue
            a, b = np.searchsorted(tr.t_ns, [lo, hi], side="left")
            if a == b:
                continue
            base = np.array(track_color(tr.track_id), np.uint8)
            close = tr.close[a:b]
            colors = np.where(close[:, None], np.array(INTERACTION_COLOR, np.uint8), base).astype(np.uint8)
            radii = np.where(close, 1.4 * PEDESTRIAN_RADIUS_M, PEDESTRIAN_RADIUS_M).astype(np.float32)
            labels = [f"{tr.track_id} ({d:.1f} m)" if c else str(tr.track_id) for d, c in zip(tr.distance[a:b], close)]
            path = f"world/pedestrians/{tr.track_id}"
            self._send(
                path,
                tr.t_ns[a:b],
                rr.Points3D.columns(positions=_xyz(tr.xy[a:b]), colors=colors, radii=radii, labels=labels).partition(
                    np.ones(b - a, int)
                ),
            )
            if self.scene.trail_ns > 0:
                trails = [tr.trail_rows(k) for k in range(a, b)]
                idx = np.fromiter((j for rows in trails for j in rows), np.int64)
                strips = _strips(rr, _xyz(tr.xy[idx]), [len(rows) for rows in trails])
                self._send(
                    f"{path}/trail",
                    tr.t_ns[a:b],
                    rr.LineStrips3D.columns(
                        strips=strips, colors=np.tile(base, (b - a, 1)), radii=np.full(b - a, 0.03, np.float32)
                    ),
                )
            # a track that ends inside the scene is removed HOLD_S later (one cut by the window end is not)
            if lo <= tr.end_ns < hi and tr.end_ns + self.hold_ns < self.scene.hi_ns:
                self.rec.set_time(TIMELINE, timestamp=np.datetime64(tr.end_ns + self.hold_ns, "ns"))
                self.rec.log(path, rr.Clear(recursive=True))

    def _plots(self, lo: int, hi: int) -> None:
        rr, o = self.rr, self.scene.odometry
        r = o.rows(lo, hi)
        self._send("plots/robot/v", o.t_ns[r], rr.Scalars.columns(scalars=o["v"][r]))
        self._send("plots/robot/omega", o.t_ns[r], rr.Scalars.columns(scalars=o["omega"][r]))
        near = self.scene.nearest_pedestrian
        r = near.rows(lo, hi)
        self._send("plots/pedestrians/nearest_m", near.t_ns[r], rr.Scalars.columns(scalars=near["distance"][r]))
        bump = self.scene.bumper
        r = bump.rows(lo, hi)
        for side in ("left", "right"):
            self._send(f"plots/bumper/{side}", bump.t_ns[r], rr.Scalars.columns(scalars=bump[side][r].astype(float)))

    def _cameras(self, lo: int, hi: int) -> int:
        rr, s = self.rr, self.scene
        n = 0
        for cam in s.cameras:
            f = s.frames(cam)
            r = f.rows(lo, hi)
            if r.start == r.stop:
                continue
            fidx = f["frame_index"][r]
            blobs = [s.image(cam, int(i)) for i in fidx]
            self._send(
                f"cameras/{cam}", f.t_ns[r], rr.EncodedImage.columns(blob=blobs, media_type=["image/jpeg"] * len(blobs))
            )
            n += len(blobs)
            has_boxes = bool(s.boxes(cam))
            if has_boxes:
                self._boxes(f"cameras/{cam}/detections", f.t_ns[r], fidx, s.boxes(cam))
            if cam in s.panorama_cameras:
                panos = [s.panorama_image(cam, int(i)) for i in fidx]
                self._send(
                    f"panoramas/{cam}",
                    f.t_ns[r],
                    rr.EncodedImage.columns(blob=panos, media_type=["image/jpeg"] * len(panos)),
                )
                if has_boxes:
                    self._boxes(f"panoramas/{cam}/detections", f.t_ns[r], fidx, s.panorama_boxes(cam))
        return n

    def _boxes(self, path: str, t_ns: np.ndarray, fidx: np.ndarray, boxes: dict[int, Any]) -> None:
        """Per frame ``fidx`` (at ``t_ns``): its boxes (none where it has none), coloured and labelled by track."""
        per = [boxes.get(int(i)) for i in fidx]
        lengths = [0 if b is None else len(b.xyxy) for b in per]
        got = [b for b in per if b is not None]
        xyxy = np.concatenate([b.xyxy for b in got]) if got else np.zeros((0, 4))
        tids = np.concatenate([b.track_ids for b in got]) if got else np.zeros(0, np.int64)
        colors = np.array([track_color(int(t)) if t >= 0 else (200, 200, 200) for t in tids], np.uint8)
        colors = colors.reshape(-1, 3)
        self._send(
            path,
            t_ns,
            self.rr.Boxes2D.columns(
                centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
                colors=colors,
                labels=[str(t) if t >= 0 else "-" for t in tids],
            ).partition(lengths),
        )


def log_episode(rec: Any, scene: EpisodeScene, *, progress: Callable[[float], None] | None = None) -> dict[str, int]:
    """Log ``scene`` into recording ``rec`` (static parts first, then window by window); rows per entity path."""
    rr = import_rerun()
    logger = EpisodeLogger(rr, rec, scene)
    logger.log_static()
    for lo, hi in scene.windows(WINDOW_S):
        frames = logger.log_window(lo, hi)
        if progress is not None and frames:
            progress(frames)
    return logger.counts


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
            rec.disconnect()
        raise
    return counts


@dataclass
class ViewReport(StageReport):
    """What a view logged: per episode ``done`` (``value``: ``path``, ``frames``, ``counts`` per entity) or
    ``failed``; ``server`` is the web / desktop viewer process this run started (the CLI waits on a web one)."""

    stage: ClassVar[str] = "view"

    files: list[Path] = field(default_factory=list)
    url: str = ""
    server: ViewerServer | None = None
    seconds: float = 0.0

    @property
    def frames(self) -> int:
        return sum(int(r.value.get("frames", 0)) for r in self.done)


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
    dataset: Any, options: ViewOptions, *, executor: Executor | None = None, progress: bool = True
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
    if options.sink == "save" and options.out is not None:
        _check_save_path(options.out, episodes)
    report = ViewReport(dataset=Path(ds.root))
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
        for cam in scene.cameras:
            scene.image_wh(cam)
        for cam in scene.panorama_cameras:
            scene.camera_model(cam)  # a model that cannot be built is a usage error before anything is logged
        if not scene.has("pedestrians"):
            report.warnings.append(
                f"episode {eid!r} has no pedestrian tracks (run `huron-data pedestrians`); shown without them"
            )
        missing = panorama_warning(scene)
        if missing:
            report.warnings.append(missing)
        weights[eid] = max(1, sum(len(scene.frames(c)) for c in scene.cameras))
        image_bytes += sum(int(scene.frames(c)["length"].sum()) for c in scene.cameras)
    server = None
    if options.sink == "save":
        targets = _targets(ds, episodes, options)
    else:
        limit = f"{max(1, int(np.ceil(2 * image_bytes / 2**30)))}GiB"
        server = start_viewer(
            "web" if options.sink == "web" else "native", options.port, options.web_port, memory_limit=limit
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
    "EpisodeLogger",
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
