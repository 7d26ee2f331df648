"""Export to the training layout of visualnav-transformer (GNM, ViNT, NoMaD).

Their ``ViNT_Dataset`` reads, unmodified, the tree this module writes::

    OUT/
      huron_export.json             marker + provenance: format, options, source, counts, status
      README.md                     how it was made, how to point the training code at it
      data_config.yaml              the entry for vint_train/data/data_config.yaml (metric_waypoint_spacing)
      datasets.yaml                 the entry for config/{gnm,vint,nomad}.yaml -> datasets:
      samples.parquet               one row per exported image: segment, index, episode, frame, t_ns, pose
      <episode>_<k>/                one forward-moving trajectory segment (their "trajectory")
        0.jpg ... (T-1).jpg         the chosen camera at the export size, JPEG
        traj_data.pkl               {"position": float64 [T, 2], "yaw": float64 [T]} in the odometry frame
      splits/<name>/train/traj_names.txt   segment folder names, one a line (split by episode)
      splits/<name>/test/traj_names.txt

Samples are taken by time at ``rate`` Hz: a grid of target times from the
first frame, each filled by the nearest camera frame within ``tolerance``
(half a period by default). Position and yaw are that frame's odometry pose
from the frames table. A segment ends where a target has no frame, the frame
has no pose, the robot moves slower than ``stop_speed`` over the sample
interval, or the displacement projected on the heading is negative (their
loader assumes forward motion); segments shorter than ``min_length`` are
dropped. Every segment folder is written under ``.staging/`` and renamed into
place; file data is flushed once (``os.sync``) before the splits and the marker's
``complete`` status, which are written last.
"""

from __future__ import annotations

import io
import json
import multiprocessing
import os
import pickle
import shlex
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from huron_data import __version__
from huron_data.errors import DatasetError, HuronError, ProcessingError, UsageError
from huron_data.format.io import fsync_dir, remove_tree, replace_dir, write_json_atomic, write_parquet_atomic

EXPORT_FORMAT = "huron-data-export"
EXPORT_VERSION = 1
MARKER = "huron_export.json"
STAGING = ".staging"
SPLITS_DIR = "splits"
TRAJ_DATA = "traj_data.pkl"

# their process_data_utils IMAGE_SIZE (160, 120), 4:3 like the fisheye; the spherical
# camera keeps its 2:1 aspect at the paper's policy size (their loader centre-crops to 4:3)
DEFAULT_IMAGE_SIZES = {"fisheye": (160, 120), "spherical": (256, 128)}
# 15 samples give one training sample in every released config: ViNT/GNM need
# context 5 + horizon 5 + end_slack 3 + 1, NoMaD context 3 + horizon 8 + end_slack 3 + 1
DEFAULT_MIN_LENGTH = 15
JPEG_QUALITY = 95
PICKLE_PROTOCOL = 4  # their environment is Python 3.8


@dataclass
class SegmentInfo:
    name: str
    episode_id: str
    length: int
    distance_m: float
    start_ns: int
    end_ns: int
    split: str = ""


@dataclass
class EpisodeCounts:
    """What sampling and cutting did to one episode (numbers of target times / steps)."""

    frames: int = 0            # camera frames in the episode
    targets: int = 0           # sample times on the rate grid
    no_frame: int = 0          # targets with no frame within the tolerance
    no_pose: int = 0           # targets whose frame has no odometry pose
    stops: int = 0             # steps slower than stop_speed
    backward: int = 0          # steps with negative displacement along the heading
    segments: int = 0          # segments kept
    short_segments: int = 0    # segments dropped as shorter than min_length
    samples: int = 0           # samples exported (images)


@dataclass
class ExportReport:
    out: Path
    name: str
    camera: str
    rate_hz: float
    image_size: tuple[int, int]
    segments: list[SegmentInfo]
    per_episode: dict[str, EpisodeCounts]
    spacing_m: float
    train: list[str]
    test: list[str]
    skipped_episodes: dict[str, str] = field(default_factory=dict)
    copied_images: int = 0
    seconds: float = 0.0
    warnings: list[str] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return sum(s.length for s in self.segments)

    @property
    def n_segments(self) -> int:
        return len(self.segments)


@dataclass
class _Plan:
    """The samples of one segment, ready for a worker."""

    name: str
    episode_id: str
    frame_index: np.ndarray  # int64 [T], rows of the camera's frames (frame_index column)
    t_ns: np.ndarray         # int64 [T]
    position: np.ndarray     # float64 [T, 2]
    yaw: np.ndarray          # float64 [T]
    use_small: bool


