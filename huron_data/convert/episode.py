"""Convert one recording into one episode directory.

An :class:`EpisodeTask` is self-contained (source paths, options, profile
reference): it can run in this process, a worker process, or on another machine.
The episode is written under the dataset's staging directory and moved into
place only when every file is complete; the caller then records it in the
manifest.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data import __version__
from huron_data.format.extrinsics import TransformTree
from huron_data.errors import ConvertError, HuronError, SchemaError
from huron_data.format.io import durability, fsync_dir, remove_tree, replace_dir, write_json_atomic, write_parquet_atomic
from huron_data.format.images import CHECKSUM_NAME, ImageFileWriter, file_checksum, file_hasher
from huron_data.format.layout import (
    CAMERA_ROLES,
    EPISODE_META,
    EPISODES_DIR,
    IMAGES_DIR,
    STAGING_DIR,
    STREAM_TABLES,
)
from huron_data.format.schema import check_table, parquet_problems
from huron_data.format.tables import TableWriter
from huron_data.geometry import interpolate_poses, quat_to_yaw, se3_from_pose, velocities_from_poses, matrix_to_quat

BASE_FRAME = "base_link"


@dataclass
class ConvertOptions:
    """Conversion options; part of an episode's identity (a change re-converts)."""

    image_sizes: dict[str, tuple[int, int]] = field(default_factory=dict)  # camera -> (W, H) training copies
    jpeg_quality: int = 90
    pose_tolerance_ns: int = 500_000_000  # no pose interpolation across odometry gaps longer than this
    scan_tolerance_ns: int = 150_000_000  # nearest scan must be this close to a frame
    recover: bool = False
    fsync: bool = True  # durable against power loss; atomic against crashes either way
    source_sha256: bool = True  # provenance digest of the sources (identity uses xxh3-128 regardless)

    def to_json(self) -> dict:
        d = asdict(self)
        d.pop("fsync")  # how durably / how documented, not what: not part of an episode's identity
        d.pop("source_sha256")
        d["image_sizes"] = {k: list(v) for k, v in sorted(self.image_sizes.items())}
        return d


@dataclass
class EpisodeTask:
    episode_id: str
    sources: list[str]
    dataset_root: str
    profile: str = "huron"
    topic_overrides: dict[str, str] = field(default_factory=dict)
    labels: dict[str, str] = field(default_factory=dict)
    options: ConvertOptions = field(default_factory=ConvertOptions)
    source_digests: list[dict] = field(default_factory=list)

    def key(self) -> str:
        """Identity of the work: source bytes, options, profile, overrides, format."""
        h = hashlib.sha256()
        payload = {
            "sources": [d[CHECKSUM_NAME] for d in self.source_digests],
            "options": self.options.to_json(),
            "profile": _profile_digest(self.profile),
            "overrides": dict(sorted(self.topic_overrides.items())),
            "labels": dict(sorted(self.labels.items())),
            "format_version": 1,
        }
        h.update(json.dumps(payload, sort_keys=True).encode())
        return h.hexdigest()


def _profile_digest(profile: str) -> str:
    from huron_data.resources import profile_path

    return hashlib.sha256(profile_path(profile).read_bytes()).hexdigest()


def file_digest(path: Path, sha256: bool = True) -> dict:
    """Size, mtime, xxh3-128 and (by default) sha256 of a source file, or of every file of a ROS 2 bag directory.

    xxh3-128 identifies the bytes for resuming (it costs nothing next to reading);
    sha256 is the provenance digest people publish and compare.
    """
    path = Path(path)
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    fast = file_hasher()
    slow = hashlib.sha256() if sha256 else None
    size = 0
    for p in files:
        with open(p, "rb") as f:
            while chunk := f.read(8 * 1024 * 1024):
                fast.update(chunk)
                if slow is not None:
                    slow.update(chunk)
                size += len(chunk)
    out = {"path": str(path.resolve()), "name": path.name, "size": size, "mtime_ns": path.stat().st_mtime_ns, CHECKSUM_NAME: fast.hexdigest()}
    if slow is not None:
        out["sha256"] = slow.hexdigest()
    return out


