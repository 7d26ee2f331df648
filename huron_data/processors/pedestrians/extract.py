"""One episode's pedestrians: detect, place, track, smooth (pure: returns tables, writes nothing).

Detect (camera boxes, LiDAR legs), place every detection in base_link and the
odometry frame, track in the ground plane, smooth; the ``pedestrians`` and
``detections`` tables are built with their declared schemas
(``schemas/tables/{pedestrians,detections}.yaml``, the one list of their columns).
The dataset run is :mod:`.pipeline`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import pyarrow as pa

from huron_data.cameras.models import CameraModel, DualFisheye, Equirectangular
from huron_data.errors import DatasetError, ProcessingError
from huron_data.format.meta import CameraFrames, DetectionCounts, PedestriansEpisodeResult
from huron_data.format.reader import Dataset
from huron_data.format.schema import table_spec
from huron_data.geometry import interpolate_poses, se3_to_se2, transform_points_2d, wrap_angle
from huron_data.processors.pedestrians.detectors import Detector, make_detector
from huron_data.processors.pedestrians.lidar import detect_people, scan_points
from huron_data.processors.pedestrians.options import PedestriansOptions, resolve_detector
from huron_data.processors.pedestrians.placement import CameraGeometry, gate_regions, gate_views, place_box
from huron_data.processors.pedestrians.tracker import Measurement, MultiTracker, Track, rts_smooth
from huron_data.processors.pedestrians.views import CameraBox, detect_in_views, sphere_views

POSE_TOLERANCE_NS = 500_000_000
LIDAR_SIGMA = {"legs": 0.07, "leg": 0.12, "body": 0.10}
RANGE_SIGMA = {"lidar_cluster": 0.08, "lidar_beams": 0.15}


def _columns(name: str) -> dict[str, list]:
    """Empty column lists of declared table ``name``."""
    return {n: [] for n in table_spec(name).names}


def _table(name: str, rows: Mapping[str, Sequence[Any]]) -> pa.Table:
    schema = table_spec(name).arrow_schema()
    return pa.Table.from_arrays([pa.array(rows[f.name], type=f.type) for f in schema], schema=schema)


class _Poses:
    """Robot pose in the odom frame at any time (odometry interpolated); identity without odometry."""

    def __init__(self, odo: pa.Table):
        self.t = np.asarray(odo["t_ns"].to_numpy(), dtype=np.int64)
        self.x, self.y, self.yaw = (odo[k].to_numpy() for k in ("x", "y", "yaw"))
        self.available = len(self.t) > 0

    def at(self, t_ns: Any) -> tuple[np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t_ns, dtype=np.int64))
        if not self.available:
            return np.zeros((len(t), 3)), np.ones(len(t), bool)
        x, y, yaw, ok = interpolate_poses(t, self.t, self.x, self.y, self.yaw, POSE_TOLERANCE_NS)
        # outside the odometry cover hold the nearest pose (flagged not ok)
        return np.stack([x, y, yaw], axis=1), ok


def _decode_rgb(data: bytes, where: str) -> np.ndarray:
    """JPEG/PNG bytes to RGB uint8 (cvtColor: ~5x faster than a contiguous copy of the channel-reversed view)."""
    import cv2

    bgr = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ProcessingError(f"image {where} could not be decoded; run `huron-data validate` on the dataset")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _cov_polar(bearing: float, rng: float, sigma_r: float, sigma_b: float) -> np.ndarray:
    c, s = np.cos(bearing), np.sin(bearing)
    Rm = np.array([[c, -s], [s, c]])
    return Rm @ np.diag([sigma_r**2, (max(rng, 0.3) * sigma_b) ** 2]) @ Rm.T


def episode_sources(ds: Dataset, episode: str, options: PedestriansOptions) -> dict[str, Any]:
    """Which cameras, scan and odometry this episode offers for ``options``."""
    cams = ds.cameras(episode)
    wanted = ["spherical", "fisheye"] if options.camera == "both" else [options.camera]
    use_cams = [c for c in wanted if c in cams] if options.image_detector else []
    has_scan = ds.has_table("scan", episode) and ds.table("scan", episode, columns=["t_ns"]).num_rows > 0
    has_odo = ds.has_table("odometry", episode) and ds.table("odometry", episode, columns=["t_ns"]).num_rows > 0
    return {"cameras": use_cams, "scan": bool(has_scan), "odometry": bool(has_odo)}


def detector_for(options: PedestriansOptions) -> Detector:
    """The camera detector of ``options`` (a fallback such as ``ssdlite-or-hog`` settled first)."""
    options, _ = resolve_detector(options)
    return make_detector(
        cast(str, options.image_detector),
        weights=options.weights,
        onnx=options.onnx,
        score_threshold=options.score_threshold,
        threads=options.threads,
        runtime=options.ssdlite_runtime,
        tiling=options.camera_tiling,
        precision=options.ssdlite_precision,
    )


def tracks_from(options: PedestriansOptions, detector: Detector | None, lidar: bool) -> str:
    """What produced an episode's tracks, in words: ``fused: ssdlite (onnxruntime 1.31.1) + LiDAR legs`` (the int8
    model: ``fused: ssdlite int8 (onnxruntime 1.31.1) + LiDAR legs``)."""
    parts = ([detector.description] if detector is not None else []) + (["LiDAR legs"] if lidar else [])
    return f"{options.detector}: {' + '.join(parts) or 'nothing'}"


@dataclass(frozen=True)
class ExtractedEpisode:
    """One episode's pedestrians: its two tables and the result the stage records for it."""

    pedestrians: pa.Table
    detections: pa.Table
    result: PedestriansEpisodeResult


