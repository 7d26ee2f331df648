"""``view -o`` writes whole columns (``send_columns``); what it writes must be what one ``rr.log`` per row writes.

The reference here logs every row of every stream on its own, straight from the layout in
:mod:`huron_data.viewers.rerun` (the static part is the viewer's own, logged once either way). Both recordings are
read back with Rerun's reader (``rerun.chunk.RrdReader``) and compared per entity path and component: the same
entities, the same ``t_ns`` values and the same component values, whatever the chunks they came in.

Run as a script to compare two recordings (e.g. one written before a change and one after)::

    python -m tests.viewers.test_rerun_columns BEFORE.rrd AFTER.rrd
"""

from __future__ import annotations

import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from huron_data.format.reader import Dataset
from huron_data.geometry import quat_to_matrix
from huron_data.viewers import rerun_columns as view
from huron_data.viewers.rerun import APPLICATION_ID, ViewOptions, import_rerun, recording_id, run_view
from huron_data.viewers.rerun_columns import TIMELINE, EpisodeColumns, batch_slices, scan_points
from huron_data.viewers.scene import INTERACTION_COLOR, EpisodeScene, Stream, track_color

pytest.importorskip("rerun", reason="the viewer tests need the [view] extra: pip install 'huron-data[view]'")

EP = "episode_000"

# wall-clock facts of a recording, not of the episode: when it was made
VOLATILE = {("/__properties", "RecordingInfo:start_time")}

Rows = dict[tuple[str, str], tuple[bool, pa.Array | None, pa.Array]]


def recording_rows(path: Path) -> Rows:
    """Per (entity path, component): (static, ``t_ns`` as int64 or None, the component's values), the rows of all
    chunks of the file's one recording in time order (rows at the same instant in the order they were logged)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    (store,) = reader.recordings()
    parts: dict[tuple[str, str], list[pa.Table]] = defaultdict(list)
    static: dict[tuple[str, str], bool] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        names = batch.schema.names
        row_id = batch.column(names.index("rerun.controls.RowId"))
        row_id = row_id.storage if isinstance(row_id, pa.ExtensionArray) else row_id
        t = batch.column(names.index("t_ns")).cast(pa.int64()) if "t_ns" in names else None
        for name in names:
            if name in ("rerun.controls.RowId", "t_ns"):
                continue
            key = (chunk.entity_path, name)
            static[key] = chunk.is_static
            columns = {"row_id": row_id, "value": batch.column(names.index(name))}
            if t is not None:
                columns["t_ns"] = t
            parts[key].append(pa.table(columns))
    out: Rows = {}
    for key, tables in parts.items():
        table = pa.concat_tables(tables)
        order = [("t_ns", "ascending")] if "t_ns" in table.column_names else []
        table = table.take(pc.sort_indices(table, sort_keys=[*order, ("row_id", "ascending")]))
        t_ns = table["t_ns"].combine_chunks() if "t_ns" in table.column_names else None
        out[key] = (static[key], t_ns, table["value"].combine_chunks())
    return out


def differences(a: Rows, b: Rows) -> list[str]:
    """What differs between two recordings' rows, one line per entity component (nothing: the same)."""
    found = []
    for key in sorted(set(a) - set(b)):
        found.append(f"{key[0]} {key[1]}: only in the first")
    for key in sorted(set(b) - set(a)):
        found.append(f"{key[0]} {key[1]}: only in the second")
    for key in sorted(set(a) & set(b)):
        (sa, ta, va), (sb, tb, vb) = a[key], b[key]
        where = f"{key[0]} {key[1]}"
        if sa != sb:
            found.append(f"{where}: static {sa} vs {sb}")
        elif (ta is None) != (tb is None) or (ta is not None and tb is not None and not ta.equals(tb)):
            na, nb = (0 if t is None else len(t) for t in (ta, tb))
            found.append(f"{where}: t_ns differ ({na} vs {nb} rows)")
        elif key not in VOLATILE and not va.equals(vb):
            if len(va) != len(vb) or va.type != vb.type:
                found.append(f"{where}: values differ ({len(va)} {va.type} vs {len(vb)} {vb.type})")
            else:
                rows = [i for i in range(len(va)) if va[i] != vb[i]]
                first = f"row {rows[0]}: {va[rows[0]]} vs {vb[rows[0]]}"[:300]
                found.append(f"{where}: values differ in {len(rows)} of {len(va)} rows ({first})")
    return found


