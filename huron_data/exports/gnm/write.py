"""Writing a GNM export: segment folders (JPEGs + ``traj_data.pkl``), splits, provenance and config files.

Every segment folder is written under ``.staging/`` and moved into place in one step
(:func:`~huron_data.format.io.install_dir`) without an fsync per file: the export flushes the
file system before its marker lists finished episodes (once per 64 MB of them,
:attr:`~huron_data.exports.target.ExportTarget.flush_bytes`), and once more before the splits
and the marker's ``complete`` status, which are written last. A full disk is one
:class:`~huron_data.errors.DiskFullError` naming the folder.
"""

from __future__ import annotations

import io
import os
import pickle
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from huron_data import __version__
from huron_data.errors import DatasetError, HuronError, ProcessingError
from huron_data.exports.gnm.plan import SegmentPlan
from huron_data.exports.gnm.view import ImageView, render
from huron_data.format.io import (
    disk_full_as_error,
    disk_full_error,
    fsync_dir,
    is_disk_full,
    remove_tree,
    replace_dir,
    write_bytes_atomic,
)
from huron_data.format.layout import STAGING_DIR
from huron_data.format.manifest import ASIDE, staged_name

if TYPE_CHECKING:
    from huron_data.exports.gnm.export import GnmExportReport
    from huron_data.format.reader import Dataset

SPLITS_DIR = "splits"
TRAJ_DATA = "traj_data.pkl"
JPEG_QUALITY = 95
PICKLE_PROTOCOL = 4  # their environment is Python 3.8


class _PortablePickler(pickle.Pickler):
    """Pickles ndarrays as ``numpy.array(list, dtype)``.

    NumPy 2 pickles name ``numpy._core``, which the NumPy 1.x of the training
    environment (Python 3.8) cannot import; ``numpy.array`` exists in every version.
    """

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return np.array, (obj.tolist(), obj.dtype.str)
        return NotImplemented


def traj_data_bytes(position: np.ndarray, yaw: np.ndarray) -> bytes:
    """``traj_data.pkl`` content: ``{"position": float64 [T, 2], "yaw": float64 [T]}``, loadable by NumPy 1 and 2."""
    buf = io.BytesIO()
    data = {
        "position": np.ascontiguousarray(position, dtype=np.float64),
        "yaw": np.ascontiguousarray(yaw, dtype=np.float64),
    }
    _PortablePickler(buf, protocol=PICKLE_PROTOCOL).dump(data)
    return buf.getvalue()


def read_traj_data(path: str | Path) -> dict[str, np.ndarray]:
    """Load one ``traj_data.pkl`` as their loader does (plain ``pickle.load``)."""
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError) as err:
        raise DatasetError(f"{path} is missing or not a pickle; re-run the export") from err


def export_image(
    data: bytes, size: tuple[int, int], quality: int = JPEG_QUALITY, where: str = ""
) -> tuple[bytes, bool]:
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


def view_image(
    data: bytes, model: Any, view: ImageView, size: tuple[int, int], quality: int = JPEG_QUALITY, where: str = ""
) -> bytes:
    """JPEG bytes of one frame as ``view`` (``front``: a perspective view, ``front_lens``: the forward lens's
    circle) at ``size`` (W, H), drawn through the camera ``model``."""
    import cv2

    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ProcessingError(f"image {where} could not be decoded; run `huron-data validate` on the dataset")
    out = render(img, model, view, size)
    ok, enc = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ProcessingError(f"image {where}: JPEG encoding failed")
    return enc.tobytes()


_MODELS: dict[tuple[str, str, str], Any] = {}


def _camera_model(ds: Dataset, root: str, episode: str, camera: str) -> Any:
    """The camera's model in one episode (built once per process)."""
    key = (root, episode, camera)
    if key not in _MODELS:
        _MODELS[key] = ds.episode_meta(episode).cameras[camera].geometry()
    return _MODELS[key]