def inventory(directory: Path, known: dict[str, str] | None = None) -> dict[str, dict]:
    """Size and checksum (xxh3-128) of every file below ``directory`` (relative paths), for ``validate``.

    ``known`` gives checksums already computed while writing (the image files).
    """
    known = known or {}
    out = {}
    for p in sorted(q for q in Path(directory).rglob("*") if q.is_file() and q.name != EPISODE_META):
        rel = p.relative_to(directory).as_posix()
        digest = known.get(rel) or file_checksum(p)
        out[rel] = {"size": p.stat().st_size, CHECKSUM_NAME: digest}
    return out





# --------------------------------------------------------------------------- messages


def _stamp_ns(header) -> int:
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))


def _parse_ros1_compressed_image(raw) -> tuple[int, str, str, int, int]:
    """(stamp_ns, frame_id, format, payload offset, payload length) of a ROS 1 CompressedImage."""
    mv = memoryview(raw)
    _seq, sec, nsec, n_fid = struct.unpack_from("<IIII", mv, 0)
    pos = 16
    frame_id = bytes(mv[pos : pos + n_fid]).decode(errors="replace")
    pos += n_fid
    (n_fmt,) = struct.unpack_from("<I", mv, pos)
    pos += 4
    fmt = bytes(mv[pos : pos + n_fmt]).decode(errors="replace")
    pos += n_fmt
    (n_data,) = struct.unpack_from("<I", mv, pos)
    pos += 4
    if pos + n_data != len(mv):
        raise ConvertError(f"malformed CompressedImage: payload of {n_data} bytes does not fit a {len(mv)}-byte message")
    return sec * 1_000_000_000 + nsec, frame_id, fmt, pos, n_data


def _image_format(fmt: str) -> str:
    f = fmt.lower()
    if "png" in f:
        return "png"
    return "jpeg"


def _raw_image_to_bgr(msg) -> np.ndarray:
    enc = msg.encoding.lower()
    h, w = int(msg.height), int(msg.width)
    data = np.asarray(msg.data, dtype=np.uint8)
    if enc in ("rgb8", "bgr8"):
        img = data.reshape(h, int(msg.step))[:, : w * 3].reshape(h, w, 3)
        return img[:, :, ::-1] if enc == "rgb8" else img
    if enc in ("mono8", "8uc1"):
        return data.reshape(h, int(msg.step))[:, :w]
    if enc in ("rgba8", "bgra8"):
        img = data.reshape(h, int(msg.step))[:, : w * 4].reshape(h, w, 4)[:, :, :3]
        return img[:, :, ::-1] if enc == "rgba8" else img
    raise ConvertError(f"image encoding {msg.encoding!r} is not supported; record CompressedImage or rgb8/bgr8/mono8 Image")