# --------------------------------------------------------------------------- sampling (pure)


def sample_by_time(t_ns: np.ndarray, rate_hz: float, tolerance_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Target times every ``1/rate`` s from the first frame, and the nearest frame of each.

    ``t_ns`` must be sorted. Returns (targets int64 [K], frame row int64 [K], -1 where no
    frame lies within ``tolerance_ns``). A frame fills at most one target: when two
    targets pick the same frame the later one gets -1.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    if len(t) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    period = int(round(1e9 / rate_hz))
    targets = t[0] + np.arange((t[-1] - t[0]) // period + 1, dtype=np.int64) * period
    hi = np.clip(np.searchsorted(t, targets), 0, len(t) - 1)
    lo = np.clip(hi - 1, 0, len(t) - 1)
    nearest = np.where(np.abs(t[hi] - targets) < np.abs(t[lo] - targets), hi, lo)
    rows = np.where(np.abs(t[nearest] - targets) <= tolerance_ns, nearest, -1).astype(np.int64)
    dup = np.zeros(len(rows), dtype=bool)
    dup[1:] = (rows[1:] == rows[:-1]) & (rows[1:] >= 0)
    rows[dup] = -1
    return targets, rows


def motion_steps(t_ns, x, y, yaw, stop_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Per step k-1 -> k (length K-1): (stopped, backward).

    ``stopped``: distance / time below ``stop_speed``; ``backward``: displacement
    projected on the heading at k-1 below zero.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    x, y, yaw = (np.asarray(a, dtype=float) for a in (x, y, yaw))
    dx, dy = np.diff(x), np.diff(y)
    dt = np.diff(t) * 1e-9
    with np.errstate(invalid="ignore", divide="ignore"):
        speed = np.hypot(dx, dy) / dt
    stopped = ~(speed >= stop_speed)
    forward = np.cos(yaw[:-1]) * dx + np.sin(yaw[:-1]) * dy
    backward = forward < 0
    return stopped, backward


def plan_episode(frames: pa.Table, rate_hz: float, tolerance_ns: int, stop_speed: float, min_length: int):
    """Segments of one camera's frames table: ([(row indices into the sorted frames), ...], counts, sorted arrays)."""
    counts = EpisodeCounts(frames=frames.num_rows)
    t_all = frames["t_ns"].to_numpy()
    order = np.argsort(t_all, kind="stable")
    t = t_all[order]
    fidx = frames["frame_index"].to_numpy().astype(np.int64)[order]
    x = frames["x"].to_numpy(zero_copy_only=False)[order].astype(float)
    y = frames["y"].to_numpy(zero_copy_only=False)[order].astype(float)
    yaw = frames["yaw"].to_numpy(zero_copy_only=False)[order].astype(float)
    has_pose = np.isfinite(x) & np.isfinite(y) & np.isfinite(yaw)
    targets, rows = sample_by_time(t, rate_hz, tolerance_ns)
    counts.targets = len(targets)
    have_frame = rows >= 0
    counts.no_frame = int((~have_frame).sum())
    ok = have_frame.copy()
    ok[have_frame] = has_pose[rows[have_frame]]
    counts.no_pose = int((have_frame & ~ok).sum())

    # step k-1 -> k joins two samples of one segment when both exist and the robot moved forward
    r = np.where(ok, rows, 0)
    stopped, backward = motion_steps(t[r], x[r], y[r], yaw[r], stop_speed)
    both = ok[:-1] & ok[1:]
    counts.stops = int((both & stopped).sum())
    counts.backward = int((both & backward & ~stopped).sum())
    joined = both & ~stopped & ~backward
    segments: list[np.ndarray] = []
    start = None
    for k in range(len(rows)):
        if not ok[k]:
            start = None
            continue
        if start is None or not joined[k - 1]:
            segments.append([k])
            start = k
        else:
            segments[-1].append(k)
    kept = []
    for seg in segments:
        if len(seg) >= min_length:
            kept.append(rows[np.asarray(seg)])
        else:
            counts.short_segments += 1
    counts.segments = len(kept)
    counts.samples = int(sum(len(s) for s in kept))
    return kept, counts, (t, fidx, x, y, yaw)


# --------------------------------------------------------------------------- writing (workers)

_DATASETS: dict[str, object] = {}


def _dataset(root: str):
    from huron_data.format.reader import Dataset

    ds = _DATASETS.get(root)
    if ds is None:
        ds = Dataset(root)
        _DATASETS[root] = ds
    return ds


class _PortablePickler(pickle.Pickler):
    """Pickles ndarrays as ``numpy.array(list, dtype)``.

    NumPy 2 pickles name ``numpy._core``, which the NumPy 1.x of the training
    environment (Python 3.8) cannot import; ``numpy.array`` exists in every version.
    """

    def reducer_override(self, obj):
        if isinstance(obj, np.ndarray):
            return np.array, (obj.tolist(), obj.dtype.str)
        return NotImplemented


def traj_data_bytes(position: np.ndarray, yaw: np.ndarray) -> bytes:
    buf = io.BytesIO()
    data = {"position": np.ascontiguousarray(position, dtype=np.float64), "yaw": np.ascontiguousarray(yaw, dtype=np.float64)}
    _PortablePickler(buf, protocol=PICKLE_PROTOCOL).dump(data)
    return buf.getvalue()


def export_image(data: bytes, size: tuple[int, int], quality: int = JPEG_QUALITY, where: str = "") -> tuple[bytes, bool]:
    """JPEG bytes of one frame at ``size`` (W, H): the input bytes when already a JPEG of that size, else
    decoded at full size, area-resized and encoded at ``quality``. Returns (bytes, copied)."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ProcessingError(f"image {where} could not be decoded; run `huron-data validate` on the dataset")
    w, h = size
    if img.shape[1] == w and img.shape[0] == h and data[:2] == b"\xff\xd8":
        return bytes(data), True
    small = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    ok, enc = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ProcessingError(f"image {where}: JPEG encoding failed")
    return enc.tobytes(), False


def _write_file(path: Path, data: bytes, durable: bool = True) -> None:
    with open(path, "wb") as f:
        f.write(data)
        if durable:
            f.flush()
            os.fsync(f.fileno())


def _write_segment(task: dict) -> dict:
    """Write one segment folder under staging, then rename it into ``out``. Runs in a worker."""
    out = Path(task["out"])
    name = task["name"]
    staging = out / STAGING / f"{name}.{os.getpid()}.{time.time_ns()}"
    final = out / name
    ds = _dataset(task["dataset"])
    size = "small" if task["use_small"] else "full"
    copied = 0
    nbytes = 0
    try:
        staging.mkdir(parents=True)
        for i, frame in enumerate(task["frame_index"]):
            where = f"{task['episode_id']}/{task['camera']}/{frame}"
            src = ds.image(task["episode_id"], task["camera"], int(frame), size=size)
            if task["use_small"]:
                data, was_copied = bytes(src), True
            else:
                data, was_copied = export_image(src, task["image_size"], task["quality"], where=where)
            copied += was_copied
            nbytes += len(data)
            _write_file(staging / f"{i}.jpg", data, durable=False)
        _write_file(staging / TRAJ_DATA, traj_data_bytes(task["position"], task["yaw"]), durable=False)
        replace_dir(staging, final, out / STAGING / f"{name}.old.{os.getpid()}.{time.time_ns()}")
    except HuronError:
        remove_tree(staging)
        raise
    except OSError as err:
        remove_tree(staging)
        raise ProcessingError(f"export of segment {name} (episode {task['episode_id']!r}) to {out} failed: {err}") from err
    except BaseException:
        remove_tree(staging)
        raise
    return {"name": name, "frames": len(task["frame_index"]), "copied": copied, "bytes": nbytes}


# --------------------------------------------------------------------------- output directory


def _check_output(out: Path) -> dict | None:
    """Refuse an output that is a file, or a non-empty directory that is not an export of ours."""
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory; choose a new or empty directory")
    if not out.is_dir():
        return None
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return None
    marker = out / MARKER
    if marker.is_file():
        try:
            previous = json.loads(marker.read_text())
        except (OSError, ValueError) as err:
            raise UsageError(f"output {out}: {MARKER} is unreadable ({err}); remove {out} or choose another directory") from err
        if isinstance(previous, dict) and previous.get("format") == EXPORT_FORMAT:
            if previous.get("export_format") != "gnm":
                raise UsageError(
                    f"output {out} holds a {previous.get('export_format')!r} export, not gnm; choose another directory"
                )
            return previous
    shown = ", ".join(entries[:5]) + (" ..." if len(entries) > 5 else "")
    raise UsageError(
        f"output {out} is not empty and not a huron-data export (no {MARKER}; holds {shown}); "
        "choose a new or empty directory"
    )


def _write_text_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    _write_file(tmp, text.encode())
    os.replace(tmp, path)


def _write_splits(out: Path, name: str, train: list[str], test: list[str]) -> None:
    """Replace ``splits/<name>`` as a whole: a fresh folder (no stale caches of their loader), then a rename."""
    splits = out / SPLITS_DIR
    splits.mkdir(parents=True, exist_ok=True)
    tmp = splits / f".{name}.{os.getpid()}.{time.time_ns()}"
    for side, names in (("train", train), ("test", test)):
        (tmp / side).mkdir(parents=True)
        _write_file(tmp / side / "traj_names.txt", "".join(f"{n}\n" for n in names).encode())
        fsync_dir(tmp / side)
    final = splits / name
    if final.exists():
        trash = out / STAGING / f"splits.{name}.old.{time.time_ns()}"
        trash.parent.mkdir(parents=True, exist_ok=True)
        os.replace(final, trash)
        os.replace(tmp, final)
        remove_tree(trash)
    else:
        os.replace(tmp, final)
    fsync_dir(splits)


# --------------------------------------------------------------------------- the export


def _parse_size(image_size) -> tuple[int, int] | None:
    if image_size is None:
        return None
    if isinstance(image_size, str):
        w, sep, h = image_size.lower().partition("x")
        if not sep or not w.isdigit() or not h.isdigit():
            raise UsageError(f"image size must be WxH, e.g. 160x120, not {image_size!r}")
        image_size = (int(w), int(h))
    w, h = (int(v) for v in image_size)
    if w < 1 or h < 1:
        raise UsageError(f"image size must be positive, not {w}x{h}")
    return w, h


def split_episodes(episodes: list[str], split: float, seed: int) -> tuple[list[str], list[str]]:
    """Seeded shuffle of the (sorted) episodes, the first ``round(split * n)`` for training.

    With two or more episodes and 0 < split < 1 both sides get at least one episode.
    """
    eps = sorted(episodes)
    order = [eps[i] for i in np.random.default_rng(seed).permutation(len(eps))]
    n = len(order)
    n_train = int(round(split * n))
    if n >= 2 and 0.0 < split < 1.0:
        n_train = min(max(n_train, 1), n - 1)
    return order[:n_train], order[n_train:]


def equivalent_command(dataset_root, out, *, camera, rate, image_size, split, seed, workers, min_length, stop_speed,
                       tolerance_s, name) -> str:
    parts = ["huron-data", "export", str(dataset_root), "--format", "gnm", "-o", str(out), "--camera", camera,
             "--rate", f"{rate:g}", "--image-size", f"{image_size[0]}x{image_size[1]}", "--split", f"{split:g}",
             "--seed", str(seed), "--workers", str(workers), "--min-length", str(min_length),
             "--stop-speed", f"{stop_speed:g}", "--name", name]
    if tolerance_s is not None:
        parts += ["--tolerance", f"{tolerance_s:g}"]
    return " ".join(shlex.quote(p) for p in parts)


def export_gnm(
    dataset_root,
    out,
    camera: str = "fisheye",
    rate: float = 4.0,
    image_size=None,
    split: float = 0.8,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    *,
    min_length: int = DEFAULT_MIN_LENGTH,
    stop_speed: float = 0.05,
    tolerance_s: float | None = None,
    name: str = "sacson",
    quality: int = JPEG_QUALITY,
) -> ExportReport:
    """Export ``dataset_root`` to the visualnav-transformer layout at ``out``; see the module docstring.

    ``image_size`` is (W, H) or "WxH" (default 160x120 for the fisheye, 256x128 for the
    spherical camera); ``name`` is the dataset key in their configs (``sacson`` is already
    in them); ``tolerance_s`` defaults to half a sample period.
    """
    from huron_data.format.reader import Dataset

    started = time.perf_counter()
    if not rate > 0:
        raise UsageError(f"rate must be positive (Hz), not {rate}")
    if not 0.0 <= split <= 1.0:
        raise UsageError(f"split must lie in [0, 1] (the training share of episodes), not {split}")
    if min_length < 1:
        raise UsageError(f"min_length must be at least 1 sample, not {min_length}")
    if not stop_speed >= 0:
        raise UsageError(f"stop_speed must be >= 0 m/s, not {stop_speed}")
    if workers < 1:
        raise UsageError(f"workers must be at least 1, not {workers}")
    if not name or "/" in name or name.startswith("."):
        raise UsageError(f"name {name!r} must be a plain dataset name such as sacson")
    size = _parse_size(image_size) or DEFAULT_IMAGE_SIZES.get(camera, (160, 120))
    period_ns = int(round(1e9 / rate))
    tolerance_ns = period_ns // 2 if tolerance_s is None else int(round(tolerance_s * 1e9))
    if tolerance_ns < 0:
        raise UsageError(f"tolerance must be >= 0 s, not {tolerance_s}")

    root = Path(dataset_root)
    out = Path(out)
    ds = Dataset(root)
    if not ds.episode_ids:
        raise UsageError(f"dataset {root} has no complete episode; run `huron-data convert` first")
    cams = ds.cameras()
    if camera not in cams:
        raise UsageError(
            f"dataset {root} has no camera {camera!r}; it has: {', '.join(cams) or 'none'}; choose one with --camera"
        )
    if out.resolve() == root.resolve() or root.resolve() in out.resolve().parents:
        raise UsageError(f"output {out} lies inside the dataset {root}; choose a directory outside it")

    # plan everything before touching the output: errors come before any write
    plans: list[_Plan] = []
    per_episode: dict[str, EpisodeCounts] = {}
    skipped: dict[str, str] = {}
    warnings: list[str] = []
    for eid in ds.episode_ids:
        meta_cams = ds.episode_meta(eid).get("cameras", {})
        if camera not in meta_cams:
            skipped[eid] = f"no camera {camera!r} (it has: {', '.join(meta_cams) or 'none'})"
            continue
        frames = ds.frames(eid, camera)
        kept, counts, (t, fidx, x, y, yaw) = plan_episode(frames, rate, tolerance_ns, stop_speed, min_length)
        per_episode[eid] = counts
        small_size = meta_cams[camera].get("small_size")
        use_small = small_size is not None and tuple(small_size) == tuple(size)
        if use_small and frames.num_rows and frames["small_file"].null_count:
            use_small = False
        for k, rows in enumerate(kept):
            plans.append(
                _Plan(
                    name=f"{eid}_{k}", episode_id=eid, frame_index=fidx[rows], t_ns=t[rows],
                    position=np.stack([x[rows], y[rows]], axis=1), yaw=yaw[rows], use_small=use_small,
                )
            )
        if counts.frames and not counts.segments:
            warnings.append(
                f"episode {eid!r}: no segment of >= {min_length} forward-moving samples "
                f"({counts.no_pose} targets without pose, {counts.stops} stops, {counts.backward} backward steps)"
            )
    if not plans:
        raise ProcessingError(
            f"dataset {root}: no trajectory segment of at least {min_length} samples at {rate:g} Hz with camera {camera!r}; "
            "lower --min-length or --stop-speed, or check that the episodes have odometry"
        )

    steps = np.concatenate([np.hypot(*np.diff(p.position, axis=0).T) for p in plans if len(p.position) > 1] or [np.zeros(0)])
    spacing = float(steps.mean()) if len(steps) else 0.0
    seg_eps = sorted({p.episode_id for p in plans})
    train_eps, test_eps = split_episodes(seg_eps, split, seed)
    side = {e: "train" for e in train_eps} | {e: "test" for e in test_eps}
    if not test_eps and split < 1.0:
        warnings.append(
            f"only {len(seg_eps)} episode(s) with segments: the test split is empty; remove the `test:` key from the training config"
        )
    if not train_eps:
        warnings.append("the train split is empty (split 0); the export is for evaluation only")

    previous = _check_output(out)
    out.mkdir(parents=True, exist_ok=True)
    remove_tree(out / STAGING)
    command = equivalent_command(root, out, camera=camera, rate=rate, image_size=size, split=split, seed=seed,
                                 workers=workers, min_length=min_length, stop_speed=stop_speed,
                                 tolerance_s=tolerance_s, name=name)
    options = {"camera": camera, "rate_hz": rate, "image_size": list(size), "split": split, "seed": seed,
               "min_length": min_length, "stop_speed": stop_speed, "tolerance_s": tolerance_ns / 1e9, "name": name,
               "jpeg_quality": quality}
    marker = {
        "format": EXPORT_FORMAT, "version": EXPORT_VERSION, "export_format": "gnm", "status": "incomplete",
        "tool": {"name": "huron-data", "version": __version__}, "created_ns": time.time_ns(),
        "source": {"dataset": str(root.resolve()), "episodes": ds.episode_ids}, "options": options, "command": command,
        "segments": sorted(set(previous.get("segments", [])) if previous else set()),
    }
    write_json_atomic(out / MARKER, marker)

    tasks = [
        {"dataset": str(root), "out": str(out), "name": p.name, "episode_id": p.episode_id, "camera": camera,
         "frame_index": p.frame_index.tolist(), "position": p.position, "yaw": p.yaw, "use_small": p.use_small,
         "image_size": size, "quality": quality}
        for p in plans
    ]
    results = _run(tasks, workers, progress)
    copied = sum(r["copied"] for r in results)

    new_names = {p.name for p in plans}
    for child in out.iterdir():
        if child.is_dir() and child.name not in new_names and (child / TRAJ_DATA).is_file():
            remove_tree(child)

    segments = [
        SegmentInfo(
            name=p.name, episode_id=p.episode_id, length=len(p.frame_index),
            distance_m=float(np.hypot(*np.diff(p.position, axis=0).T).sum()) if len(p.position) > 1 else 0.0,
            start_ns=int(p.t_ns[0]), end_ns=int(p.t_ns[-1]), split=side[p.episode_id],
        )
        for p in plans
    ]
    train = [s.name for s in segments if s.split == "train"]
    test = [s.name for s in segments if s.split == "test"]
    report = ExportReport(
        out=out, name=name, camera=camera, rate_hz=rate, image_size=size, segments=segments, per_episode=per_episode,
        spacing_m=spacing, train=train, test=test, skipped_episodes=skipped, copied_images=copied, warnings=warnings,
    )
    _write_samples(out, plans)
    _write_text_atomic(out / "data_config.yaml", _data_config_text(name, spacing, size))
    _write_text_atomic(out / "datasets.yaml", _datasets_text(name, out))
    report.seconds = time.perf_counter() - started
    _write_text_atomic(out / "README.md", _readme_text(report, root, command, ds))
    # segment files are not fsynced one by one (3-4 ms each); one flush makes them durable
    # before the marker says complete, so a crash before this point leaves an "incomplete" export
    os.sync()
    _write_splits(out, name, train, test)
    marker.update(
        status="complete", finished_ns=time.time_ns(), segments=sorted(new_names),
        splits={"train": train, "test": test, "train_episodes": train_eps, "test_episodes": test_eps},
        counts={"segments": len(segments), "frames": report.frames, "episodes": len(seg_eps),
                "spacing_m": spacing, "copied_images": copied,
                "per_episode": {e: asdict(c) for e, c in per_episode.items()}},
        skipped_episodes=skipped, warnings=warnings,
    )
    write_json_atomic(out / MARKER, marker)
    remove_tree(out / STAGING)
    report.seconds = time.perf_counter() - started
    return report


def _run(tasks: list[dict], workers: int, progress: bool) -> list[dict]:
    from tqdm import tqdm

    results = []
    bar = tqdm(total=sum(len(t["frame_index"]) for t in tasks), unit="frame", desc="export gnm", disable=not progress)
    try:
        if workers <= 1 or len(tasks) <= 1:
            for task in tasks:
                results.append(_write_segment(task))
                bar.update(results[-1]["frames"])
            return results
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            queue = list(reversed(tasks))
            pending = set()
            while queue or pending:
                while queue and len(pending) < 2 * workers:
                    pending.add(pool.submit(_write_segment, queue.pop()))
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    results.append(fut.result())
                    bar.update(results[-1]["frames"])
        return results
    finally:
        bar.close()


def _write_samples(out: Path, plans: list[_Plan]) -> None:
    """Provenance: which dataset frame each exported image is."""
    names, idx, eps, fr, ts, xs, ys, yaws = [], [], [], [], [], [], [], []
    for p in plans:
        n = len(p.frame_index)
        names += [p.name] * n
        idx.append(np.arange(n, dtype=np.int32))
        eps += [p.episode_id] * n
        fr.append(p.frame_index.astype(np.int32))
        ts.append(p.t_ns)
        xs.append(p.position[:, 0])
        ys.append(p.position[:, 1])
        yaws.append(p.yaw)
    table = pa.table(
        {
            "segment": pa.array(names, pa.string()), "index": pa.array(np.concatenate(idx)),
            "episode_id": pa.array(eps, pa.string()), "frame_index": pa.array(np.concatenate(fr)),
            "t_ns": pa.array(np.concatenate(ts)), "x": pa.array(np.concatenate(xs)), "y": pa.array(np.concatenate(ys)),
            "yaw": pa.array(np.concatenate(yaws)),
        }
    )
    write_parquet_atomic(out / "samples.parquet", table, compression="zstd")


def _data_config_text(name: str, spacing: float, size: tuple[int, int]) -> str:
    return (
        "# Entry for visualnav-transformer train/vint_train/data/data_config.yaml (add or replace the key).\n"
        "# metric_waypoint_spacing: mean distance [m] between consecutive samples over all exported segments.\n"
        "# camera_metrics (visualisation only) is left out: the fisheye is not an OpenCV pinhole camera.\n"
        f"{name}:\n"
        f"  metric_waypoint_spacing: {spacing:.4f}\n"
    )


def _datasets_text(name: str, out: Path) -> str:
    o = out.resolve()
    return (
        "# Entry for the `datasets:` section of visualnav-transformer train/config/{gnm,vint,nomad}.yaml.\n"
        f"{name}:\n"
        f"  data_folder: {o}\n"
        f"  train: {o / SPLITS_DIR / name / 'train'}/\n"
        f"  test: {o / SPLITS_DIR / name / 'test'}/\n"
        "  end_slack: 3\n"
        "  goals_per_obs: 1\n"
        "  negative_mining: True\n"
    )


def _readme_text(report: ExportReport, root: Path, command: str, ds) -> str:
    o = report.out.resolve()
    w, h = report.image_size
    n_train_eps = len({s.episode_id for s in report.segments if s.split == "train"})
    n_test_eps = len({s.episode_id for s in report.segments if s.split == "test"})
    lines = [
        f"# {report.name}: visualnav-transformer (GNM / ViNT / NoMaD) export",
        "",
        f"Made by huron-data {__version__} from the dataset `{root.resolve()}` ({len(ds.episode_ids)} episodes) with",
        "",
        "```",
        command,
        "```",
        "",
        f"- camera `{report.camera}`, {w}x{h} JPEG; sampled by time at {report.rate_hz:g} Hz from the frames table",
        f"- {report.n_segments} trajectory segments, {report.frames} images, "
        f"metric_waypoint_spacing {report.spacing_m:.4f} m (measured)",
        f"- split by episode: train {len(report.train)} segments from {n_train_eps} episodes, "
        f"test {len(report.test)} segments from {n_test_eps} episodes",
        "- segments end where the robot stops, reverses, or a sample has no frame or pose; "
        "`samples.parquet` maps every image to its dataset frame",
        "",
        "## Train on it",
        "",
        f"1. Add `data_config.yaml` (here) to `train/vint_train/data/data_config.yaml` (key `{report.name}`).",
        "2. In `train/config/gnm.yaml`, `vint.yaml` or `nomad.yaml`, set under `datasets:` (see `datasets.yaml`):",
        "",
        "```yaml",
        f"  {report.name}:",
        f"    data_folder: {o}",
        f"    train: {o / SPLITS_DIR / report.name / 'train'}/",
        f"    test: {o / SPLITS_DIR / report.name / 'test'}/",
        "    end_slack: 3",
        "    goals_per_obs: 1",
        "    negative_mining: True",
        "```",
        "",
        "3. `cd train && python train.py -c config/vint.yaml` (their loader centre-crops to 4:3 and resizes to",
        "   the config's `image_size`; it writes its index and LMDB cache into the split folders).",
        "",
    ]
    if report.warnings or report.skipped_episodes:
        lines += ["## Warnings", ""]
        lines += [f"- {w}" for w in report.warnings]
        lines += [f"- episode {e!r} skipped: {r}" for e, r in report.skipped_episodes.items()]
        lines.append("")
    return "\n".join(lines)


def read_traj_data(path) -> dict:
    """Load one ``traj_data.pkl`` as their loader does (plain ``pickle.load``)."""
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError) as err:
        raise DatasetError(f"{path} is missing or not a pickle; re-run the export") from err


__all__ = ["export_gnm", "ExportReport", "SegmentInfo", "EpisodeCounts", "sample_by_time", "motion_steps",
           "plan_episode", "split_episodes", "export_image", "traj_data_bytes", "read_traj_data", "MARKER"]