def extract_episode(
    ds: Dataset, episode: str, options: PedestriansOptions, detector: Detector | None = None
) -> ExtractedEpisode:
    """Run detection and tracking on one episode: its ``pedestrians`` and ``detections`` tables and result."""
    src = episode_sources(ds, episode, options)
    use_lidar_det = options.uses_lidar_detections and src["scan"]
    if not src["cameras"] and not use_lidar_det:
        have = ", ".join(ds.cameras(episode)) or "no camera"
        need = "a scan" if options.detector == "lidar" else f"the {options.camera} camera or a scan"
        raise ProcessingError(
            f"episode {episode!r} has {have} and {'a' if src['scan'] else 'no'} scan: detector {options.detector!r} "
            f"needs {need}; choose another detector or camera"
        )
    if src["cameras"] and detector is None:
        detector = detector_for(options)
    camera_detector = cast(Detector, detector)  # set whenever src["cameras"] is not empty
    poses = _Poses(ds.table("odometry", episode) if src["odometry"] else ds.table("odometry", episode).slice(0, 0))

    # ------------------------------------------------------------ LiDAR
    scans_xy: list[np.ndarray] = []
    lidar_dets: list[list] = []
    scan_t = np.zeros(0, np.int64)
    det_rows = _columns("detections")
    det_track: list[Track | None] = []

    def add_det(**kw: Any) -> int:
        for name, column in det_rows.items():
            column.append(kw.get(name))
        det_track.append(None)
        return len(det_track) - 1

    if src["scan"]:
        scan = ds.table("scan", episode)
        scan_t = scan["t_ns"].to_numpy()
        T_bl = _laser_transform(ds, episode)
        pose_bl, _, _ = se3_to_se2(T_bl)
        ranges = scan["ranges"]
        amin, ainc = scan["angle_min"].to_numpy(), scan["angle_increment"].to_numpy()
        rmin, rmax = scan["range_min"].to_numpy(), scan["range_max"].to_numpy()
        flat = ranges.combine_chunks().flatten().to_numpy(zero_copy_only=False).reshape(len(scan_t), -1)
        for k in range(len(scan_t)):
            r = flat[k]
            x, y, valid = scan_points(r, amin[k], ainc[k], rmin[k], rmax[k])
            pts = transform_points_2d(pose_bl, np.stack([x[valid], y[valid]], axis=1))
            scans_xy.append(pts)
            dets = detect_people(r, amin[k], ainc[k], rmin[k], rmax[k], options.lidar) if use_lidar_det else []
            lidar_dets.append([(transform_points_2d(pose_bl, np.array([[d.x, d.y]]))[0], d) for d in dets])

    # ------------------------------------------------------------ events
    events: list[tuple[int, int, str, int]] = []  # (t_ns, order, kind, payload)
    if use_lidar_det:
        for k, t_scan in enumerate(scan_t):
            events.append((int(t_scan), 1, "scan", k))
    cam_geoms: dict[str, CameraGeometry] = {}
    frames_by_cam: dict[str, dict[str, list]] = {}
    for cam in src["cameras"]:
        cam_geoms[cam] = CameraGeometry.from_dataset(ds, episode, cam)
        fr = ds.frames(episode, cam).select(["frame_index", "t_ns", "scan_index"]).to_pydict()
        frames_by_cam[cam] = fr
        for i in range(0, len(fr["t_ns"]), options.frame_step):
            events.append((int(fr["t_ns"][i]), 0, cam, i))
    events.sort()

    tracker = MultiTracker(options.tracker)
    box_areas: dict[int, tuple[str, Any]] = {}
    gate_on = options.detector == "fused" and use_lidar_det and options.camera_gate_m > 0
    cam_frames = {"frames": 0, "detected": 0, "gated_out": 0}
    passes0 = getattr(detector, "passes", 0)
    for t, _, kind, idx in events:
        pose, _ = poses.at(t)
        pose = pose[0]
        meas = []
        refs = []
        if kind == "scan":
            for xy_b, d in lidar_dets[idx]:
                xy_o = transform_points_2d(pose, xy_b[None])[0]
                j = add_det(
                    t_ns=t,
                    sensor="scan",
                    frame_index=None,
                    scan_index=idx,
                    detector="lidar",
                    kind=d.kind,
                    score=d.score,
                    bearing=float(np.arctan2(xy_b[1], xy_b[0])),
                    range=float(np.hypot(*xy_b)),
                    range_source="lidar",
                    x_base=float(xy_b[0]),
                    y_base=float(xy_b[1]),
                    x=float(xy_o[0]),
                    y=float(xy_o[1]),
                )
                s = LIDAR_SIGMA[d.kind]
                meas.append(Measurement(xy_o, np.eye(2) * s * s, "lidar", j))
                refs.append(j)
        else:
            geom = cam_geoms[kind]
            fr = frames_by_cam[kind]
            fi = int(fr["frame_index"][idx])
            si = fr["scan_index"][idx]
            si = int(si) if si is not None and si >= 0 and src["scan"] else -1
            lid = np.array([p for p, _ in lidar_dets[si]]) if si >= 0 and lidar_dets and lidar_dets[si] else None
            beams = scans_xy[si] if si >= 0 else None
            # LiDAR gating: look only where the scan sees a person candidate the camera could detect
            gate = gate_on and si >= 0
            cam_frames["frames"] += 1
            cboxes: list[CameraBox]
            if geom.uses_views:  # dual fisheye: the detector sees perspective views, never the raw lenses
                views = gate_views(geom, lid, options.camera_gate_m) if gate else sphere_views()
                if not views:
                    cboxes = []
                    cam_frames["gated_out"] += 1
                else:
                    img = _decode_rgb(ds.image(episode, kind, idx), f"{episode}/{kind}/{idx}")
                    cboxes = detect_in_views(camera_detector, img, geom.model, views)
                    cam_frames["detected"] += 1
            else:
                regions = gate_regions(geom, lid, options.camera_gate_m) if gate else None
                if regions is not None and not regions:
                    cboxes = []
                    cam_frames["gated_out"] += 1
                else:
                    img = _decode_rgb(ds.image(episode, kind, idx), f"{episode}/{kind}/{idx}")
                    found = camera_detector.detect(img, panorama=geom.kind == "equirectangular", regions=regions)
                    cboxes = [geom.camera_box(b) for b in found]
                    cam_frames["detected"] += 1
            used = set()
            for cb in cboxes:
                b = cb.box
                xy_b, rsrc, bearing, rng, li = place_box(geom, cb, lid, beams)
                if li >= 0 and li in used:
                    xy_b, rsrc, bearing, rng, li = place_box(geom, cb, None, beams)
                if li >= 0:
                    used.add(li)
                xy_o = transform_points_2d(pose, xy_b[None])[0] if xy_b is not None else None
                j = add_det(
                    t_ns=t,
                    sensor=kind,
                    frame_index=fi,
                    scan_index=si if si >= 0 else None,
                    detector=camera_detector.name,
                    kind="person",
                    box_u0=b.u0,
                    box_v0=b.v0,
                    box_u1=b.u1,
                    box_v1=b.v1,
                    score=b.score,
                    bearing=float(wrap_angle(bearing)),
                    range=rng,
                    range_source=rsrc,
                    x_base=None if xy_b is None else float(xy_b[0]),
                    y_base=None if xy_b is None else float(xy_b[1]),
                    x=None if xy_o is None else float(xy_o[0]),
                    y=None if xy_o is None else float(xy_o[1]),
                )
                box_areas[j] = (kind, b)
                if xy_o is None or rng is None:  # not placed (above the horizon, no LiDAR)
                    continue
                sr = RANGE_SIGMA.get(rsrc, 0.1 + 0.12 * rng)
                R = _cov_polar(bearing + pose[2], rng, sr, 0.03)
                meas.append(Measurement(xy_o, R, "fused" if rsrc.startswith("lidar") else "camera", j, camera=True))
                refs.append(j)
        assigned = tracker.step(t, meas)
        for mj, tr in assigned.items():
            det_track[meas[mj].ref] = tr
    tracks = tracker.finish()

    # ------------------------------------------------------------ post-processing
    camera_on = bool(src["cameras"])
    kept, suppressed = [], 0
    for tr in tracks:
        if len(tr.history) < 2:
            continue
        xs, _ = rts_smooth(tr.history)
        extent = float(np.hypot(*(xs[:, :2].max(0) - xs[:, :2].min(0))))
        if camera_on and use_lidar_det and tr.camera_hits == 0 and extent < options.static_extent_m:
            suppressed += 1  # a static leg-like object the camera never saw as a person (table legs, posts)
            tr.track_id = -1
            continue
        kept.append((tr, xs))

    ped = _columns("pedestrians")
    for tr, xs in kept:
        t_arr = np.array([h[0] for h in tr.history], dtype=np.int64)
        rp, _ = poses.at(t_arr)
        for k, h in enumerate(tr.history):
            srcname, ref = h[6], h[7]
            box = box_areas.get(ref) if ref >= 0 else None
            rel = xs[k, :2] - rp[k, :2]
            ped["track_id"].append(tr.track_id)
            ped["t_ns"].append(int(h[0]))
            ped["x"].append(float(xs[k, 0]))
            ped["y"].append(float(xs[k, 1]))
            ped["vx"].append(float(xs[k, 2]))
            ped["vy"].append(float(xs[k, 3]))
            ped["source"].append(srcname)
            ped["frame_index"].append(det_rows["frame_index"][ref] if box is not None else None)
            for c, attr in (("box_u0", "u0"), ("box_v0", "v0"), ("box_u1", "u1"), ("box_v1", "v1")):
                ped[c].append(float(getattr(box[1], attr)) if box is not None else None)
            ped["distance"].append(float(np.hypot(*rel)))
            ped["bearing"].append(float(wrap_angle(np.arctan2(rel[1], rel[0]) - rp[k, 2])))
    det_rows["track_id"] = [None if tr is None or tr.track_id < 0 else int(tr.track_id) for tr in det_track]
    ped_table = _table("pedestrians", ped)
    det_table = _table("detections", det_rows)
    sources = list(src["cameras"]) + (["scan"] if src["scan"] else []) + (["odometry"] if src["odometry"] else [])
    result = replace(
        episode_metrics(ped_table, kept, cam_geoms, options),
        sources=tuple(sources),
        detector=str(options.detector),
        image_detector=camera_detector.name if src["cameras"] else None,
        tracks_from=tracks_from(options, camera_detector if src["cameras"] else None, use_lidar_det),
        lidar_detector=bool(use_lidar_det),
        frame="odom" if src["odometry"] else "base_link (no odometry: positions are relative to the robot)",
        detections=DetectionCounts(
            camera=int(sum(1 for s in det_rows["sensor"] if s != "scan")),
            lidar=int(sum(1 for s in det_rows["sensor"] if s == "scan")),
        ),
        suppressed_static_tracks=suppressed,
        camera_frames=CameraFrames(**cam_frames, passes=getattr(detector, "passes", 0) - passes0),
    )
    return ExtractedEpisode(ped_table, det_table, result)