def _write_file(path: Path, data: bytes, durable: bool = True) -> None:
    with open(path, "wb") as f:
        f.write(data)
        if durable:
            f.flush()
            os.fsync(f.fileno())


_DATASETS: dict[str, Dataset] = {}


def _dataset(root: str) -> Dataset:
    """One open dataset per process (a worker reads each frame with one ``pread``)."""
    from huron_data.format.reader import Dataset

    ds = _DATASETS.get(root)
    if ds is None:
        ds = Dataset(root)
        _DATASETS[root] = ds
    return ds


def write_segment(
    out: str, dataset: str, plan: SegmentPlan, camera: str, image_size: tuple[int, int], quality: int
) -> dict[str, Any]:
    """Write one segment folder under staging, then rename it into ``out`` (a piece of the export: a task of the
    runner). Returns ``{name, frames, copied, bytes}``."""
    root = Path(out)
    name = plan.name
    staging = root / STAGING_DIR / staged_name(name, str(os.getpid()))
    ds = _dataset(dataset)
    size = "small" if plan.use_small else "full"
    view = plan.view if plan.view.kind != "raw" else None
    copied = 0
    nbytes = 0
    written = 0
    try:
        staging.mkdir(parents=True)
        for i, frame in enumerate(plan.frame_index):
            where = f"{plan.episode_id}/{camera}/{frame}"
            src = ds.image(plan.episode_id, camera, int(frame), size=size)
            if view is not None:
                model = _camera_model(ds, dataset, plan.episode_id, camera)
                data, was_copied = view_image(src, model, view, image_size, quality, where=where), False
            elif plan.use_small:
                data, was_copied = bytes(src), True
            else:
                data, was_copied = export_image(src, image_size, quality, where=where)
            copied += was_copied
            nbytes += len(data)
            _write_file(staging / f"{i}.jpg", data, durable=False)
            written += 1
        _write_file(staging / TRAJ_DATA, traj_data_bytes(plan.position, plan.yaw), durable=False)
        replace_dir(staging, root / name, root / STAGING_DIR / staged_name(name, ASIDE))
    except HuronError:
        remove_tree(staging)
        raise
    except OSError as err:
        remove_tree(staging)
        if is_disk_full(err):
            # the mean size of the images so far, times the images of the segment
            needed = (nbytes // max(written, 1) + 1) * len(plan.frame_index)
            raise disk_full_error(root, needed, what=f"segment {name} of the export") from err
        raise ProcessingError(
            f"export of segment {name} (episode {plan.episode_id!r}) to {root} failed: {err}"
        ) from err
    except BaseException:
        remove_tree(staging)
        raise
    return {"name": name, "frames": len(plan.frame_index), "copied": copied, "bytes": nbytes}


def write_samples(out: Path, plans: list[SegmentPlan], *, durable: bool = True) -> None:
    """Write ``samples.parquet`` (:func:`samples_table`, zstd) atomically."""
    import pyarrow.parquet as pq

    sink = pa.BufferOutputStream()
    pq.write_table(samples_table(plans), sink, compression="zstd")
    write_bytes_atomic(out / "samples.parquet", sink.getvalue().to_pybytes(), durable=durable)


def remove_stale_segments(out: Path, keep: set[str]) -> None:
    """Remove the segment folders of an earlier export that are not in ``keep``."""
    for child in out.iterdir():
        if child.is_dir() and child.name not in keep and (child / TRAJ_DATA).is_file():
            remove_tree(child)


def write_text_atomic(path: Path, text: str, *, durable: bool = True) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (fsynced unless not ``durable``: the
    caller then flushes the file system before it commits what depends on the file)."""
    write_bytes_atomic(path, text.encode(), durable=durable)


def write_splits(out: Path, name: str, train: list[str], test: list[str]) -> None:
    """Replace ``splits/<name>`` as a whole: a fresh folder (no stale caches of their loader), then a rename."""
    splits = out / SPLITS_DIR
    tmp = out / STAGING_DIR / staged_name(f"splits.{name}", str(os.getpid()))
    texts = [(side, "".join(f"{n}\n" for n in names).encode()) for side, names in (("train", train), ("test", test))]
    try:
        with disk_full_as_error(out, sum(len(t) for _, t in texts), what=f"the splits {SPLITS_DIR}/{name}"):
            splits.mkdir(parents=True, exist_ok=True)
            for side, text in texts:
                (tmp / side).mkdir(parents=True)
                _write_file(tmp / side / "traj_names.txt", text)
                fsync_dir(tmp / side)
            replace_dir(tmp, splits / name, out / STAGING_DIR / staged_name(f"splits.{name}", ASIDE))
            fsync_dir(splits)
    finally:
        remove_tree(tmp)


def samples_table(plans: list[SegmentPlan]) -> pa.Table:
    """``samples.parquet``, the provenance: which dataset frame each exported image is."""
    names: list[str] = []
    eps: list[str] = []
    idx: list[np.ndarray] = [np.zeros(0, np.int32)]
    fr: list[np.ndarray] = [np.zeros(0, np.int32)]
    ts: list[np.ndarray] = [np.zeros(0, np.int64)]
    xs: list[np.ndarray] = [np.zeros(0)]
    ys: list[np.ndarray] = [np.zeros(0)]
    yaws: list[np.ndarray] = [np.zeros(0)]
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
    return pa.table(
        {
            "segment": pa.array(names, pa.string()),
            "index": pa.array(np.concatenate(idx)),
            "episode_id": pa.array(eps, pa.string()),
            "frame_index": pa.array(np.concatenate(fr)),
            "t_ns": pa.array(np.concatenate(ts)),
            "x": pa.array(np.concatenate(xs)),
            "y": pa.array(np.concatenate(ys)),
            "yaw": pa.array(np.concatenate(yaws)),
        }
    )


def data_config_text(name: str, spacing: float) -> str:
    """The entry for their ``data_config.yaml``."""
    return (
        "# Entry for visualnav-transformer train/vint_train/data/data_config.yaml (add or replace the key).\n"
        "# metric_waypoint_spacing: mean distance [m] between consecutive samples over all exported segments.\n"
        "# camera_metrics (visualisation only) is left out: the fisheye is not an OpenCV pinhole camera\n"
        "# (a front view of a 360 camera is: huron_export.json -> images.pinhole).\n"
        f"{name}:\n"
        f"  metric_waypoint_spacing: {spacing:.4f}\n"
    )


def datasets_text(name: str, out: Path) -> str:
    """The entry for the ``datasets:`` section of their training configs."""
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


VIEW_TEXT = {
    "raw": "each image the stored frame, resized",
    "front": "each image an undistorted perspective view looking forward, drawn through the camera's model "
    "(`huron_export.json` -> `images.pinhole` has its intrinsics)",
    "front_lens": "each image the raw circle of the lens that looks forward, cropped square",
}


def readme_text(report: GnmExportReport, root: Path, command: str, n_episodes: int) -> str:
    """``README.md`` of an export: how it was made and how to train on it."""
    o = report.out.resolve()
    w, h = report.image_size
    n_train_eps = len({s.episode_id for s in report.segments if s.split == "train"})
    n_test_eps = len({s.episode_id for s in report.segments if s.split == "test"})
    lines = [
        f"# {report.name}: visualnav-transformer (GNM / ViNT / NoMaD) export",
        "",
        f"Made by huron-data {__version__} from the dataset `{root.resolve()}` ({n_episodes} episodes) with",
        "",
        "```",
        command,
        "```",
        "",
        f"- camera `{report.camera}`, {w}x{h} JPEG, {VIEW_TEXT.get(report.view, report.view)}; sampled by time at "
        f"{report.rate_hz:g} Hz from the frames table",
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
