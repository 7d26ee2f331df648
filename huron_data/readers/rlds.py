"""RLDS datasets as TFDS writes them (Open X-Embodiment): one ``tf.train.Example`` record per episode.

A TFDS dataset directory (``berkeley_gnm_sac_son/0.1.0/``) holds ``dataset_info.json`` (name, splits,
records per shard), ``features.json`` (the feature tree) and the shards
``<name>-<split>.tfrecord-<i>-of-<n>``. An RLDS episode is one record: the step features are
flattened under ``steps/`` and concatenated over the steps (``steps/observation/state`` holds
steps x 3 floats, ``steps/observation/image`` one JPEG per step); episode features
(``episode_metadata/file_path``) hold one value. Everything here is driven by ``features.json``,
so any dataset with images and a planar state reads the same way; no TensorFlow is needed.

Episodes are addressed ``DIR#<split>:<index>`` (index in file order, as TFDS reads with
``shuffle_files=False``); :func:`iter_episodes` streams a split shard by shard with flat memory.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from huron_data.errors import ReaderError
from huron_data.format.images import file_hasher
from huron_data.readers.episodic import (
    ACTIONS_TOPIC,
    ACTIONS_TYPE,
    IMAGE_TYPE,
    ODOMETRY_TYPE,
    EpisodeAddress,
    EpisodeSource,
    EpisodeSteps,
    StepsSpec,
    actions_message,
    image_message,
    odometry_message,
    pose_indices,
)
from huron_data.readers.sources import _KeyCounter
from huron_data.readers.tfrecord import (
    ExampleError,
    TFRecordError,
    Value,
    iter_records,
    locate,
    parse_example,
    read_record,
)

STEPS = "steps"
_FLOATS = {"float16", "float32", "float64", "bfloat16"}
_INTS = {"int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64", "bool"}


@dataclass(frozen=True, slots=True)
class Leaf:
    """One leaf of the feature tree: its flat key (``steps/observation/state``), kind, dtype and per-step shape."""

    key: str
    kind: str  # tensor | image | text | unsupported
    dtype: str
    shape: tuple[int, ...]
    encoding: str = "none"  # tensors: none; images: jpeg | png

    @property
    def in_steps(self) -> bool:
        return self.key.startswith(STEPS + "/")

    @property
    def name(self) -> str:
        """The key inside a step (``observation/state``) or of the episode (``episode_metadata/file_path``)."""
        return self.key[len(STEPS) + 1 :] if self.in_steps else self.key


@dataclass(frozen=True)
class Split:
    name: str
    shards: tuple[Path, ...]
    lengths: tuple[int, ...]  # episodes per shard


@dataclass(frozen=True)
class RldsDataset:
    """A TFDS dataset directory: name, version, splits (shards and their episode counts), feature leaves."""

    root: Path
    name: str
    version: str
    splits: dict[str, Split]
    leaves: dict[str, Leaf]

    def step_leaf(self, name: str) -> Leaf | None:
        return self.leaves.get(f"{STEPS}/{name}")

    def locate(self, split: str, index: int) -> tuple[Path, int]:
        """(shard, record index in it) of episode ``index`` of ``split``."""
        sp = self.splits.get(split)
        if sp is None:
            raise ReaderError(f"{self.root} has no split {split!r}; it has {', '.join(self.splits)}")
        start = 0
        for shard, n in zip(sp.shards, sp.lengths):
            if index < start + n:
                return shard, index - start
            start += n
        raise ReaderError(f"{self.root}: split {split} has {start} episodes, so it has no episode {index}")


def _json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ReaderError(f"{path} could not be read as JSON ({err}); restore it from the dataset's source") from err


def _dims(shape: Any) -> tuple[int, ...]:
    return tuple(int(d) for d in (shape or {}).get("dimensions", []))


def _walk(node: dict[str, Any], prefix: str, out: dict[str, Leaf], in_sequence: bool) -> None:
    if "featuresDict" in node:
        for name, child in node["featuresDict"].get("features", {}).items():
            _walk(child, f"{prefix}/{name}" if prefix else name, out, in_sequence)
    elif "sequence" in node:
        if in_sequence:  # a sequence inside the steps: ragged, not read
            out[prefix] = Leaf(prefix, "unsupported", "", ())
            return
        _walk(node["sequence"]["feature"], prefix, out, True)
    elif "tensor" in node:
        t = node["tensor"]
        dtype = str(t.get("dtype", ""))
        kind = "text" if dtype == "string" else "tensor"
        out[prefix] = Leaf(prefix, kind, dtype, _dims(t.get("shape")), str(t.get("encoding", "none")))
    elif "image" in node:
        im = node["image"]
        out[prefix] = Leaf(
            prefix, "image", str(im.get("dtype", "uint8")), _dims(im.get("shape")), im.get("encodingFormat") or "png"
        )
    elif "text" in node:
        out[prefix] = Leaf(prefix, "text", "string", ())
    else:
        out[prefix] = Leaf(prefix, "unsupported", "", ())


@lru_cache(maxsize=16)
def _load(root: Path, _mtime_ns: int) -> RldsDataset:
    info = _json(root / "dataset_info.json")
    features = _json(root / "features.json")
    if not isinstance(info, dict) or not isinstance(features, dict):
        raise ReaderError(f"{root}: dataset_info.json and features.json must be JSON objects")
    name = str(info.get("name") or root.parent.name)
    file_format = str(info.get("fileFormat") or "tfrecord")
    if file_format != "tfrecord":
        raise ReaderError(f"{root}: its shards are {file_format}; only tfrecord shards are read (convert them first)")
    splits = {}
    for sp in info.get("splits", []):
        lengths = tuple(int(n) for n in sp.get("shardLengths", []))
        template = str(sp.get("filepathTemplate") or "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}")
        shards = []
        for i in range(len(lengths)):
            fname = (
                template.replace("{DATASET}", name)
                .replace("{SPLIT}", str(sp["name"]))
                .replace("{FILEFORMAT}", file_format)
                .replace("{SHARD_X_OF_Y}", f"{i:05d}-of-{len(lengths):05d}")
                .replace("{SHARD_INDEX}", f"{i:05d}")
                .replace("{NUM_SHARDS}", f"{len(lengths):05d}")
            )
            shards.append(root / fname)
        missing = [p.name for p in shards if not p.is_file()]
        if missing:
            raise ReaderError(
                f"{root}: split {sp['name']} lists {len(shards)} shards but {len(missing)} are missing "
                f"({', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}); download them or remove the split"
            )
        splits[str(sp["name"])] = Split(str(sp["name"]), tuple(shards), lengths)
    leaves: dict[str, Leaf] = {}
    _walk(features, "", leaves, False)
    if not any(leaf.in_steps for leaf in leaves.values()):
        raise ReaderError(f"{root}/features.json has no 'steps' sequence: it is a TFDS dataset but not RLDS")
    return RldsDataset(root, name, str(info.get("version", "")), splits, leaves)


def load(root: Path) -> RldsDataset:
    """The dataset at ``root`` (cached per modification time of dataset_info.json)."""
    root = Path(root)
    try:
        mtime = (root / "dataset_info.json").stat().st_mtime_ns
    except OSError as err:
        raise ReaderError(f"{root}/dataset_info.json could not be read ({err.strerror})") from err
    return _load(root.resolve(), mtime)


def addresses(root: Path) -> list[EpisodeAddress]:
    """Every episode, split by split in file order."""
    ds = load(root)
    return [
        EpisodeAddress(Path(root), "rlds", f"{sp.name}:{i}")
        for sp in ds.splits.values()
        for i in range(sum(sp.lengths))
    ]


def _split_index(address: EpisodeAddress) -> tuple[str, int]:
    split, sep, index = address.selector.rpartition(":")
    if not sep or not index.isdigit():
        raise ReaderError(f"{address}: an RLDS episode is addressed DIR#<split>:<index>, e.g. DIR#train:0")
    return split, int(index)


def episode_name(address: EpisodeAddress) -> str:
    split, index = _split_index(address)
    return f"{load(address.directory).name}_{split}_{index:06d}"


def _record(address: EpisodeAddress) -> tuple[Path, int]:
    split, index = _split_index(address)
    return load(address.directory).locate(split, index)


def episode_size(address: EpisodeAddress) -> int:
    """The record's length; for a record that cannot be located (damaged shard) the shard's size, so that
    finding the episodes never fails: reading it does, in its own task, naming the shard."""
    shard, record = _record(address)
    try:
        return locate(shard, record).length
    except TFRecordError:
        return shard.stat().st_size


def episode_mtime_ns(address: EpisodeAddress) -> int:
    shard, _ = _record(address)
    return shard.stat().st_mtime_ns


def episode_digest(address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
    """Digests of the record's bytes (of the whole shard when the record is damaged: its identity for the
    failure record)."""
    shard, record = _record(address)
    try:
        data = read_record(shard, locate(shard, record))
    except TFRecordError:
        data = shard.read_bytes()
    fast = file_hasher()
    fast.update(data)
    return len(data), shard.stat().st_mtime_ns, fast.hexdigest(), hashlib.sha256(data).hexdigest() if sha256 else None


# --------------------------------------------------------------------------- decoding an episode


def _steps_array(ds: RldsDataset, leaf: Leaf, value: Value, where: str) -> tuple[np.ndarray | list[memoryview], int]:
    """A step leaf's values, one per step (arrays reshaped to (steps, *shape)), and the number of steps."""
    if leaf.kind in ("image", "text") or (leaf.kind == "tensor" and leaf.dtype == "string"):
        if not isinstance(value, list):
            raise ReaderError(f"{where}: feature {leaf.key} should be a bytes list in {ds.root}")
        return value, len(value)
    if leaf.encoding not in ("none", ""):
        raise ReaderError(f"{where}: feature {leaf.key} uses tensor encoding {leaf.encoding!r}, which is not read")
    if isinstance(value, list):
        raise ReaderError(f"{where}: feature {leaf.key} should be a numeric list in {ds.root}")
    width = int(np.prod(leaf.shape)) if leaf.shape else 1
    if width <= 0 or len(value) % width:
        raise ReaderError(
            f"{where}: feature {leaf.key} has {len(value)} values, not a multiple of its shape {leaf.shape}"
        )
    arr = value.reshape((-1, *leaf.shape)) if leaf.shape else value
    if leaf.dtype == "bool":
        arr = arr.astype(bool)
    elif leaf.dtype in _FLOATS:
        arr = arr.astype(np.float64 if leaf.dtype == "float64" else np.float32)
    return arr, len(arr)


