"""Topological graph of an episode (SACSoN "Data collection" and appendix "Localization with Long-term Anchors").

Nodes are camera frames subsampled by time at ``fps`` (0.5 in the paper): node k is the
frame nearest to ``t_first + step / fps`` within ``tolerance_s``; a time-grid step with
no frame that close is skipped, so the edge over the gap spans several steps. Edges
join consecutive nodes with their temporal distance (seconds and grid steps) and
odometry path length. The AR association list holds, per pass of each tag (its
chain anchor), ``{tag id, tag pose in the robot frame, node number}``: the node closest
in time to the anchor detection and the tag pose re-expressed in that node's
``base_link`` through the odometry.
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa

from huron_data.errors import ProcessingError, UsageError
from huron_data.format.io import disk_full_as_error, remove_tree, replace_dir
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import ASIDE, staged_name, writer_lock
from huron_data.format.meta import DerivedEntry, GraphEpisodeResult, GraphSummary
from huron_data.format.reader import Dataset
from huron_data.format.schema import table_spec
from huron_data.geometry import flatten_se3, se2_to_se3, se3_inverse, unflatten_se3
from huron_data.options import episodes_field, force_field, option, workers_field
from huron_data.processors.chain.anchors import episode_anchors, nearest_index
from huron_data.processors.chain.options import ChainOptions
from huron_data.processors.tags.table import Detections, detections_field, episode_tag_detections
from huron_data.runner import Executor
from huron_data.stage import EpisodeStage, StageOptions, StageReport, how, run_options_stage

GRAPH_TABLES = ("graph_nodes", "graph_edges", "graph_tags")


@dataclass
class EpisodeGraph:
    episode_id: str
    camera: str
    fps: float
    nodes: pa.Table
    edges: pa.Table
    tags: pa.Table

    def to_json(self) -> dict[str, Any]:
        nodes = self.nodes.to_pylist()
        for n in nodes:
            n["image"] = f"{n['node']}.jpg"
        tags = self.tags.to_pylist()
        for t in tags:
            t["T_base_tag"] = np.asarray(t["T_base_tag"]).reshape(4, 4).tolist()
        return {
            "episode_id": self.episode_id,
            "camera": self.camera,
            "fps": self.fps,
            "frame": "nodes: odom frame of the episode; tags: base_link of their node (REP-103)",
            "nodes": nodes,
            "edges": self.edges.to_pylist(),
            "tags": tags,
        }


def _typed(name: str, data: Mapping[str, Any]) -> pa.Table:
    schema = table_spec(name).arrow_schema()
    arrays = []
    for f in schema:
        v = data[f.name]
        if pa.types.is_fixed_size_list(f.type):
            flat = pa.array(np.asarray(v, dtype=float).reshape(-1), type=pa.float64())
            arrays.append(pa.FixedSizeListArray.from_arrays(flat, f.type.list_size))
        else:
            arrays.append(pa.array(v, type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


def graph_nodes(frames: pa.Table, fps: float = 0.5, tolerance_s: float = 0.5) -> dict[str, np.ndarray]:
    """Node columns from the frames of one camera: the frame nearest to each step of a ``fps`` time grid."""
    if not fps > 0:
        raise UsageError(f"fps must be > 0 nodes per second, got {fps}")
    t = np.asarray(frames["t_ns"].to_numpy(), dtype=np.int64)
    order = np.argsort(t, kind="stable")
    t = t[order]
    if not len(t):
        return {"step": np.zeros(0, dtype=np.int64), "row": np.zeros(0, dtype=np.int64)}
    period = 1e9 / fps
    steps = np.arange(int((t[-1] - t[0]) // period) + 1, dtype=np.int64)
    pick = nearest_index(t, t[0] + np.round(steps * period).astype(np.int64), int(round(tolerance_s * 1e9)))
    keep = pick >= 0
    steps, pick = steps[keep], pick[keep]
    first = np.ones(len(pick), dtype=bool)
    first[1:] = pick[1:] != pick[:-1]
    return {"step": steps[first], "row": order[pick[first]]}


def build_graph(
    episode_id: str,
    frames: pa.Table,
    anchors: Mapping[str, Any],
    camera: str,
    fps: float = 0.5,
    tolerance_s: float = 0.5,
) -> EpisodeGraph:
    """The graph of one episode from its camera frames and its chain anchors (columns of :func:`episode_anchors`)."""
    sel = graph_nodes(frames, fps, tolerance_s)
    rows = sel["row"]
    n = len(rows)
    f = frames.take(pa.array(rows, type=pa.int64()))
    t_ns = np.asarray(f["t_ns"].to_numpy(), dtype=np.int64)
    pose_cols = {c: f[c].to_pylist() for c in ("x", "y", "yaw")}
    nodes = _typed(
        "graph_nodes",
        {
            "node": np.arange(n, dtype=np.int32),
            "step": sel["step"].astype(np.int32),
            "camera": [camera] * n,
            "frame_index": f["frame_index"].to_numpy(),
            "t_ns": t_ns,
            **pose_cols,
        },
    )
    # odometry path length along every frame with a pose, to measure each edge
    ft = np.asarray(frames["t_ns"].to_numpy(), dtype=np.int64)
    has = np.asarray(frames["x"].is_valid()) & np.asarray(frames["y"].is_valid())
    o = np.argsort(ft[has], kind="stable")
    px = np.asarray(frames["x"].to_numpy(zero_copy_only=False), dtype=float)[has][o]
    py = np.asarray(frames["y"].to_numpy(zero_copy_only=False), dtype=float)[has][o]
    pt = ft[has][o]
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(px), np.diff(py)))]) if len(pt) else np.zeros(0)
    node_has = np.asarray([v is not None for v in pose_cols["x"]], dtype=bool)
    dist: list[float | None] = [None] * max(n - 1, 0)
    if len(pt):
        at = np.searchsorted(pt, t_ns)
        at = np.clip(at, 0, len(pt) - 1)
        for i in range(n - 1):
            if node_has[i] and node_has[i + 1]:
                dist[i] = float(cum[at[i + 1]] - cum[at[i]])
    edges = _typed(
        "graph_edges",
        {
            "source": np.arange(max(n - 1, 0), dtype=np.int32),
            "target": np.arange(1, max(n, 1), dtype=np.int32),
            "dt_s": np.diff(t_ns) * 1e-9,
            "steps": np.diff(sel["step"]).astype(np.int32),
            "distance_m": dist,
        },
    )
    tag_columns = ("tag_id", "node", "pass_index", "t_ns", "node_dt_s", "px", "py", "pz", "yaw", "T_base_tag")
    tag_rows: dict[str, Any] = {k: [] for k in tag_columns}
    if n and anchors["tag_id"]:
        a_t = np.asarray(anchors["t_ns"], dtype=np.int64)
        hi = np.clip(np.searchsorted(t_ns, a_t), 0, n - 1)
        lo = np.clip(hi - 1, 0, n - 1)
        node = np.where(np.abs(t_ns[lo] - a_t) <= np.abs(t_ns[hi] - a_t), lo, hi)
        T_mc = unflatten_se3(np.asarray(anchors["T_base_tag"], dtype=float))
        T_odom_anchor = se2_to_se3(np.stack([anchors["odom_x"], anchors["odom_y"], anchors["odom_yaw"]], axis=-1))
        for i, k in enumerate(node):
            if not node_has[k]:
                continue
            T_odom_node = se2_to_se3(np.array([pose_cols["x"][k], pose_cols["y"][k], pose_cols["yaw"][k]]))
            T = se3_inverse(T_odom_node) @ T_odom_anchor[i] @ T_mc[i]
            tag_rows["tag_id"].append(int(anchors["tag_id"][i]))
            tag_rows["node"].append(int(k))
            tag_rows["pass_index"].append(int(anchors["pass_index"][i]))
            tag_rows["t_ns"].append(int(a_t[i]))
            tag_rows["node_dt_s"].append(float((t_ns[k] - a_t[i]) * 1e-9))
            tag_rows["px"].append(float(T[0, 3]))
            tag_rows["py"].append(float(T[1, 3]))
            tag_rows["pz"].append(float(T[2, 3]))
            tag_rows["yaw"].append(float(np.arctan2(T[1, 2], T[0, 2])))
            tag_rows["T_base_tag"].append(flatten_se3(T))
    if not tag_rows["T_base_tag"]:
        tag_rows["T_base_tag"] = np.zeros((0, 16))
    tags = _typed("graph_tags", tag_rows)
    return EpisodeGraph(episode_id, camera, fps, nodes, edges, tags)


def episode_graph(
    ds: Dataset,
    episode: str,
    fps: float = 0.5,
    camera: str = "spherical",
    options: ChainOptions | None = None,
    tolerance_s: float = 0.5,
    detections: Detections | None = None,
) -> EpisodeGraph:
    """The topological graph of one episode of ``ds`` (anchors by the chaining's pass logic and ``options``)."""
    cams = ds.episode_meta(episode).cameras
    if camera not in cams:
        raise ProcessingError(
            f"episode {episode!r} of {ds.root} has no camera {camera!r} (it has: {', '.join(cams) or 'none'}); "
            "choose camera from those"
        )
    options = replace(options or ChainOptions(), camera=camera)
    if detections is not None:
        options = replace(options, detections=detections)
    frames = ds.frames(episode, camera)
    anchors = episode_anchors(
        episode,
        episode_tag_detections(ds, episode, options.detections),
        ds.table("odometry", episode),
        frames.select(["frame_index", "t_ns", "x", "y", "yaw"]),
        options,
    )
    return build_graph(episode, frames, anchors, camera, fps, tolerance_s)


def write_graph(ds: Dataset, graph: EpisodeGraph) -> None:
    """Store the three graph tables of one episode (``episodes/<id>/graph_*.parquet``)."""
    for name, table in zip(GRAPH_TABLES, (graph.nodes, graph.edges, graph.tags)):
        ds.write_table(name, table, graph.episode_id)


def stored_graph(ds: Dataset, episode: str, camera: str, fps: float) -> EpisodeGraph:
    """The graph of ``episode`` as :func:`write_graph` stored it."""
    nodes, edges, tags = (ds.table(name, episode) for name in GRAPH_TABLES)
    return EpisodeGraph(episode, camera, fps, nodes, edges, tags)


def export_graph(ds: Dataset, graph: EpisodeGraph, out_dir: str | Path) -> Path:
    """``out_dir/<episode>/<node>.jpg`` for every node plus ``graph.json`` (nodes, edges, tags).

    The folder is written under ``out_dir/.staging/`` and moved into place in one step, so
    ``out_dir/<episode>`` is at every instant the earlier export or the new one; a full disk
    is one :class:`~huron_data.errors.DiskFullError`.
    """
    import cv2

    from huron_data.format.reader import decode_image

    out = Path(out_dir)
    dest = out / graph.episode_id
    staging = out / STAGING_DIR / staged_name(graph.episode_id, str(os.getpid()))
    frames = ds.frames(graph.episode_id, graph.camera)
    fmt = dict(zip(frames["frame_index"].to_pylist(), frames["image_format"].to_pylist()))
    length = dict(zip(frames["frame_index"].to_pylist(), frames["image_length"].to_pylist()))
    needed = sum(int(length.get(fi) or 0) for fi in graph.nodes["frame_index"].to_pylist())
    try:
        with disk_full_as_error(out, needed, what=f"the graph images of episode {graph.episode_id}"):
            staging.mkdir(parents=True)
            for node, fi in zip(graph.nodes["node"].to_pylist(), graph.nodes["frame_index"].to_pylist()):
                data = ds.image(graph.episode_id, graph.camera, fi)
                if fmt.get(fi) != "jpeg":
                    rgb = decode_image(data, where=f"{graph.episode_id}/{graph.camera}/{fi}")
                    ok, enc = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
                    if not ok:
                        raise ProcessingError(f"could not encode node {node} of {graph.episode_id} as JPEG")
                    data = enc.tobytes()
                (staging / f"{node}.jpg").write_bytes(data)
            (staging / "graph.json").write_text(json.dumps(graph.to_json(), indent=1))
            replace_dir(staging, dest, out / STAGING_DIR / staged_name(graph.episode_id, ASIDE))
    finally:
        remove_tree(staging)
    return dest


# --------------------------------------------------------------------------- the stage


@dataclass(frozen=True)
class GraphOptions(StageOptions):
    """What ``huron-data graph`` builds: nodes at ``fps`` from the frames of ``camera``.

    ``export_dir`` (node JPEGs and ``graph.json`` per episode) changes no table, so it
    is a how-field like ``episodes``, ``force`` and ``workers``.
    """

    fps: float = option(0.5, minimum=0.0, min_open=True, help="Node rate, frames per second.")
    camera: str = option("spherical", help="Camera of the node images.")
    detections: Detections = detections_field()  # as ChainOptions.detections
    episodes: tuple[str, ...] = episodes_field()
    force: bool = force_field()
    export_dir: str | None = how(
        None,
        flag="--export-images",
        metavar="DIRECTORY",
        help="Also write DIR/<episode>/<node>.jpg and DIR/<episode>/graph.json for deployment tools.",
    )
    workers: int = workers_field()

    def validate(self) -> None:
        if not self.fps > 0:
            self.fail("fps", f"must be > 0 nodes per second, got {self.fps}")
        if not self.camera:
            self.fail("camera", "must name a camera (e.g. spherical)")
        if self.export_dir is not None and Path(self.export_dir).exists() and not Path(self.export_dir).is_dir():
            self.fail("export_dir", f"{self.export_dir} is a file, not a directory")
        if self.workers < 1:
            self.fail("workers", f"must be >= 1, got {self.workers}")

    def check_camera(self, cameras: list[str]) -> None:
        """``camera`` must be one the dataset has (else every episode would be skipped)."""
        if self.camera not in cameras:
            self.fail(
                "camera",
                f"no episode has camera {self.camera!r}; the dataset's cameras: {', '.join(cameras) or 'none'}",
            )


@dataclass
class GraphReport(StageReport[GraphSummary]):
    """Per episode ``done`` / ``skipped`` (no such camera: value None; or already built) with its
    :class:`GraphEpisodeResult`; ``summary`` as recorded under ``derived.graph``; ``export_dir`` where the node
    images went (None: not exported)."""

    stage: ClassVar[str] = "graph"

    summary: GraphSummary = field(default_factory=GraphSummary)
    export_dir: str | None = None

    @property
    def episodes(self) -> dict[str, GraphEpisodeResult]:
        """Episode id -> its result, for the episodes built or skipped as already built in this run."""
        return {r.episode_id: r.value for r in self.results if isinstance(r.value, GraphEpisodeResult)}

    def notes(self) -> list[str]:
        """The episodes left out, one line each (the command line prints them on stderr)."""
        return [f"episode {r.episode_id}: {r.reason}, skipped" for r in self.skipped if r.value is None]

    def lines(self) -> list[str]:
        out = [
            f"{eid}: {g.nodes} nodes, {g.edges} edges, {g.tags} tag associations" for eid, g in self.episodes.items()
        ]
        if self.export_dir:
            out.append(f"node images and graph.json under {self.export_dir}")
        return out


def graph_episode_task(root: str, episode: str, options: GraphOptions) -> GraphEpisodeResult:
    """One task of the graph stage: build and store the graph of ``episode`` (and export it when asked)."""
    ds = Dataset(root)
    g = episode_graph(ds, episode, fps=options.fps, camera=options.camera, detections=options.detections)
    write_graph(ds, g)
    if options.export_dir is not None:
        export_graph(ds, g, options.export_dir)
    return GraphEpisodeResult(nodes=g.nodes.num_rows, edges=g.edges.num_rows, tags=g.tags.num_rows)


def _graph_done(ds: Dataset, episode: str) -> bool:
    return all(ds.has_table(name, episode) for name in GRAPH_TABLES)


def _without_camera(ds: Dataset, episode: str, options: GraphOptions) -> str | None:
    return None if options.camera in ds.episode_meta(episode).cameras else f"no camera {options.camera!r}"


def _graph_summary(episodes: Mapping[str, GraphEpisodeResult]) -> GraphSummary:
    eps = list(episodes.values())
    return GraphSummary(
        episodes=len(eps),
        nodes=int(sum(e.nodes for e in eps)),
        edges=int(sum(e.edges for e in eps)),
        tags=int(sum(e.tags for e in eps)),
    )


GRAPH_STAGE = EpisodeStage(
    name="graph",
    work=graph_episode_task,
    is_done=_graph_done,
    summarize=_graph_summary,
    applies=_without_camera,
    writes=lambda options: [options.export_dir] if options.export_dir is not None else [],
    result_type=GraphEpisodeResult,
    summary_type=GraphSummary,
)


def run_graph(
    dataset: Dataset | str | Path, options: GraphOptions, *, executor: Executor | None = None, progress: bool = True
) -> GraphReport:
    """Build and store the graph of every episode of ``dataset`` (or ``options.episodes``).

    Episodes without ``options.camera`` are skipped and listed under ``derived.graph.skipped``;
    episodes built before with the same options are skipped unless ``options.force`` (their
    stored graph is still exported when ``options.export_dir`` is set).
    """
    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    options.check_camera(ds.cameras())
    with contextlib.ExitStack() as locks:
        locks.enter_context(writer_lock(ds.root, GRAPH_STAGE.name))
        if options.export_dir is not None:
            export = Path(options.export_dir)
            locks.enter_context(writer_lock(export, "graph export", heal=False))
            remove_tree(export / STAGING_DIR)  # what a killed export left (the lock says none is running)
        return _run_graph(ds, options, executor, progress)


def _run_graph(ds: Dataset, options: GraphOptions, executor: Executor | None, progress: bool) -> GraphReport:
    report = GraphReport(ds.root, export_dir=options.export_dir)
    run_options_stage(GRAPH_STAGE, ds, options, report, executor=executor, progress=progress)
    without_camera = {r.episode_id: r.reason for r in report.skipped if r.value is None}
    if options.export_dir is not None:
        for r in report.skipped:
            if r.value is not None:
                export_graph(ds, stored_graph(ds, r.episode_id, options.camera, options.fps), options.export_dir)
    with ds.manifest_transaction() as m:
        entry = m.derived.get(GRAPH_STAGE.name)
        if entry is None:  # every chosen episode was skipped for its camera
            entry = DerivedEntry(options=options.to_json(), options_key=options.key)
            entry.put_summary(_graph_summary({}))
            m.derived[GRAPH_STAGE.name] = entry
        entry.extra["skipped"] = without_camera
    report.summary = entry.summary_as(GraphSummary)
    return report
