"""Synthetic HuRoN-like recordings with exact ground truth: the ``synth`` stage.

:func:`run_synth` writes, per episode ("day"), one bag with the HuRoN topics and a
ground-truth folder beside it::

    OUT/
      world.json                  walls, tags, route (the same for every episode)
      world.png                   top-down map: route, tags, episode 0 path and a pedestrian snapshot
      episode_000.bag             (fmt ros1) or episode_000/ (ros2-mcap: metadata.yaml + .mcap)
      episode_000.truth/
        robot.parquet             true robot pose at every odometry stamp (table truth_robot)
        pedestrians.parquet       pedestrians at every spherical camera stamp (table truth_pedestrians)
        tags.parquet              tag world poses (table truth_tags)
        truth.json                T_world_odom, seed, parameters, camera models, extrinsics, topics

Episodes are seed-deterministic: numpy Generators from ``SeedSequence([seed, episode])``.
Each role is written on the first topic the huron profile lists for it. See docs/SYNTH.md.
"""

from __future__ import annotations

import heapq
import io
import json
import shutil
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, NoReturn

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import ArrayLike

from huron_data.errors import DatasetError, ProfileError, UsageError
from huron_data.format.io import commit_rename, remove_leftover_temps, write_bytes_atomic
from huron_data.format.manifest import writer_lock
from huron_data.format.paths import check_output_dir
from huron_data.format.schema import check_table
from huron_data.format.versions import SYNTH_TRUTH
from huron_data.geometry import (
    matrix_to_quat,
    se2_to_se3,
    se3_inverse,
    wrap_angle,
    yaw_to_quat,
)
from huron_data.processors.tags.families import FAMILIES
from huron_data.runner import Executor, ProgressFn, Task, make_executor, run_tasks
from huron_data.sim.options import BagFormat, SphericalModel, SynthOptions, canonical_tag_family, is_int
from huron_data.sim.render import BODY_BGR, DualFisheyeCamera, Figure, FisheyeCamera, LaserScanner, PanoramaRenderer
from huron_data.sim.synth_bag import BagWriter
from huron_data.sim.synth_sim import MODES, EpisodeSim, SynthParams, simulate_episode
from huron_data.sim.world import (
    DEFAULT_TAG_FAMILY,
    TAG_QUIET_ZONE_CELLS,
    Tag,
    World,
    cast_rays,
    default_world,
    line_of_sight,
)
from huron_data.stage import EpisodeResult, OptionError, StageReport

if TYPE_CHECKING:
    from huron_data.cameras.models import CameraModel

PedestrianState = tuple[int, float, float, float, float, float, float, bool]
"""A pedestrian at one instant: (ped_id, x, y, vx, vy, heading, gait phase, standing)."""
Marker = tuple[int, np.ndarray, np.ndarray, int]
"""A tag detection: (tag_id, position [3] and quaternion xyzw [4] in the camera optical frame, confidence)."""

T0_NS = 1_700_000_000 * 1_000_000_000  # start of day 0 (2023-11-14T22:13:20Z)
DAY_NS = 86_400 * 1_000_000_000

# the roles of a synthetic recording, in the order their connections are written
ROLES = ("spherical", "fisheye", "scan", "odometry", "bumper", "ar_detections", "cmd_vel", "tf_static")
CAMERAS = ("spherical", "fisheye")
# what the spherical camera renders, and its default image size (W, H): dual_fisheye is the RICOH THETA S raw
# image of the huron profile (two lens circles side by side, the robot's body in the back lens),
# equirectangular a stitched panorama (as synth rendered before the dual-fisheye camera)
SPHERICAL_MODELS: dict[SphericalModel, tuple[int, int]] = {
    SphericalModel.DUAL_FISHEYE: (1280, 640),
    SphericalModel.EQUIRECTANGULAR: (960, 480),
}


@dataclass
class SynthReport(StageReport):
    """One result per episode (``value``: ``bag``, ``truth`` paths and the stage ``timings``), in episode order."""

    stage: ClassVar[str] = "synth"

    @property
    def paths(self) -> list[Path]:
        """The recordings, in episode order: written now, or by an earlier run with the same options."""
        return [Path(r.value["bag"]) for r in self.results if r.status in ("done", "skipped")]

    def lines(self) -> list[str]:
        """The recordings, one a line."""
        return [str(p) for p in self.paths]


def run_synth(
    out_dir: str | Path, options: SynthOptions, *, executor: Executor | None = None, progress: bool = True
) -> SynthReport:
    """Write ``options.episodes`` synthetic recordings into ``out_dir`` (one task per episode on the runner).

    Resumable: an episode already there, made with the same options (its ``truth.json`` says so), is skipped;
    one made with other options is never overwritten (the run is refused before anything is written). A run
    killed midway leaves whole episodes only (the recording is each episode's commit point), and rerunning it
    makes the rest. The run holds ``out_dir``'s writer lock.
    """
    out = check_output_dir(out_dir)  # under a file, /proc or /sys, not writable: one clear line before any work
    out.mkdir(parents=True, exist_ok=True)
    with writer_lock(out, "synth", heal=False):
        return _run_synth(out, options, executor, progress)


def _done_before(out: Path, i: int, options: SynthOptions) -> Path | None:
    """The recording of episode ``i`` when it is there, made with ``options``; None when it is not there; a
    :class:`UsageError` when something else has its name."""
    name = _episode_name(i)
    bag = out / (f"{name}.bag" if options.fmt == "ros1" else name)
    others = [p for p in (out / f"{name}.bag", out / name) if p.exists() and p != bag]
    if others:
        raise UsageError(
            f"{others[0]} exists already; write to a new output directory or delete the old episodes first"
        )
    if not bag.exists():
        return None
    try:
        doc = json.loads((out / f"{name}.truth" / "truth.json").read_text())
        sensors = doc["parameters"]["sensors"]
        same = (
            doc.get("format") == SYNTH_TRUTH.name
            and doc["episode"] == i
            and doc["seed"] == options.seed
            and doc["minutes"] == options.minutes
            and doc["bag_format"] == options.fmt
            and sensors.get("spherical_model") == options.spherical_model
            and sensors.get("tag_family") == options.tag_family
        )
    except (OSError, ValueError, KeyError, TypeError):
        same = False
    if not same:
        raise UsageError(
            f"{bag} exists already, made with other options (or without its truth); write to a new output "
            "directory or delete the old episodes first"
        )
    return bag