def center_offset(model: CameraModel, u: float, v: float) -> float:
    """Table IV's horizontal offset (px) of a box centre from the image centre: for a dual-fisheye image
    from the centre of the lens that holds it, for a panorama from its forward column (wrapped)."""
    w = model.width
    if isinstance(model, DualFisheye):
        idx, _ = model.lens_of(u, v)
        lens = model.lenses[int(idx)] if int(idx) >= 0 else min(model.lenses, key=lambda ln: abs(ln.cx * w - u))
        return float(u - lens.cx * w)
    if isinstance(model, Equirectangular):
        return float((u - w / 2.0 + w / 2.0) % w - w / 2.0)
    return float(u - w / 2.0)


def _laser_transform(ds: Dataset, episode: str) -> np.ndarray:
    for frame in ("laser", "base_laser", "laser_link", "base_scan"):
        try:
            return ds.transform(episode, "base_link", frame)
        except DatasetError:
            continue
    return np.eye(4)


def episode_metrics(
    ped: pa.Table,
    kept: list[tuple[Track, np.ndarray]],
    cam_geoms: Mapping[str, CameraGeometry],
    options: PedestriansOptions,
) -> PedestriansEpisodeResult:
    """Table IV metrics and the interaction count of one episode (sums and counts, so episodes pool exactly): the
    result's measured fields, the rest at their defaults."""
    d = ped.to_pydict()
    t = np.asarray(d["t_ns"], dtype=np.int64)
    dist = np.asarray(d["distance"], dtype=float)
    tid = np.asarray(d["track_id"], dtype=np.int64)
    # (i) distance: per tracked instant, the nearest pedestrian
    nearest: dict[int, float] = {}
    for ti, di in zip(t, dist):
        if ti not in nearest or di < nearest[ti]:
            nearest[ti] = di
    # (ii), (iii): per camera frame, the box of the nearest pedestrian with a box
    box_best: dict = {}
    for k in range(len(t)):
        if d["box_u0"][k] is None:
            continue
        key = d["frame_index"][k], t[k]
        if key not in box_best or dist[k] < dist[box_best[key]]:
            box_best[key] = k
    areas, offsets = [], []
    sph = cam_geoms.get("spherical") or next(iter(cam_geoms.values()), None)
    for k in box_best.values():
        u0, v0, u1, v1 = d["box_u0"][k], d["box_v0"][k], d["box_u1"][k], d["box_v1"][k]
        areas.append((u1 - u0) * (v1 - v0))
        if sph is not None:
            offsets.append(abs(center_offset(sph.model, 0.5 * (u0 + u1), 0.5 * (v0 + v1))))
    # interactions: a track within interaction_distance_m of the robot while moving for >= interaction_min_s
    interactions = 0
    for tr, xs in kept:
        m = tid == tr.track_id
        tt, dd = t[m], dist[m]
        speed = np.hypot(xs[:, 2], xs[:, 3])
        close = (dd <= options.interaction_distance_m) & (speed >= options.moving_speed_mps)
        best, run_start = 0.0, None
        for k in range(len(tt)):
            if close[k]:
                run_start = tt[k] if run_start is None else run_start
                best = max(best, (tt[k] - run_start) * 1e-9)
            else:
                run_start = None
        interactions += int(best >= options.interaction_min_s)
    durations = [(tr.history[-1][0] - tr.history[0][0]) * 1e-9 for tr, _ in kept]
    return PedestriansEpisodeResult(
        tracks=len(kept),
        track_seconds=float(sum(durations)),
        rows=int(ped.num_rows),
        interactions=interactions,
        distance_sum=float(sum(nearest.values())),
        distance_n=len(nearest),
        area_sum=float(sum(areas)),
        area_n=len(areas),
        offset_sum=float(sum(offsets)),
        offset_n=len(offsets),
        mean_distance_m=float(np.mean(list(nearest.values()))) if nearest else None,
        box_area_px2=float(np.mean(areas)) if areas else None,
        center_offset_px=float(np.mean(offsets)) if offsets else None,
    )