# --------------------------------------------------------------------------- the reference: one rr.log per row


def _at(rec: Any, t_ns: int) -> None:
    rec.set_time(TIMELINE, timestamp=np.datetime64(int(t_ns), "ns"))


def log_rows(rr: Any, rec: Any, scene: Any) -> None:
    """Log ``scene`` one row at a time: the static part as the viewer does, then every stream's rows with ``rr.log``
    at their instants (an entity's empty row: its components logged as empty lists)."""
    for path, archetypes in EpisodeColumns(rr, scene).static():
        rec.log(path, *archetypes, static=True)
    grey = (60, 60, 60)
    o = scene.odometry
    for i in range(len(o)):
        _at(rec, o.t_ns[i])
        xyz = [o["x"][i], o["y"][i], o["z"][i]]
        rec.log("world/robot", rr.Transform3D.from_fields(translation=xyz, quaternion=o["quat"][i]))
        rec.log("plots/robot/v", rr.Scalars(o["v"][i]))
        rec.log("plots/robot/omega", rr.Scalars(o["omega"][i]))
    piece = (o.t_ns - scene.lo_ns) // int(view.PATH_PIECE_S * 1e9)
    head = (o.t_ns - scene.lo_ns) // int(view.PATH_HEAD_S * 1e9)
    xyz_all = np.column_stack([o["x"], o["y"], o["z"]]).astype(np.float32)
    for i in range(len(o)):
        first = int(np.searchsorted(piece, piece[i], side="left"))
        if i + 1 < len(o) and piece[i + 1] != piece[i]:  # the piece is complete: it reaches the next one's first
            _at(rec, o.t_ns[i])
            rec.log(
                f"world/path/piece_{int(piece[i]):04d}",
                rr.LineStrips3D([xyz_all[first : i + 2]], colors=[grey], radii=[0.02]),
            )
        if i == 0 or head[i] != head[i - 1] or i == len(o) - 1:
            _at(rec, o.t_ns[i])
            rec.log("world/path/head", rr.LineStrips3D([xyz_all[first : i + 1]], colors=[grey], radii=[0.02]))
    s = scene.scan
    for i in range(len(s)):
        pts, _ = scene.scan_points(slice(i, i + 1))
        _at(rec, s.t_ns[i])
        rec.log(
            "world/robot/scan",
            rr.Points3D(pts, colors=[(0, 170, 255)] * len(pts), radii=np.full(len(pts), 0.03, np.float32)),
        )
    ar, groups, hold = scene.ar_detections, scene.ar_groups, int(view.HOLD_S * 1e9)
    for k, (t, rows) in enumerate(groups):
        _at(rec, t)
        n = rows.stop - rows.start
        rec.log(
            "world/robot/ar_detections",
            rr.Boxes3D(
                centers=ar["xyz"][rows],
                quaternions=ar["quat"][rows],
                half_sizes=[view.TAG_HALF_SIZES] * n,
                colors=[(250, 120, 0)] * n,
                labels=[f"tag {int(i)}" for i in ar["tag_id"][rows]],
            ),
        )
        nxt = groups[k + 1][0] if k + 1 < len(groups) else None
        if (nxt is None or nxt - t > hold) and t + hold < scene.hi_ns:  # the tags stay drawn HOLD_S, then go
            _at(rec, t + hold)
            rec.log(
                "world/robot/ar_detections",
                rr.Boxes3D(centers=np.zeros((0, 3)), quaternions=[], half_sizes=[], colors=[], labels=[]),
            )
    for tr in scene.tracks:
        path = f"world/pedestrians/{tr.track_id}"
        for k in range(len(tr.t_ns)):
            _at(rec, tr.t_ns[k])
            close = bool(tr.close[k])
            rec.log(
                path,
                rr.Points3D(
                    [[tr.xy[k, 0], tr.xy[k, 1], 0.0]],
                    colors=[INTERACTION_COLOR if close else track_color(tr.track_id)],
                    radii=[np.float32(1.4 * view.PEDESTRIAN_RADIUS_M if close else view.PEDESTRIAN_RADIUS_M)],
                    labels=[f"{tr.track_id} ({tr.distance[k]:.1f} m)" if close else str(tr.track_id)],
                ),
            )
            if scene.trail_ns > 0:
                trail = scene.trail(tr, k)
                rec.log(
                    f"{path}/trail",
                    rr.LineStrips3D(
                        [np.column_stack([trail, np.zeros(len(trail))])],
                        colors=[track_color(tr.track_id)],
                        radii=[0.03],
                    ),
                )
        if tr.end_ns + hold < scene.hi_ns:
            _at(rec, tr.end_ns + hold)
            rec.log(path, rr.Clear(recursive=True))
    near = scene.nearest_pedestrian
    for i in range(len(near)):
        _at(rec, near.t_ns[i])
        rec.log("plots/pedestrians/nearest_m", rr.Scalars(near["distance"][i]))
    bump = scene.bumper
    for i in range(len(bump)):
        _at(rec, bump.t_ns[i])
        for side in ("left", "right"):
            rec.log(f"plots/bumper/{side}", rr.Scalars(float(bump[side][i])))
    for cam in scene.cameras:
        f = scene.frames(cam)
        boxes = scene.boxes(cam)
        shown = [(f"cameras/{cam}", scene.image, boxes)]
        if cam in scene.panorama_cameras:
            shown.append((f"panoramas/{cam}", scene.panorama_image, scene.panorama_boxes(cam)))
        for path, image, per_frame in shown:
            for t, i in zip(f.t_ns, f["frame_index"]):
                _at(rec, t)
                rec.log(path, rr.EncodedImage(contents=image(cam, int(i)), media_type="image/jpeg"))
                if boxes:
                    b = per_frame.get(int(i))
                    xyxy = b.xyxy if b is not None else np.zeros((0, 4))
                    tids = b.track_ids if b is not None else np.zeros(0, np.int64)
                    rec.log(
                        f"{path}/detections",
                        rr.Boxes2D(
                            centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                            half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
                            colors=np.array(
                                [track_color(int(t)) if t >= 0 else (200, 200, 200) for t in tids], np.uint8
                            ).reshape(-1, 3),
                            labels=[str(t) if t >= 0 else "-" for t in tids],
                        ),
                    )