def _run_synth(out: Path, options: SynthOptions, executor: Executor | None, progress: bool) -> SynthReport:
    remove_leftover_temps(out)  # of a run killed mid-write
    done = {i: _done_before(out, i, options) for i in range(options.episodes)}
    world = default_world(options.tag_family)
    world.save_json(out / "world.json")
    seconds = options.minutes * 60.0
    tasks = [
        Task(
            _episode_name(i),
            _synth_task,
            (str(out), i, options.minutes, options.seed, options.fmt, options.spherical_model, options.tag_family),
            weight=seconds,
            reports_progress=True,
        )
        for i in range(options.episodes)
        if done[i] is None
    ]
    report = SynthReport(dataset=out)
    for i, bag in done.items():
        if bag is not None:
            value = {"bag": str(bag), "truth": str(out / f"{_episode_name(i)}.truth"), "timings": {}}
            report.results.append(EpisodeResult(_episode_name(i), "skipped", "already synthesized", value=value))
    for outcome in run_tasks(
        tasks,
        executor or make_executor("local", options.workers),
        desc="synth (recorded seconds)",
        unit="s",
        progress=progress,
        writes=[out],
    ):
        if outcome.error is not None:
            report.results.append(EpisodeResult(outcome.key, "failed", str(outcome.error), outcome.seconds))
        else:
            report.results.append(EpisodeResult(outcome.key, "done", seconds=outcome.seconds, value=outcome.value))
    report.results.sort(key=lambda r: r.episode_id)
    report.summary = {
        "episodes": len(report.done) + len(report.skipped),
        "failed": len(report.failed),
        "minutes": options.minutes,
        "fmt": options.fmt,
        "seed": options.seed,
        "spherical_model": options.spherical_model,
        "tag_family": options.tag_family,
    }
    _plot_world(out, world)
    return report


def _synth_task(
    out_dir: str,
    episode: int,
    minutes: float,
    seed: int,
    fmt: BagFormat,
    spherical_model: SphericalModel,
    tag_family: str,
    progress: ProgressFn | None = None,
) -> dict[str, Any]:
    timings = Timings()
    sensors = SensorConfig(spherical_model=spherical_model, tag_family=tag_family)
    path = synthesize_episode(out_dir, episode, minutes, seed, fmt, sensors=sensors, progress=progress, timings=timings)
    return {
        "bag": str(path),
        "truth": str(Path(out_dir) / f"{_episode_name(episode)}.truth"),
        "timings": timings.as_dict(),
    }


def synthesize(out_dir: str | Path, *, progress: bool = True, **fields: Any) -> list[Path]:
    """:func:`run_synth` in one call, ``fields`` those of :class:`SynthOptions`: the bag paths in episode order
    (a failed episode raises)."""
    report = run_synth(out_dir, SynthOptions(**fields), progress=progress)
    report.raise_for_failures()
    return report.paths


@dataclass(frozen=True)
class SensorConfig:
    """Rates, stamp offsets (from the start of the episode) and camera/LiDAR models.

    ``spherical_model``: ``dual_fisheye`` (default: the RICOH THETA S raw image with the huron profile's
    lenses, mask and robot-body occlusion, remapped from a ``spherical_pano_width`` x
    ``spherical_pano_height`` panorama) or ``equirectangular`` (the panorama itself). Sizes left at 0 are
    the model's defaults (:data:`SPHERICAL_MODELS`; the panorama of a dual fisheye: 2H x H of its image);
    a constructed config holds the actual sizes. ``tag_family``: the family of the world's tags
    (:mod:`huron_data.processors.tags.families`; a constructed config holds its canonical name).
    A bad value raises :class:`OptionError` naming the field.
    """

    camera_fps: float = 3.0
    spherical_offset_s: float = 0.010
    fisheye_offset_s: float = 0.060
    scan_hz: float = 10.0
    scan_offset_s: float = 0.030
    bumper_hz: float = 10.0
    bumper_offset_s: float = 0.005
    cmd_offset_s: float = 0.002  # cmd_vel is sent at the 10 Hz controller ticks
    spherical_model: SphericalModel = SphericalModel.DUAL_FISHEYE
    spherical_width: int = 0  # 0: the model's default (1280 x 640 dual fisheye, 960 x 480 equirectangular)
    spherical_height: int = 0
    spherical_pano_width: int = 0  # dual_fisheye: the panorama it is remapped from (0: 2 x its height)
    spherical_pano_height: int = 0  # (0: the image height)
    fisheye_pano_width: int = 960  # the panorama whose window the fisheye remaps
    fisheye_pano_height: int = 480
    fisheye_width: int = 640
    fisheye_height: int = 480
    fisheye_f: float = 155.0
    # the optical axis in integer-centred pixels: (320, 240) in the camera models' convention (centres at
    # i + 0.5), as the huron profile declares the fisheye
    fisheye_cx: float = 319.5
    fisheye_cy: float = 239.5
    fisheye_fov_deg: float = 170.0
    jpeg_quality: int = 85
    scan_beams: int = 720
    scan_range_min: float = 0.1
    scan_range_max: float = 12.0
    scan_noise_sigma: float = 0.01
    scan_dropout: float = 0.002  # probability of a NaN return per beam
    log_delay_s: tuple[float, float] = (0.0005, 0.005)  # log time = stamp + uniform delay in this range
    ar_max_distance: float = 4.0
    ar_max_view_angle_deg: float = 70.0
    ar_sigma_pos: tuple[float, float] = (0.008, 0.004)  # sigma = a + b * distance [m]
    ar_sigma_rot_deg: tuple[float, float] = (1.0, 0.3)  # sigma = a + b * distance [deg]
    tag_family: str = DEFAULT_TAG_FAMILY  # the tags on the walls (what the camera images show)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tag_family", canonical_tag_family(self.tag_family, self._fail))
        try:
            object.__setattr__(self, "spherical_model", SphericalModel.parse(self.spherical_model))
        except ValueError as err:
            self._fail("spherical_model", str(err))
        w0, h0 = SPHERICAL_MODELS[self.spherical_model]
        sizes = {
            "spherical_width": self.spherical_width or w0,
            "spherical_height": self.spherical_height or h0,
        }
        sizes["spherical_pano_height"] = self.spherical_pano_height or sizes["spherical_height"]
        sizes["spherical_pano_width"] = self.spherical_pano_width or 2 * sizes["spherical_pano_height"]
        for name in (*sizes, "fisheye_pano_width", "fisheye_pano_height", "fisheye_width", "fisheye_height"):
            value = sizes.get(name, getattr(self, name))
            if not is_int(value) or value < 1:
                self._fail(name, f"must be a whole number of pixels of at least 1, got {value!r}")
        for name, value in sizes.items():
            object.__setattr__(self, name, int(value))

    def _fail(self, option: str, problem: str) -> NoReturn:
        raise OptionError(option, problem, type(self).__name__)


def topics() -> dict[str, tuple[str, str]]:
    """role -> (topic, message type) of a synthetic recording: the huron profile's first topic and type of each role."""
    return dict(_profile_topics())


@lru_cache(maxsize=1)
def _profile_topics() -> tuple[tuple[str, tuple[str, str]], ...]:
    from huron_data.readers import load_profile

    profile = load_profile("huron")
    missing = [r for r in ROLES if r not in profile.roles]
    missing += [f"cameras.{c}" for c in CAMERAS if c not in profile.cameras]
    if missing:
        raise ProfileError(f"profile huron lacks {', '.join(missing)}; restore schemas/profiles/huron.yaml")
    return tuple((r, (profile.roles[r].topics[0], profile.roles[r].types[0])) for r in ROLES)