def jpeg_size(data) -> tuple[int, int] | None:
    """(width, height) from a JPEG's frame header, without decoding it (None if not found)."""
    mv = memoryview(data)
    n = len(mv)
    if n < 4 or mv[0] != 0xFF or mv[1] != 0xD8:
        return None
    i = 2
    while i + 9 < n:
        if mv[i] != 0xFF:
            return None
        marker = mv[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
            i += 2
            continue
        length = (mv[i + 2] << 8) | mv[i + 3]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            h = (mv[i + 5] << 8) | mv[i + 6]
            w = (mv[i + 7] << 8) | mv[i + 8]
            return w, h
        i += 2 + length
    return None


_REDUCED = ((8, cv2.IMREAD_REDUCED_COLOR_8), (4, cv2.IMREAD_REDUCED_COLOR_4), (2, cv2.IMREAD_REDUCED_COLOR_2))


def _small_copy(payload, size: tuple[int, int], quality: int) -> bytes:
    """Decode at reduced resolution where JPEG allows, area-resize, re-encode JPEG."""
    buf = np.frombuffer(payload, dtype=np.uint8)
    w, h = size
    flag = cv2.IMREAD_COLOR
    dims = jpeg_size(payload)
    if dims is not None:
        for factor, reduced in _REDUCED:
            if dims[0] >= w * factor and dims[1] >= h * factor:
                flag = reduced
                break
    img = cv2.imdecode(buf, flag)
    if img is None:
        raise ConvertError("an image could not be decoded for its training-size copy")
    small = img if img.shape[1] == w and img.shape[0] == h else cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    ok, out = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ConvertError("JPEG encoding of a training-size copy failed")
    return out.tobytes()


class _SmallCopies:
    """Makes training-size copies on a small thread pool (OpenCV releases the GIL) and
    adds them to their file in frame order."""

    def __init__(self, writer: ImageFileWriter, size: tuple[int, int], quality: int, pool: ThreadPoolExecutor):
        self.writer, self.size, self.quality, self.pool = writer, size, quality, pool
        self.pending: deque = deque()

    def add(self, t_ns: int, stamp_ns: int, payload) -> None:
        self.pending.append((t_ns, stamp_ns, self.pool.submit(_small_copy, payload, self.size, self.quality)))
        while len(self.pending) > 16:
            self._drain_one()

    def _drain_one(self) -> None:
        t_ns, stamp_ns, fut = self.pending.popleft()
        self.writer.add(t_ns, stamp_ns, "jpeg", fut.result())

    def finish(self) -> None:
        while self.pending:
            self._drain_one()


class _StreamState:
    """Per-topic bookkeeping: duplicates dropped, stamps out of order."""

    def __init__(self):
        self.last_t = None
        self.last_raw_hash = None
        self.last_stamp = None
        self.duplicates = 0
        self.stamp_regressions = 0


# --------------------------------------------------------------------------- the task


def run_episode_task(task: EpisodeTask, progress: Callable[[float], None] | None = None) -> dict:
    """Convert one recording; returns the manifest entry of the complete episode.

    Raises :class:`HuronError` subclasses for bad input; the staging directory is
    removed on any failure.
    """
    with durability(task.options.fsync):
        return _run_episode_task(task, progress)


def _run_episode_task(task: EpisodeTask, progress: Callable[[float], None] | None) -> dict:
    from huron_data.readers import load_profile, open_recording, resolve_roles

    root = Path(task.dataset_root)
    staging = root / STAGING_DIR / f"{task.episode_id}.{os.getpid()}.{time.time_ns()}"
    final = root / EPISODES_DIR / task.episode_id
    started = time.perf_counter()
    hashing = None
    if not task.source_digests:
        # hash the sources on the other core while converting (hashlib releases the GIL)
        pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="source-digest")
        hashing = pool.submit(lambda: [file_digest(Path(s), task.options.source_sha256) for s in task.sources])
        pool.shutdown(wait=False)
    try:
        staging.mkdir(parents=True)
        (staging / IMAGES_DIR).mkdir()
        profile = load_profile(task.profile)
        with open_recording([Path(s) for s in task.sources], recover=task.options.recover) as rec:
            bindings = resolve_roles(rec, profile, task.topic_overrides or None)
            meta = _convert_into(staging, task, rec, profile, bindings, progress)
        if hashing is not None:
            task.source_digests = hashing.result()
        meta["sources"] = task.source_digests
        meta["task_key"] = task.key()
        meta["files"] = inventory(staging, meta.pop("_digests"))
        meta["seconds"] = round(time.perf_counter() - started, 3)
        write_json_atomic(staging / EPISODE_META, meta)
        fsync_dir(staging)
        final.parent.mkdir(parents=True, exist_ok=True)
        replace_dir(staging, final, root / STAGING_DIR / f"{task.episode_id}.old.{time.time_ns()}")
        fsync_dir(final.parent)
        return meta
    except HuronError:
        remove_tree(staging)
        raise
    except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError, struct.error) as err:
        remove_tree(staging)
        raise ConvertError(f"{', '.join(task.sources)}: conversion failed: {type(err).__name__}: {err}") from err
    except BaseException:
        remove_tree(staging)
        raise