def write_reference(root: Path, out: Path, **scene_options: Any) -> None:
    """The reference recording of one episode (``episode`` and the scene's options in ``scene_options``)."""
    rr = import_rerun()
    ds = Dataset(root)
    episode = scene_options.pop("episode")
    scene = EpisodeScene(ds, episode, **scene_options)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(ds, episode), send_properties=True)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(out)
    start_s, end_s = scene_options.get("start_s"), scene_options.get("end_s")
    rec.send_recording_name(episode)
    rec.send_property(
        "huron",
        rr.AnyValues(
            dataset=str(Path(root).resolve()),
            episode=episode,
            start_s=float(start_s or 0.0),
            end_s=float(end_s if end_s is not None else -1.0),
        ),
    )
    log_rows(rr, rec, scene)
    rec.flush()
    rec.disconnect()


# --------------------------------------------------------------------------- the tests

# (dataset, view options): the whole episode with the chain drawn; panoramas; a cut with the small images and
# short trails; a dataset without pedestrians
CASES = {
    "chain": ("dataset", {"chain": 0}),
    "panorama": ("dataset", {"panorama": True, "end_s": 10.0}),
    "cut": ("dataset", {"start_s": 5.0, "end_s": 15.0, "images": "small", "trail_s": 1.0}),
    "bare": ("bare", {}),
}
SCENE_NAMES = {"images": "size"}  # ViewOptions field -> EpisodeScene keyword


@pytest.fixture(scope="module")
def reference(viewer_world, tmp_path_factory):
    """``reference(case)``: the rows of the case's reference recording (written once per case)."""
    made: dict[str, Rows] = {}

    def rows_of(case: str) -> Rows:
        if case not in made:
            which, options = CASES[case]
            out = tmp_path_factory.mktemp(f"reference_{case}") / "reference.rrd"
            scene_options = {SCENE_NAMES.get(k, k): v for k, v in options.items()}
            write_reference(viewer_world[which], out, episode=EP, **scene_options)
            made[case] = recording_rows(out)
        return made[case]

    return rows_of