@lru_cache(maxsize=1)
def _camera_frames() -> dict[str, str]:
    from huron_data.readers import load_profile

    _profile_topics()  # checks the profile
    cameras = load_profile("huron").cameras
    return {c: cameras[c].frame_id for c in CAMERAS}


def extrinsics() -> dict[str, np.ndarray]:
    """Sensor frames as 4x4 ``T_parent_child``, from the huron profile's extrinsics: the
    synthetic robot is the one the profile describes (fisheye_optical is z forward, x right, y down)."""
    return {k: v.copy() for k, v in _profile_extrinsics().items()}


@lru_cache(maxsize=1)
def _profile_extrinsics() -> dict[str, np.ndarray]:
    from huron_data.format.extrinsics import TransformTree
    from huron_data.readers import load_profile

    tree = TransformTree([e.edge() for e in load_profile("huron").extrinsics])
    pairs = [(parent, child) for parent, child, _ in _TF_EDGES] + [("base_link", "fisheye_optical")]
    found = {f"T_{parent}_{child}": tree.lookup(parent, child) for parent, child in pairs}
    out = {k: v for k, v in found.items() if v is not None}
    missing = [k for k in found if k not in out]
    if missing:
        raise ProfileError(
            f"profile huron lacks the extrinsics {', '.join(missing)}; restore schemas/profiles/huron.yaml"
        )
    return out


_TF_EDGES = [
    ("base_link", "theta_link", "T_base_link_theta_link"),
    ("base_link", "fisheye_link", "T_base_link_fisheye_link"),
    ("fisheye_link", "fisheye_optical", "T_fisheye_link_fisheye_optical"),
    ("base_link", "laser", "T_base_link_laser"),
]


def _episode_name(i: int) -> str:
    return f"episode_{i:03d}"


def _lighting(rng: np.random.Generator) -> dict[str, Any]:
    brightness = float(rng.uniform(0.75, 1.2))
    colour = rng.uniform(0.88, 1.12, 3)
    gain = np.clip(brightness * colour, 0.4, 1.6)
    return {"brightness": brightness, "colour_gain_bgr": colour.round(6).tolist(), "gain_bgr": gain.round(6).tolist()}


class _Sampler:
    """State of an EpisodeSim at arbitrary times (linear in x, y; shortest arc in yaw)."""

    def __init__(self, sim: EpisodeSim, dt: float) -> None:
        self.sim, self.dt = sim, dt

    def _idx(self, t_s: float) -> tuple[int, float]:
        f = t_s / self.dt
        k = int(np.floor(f))
        k = min(max(k, 0), len(self.sim.t_s) - 2)
        return k, float(np.clip(f - k, 0.0, 1.0))

    def robot(self, t_s: float) -> np.ndarray:
        k, w = self._idx(t_s)
        a, b = self.sim.pose[k], self.sim.pose[k + 1]
        return np.array(
            [a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), wrap_angle(a[2] + w * wrap_angle(b[2] - a[2]))]
        )

    def pedestrians(self, t_s: float) -> list[PedestrianState]:
        """The pedestrians present at ``t_s``."""
        s = self.sim
        k, w = self._idx(t_s)
        out: list[PedestrianState] = []
        for i in range(s.ped_id.shape[1]):
            pa_, pb = s.ped_id[k, i], s.ped_id[k + 1, i]
            if pa_ < 0 and pb < 0:
                continue
            if pa_ >= 0 and pb == pa_:
                p = s.ped_pos[k, i] + w * (s.ped_pos[k + 1, i] - s.ped_pos[k, i])
                v = s.ped_vel[k, i] + w * (s.ped_vel[k + 1, i] - s.ped_vel[k, i])
                h = wrap_angle(s.ped_heading[k, i] + w * wrap_angle(s.ped_heading[k + 1, i] - s.ped_heading[k, i]))
                dph = (s.ped_phase[k + 1, i] - s.ped_phase[k, i]) % (2 * np.pi)
                ph = s.ped_phase[k, i] + w * dph
                out.append((int(pa_), p[0], p[1], v[0], v[1], float(h), ph, bool(s.ped_standing[k, i])))
            else:
                j = k if (w < 0.5 and pa_ >= 0) or pb < 0 else k + 1
                pid = s.ped_id[j, i]
                if pid < 0 or np.isnan(s.ped_pos[j, i, 0]):
                    continue
                p, v = s.ped_pos[j, i], s.ped_vel[j, i]
                out.append(
                    (
                        int(pid),
                        p[0],
                        p[1],
                        v[0],
                        v[1],
                        s.ped_heading[j, i],
                        s.ped_phase[j, i],
                        bool(s.ped_standing[j, i]),
                    )
                )
        return out


def _figures(sim: EpisodeSim, peds: Iterable[PedestrianState]) -> list[Figure]:
    figs = []
    for pid, x, y, vx, vy, h, ph, _st in peds:
        a = sim.peds[pid]
        figs.append(
            Figure(
                x=x,
                y=y,
                heading=h,
                phase=ph,
                height=a["height"],
                shirt=a["shirt"],
                trousers=a["trousers"],
                skin=a["skin"],
                hair=a["hair"],
                speed=float(np.hypot(vx, vy)),
            )
        )
    return figs


def leg_circles(fig: Figure) -> np.ndarray:
    """The two leg cylinders of a figure at LiDAR height as [2, 3] (cx, cy, r), as drawn by the cameras."""
    from huron_data.sim.render import figure_parts

    legs = [p for p in figure_parts(fig) if p[0] == "cyl" and p[4] == 0.0 and p[5] > 0.5]
    return np.array([[p[1], p[2], p[3]] for p in legs])


class Timings:
    """Seconds per stage of one episode: wall clock, or with ``clock="cpu"`` this process's CPU time
    (``time.process_time``; what a stage costs when other jobs share the machine)."""

    def __init__(self, clock: str = "wall"):
        from time import perf_counter, process_time

        if clock not in ("wall", "cpu"):
            raise UsageError(f"Timings clock must be 'wall' or 'cpu', got {clock!r}")
        self.clock_name = clock
        self.clock = perf_counter if clock == "wall" else process_time
        self.sim = self.render = self.jpeg = self.scan = self.bag = self.other = 0.0

    def as_dict(self) -> dict[str, float]:
        return dict(sim=self.sim, render=self.render, jpeg=self.jpeg, scan=self.scan, bag=self.bag, other=self.other)