def decode_episode(ds: RldsDataset, data: bytes, where: str) -> tuple[dict[str, Any], dict[str, Any], int]:
    """(step features by name, episode features by name, steps) of one record."""
    try:
        example = parse_example(data)
    except ExampleError as err:
        raise ReaderError(f"{where} is not a tf.train.Example ({err}); the shard is corrupt") from err
    steps: dict[str, Any] = {}
    episode: dict[str, Any] = {}
    n_steps: int | None = None
    for key, leaf in ds.leaves.items():
        if leaf.kind == "unsupported" or key not in example:
            continue
        if leaf.in_steps:
            values, n = _steps_array(ds, leaf, example[key], where)
            if n_steps is not None and n != n_steps:
                raise ReaderError(f"{where}: feature {key} has {n} steps, others {n_steps}; the record is corrupt")
            n_steps = n
            steps[leaf.name] = values
        else:
            episode[leaf.name] = example[key]
    return steps, episode, n_steps or 0


def _text(values: Any) -> list[str]:
    return [bytes(v).decode("utf-8", errors="replace") for v in values] if isinstance(values, list) else []


def open_episode(address: EpisodeAddress, spec: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
    """One RLDS episode as a source of synthesized messages (see :mod:`huron_data.readers.episodic`)."""
    ds = load(address.directory)
    split, index = _split_index(address)
    shard, record = ds.locate(split, index)
    where = f"{shard} record {record} (episode {split}:{index})"
    data = read_record(shard, locate(shard, record))
    steps, episode, n = decode_episode(ds, data, where)
    period = spec.period_ns
    times = np.arange(n, dtype=np.int64) * period
    labels = {"source_episode": f"{ds.name}:{split}:{index}"}
    for name, value in episode.items():
        texts = _text(value)
        if len(texts) == 1:
            labels[name] = texts[0]
    warnings: list[str] = []
    topics: dict[str, str] = {}
    images, poses, actions = [], [], []
    for name, role in spec.features.items():
        leaf = ds.step_leaf(name)
        if leaf is None or name not in steps:
            continue
        values = steps[name]
        if role.kind == "image":
            if leaf.kind != "image":
                raise ReaderError(f"{where}: profile maps {name} as an image, but it is a {leaf.kind} {leaf.dtype}")
            images.append((role.topic, values, str(leaf.encoding).lower()))
            topics[role.topic] = IMAGE_TYPE
        elif role.kind == "pose2d":
            arr = np.asarray(values, dtype=np.float64)
            if arr.ndim != 2 or arr.shape[1] < len(role.fields):
                raise ReaderError(
                    f"{where}: profile maps {name} as a pose [{', '.join(role.fields)}], but its shape is {leaf.shape}"
                )
            ix, iy, iyaw = pose_indices(role)
            poses.append((role.topic, arr[:, ix], arr[:, iy], arr[:, iyaw]))
            topics[role.topic] = ODOMETRY_TYPE
        elif role.kind == "action":
            actions.append((name, np.asarray(values, dtype=np.float64).reshape(n, -1)))
            topics[ACTIONS_TOPIC] = ACTIONS_TYPE
        elif role.kind == "task":
            texts = sorted(set(_text(values)))
            if texts:
                labels["task"] = texts[0]
            if len(texts) > 1:
                warnings.append(f"{name} changes within the episode ({len(texts)} texts); label task holds the first")
    for flag, at in (("is_first", 0), ("is_last", n - 1)):
        if flag in steps and n:
            marks = np.flatnonzero(np.asarray(steps[flag]))
            if list(marks) != [at]:
                warnings.append(
                    f"{flag} is set at steps {list(marks)[:5]}, not only at step {at}: episode bounds differ"
                )

    def messages() -> Iterator[tuple[int, str, bytes]]:
        for k in range(n):
            t = int(times[k])
            for topic, values, fmt in images:
                yield t, topic, image_message(k, t, topic.strip("/"), fmt, values[k])
            for topic, xs, ys, yaws in poses:
                yield t, topic, odometry_message(k, t, xs[k], ys[k], yaws[k])
            if actions:
                yield t, ACTIONS_TOPIC, actions_message([(name, v[k]) for name, v in actions])

    counts = dict.fromkeys(topics, n)
    return EpisodeSource(
        Path(str(address)),
        keys,
        EpisodeSteps(times, spec.rate_hz or 1e9 / period, topics, messages(), labels, warnings),
        counts,
    )


def iter_episodes(root: Path, split: str = "train") -> Iterator[tuple[int, dict[str, Any], int]]:
    """(index, step features, steps) of every episode of ``split``, shard by shard (one record in memory)."""
    ds = load(root)
    sp = ds.splits.get(split)
    if sp is None:
        raise ReaderError(f"{root} has no split {split!r}; it has {', '.join(ds.splits)}")
    index = 0
    for shard in sp.shards:
        for span, data in iter_records(shard):
            steps, _, n = decode_episode(ds, data, f"{shard} record {span.index}")
            yield index, steps, n
            index += 1


__all__ = ["Leaf", "RldsDataset", "addresses", "decode_episode", "iter_episodes", "load", "open_episode"]