def _view(world: dict[str, Path], case: str, tmp_path: Path) -> Rows:
    which, options = CASES[case]
    out = tmp_path / "view.rrd"
    run_view(
        world[which], ViewOptions(episodes=(EP,), sink="save", out=out, **options), progress=False
    ).raise_for_failures()
    return recording_rows(out)


@pytest.mark.parametrize("case", sorted(CASES))
def test_columns_are_the_rows_logged_one_by_one(viewer_world, reference, case, tmp_path):
    got = _view(viewer_world, case, tmp_path)
    assert not differences(got, reference(case))
    assert any(path.startswith("/cameras/") for path, _ in got)
    if case != "bare":
        assert any(path.startswith("/world/pedestrians/") for path, _ in got)
    if case == "panorama":
        assert any(path.startswith("/panoramas/") for path, _ in got)


def test_any_batch_size_gives_the_same_recording(viewer_world, reference, tmp_path, monkeypatch):
    """Tiny batches cut every stream (a track, the path head, the AR hold rows, a frame's boxes) at many places:
    the rows are still the same."""
    monkeypatch.setattr(view, "BATCH_BYTES", 2000)
    monkeypatch.setattr(view, "BATCH_ROWS", 7)
    assert not differences(_view(viewer_world, "chain", tmp_path), reference("chain"))


def test_batches_go_out_in_time_order_within_their_limits(viewer_world):
    rr = import_rerun()
    scene = EpisodeScene(Dataset(viewer_world["dataset"]), EP)
    batches = EpisodeColumns(rr, scene).batches()
    firsts = [b.first_ns for b in batches]
    assert firsts == sorted(firsts)
    assert max(len(b) for b in batches) <= view.BATCH_ROWS
    frames = sum(len(scene.frames(c)) for c in scene.cameras)
    assert sum(b.frames for b in batches) == frames  # the progress bar's unit: every camera frame once
    images = [b for b in batches if b.path.startswith("cameras/") and "/detections" not in b.path]
    assert len(images) > 2 and all(len(b) == b.frames for b in images)


def test_batch_slices():
    assert batch_slices(np.array([], np.int64), 0) == []
    # a row larger than the budget is a batch of its own; then as many rows as fit
    sizes = np.array([view.BATCH_BYTES + 1, 10, 10, view.BATCH_BYTES - 20, 1], np.int64)
    assert batch_slices(sizes, 5) == [slice(0, 1), slice(1, 4), slice(4, 5)]
    rows = view.BATCH_ROWS
    assert batch_slices(np.ones(rows + 3, np.int64), rows + 3) == [slice(0, rows), slice(rows, rows + 3)]
    # one size for all rows: the same cut
    per = view.BATCH_BYTES // 3000
    assert batch_slices(3000, 2 * per + 1) == batch_slices(np.full(2 * per + 1, 3000), 2 * per + 1)
    assert batch_slices(0, rows + 1) == [slice(0, rows), slice(rows, rows + 1)]
    assert batch_slices(view.BATCH_BYTES * 2, 2) == [slice(0, 1), slice(1, 2)]


def test_scan_points_equal_the_scenes(viewer_world):
    """The viewer's own scan geometry gives the scene's points bit for bit: a tilted, offset laser, and scans that
    do not share one fan."""
    scene = EpisodeScene(Dataset(viewer_world["dataset"]), EP)
    T = np.eye(4)
    T[:3, :3] = quat_to_matrix([0.1, -0.2, 0.3, 0.9])
    T[:3, 3] = [0.13, -0.071, 0.2345]
    scene.__dict__["T_base_laser"] = T  # the scene's cached transform, replaced
    s = scene.scan
    fans = Stream(s.t_ns, dict(s.columns))
    fans.columns["angle_min"] = s["angle_min"] + np.float32(0.01) * (np.arange(len(s)) % 3).astype(np.float32)
    for stream in (s, fans):
        scene.__dict__["scan"] = stream
        for rows in (slice(0, len(s)), slice(3, 4), slice(5, 5)):
            got, want = scan_points(stream, rows, T), scene.scan_points(rows)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def main(argv: list[str]) -> int:
    """``BEFORE.rrd AFTER.rrd``: print what differs; exit status 1 if anything does."""
    a, b = (recording_rows(Path(p)) for p in argv)
    found = differences(a, b)
    print("\n".join(found) or f"the same: {len(a)} entity components, {sum(len(v) for _, _, v in a.values())} rows")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