def _convert_into(staging: Path, task: EpisodeTask, rec, profile, bindings, progress) -> dict:
    opts = task.options
    topic_role = {b.topic: role for role, b in bindings.items()}
    cameras = [r for r in CAMERA_ROLES if r in bindings]
    writers: dict[str, TableWriter] = {}
    for name in STREAM_TABLES:
        role = {"odometry": "odometry", "scan": "scan", "bumper": "bumper", "ar_detections": "ar_tags", "cmd_vel": "cmd_vel"}[name]
        if role in bindings:
            writers[name] = TableWriter(staging / f"{name}.parquet", name)
    cam_models = profile.cameras or {}
    image_writers: dict[str, ImageFileWriter] = {}
    small_writers: dict[str, ImageFileWriter] = {}
    frame_rows: dict[str, dict[str, list]] = {c: {"t_ns": [], "stamp_ns": [], "format": []} for c in cameras}
    for cam in cameras:
        frame_id = (cam_models.get(cam) or {}).get("frame_id", cam)
        image_writers[cam] = ImageFileWriter(staging / IMAGES_DIR / f"{cam}.mcap", bindings[cam].topic, frame_id)
        if cam in opts.image_sizes:
            w, h = opts.image_sizes[cam]
            small_writers[cam] = ImageFileWriter(
                staging / IMAGES_DIR / f"{cam}_{w}x{h}.mcap", f"{bindings[cam].topic}/{w}x{h}", frame_id
            )
    pool = ThreadPoolExecutor(max_workers=2, thread_name_prefix="small-copies") if small_writers else None
    small_copies = {cam: _SmallCopies(w, opts.image_sizes[cam], opts.jpeg_quality, pool) for cam, w in small_writers.items()}
    tf_static_edges: list[dict] = []
    ar_raw: list[tuple] = []
    states: dict[str, _StreamState] = {}
    nonfinite_odom = 0
    span = max(1, rec.end_ns - rec.start_ns)
    last_progress = 0.0
    count = 0
    try:
        for msg in rec.iter_messages(list(topic_role)):
            role = topic_role[msg.topic]
            st = states.setdefault(msg.topic, _StreamState())
            raw_hash = hash(bytes(msg.rawdata)) if role not in CAMERA_ROLES else len(msg.rawdata)
            if st.last_t == msg.t_ns and st.last_raw_hash == raw_hash:
                st.duplicates += 1
                continue
            st.last_t, st.last_raw_hash = msg.t_ns, raw_hash
            count += 1
            if progress is not None and count % 256 == 0:
                frac = (msg.t_ns - rec.start_ns) / span
                if frac - last_progress > 0.01:
                    progress(frac)
                    last_progress = frac
            if role in CAMERA_ROLES:
                stamp, fmt = _write_image(msg, rec, image_writers[role], small_copies.get(role), opts)
                rows = frame_rows[role]
                rows["t_ns"].append(msg.t_ns)
                rows["stamp_ns"].append(stamp)
                rows["format"].append(fmt)
                _note_stamp(st, stamp)
                continue
            decoded = rec.deserialize(msg)
            if role == "odometry":
                stamp = _stamp_ns(decoded.header)
                p, q = decoded.pose.pose.position, decoded.pose.pose.orientation
                tw = decoded.twist.twist
                if not all(np.isfinite(v) for v in (p.x, p.y, q.x, q.y, q.z, q.w)):
                    nonfinite_odom += 1
                    continue
                writers["odometry"].append(
                    {
                        "t_ns": msg.t_ns, "stamp_ns": stamp, "x": p.x, "y": p.y, "z": p.z,
                        "yaw": float(quat_to_yaw(q.x, q.y, q.z, q.w)),
                        "twist_vx": tw.linear.x, "twist_vy": tw.linear.y, "twist_wz": tw.angular.z,
                    }
                )
            elif role == "scan":
                stamp = _stamp_ns(decoded.header)
                writers["scan"].append(
                    {
                        "t_ns": msg.t_ns, "stamp_ns": stamp, "angle_min": decoded.angle_min,
                        "angle_increment": decoded.angle_increment, "time_increment": decoded.time_increment,
                        "range_min": decoded.range_min, "range_max": decoded.range_max,
                        "ranges": np.asarray(decoded.ranges, dtype=np.float32),
                    }
                )
            elif role == "bumper":
                stamp = _stamp_ns(decoded.header)
                d = decoded
                writers["bumper"].append(
                    {
                        "t_ns": msg.t_ns, "stamp_ns": stamp, "left": bool(d.is_left_pressed), "right": bool(d.is_right_pressed),
                        "light_left": bool(d.is_light_left), "light_front_left": bool(d.is_light_front_left),
                        "light_center_left": bool(d.is_light_center_left), "light_center_right": bool(d.is_light_center_right),
                        "light_front_right": bool(d.is_light_front_right), "light_right": bool(d.is_light_right),
                        "signal_left": int(d.light_signal_left), "signal_front_left": int(d.light_signal_front_left),
                        "signal_center_left": int(d.light_signal_center_left), "signal_center_right": int(d.light_signal_center_right),
                        "signal_front_right": int(d.light_signal_front_right), "signal_right": int(d.light_signal_right),
                    }
                )
            elif role == "ar_tags":
                stamp = _stamp_ns(decoded.header)
                for m in decoded.markers:
                    frame = m.pose.header.frame_id or m.header.frame_id or decoded.header.frame_id
                    m_stamp = _stamp_ns(m.pose.header) or _stamp_ns(m.header) or stamp
                    pp, pq_ = m.pose.pose.position, m.pose.pose.orientation
                    ar_raw.append((msg.t_ns, m_stamp, frame, int(m.id), int(m.confidence), pp.x, pp.y, pp.z, pq_.x, pq_.y, pq_.z, pq_.w))
            elif role == "cmd_vel":
                if hasattr(decoded, "twist"):
                    stamp, tw = _stamp_ns(decoded.header), decoded.twist
                else:
                    stamp, tw = None, decoded
                writers["cmd_vel"].append(
                    {"t_ns": msg.t_ns, "stamp_ns": stamp, "linear_x": tw.linear.x, "linear_y": tw.linear.y, "angular_z": tw.angular.z}
                )
            elif role == "tf_static":
                for tr in decoded.transforms:
                    t, r = tr.transform.translation, tr.transform.rotation
                    tf_static_edges.append(
                        {"parent": tr.header.frame_id, "child": tr.child_frame_id, "xyz": [t.x, t.y, t.z], "quat": [r.x, r.y, r.z, r.w]}
                    )
            if role in ("odometry", "scan", "bumper", "ar_tags"):
                _note_stamp(st, stamp)
        for copies in small_copies.values():
            copies.finish()
        if pool is not None:
            pool.shutdown(wait=True)
        image_locations = {cam: w.close() for cam, w in image_writers.items()}
        small_locations = {cam: w.close() for cam, w in small_writers.items()}
        digests = {
            w.path.relative_to(staging).as_posix(): w.checksum for w in [*image_writers.values(), *small_writers.values()]
        }
    except BaseException:
        for w in list(image_writers.values()) + list(small_writers.values()):
            w.abort()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        for w in writers.values():
            w.abort()
        raise

    # extrinsics: /tf_static wins, the profile fills in
    profile_edges = list(profile.extrinsics or [])
    if tf_static_edges:
        extr_source = "tf_static"
        have = {(e["parent"].lstrip("/"), e["child"].lstrip("/")) for e in tf_static_edges}
        edges = tf_static_edges + [e for e in profile_edges if (e["parent"], e["child"]) not in have]
    else:
        extr_source = "profile"
        edges = profile_edges
    tree = TransformTree(edges)
    ar_cfg = profile.ar_tags or {}
    if "ar_detections" in writers:
        _write_ar(writers["ar_detections"], ar_raw, tree, ar_cfg.get("frame_id"))

    counts = {name: w.close() for name, w in writers.items()}
    # Empty role tables are still written so every episode has the same files.
    for name in writers:
        problems = parquet_problems(staging / f"{name}.parquet", name, where=task.episode_id)
        if problems:
            raise SchemaError("; ".join(problems))
    # only the columns the frames table needs: a scan table can be hundreds of MB
    needed = {"odometry": None, "scan": ["t_ns"], "bumper": ["t_ns", "left", "right"]}
    tables = {
        name: pq.read_table(staging / f"{name}.parquet", columns=cols)
        for name, cols in needed.items()
        if name in writers and counts[name]
    }

    frames = _build_frames(staging, cameras, frame_rows, image_locations, small_locations, opts, tables)
    check_table(frames, "frames", where=task.episode_id)
    write_parquet_atomic(staging / "frames.parquet", frames, compression="zstd")

    odo = tables.get("odometry")
    distance = 0.0
    if odo is not None and odo.num_rows > 1:
        x, y = odo["x"].to_numpy(), odo["y"].to_numpy()
        distance = float(np.sum(np.hypot(np.diff(x), np.diff(y))))
    warnings = list(rec.warnings)
    for topic, st in states.items():
        if st.duplicates:
            warnings.append(f"{topic}: dropped {st.duplicates} duplicate messages (same log time and content)")
        if st.stamp_regressions:
            warnings.append(f"{topic}: {st.stamp_regressions} header stamps go backwards (kept; alignment uses log time)")
    if nonfinite_odom:
        warnings.append(f"odometry: dropped {nonfinite_odom} messages with NaN/inf pose")
    n_frames = {cam: len(frame_rows[cam]["t_ns"]) for cam in cameras}
    return {
        "episode_id": task.episode_id,
        "status": "complete",
        "tool_version": __version__,
        "kind": rec.kind,
        "start_ns": int(rec.start_ns),
        "end_ns": int(rec.end_ns),
        "duration_s": (rec.end_ns - rec.start_ns) / 1e9,
        "distance_m": distance,
        "roles": {role: {"topic": b.topic, "msgtype": b.msgtype, "how": b.how} for role, b in bindings.items()},
        "counts": {
            "odometry": counts.get("odometry", 0), "scan": counts.get("scan", 0), "bumper": counts.get("bumper", 0),
            "ar_markers": counts.get("ar_detections", 0), "cmd_vel": counts.get("cmd_vel", 0),
            **{f"frames_{cam}": n for cam, n in n_frames.items()},
        },
        "cameras": {
            cam: {
                **(cam_models.get(cam) or {}),
                "topic": bindings[cam].topic,
                "file": f"{IMAGES_DIR}/{cam}.mcap",
                "small_size": list(opts.image_sizes[cam]) if cam in opts.image_sizes else None,
            }
            for cam in cameras
        },
        "tables": sorted(["frames", *writers]),
        "extrinsics": {"source": extr_source, "base_frame": BASE_FRAME, "edges": tree.edges},
        "labels": dict(task.labels),
        "options": opts.to_json(),
        "warnings": warnings,
        "_digests": digests,
    }