def synthesize_episode(
    out_dir: str | Path,
    episode: int,
    minutes: float,
    seed: int,
    fmt: BagFormat = BagFormat.ROS1,
    params: SynthParams | None = None,
    sensors: SensorConfig | None = None,
    progress: ProgressFn | None = None,
    timings: Timings | None = None,
) -> Path:
    """Simulate and write one episode (bag + truth folder) atomically; returns the bag path.

    ``progress`` is called with recorded seconds as they are written. OpenCV runs single-threaded
    meanwhile (restored afterwards): the per-frame work is small, so threads would cost more CPU than
    they save, and ``run_synth`` with ``workers=N`` runs N episodes at once.
    """
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        return _synthesize_episode(out_dir, episode, minutes, seed, fmt, params, sensors, progress, timings)
    finally:
        cv2.setNumThreads(threads)


def _synthesize_episode(
    out_dir: str | Path,
    episode: int,
    minutes: float,
    seed: int,
    fmt: BagFormat,
    params: SynthParams | None,
    sensors: SensorConfig | None,
    progress: ProgressFn | None,
    timings: Timings | None,
) -> Path:
    SynthOptions(minutes=minutes, seed=seed, fmt=fmt)  # the same checks as the stage's options
    params = params or SynthParams()
    sensors = sensors or SensorConfig()
    timings = timings if timings is not None else Timings()
    clock = timings.clock
    out_dir = Path(out_dir)
    name = _episode_name(episode)
    bag_final = out_dir / (f"{name}.bag" if fmt == "ros1" else name)
    truth_final = out_dir / f"{name}.truth"
    if bag_final.exists():
        raise UsageError(f"{bag_final} exists already; write to a new output directory or delete the old episode first")
    _remove_stale_truth(truth_final)
    stage = out_dir / f".partial_{name}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir(parents=True)

    world = default_world(sensors.tag_family)
    seqs = np.random.SeedSequence([int(seed), int(episode)]).spawn(8)
    rng_sim, rng_ped, rng_odom, rng_scan, rng_ar, rng_delay, rng_misc, rng_bump = (
        np.random.default_rng(s) for s in seqs
    )
    busy = episode % 2 == 0
    lighting = _lighting(rng_misc)
    gain = tuple(lighting["gain_bgr"])
    t_start_ns = T0_NS + episode * DAY_NS + int(rng_misc.integers(8 * 3600, 18 * 3600)) * 1_000_000_000

    t = clock()
    sim = simulate_episode(world, minutes, rng_sim, rng_ped, rng_odom, params, busy)
    timings.sim += clock() - t
    sampler = _Sampler(sim, params.dt)
    duration_s = minutes * 60.0
    ext = extrinsics()
    role_topics, frames = topics(), _camera_frames()
    spherical = spherical_camera(world, sensors)
    z_spherical = float(ext["T_base_link_theta_link"][2, 3])  # 0.35 m (the huron profile's extrinsics)
    fe_x, _fe_y, fe_z = (float(v) for v in ext["T_base_link_fisheye_link"][:3, 3])  # 0.10 m ahead, 0.30 m up
    fisheye = FisheyeCamera(
        world,
        sensors.fisheye_width,
        sensors.fisheye_height,
        sensors.fisheye_f,
        sensors.fisheye_cx,
        sensors.fisheye_cy,
        sensors.fisheye_fov_deg,
        pano_width=sensors.fisheye_pano_width,
        pano_height=sensors.fisheye_pano_height,
    )
    lidar = LaserScanner(
        world,
        sensors.scan_beams,
        -np.pi,
        sensors.scan_range_min,
        sensors.scan_range_max,
        sensors.scan_noise_sigma,
        sensors.scan_dropout,
    )
    floor_marks = [tuple(o) for o in sim.obstacles]
    jpeg_args = [cv2.IMWRITE_JPEG_QUALITY, int(sensors.jpeg_quality)]

    def ns(t_s: float) -> int:
        return t_start_ns + int(round(t_s * 1e9))

    # the event list: (stamp offset s, order, kind, index)
    events = []
    cam_period = 1.0 / sensors.camera_fps
    n_cam = int(np.floor((duration_s - max(sensors.spherical_offset_s, sensors.fisheye_offset_s)) / cam_period)) + 1
    events += [(sensors.spherical_offset_s + i * cam_period, 0, "spherical", i) for i in range(n_cam)]
    events += [(sensors.fisheye_offset_s + i * cam_period, 1, "fisheye", i) for i in range(n_cam)]
    n_scan = int(np.floor((duration_s - sensors.scan_offset_s) * sensors.scan_hz)) + 1
    events += [(sensors.scan_offset_s + i / sensors.scan_hz, 2, "scan", i) for i in range(n_scan)]
    n_odom = min(int(np.ceil(duration_s / params.dt - 1e-9)), len(sim.t_s))  # stamps k * dt < duration
    events += [(k * params.dt, 3, "odometry", k) for k in range(n_odom)]
    n_bump = int(np.floor((duration_s - sensors.bumper_offset_s) * sensors.bumper_hz)) + 1
    events += [(sensors.bumper_offset_s + i / sensors.bumper_hz, 4, "bumper", i) for i in range(n_bump)]
    events += [(sensors.cmd_offset_s + k * params.dt, 5, "cmd_vel", k) for k in range(0, n_odom, 2)]
    events = [e for e in events if e[0] < duration_s]
    events.sort()

    bag_tmp = stage / bag_final.name
    truth_tmp = stage / truth_final.name
    truth_tmp.mkdir()
    ped_rows: list[tuple] = []
    n_markers = [0]
    heap: list[tuple[int, int, str, bytes | memoryview]] = []
    counter = [0]

    topic_of = {role: topic for role, (topic, _type) in role_topics.items()}

    def push(role: str, stamp_ns: int, message: Any) -> None:
        data = bag.serialize(topic_of[role], message)
        delay = int(rng_delay.uniform(*sensors.log_delay_s) * 1e9)
        counter[0] += 1
        heapq.heappush(heap, (stamp_ns + delay, counter[0], topic_of[role], data))

    with BagWriter(bag_tmp, fmt) as bag:
        for role, (topic, msgtype) in role_topics.items():
            bag.add(topic, msgtype, latched=(role == "tf_static"))
        M = bag.msg
        # tf_static
        ts = []
        for parent, child, key in _TF_EDGES:
            T = ext[key]
            q = matrix_to_quat(T[:3, :3])
            ts.append(
                M("geometry_msgs/msg/TransformStamped")(
                    header=bag.header(topic_of["tf_static"], t_start_ns, parent),
                    child_frame_id=child,
                    transform=M("geometry_msgs/msg/Transform")(
                        translation=M("geometry_msgs/msg/Vector3")(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                        rotation=M("geometry_msgs/msg/Quaternion")(x=q[0], y=q[1], z=q[2], w=q[3]),
                    ),
                )
            )
        push("tf_static", t_start_ns, M("tf2_msgs/msg/TFMessage")(transforms=ts))
        last_second = 0
        for t_s, _o, kind, i in events:
            stamp = ns(t_s)
            t0 = clock()
            if kind in CAMERAS:
                rp = sampler.robot(t_s)
                peds = sampler.pedestrians(t_s)
                figs = _figures(sim, peds)
                if kind == "spherical":
                    for pid, x, y, vx, vy, h, _ph, st in peds:
                        a = sim.peds[pid]
                        ped_rows.append(
                            (stamp, pid, x, y, vx, vy, h, "standing" if st else "walking", a["kind"], a["height"])
                        )
                    img = spherical.render(rp[0], rp[1], z_spherical, rp[2], figs, floor_marks, gain)
                else:
                    c, s = np.cos(rp[2]), np.sin(rp[2])
                    img = fisheye.render(rp[0] + fe_x * c, rp[1] + fe_x * s, fe_z, rp[2], figs, floor_marks, gain)
                t1 = clock()
                timings.render += t1 - t0
                ok, buf = cv2.imencode(".jpg", img, jpeg_args)
                t2 = clock()
                timings.jpeg += t2 - t1
                header = bag.header(topic_of[kind], stamp, frames[kind])
                push(
                    kind,
                    stamp,
                    M("sensor_msgs/msg/CompressedImage")(header=header, format="jpeg", data=buf.reshape(-1)),
                )
                if kind == "fisheye":
                    markers = _detect_tags(world, rp, peds, sensors, rng_ar)
                    n_markers[0] += len(markers)
                    push("ar_detections", stamp, _markers_msg(bag, topic_of["ar_detections"], stamp, markers))
                timings.bag += clock() - t2
            elif kind == "scan":
                rp = sampler.robot(t_s)
                legs = [leg_circles(f) for f in _figures(sim, sampler.pedestrians(t_s))]
                circles = np.vstack(legs) if legs else None
                ranges = lidar.scan(rp[0], rp[1], rp[2], circles, rng_scan)
                t1 = clock()
                timings.scan += t1 - t0
                msg = M("sensor_msgs/msg/LaserScan")(
                    header=bag.header(topic_of["scan"], stamp, "laser"),
                    angle_min=float(lidar.angle_min),
                    angle_max=float(lidar.angle_min + (lidar.beams - 1) * lidar.angle_increment),
                    angle_increment=float(lidar.angle_increment),
                    time_increment=0.0,
                    scan_time=1.0 / sensors.scan_hz,
                    range_min=lidar.range_min,
                    range_max=lidar.range_max,
                    ranges=ranges,
                    intensities=np.zeros(0, dtype=np.float32),
                )
                push("scan", stamp, msg)
                timings.bag += clock() - t1
            elif kind == "odometry":
                push("odometry", stamp, _odom_msg(bag, topic_of["odometry"], stamp, sim, i))
                timings.bag += clock() - t0
            elif kind == "bumper":
                k = min(int(round(t_s / params.dt)), len(sim.t_s) - 1)
                push("bumper", stamp, _bumper_msg(bag, topic_of["bumper"], stamp, world, sim, k, params, rng_bump))
                timings.bag += clock() - t0
            else:
                v_cmd, w_cmd = sim.cmd[i]
                V3 = M("geometry_msgs/msg/Vector3")
                msg = M("geometry_msgs/msg/Twist")(
                    linear=V3(x=float(v_cmd), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(w_cmd))
                )
                push("cmd_vel", stamp, msg)
                timings.bag += clock() - t0
            t0 = clock()
            while heap and heap[0][0] <= stamp:
                t_log, _c, topic, data = heapq.heappop(heap)
                bag.write(topic, t_log, data)
            timings.bag += clock() - t0
            if progress is not None and int(t_s) > last_second:
                progress(int(t_s) - last_second)
                last_second = int(t_s)
        t0 = clock()
        while heap:
            t_log, _c, topic, data = heapq.heappop(heap)
            bag.write(topic, t_log, data)
        timings.bag += clock() - t0
    if progress is not None and duration_s > last_second:
        progress(duration_s - last_second)

    t0 = clock()
    _write_truth(
        truth_tmp,
        world,
        sim,
        params,
        sensors,
        seed,
        episode,
        minutes,
        fmt,
        lighting,
        t_start_ns,
        n_odom,
        ped_rows,
        n_markers[0],
    )
    # the bag is the commit point: an episode exists once its bag does; its truth is committed just before it,
    # and a truth without its bag (a run killed between the two) is redone by the next run
    commit_rename(truth_tmp, truth_final)
    commit_rename(bag_tmp, bag_final)
    shutil.rmtree(stage)
    timings.other += clock() - t0
    return bag_final


def _is_synth_truth(path: Path) -> bool:
    """Whether ``path`` is a truth folder synth wrote (its ``truth.json`` says so)."""
    try:
        doc = json.loads((path / "truth.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("format") == SYNTH_TRUTH.name


def _remove_stale_truth(truth: Path) -> None:
    """A truth folder without its recording: left by a run killed between the two commits, redone now.
    Anything else by that name is not ours to remove."""
    if not truth.exists():
        return
    if not _is_synth_truth(truth):
        raise UsageError(f"{truth} exists and is not a synthetic ground truth; choose another output directory")
    shutil.rmtree(truth)


def _odom_msg(bag: BagWriter, topic: str, stamp: int, sim: EpisodeSim, k: int) -> Any:
    M = bag.msg
    x, y, yaw = sim.odom_pose[k]
    vm, wm = sim.odom_twist[k]
    q = yaw_to_quat(yaw)
    cov = np.zeros(36)
    cov[[0, 7, 14, 21, 28, 35]] = [1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2]
    tcov = np.zeros(36)
    tcov[[0, 7, 14, 21, 28, 35]] = [1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2]
    V3 = M("geometry_msgs/msg/Vector3")
    return M("nav_msgs/msg/Odometry")(
        header=bag.header(topic, stamp, "odom"),
        child_frame_id="base_link",
        pose=M("geometry_msgs/msg/PoseWithCovariance")(
            pose=M("geometry_msgs/msg/Pose")(
                position=M("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0),
                orientation=M("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=float(q[2]), w=float(q[3])),
            ),
            covariance=cov,
        ),
        twist=M("geometry_msgs/msg/TwistWithCovariance")(
            twist=M("geometry_msgs/msg/Twist")(
                linear=V3(x=float(vm), y=0.0, z=0.0), angular=V3(x=0.0, y=0.0, z=float(wm))
            ),
            covariance=tcov,
        ),
    )


_LIGHT_BEARINGS = np.radians([60.0, 30.0, 10.0, -10.0, -30.0, -60.0])  # left ... right


def _bumper_msg(
    bag: BagWriter,
    topic: str,
    stamp: int,
    world: World,
    sim: EpisodeSim,
    k: int,
    params: SynthParams,
    rng: np.random.Generator,
) -> Any:
    x, y, yaw = sim.pose[k]
    a = yaw + _LIGHT_BEARINGS
    dirs = np.stack([np.cos(a), np.sin(a)], axis=1)
    dist, _, _ = cast_rays((x, y), dirs, world.walls)
    if len(sim.obstacles):
        rel = sim.obstacles[:, :2] - np.array([x, y])
        proj = dirs @ rel.T
        perp2 = (rel**2).sum(1)[None] - proj**2
        r2 = (sim.obstacles[:, 2] ** 2)[None]
        t = np.where((perp2 < r2) & (proj > 0), proj - np.sqrt(np.maximum(r2 - perp2, 0)), np.inf)
        dist = np.minimum(dist, t.min(axis=1))
    edge = dist - params.robot_radius
    seen = edge < 0.15
    signal = np.where(seen, np.clip(3000.0 * np.exp(-np.maximum(edge, 0) / 0.05), 0, 4095), rng.integers(0, 12, 6))
    sig = [int(v) for v in signal]
    left, right = (bool(b) for b in sim.bumper[k])
    return bag.msg("ca_msgs/msg/Bumper")(
        header=bag.header(topic, stamp, "base_link"),
        is_left_pressed=left,
        is_right_pressed=right,
        is_light_left=bool(seen[0]),
        is_light_front_left=bool(seen[1]),
        is_light_center_left=bool(seen[2]),
        is_light_center_right=bool(seen[3]),
        is_light_front_right=bool(seen[4]),
        is_light_right=bool(seen[5]),
        light_signal_left=sig[0],
        light_signal_front_left=sig[1],
        light_signal_center_left=sig[2],
        light_signal_center_right=sig[3],
        light_signal_front_right=sig[4],
        light_signal_right=sig[5],
    )


def T_world_fisheye_optical(robot_pose: ArrayLike, ext: dict[str, np.ndarray] | None = None) -> np.ndarray:
    """World pose of the fisheye optical frame for a planar robot pose (x, y, yaw)."""
    ext = ext or extrinsics()
    return se2_to_se3(np.asarray(robot_pose, dtype=float)) @ ext["T_base_link_fisheye_optical"]


def visible_tags(
    world: World,
    robot_pose: ArrayLike,
    peds: Iterable[PedestrianState] = (),
    sensors: SensorConfig | None = None,
) -> list[tuple[Tag, np.ndarray, float, float]]:
    """Tags the fisheye detector sees from ``robot_pose``: list of (tag, T_cam_tag, distance, view angle)."""
    sensors = sensors or SensorConfig()
    T_wc = T_world_fisheye_optical(robot_pose)
    T_cw = se3_inverse(T_wc)
    cam = T_wc[:3, 3]
    out: list[tuple[Tag, np.ndarray, float, float]] = []
    for tag in world.tags:
        T_ct = T_cw @ tag.T_world_tag
        p = T_ct[:3, 3]
        d = float(np.linalg.norm(p))
        if d > sensors.ar_max_distance or d < 0.2:
            continue
        theta = np.degrees(np.arctan2(np.hypot(p[0], p[1]), p[2]))
        if theta > sensors.fisheye_fov_deg / 2.0 - 3.0:
            continue
        to_cam = cam - tag.position
        view = np.degrees(np.arccos(np.clip(to_cam @ tag.T_world_tag[:3, 2] / np.linalg.norm(to_cam), -1, 1)))
        if view > sensors.ar_max_view_angle_deg:
            continue
        if not line_of_sight(cam[:2], tag.position[:2], world.walls, tolerance=0.02):
            continue
        blocked = False
        for _pid, x, y, *_rest in peds:
            a, b = cam[:2], tag.position[:2]
            e = b - a
            u = np.clip(np.dot(np.array([x, y]) - a, e) / np.dot(e, e), 0, 1)
            if np.hypot(*(a + u * e - np.array([x, y]))) < 0.22:
                blocked = True
                break
        if blocked:
            continue
        out.append((tag, T_ct, d, float(view)))
    return out


def _detect_tags(
    world: World,
    robot_pose: ArrayLike,
    peds: Iterable[PedestrianState],
    sensors: SensorConfig,
    rng: np.random.Generator,
) -> list[Marker]:
    """What the fisheye tag detector reports from ``robot_pose``: the visible tags with noisy poses."""
    out: list[Marker] = []
    for tag, T_ct, d, view in visible_tags(world, robot_pose, peds, sensors):
        sp = sensors.ar_sigma_pos[0] + sensors.ar_sigma_pos[1] * d
        sr = np.radians(sensors.ar_sigma_rot_deg[0] + sensors.ar_sigma_rot_deg[1] * d)
        pos = T_ct[:3, 3] + rng.normal(0, sp, 3)
        rv = rng.normal(0, sr, 3)
        ang = np.linalg.norm(rv)
        R = cv2.Rodrigues(rv.reshape(3, 1))[0] if ang > 0 else np.eye(3)
        q = matrix_to_quat(R @ T_ct[:3, :3])
        conf = int(np.clip(round(100 * (1 - d / sensors.ar_max_distance) * np.cos(np.radians(view))), 1, 100))
        out.append((tag.tag_id, pos, q, conf))
    return out


def _markers_msg(bag: BagWriter, topic: str, stamp: int, markers: list) -> Any:
    M = bag.msg
    frame = _camera_frames()["fisheye"]  # the detector reports poses in the fisheye optical frame
    items = []
    for tag_id, pos, q, conf in markers:
        pose = M("geometry_msgs/msg/PoseStamped")(
            header=bag.header(f"{topic}#pose", stamp, frame),
            pose=M("geometry_msgs/msg/Pose")(
                position=M("geometry_msgs/msg/Point")(x=float(pos[0]), y=float(pos[1]), z=float(pos[2])),
                orientation=M("geometry_msgs/msg/Quaternion")(
                    x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                ),
            ),
        )
        items.append(
            M("ar_track_alvar_msgs/msg/AlvarMarker")(
                header=bag.header(f"{topic}#marker", stamp, frame), id=int(tag_id), confidence=int(conf), pose=pose
            )
        )
    return M("ar_track_alvar_msgs/msg/AlvarMarkers")(header=bag.header(topic, stamp, frame), markers=items)


@lru_cache(maxsize=1)
def _profile_spherical() -> dict[str, Any]:
    from huron_data.readers import load_profile

    _profile_topics()  # checks the profile
    cam = load_profile("huron").cameras["spherical"].params()
    if cam.get("model") != "dual_fisheye" or not cam.get("lenses"):
        raise ProfileError(
            "profile huron must declare the spherical camera as model dual_fisheye with its lenses "
            "(the synthetic world renders that camera); restore schemas/profiles/huron.yaml"
        )
    return cam


def spherical_geometry(sensors: SensorConfig | None = None) -> CameraModel:
    """The pixel <-> ray model of the synthetic spherical camera at its image size: the huron profile's
    dual fisheye (lenses, mask, robot-body occlusion), or an :class:`Equirectangular` panorama."""
    from huron_data.cameras.models import Equirectangular, model_from_params

    s = sensors or SensorConfig()
    if s.spherical_model == "equirectangular":
        return Equirectangular(s.spherical_width, s.spherical_height)
    return model_from_params(_profile_spherical(), s.spherical_width, s.spherical_height)


def spherical_camera(world: World, sensors: SensorConfig | None = None) -> PanoramaRenderer | DualFisheyeCamera:
    """The renderer of the synthetic spherical camera (its ``render`` gives the image of the bag)."""
    s = sensors or SensorConfig()
    if s.spherical_model == "equirectangular":
        return PanoramaRenderer(world, s.spherical_width, s.spherical_height)
    return DualFisheyeCamera(world, spherical_geometry(s), s.spherical_pano_width, s.spherical_pano_height)


def camera_models(sensors: SensorConfig | None = None) -> dict[str, dict[str, Any]]:
    """The camera and LiDAR models of the synthetic robot, as ``truth.json`` records them.

    The spherical camera's entry is a camera declaration (:func:`huron_data.cameras.model_from_params`
    builds it): for ``dual_fisheye`` the huron profile's lenses and occlusions at the rendered size, the
    same declaration ``huron-data convert`` applies to the recordings.
    """
    s = sensors or SensorConfig()
    frames = _camera_frames()
    mount = float(_profile_extrinsics()["T_base_link_theta_link"][2, 3])
    spherical: dict[str, Any]
    if s.spherical_model == "equirectangular":
        spherical = {
            "model": "equirectangular",
            "width": s.spherical_width,
            "height": s.spherical_height,
            "frame_id": frames["spherical"],
            "mount_height_m": mount,
            "bearing": f"phi = (W/2 - u) * 2*pi/W, CCW from +x of {frames['spherical']}, "
            "u the integer column index (pixel centre)",
            "elevation": "el = (H/2 - v) * pi/H, v the integer row index (pixel centre)",
        }
    else:
        prof = _profile_spherical()
        spherical = {
            "model": "dual_fisheye",
            "width": s.spherical_width,
            "height": s.spherical_height,
            "frame_id": frames["spherical"],
            "mount_height_m": mount,
            "lenses": [dict(x) for x in prof["lenses"]],
            "occlusions": [dict(x) for x in prof.get("occlusions") or []],
            "pixels": "continuous, pixel i spans [i, i + 1) (centre i + 0.5); rays in REP-103 axes of "
            f"{frames['spherical']}; front lens along +x (left half), back lens along -x (right half), image up +z",
            "rendered_from": {
                "panorama": [s.spherical_pano_width, s.spherical_pano_height],
                "interpolation": "bilinear",
                "outside_lenses": [0, 0, 0],
                "occlusion_bgr": [list(c) for c in BODY_BGR],
            },
        }
    return {
        "spherical": spherical,
        "fisheye": {
            "model": "equidistant",
            "width": s.fisheye_width,
            "height": s.fisheye_height,
            "f": s.fisheye_f,
            "cx": s.fisheye_cx,
            "cy": s.fisheye_cy,
            "fov_deg": s.fisheye_fov_deg,
            "frame_id": frames["fisheye"],
            "projection": "r = f * theta, r = |(x - cx, y - cy)| in px with integer pixel centres; "
            "theta from the optical z axis; (x - cx, y - cy) parallel to (X, Y) of the ray",
        },
        "laser": {
            "beams": s.scan_beams,
            "angle_min": -np.pi,
            "angle_increment": 2 * np.pi / s.scan_beams,
            "range_min": s.scan_range_min,
            "range_max": s.scan_range_max,
            "noise_sigma": s.scan_noise_sigma,
            "dropout": "NaN",
            "dropout_probability": s.scan_dropout,
            "beyond_range": "inf",
        },
    }


def tags_truth(world: World) -> dict[str, Any]:
    """The tags as ``truth.json`` records them (``tags``): family, its ``cv2.aruco`` dictionary, ids,
    sizes, the pattern's cells, the quiet zone and the corner convention (poses: ``tags.parquet``)."""
    family = world.tag_family
    tag = world.tags[0] if world.tags else None
    return {
        "family": family,
        "dictionary": f"cv2.aruco.{FAMILIES[family]}",
        "ids": [t.tag_id for t in world.tags],
        "size_m": sorted({float(t.size) for t in world.tags}),
        "size": "edge of the black square (the family's border cells included, the quiet zone not)",
        "cells": int(tag.pattern().shape[0]) if tag else 0,
        "quiet_zone_cells": TAG_QUIET_ZONE_CELLS,
        "quiet_zone_m": round(float(tag.quiet_zone), 9) if tag else 0.0,
        "corners": "top-left, top-right, bottom-right, bottom-left of the black square seen from the front "
        "(the order cv2.aruco reports): tag frame (-s/2, s/2, 0), (s/2, s/2, 0), (s/2, -s/2, 0), (-s/2, -s/2, 0)",
        "rendering": "anti-aliased: every panorama pixel the printed tag touches gets the area fraction of each cell "
        "and of the quiet zone; black 0.03, white 0.98, quiet zone 0.97 times the lighting gain",
        "ar_detections": "the published detections are simulated from the poses (visibility rules and noise), "
        "not detected in the images",
        "patterns": "../world.json",
    }


def _write_truth(
    dst: Path,
    world: World,
    sim: EpisodeSim,
    params: SynthParams,
    sensors: SensorConfig,
    seed: int,
    episode: int,
    minutes: float,
    fmt: str,
    lighting: dict[str, Any],
    t_start_ns: int,
    n_odom: int,
    ped_rows: list[tuple],
    n_markers: int,
) -> None:
    t_ns = np.array([t_start_ns + int(round(k * params.dt * 1e9)) for k in range(n_odom)], dtype=np.int64)
    robot = pa.table(
        {
            "t_ns": pa.array(t_ns, pa.int64()),
            "x": pa.array(sim.pose[:n_odom, 0], pa.float64()),
            "y": pa.array(sim.pose[:n_odom, 1], pa.float64()),
            "yaw": pa.array(sim.pose[:n_odom, 2], pa.float64()),
            "v": pa.array(sim.v[:n_odom], pa.float64()),
            "omega": pa.array(sim.omega[:n_odom], pa.float64()),
            "bumper": pa.array(sim.bumper[:n_odom].any(axis=1), pa.bool_()),
            "bumper_left": pa.array(sim.bumper[:n_odom, 0], pa.bool_()),
            "bumper_right": pa.array(sim.bumper[:n_odom, 1], pa.bool_()),
            "mode": pa.array([MODES[m] for m in sim.mode[:n_odom]], pa.string()),
        }
    )
    cols: list[Sequence[Any]] = list(zip(*ped_rows)) if ped_rows else [[] for _ in range(10)]
    peds = pa.table(
        {
            "t_ns": pa.array(cols[0], pa.int64()),
            "ped_id": pa.array(cols[1], pa.int32()),
            "x": pa.array(cols[2], pa.float64()),
            "y": pa.array(cols[3], pa.float64()),
            "vx": pa.array(cols[4], pa.float64()),
            "vy": pa.array(cols[5], pa.float64()),
            "heading": pa.array(cols[6], pa.float64()),
            "state": pa.array(cols[7], pa.string()),
            "kind": pa.array(cols[8], pa.string()),
            "height": pa.array(cols[9], pa.float64()),
        }
    )
    tags = pa.table(
        {
            "tag_id": pa.array([t.tag_id for t in world.tags], pa.int32()),
            **{k: pa.array([float(t.position[i]) for t in world.tags], pa.float64()) for i, k in enumerate("xyz")},
            **{
                k: pa.array([float(t.quat[i]) for t in world.tags], pa.float64())
                for i, k in enumerate(("qx", "qy", "qz", "qw"))
            },
            "size": pa.array([t.size for t in world.tags], pa.float64()),
            "family": pa.array([t.family for t in world.tags], pa.string()),
        }
    )
    for table, name in ((robot, "truth_robot"), (peds, "truth_pedestrians"), (tags, "truth_tags")):
        check_table(table, name, where=str(dst.name))
    pq.write_table(robot, dst / "robot.parquet")
    pq.write_table(peds, dst / "pedestrians.parquet")
    pq.write_table(tags, dst / "tags.parquet")
    x, y, yaw = sim.T_world_odom
    ext = extrinsics()
    doc = {
        **SYNTH_TRUTH.stamp(),
        "episode": episode,
        "seed": seed,
        "minutes": minutes,
        "bag_format": fmt,
        "t_start_ns": t_start_ns,
        "busy": bool(sim.busy),
        "lighting": lighting,
        "T_world_odom": {
            "x": float(x),
            "y": float(y),
            "yaw": float(yaw),
            "matrix": se2_to_se3(sim.T_world_odom).tolist(),
        },
        "odometry_drift": sim.odom_drift,
        "low_obstacles": [
            {"x": float(o[0]), "y": float(o[1]), "radius": float(o[2]), "height": params.obstacle_height}
            for o in sim.obstacles
        ],
        "pedestrians": {
            str(k): {"kind": v["kind"], "height": v["height"], "desired_speed": v["desired_speed"]}
            for k, v in sim.peds.items()
        },
        "counts": {
            "pedestrians": len(sim.peds),
            "bumps": int(np.sum(np.diff(sim.bumper[:n_odom].any(1).astype(int)) == 1)),
            "ar_detections": n_markers,
        },
        "parameters": {"sim": params.to_json(), "sensors": asdict(sensors)},
        "camera_models": camera_models(sensors),
        "tags": tags_truth(world),
        "extrinsics": {k: v.round(12).tolist() for k, v in ext.items()},
        "topics": {role: {"topic": topic, "type": msgtype} for role, (topic, msgtype) in topics().items()},
        "rates_hz": {
            "spherical": sensors.camera_fps,
            "fisheye": sensors.camera_fps,
            "ar_detections": sensors.camera_fps,
            "scan": sensors.scan_hz,
            "odometry": 1.0 / params.dt,
            "bumper": sensors.bumper_hz,
            "cmd_vel": 1.0 / (2 * params.dt),
        },
        "truth_times": {"robot": "odometry header stamps", "pedestrians": "spherical camera header stamps"},
        "world": "../world.json",
    }
    with open(dst / "truth.json", "w") as fh:
        json.dump(doc, fh, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))


def load_truth(episode_truth_dir: str | Path) -> dict[str, Any]:
    """Ground truth of one episode: ``{"robot", "pedestrians", "tags": pyarrow.Table, "truth": dict}``.

    The tables are checked against their declarations and ``truth.json`` against :data:`SYNTH_TRUTH`.
    """
    d = Path(episode_truth_dir)
    need = ["robot.parquet", "pedestrians.parquet", "tags.parquet", "truth.json"]
    missing = [n for n in need if not (d / n).is_file()]
    if missing:
        raise UsageError(
            f"{d} is not a synthetic ground-truth folder (missing {', '.join(missing)}); "
            "pass an OUT/episode_XXX.truth directory written by `huron-data synth`"
        )
    try:
        doc = json.loads((d / "truth.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetError(
            f"{d / 'truth.json'} is not valid JSON ({err}); regenerate it with `huron-data synth`"
        ) from err
    SYNTH_TRUTH.check(doc, d / "truth.json")
    out: dict[str, Any] = {"truth": doc}
    for stem, name in (("robot", "truth_robot"), ("pedestrians", "truth_pedestrians"), ("tags", "truth_tags")):
        table = pq.read_table(d / f"{stem}.parquet")
        if stem == "tags" and "family" not in table.column_names:
            raise DatasetError(
                f"{d / 'tags.parquet'} has no tag family (written before the synthetic tags were a real "
                "family's); regenerate it with `huron-data synth`"
            )
        check_table(table, name, where=str(d / f"{stem}.parquet"))
        out[stem] = table
    return out


def _plot_world(out: Path, world: World) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(11, 7))
    for a, b in world.walls:
        ax.plot([a[0], b[0]], [a[1], b[1]], color="0.2", lw=2)
    r = np.vstack([world.route, world.route[:1]])
    ax.plot(r[:, 0], r[:, 1], "--", color="tab:blue", lw=1, label="route (counter-clockwise)")
    for tag in world.tags:
        p, n = tag.position, tag.T_world_tag[:3, 2]
        ax.plot(p[0], p[1], "s", color="k", ms=6)
        ax.annotate(f"tag {tag.tag_id}", (p[0] + 0.8 * n[0], p[1] + 0.8 * n[1]), fontsize=7, ha="center")
    truth_dir = out / "episode_000.truth"
    if truth_dir.is_dir():
        t = load_truth(truth_dir)
        rb = t["robot"]
        ax.plot(rb["x"].to_numpy(), rb["y"].to_numpy(), color="tab:red", lw=1.2, label="episode 0 robot path")
        for o in t["truth"]["low_obstacles"]:
            ax.add_patch(plt.Circle((o["x"], o["y"]), o["radius"], color="tab:brown"))
        ped = t["pedestrians"]
        if ped.num_rows:
            ts = ped["t_ns"].to_numpy()
            mid = np.unique(ts)[len(np.unique(ts)) // 2]
            sel = ts == mid
            ax.plot(
                ped["x"].to_numpy()[sel],
                ped["y"].to_numpy()[sel],
                "o",
                color="tab:green",
                ms=5,
                label="pedestrians (episode 0, mid-episode snapshot)",
            )
            k = int(np.argmin(np.abs(rb["t_ns"].to_numpy() - mid)))
            ax.plot(rb["x"].to_numpy()[k], rb["y"].to_numpy()[k], "^", color="tab:red", ms=9)
    ax.set_aspect("equal")
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title("huron-data synthetic world")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, dpi=100, format="png")
    write_bytes_atomic(out / "world.png", buf.getvalue())
    plt.close(fig)