def _note_stamp(st: _StreamState, stamp) -> None:
    if stamp is None:
        return
    if st.last_stamp is not None and stamp < st.last_stamp:
        st.stamp_regressions += 1
    st.last_stamp = stamp


def _write_image(msg, rec, writer: ImageFileWriter, small: "_SmallCopies | None", opts: ConvertOptions):
    """Copy one camera message into the image files; returns (stamp_ns, format)."""
    if msg.msgtype.endswith("CompressedImage") and msg.encoding == "ros1":
        stamp, _fid, fmt, off, n = _parse_ros1_compressed_image(msg.rawdata)
        raw = msg.rawdata if isinstance(msg.rawdata, bytes) else bytes(msg.rawdata)  # the writer keeps it until written
        writer.add_raw_ros1(msg.t_ns, stamp, raw, off, n)
        payload = memoryview(raw)[off : off + n] if small is not None else None
        fmt = _image_format(fmt)
    else:
        decoded = rec.deserialize(msg)
        stamp = _stamp_ns(decoded.header)
        if msg.msgtype.endswith("CompressedImage"):
            payload = np.asarray(decoded.data, dtype=np.uint8).tobytes()
            fmt = _image_format(decoded.format)
        else:
            ok, enc = cv2.imencode(".jpg", _raw_image_to_bgr(decoded), [cv2.IMWRITE_JPEG_QUALITY, opts.jpeg_quality])
            if not ok:
                raise ConvertError(f"{msg.topic}: JPEG encoding of a raw image failed")
            payload, fmt = enc.tobytes(), "jpeg"
        writer.add(msg.t_ns, stamp, fmt, payload)
    if small is not None:
        small.add(msg.t_ns, stamp, payload)
    return stamp, fmt


def _write_ar(writer: TableWriter, rows: list[tuple], tree: TransformTree, default_frame: str | None) -> None:
    for t_ns, stamp, frame, tag_id, conf, x, y, z, qx, qy, qz, qw in rows:
        frame = (frame or default_frame or "").lstrip("/")
        t_base_sensor = tree.lookup(BASE_FRAME, frame) if frame else None
        row = {
            "t_ns": t_ns, "stamp_ns": stamp, "frame_id": frame, "tag_id": tag_id, "confidence": conf,
            "sx": x, "sy": y, "sz": z, "sqx": qx, "sqy": qy, "sqz": qz, "sqw": qw,
        }
        if t_base_sensor is not None:
            t_base_tag = t_base_sensor @ se3_from_pose([x, y, z], [qx, qy, qz, qw])
            q = matrix_to_quat(t_base_tag[:3, :3])
            row.update(bx=t_base_tag[0, 3], by=t_base_tag[1, 3], bz=t_base_tag[2, 3], bqx=q[0], bqy=q[1], bqz=q[2], bqw=q[3])
        writer.append(row)


def _build_frames(staging, cameras, frame_rows, image_locations, small_locations, opts, tables) -> pa.Table:
    from huron_data.format.schema import table_spec

    schema = table_spec("frames").arrow_schema()
    odo = tables.get("odometry")
    scan = tables.get("scan")
    bump = tables.get("bumper")
    if odo is not None:
        ot = odo["t_ns"].to_numpy()
        ox, oy, oyaw = odo["x"].to_numpy(), odo["y"].to_numpy(), odo["yaw"].to_numpy()
        ov, ow = velocities_from_poses(ot, ox, oy, oyaw)
    st = scan["t_ns"].to_numpy() if scan is not None else None
    if bump is not None:
        bt = bump["t_ns"].to_numpy()
        bl, br = bump["left"].to_numpy(zero_copy_only=False), bump["right"].to_numpy(zero_copy_only=False)
    parts = []
    for cam in cameras:
        rows = frame_rows[cam]
        t = np.asarray(rows["t_ns"], dtype=np.int64)
        n = len(t)
        cols: dict[str, object] = {
            "camera": pa.array([cam] * n, pa.string()),
            "frame_index": pa.array(np.arange(n, dtype=np.int32)),
            "t_ns": pa.array(t),
            "stamp_ns": pa.array(np.asarray(rows["stamp_ns"], dtype=np.int64)),
        }
        if odo is not None and n:
            x, y, yaw, valid = interpolate_poses(t, ot, ox, oy, oyaw, tolerance_ns=opts.pose_tolerance_ns)
            v = np.interp(t, ot, ov)
            w = np.interp(t, ot, ow)
            mask = ~valid
            for name, arr in (("x", x), ("y", y), ("yaw", yaw), ("v", v), ("omega", w)):
                cols[name] = pa.array(arr, pa.float64(), mask=mask)
        else:
            for name in ("x", "y", "yaw", "v", "omega"):
                cols[name] = pa.nulls(n, pa.float64())
        if st is not None and len(st) and n:
            hi = np.clip(np.searchsorted(st, t), 0, len(st) - 1)
            lo = np.clip(hi - 1, 0, len(st) - 1)
            nearest = np.where(np.abs(st[hi] - t) <= np.abs(st[lo] - t), hi, lo)
            dt = st[nearest] - t
            ok = np.abs(dt) <= opts.scan_tolerance_ns
            cols["scan_index"] = pa.array(np.where(ok, nearest, -1).astype(np.int32))
            cols["scan_dt_ns"] = pa.array(dt.astype(np.int64), mask=~ok)
        else:
            cols["scan_index"] = pa.array(np.full(n, -1, dtype=np.int32))
            cols["scan_dt_ns"] = pa.nulls(n, pa.int64())
        if bump is not None and len(bt) and n:
            idx = np.searchsorted(bt, t, side="right") - 1
            before = idx < 0
            idx = np.clip(idx, 0, len(bt) - 1)
            cols["bumper_left"] = pa.array(bl[idx].astype(bool), mask=before)
            cols["bumper_right"] = pa.array(br[idx].astype(bool), mask=before)
        else:
            cols["bumper_left"] = pa.nulls(n, pa.bool_())
            cols["bumper_right"] = pa.nulls(n, pa.bool_())
        locs = image_locations[cam]
        cols["image_file"] = pa.array([f"{IMAGES_DIR}/{cam}.mcap"] * n, pa.string())
        cols["image_offset"] = pa.array([o for o, _ in locs], pa.int64())
        cols["image_length"] = pa.array([ln for _, ln in locs], pa.int64())
        cols["image_format"] = pa.array(rows["format"], pa.string())
        if cam in small_locations:
            w, h = opts.image_sizes[cam]
            sl = small_locations[cam]
            cols["small_file"] = pa.array([f"{IMAGES_DIR}/{cam}_{w}x{h}.mcap"] * n, pa.string())
            cols["small_offset"] = pa.array([o for o, _ in sl], pa.int64())
            cols["small_length"] = pa.array([ln for _, ln in sl], pa.int64())
        else:
            cols["small_file"] = pa.nulls(n, pa.string())
            cols["small_offset"] = pa.nulls(n, pa.int64())
            cols["small_length"] = pa.nulls(n, pa.int64())
        parts.append(pa.table([cols[f.name] for f in schema], schema=schema))
    if not parts:
        return schema.empty_table()
    return pa.concat_tables(parts)
