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
import re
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
    WHOLE_DATASET,
    EpisodeAddress,
    EpisodeReader,
    EpisodeSource,
    EpisodeSteps,
    MetadataError,
    StepsSpec,
    inside,
    newest_mtime_ns,
    one_line,
    pose_indices,
    show,
)
from huron_data.readers.sources import _KeyCounter
from huron_data.readers.tfrecord import (
    ExampleError,
    TFRecordError,
    Value,
    census,
    iter_records,
    locate,
    parse_example,
    read_record,
)
from huron_data.readers.values import Actions, Encoded, Pose
from huron_data.readers.values import Value as StepValue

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
    lengths: tuple[int, ...]  # episodes per shard: the records found (dataset_info.json's when a shard is damaged)
    warnings: tuple[str, ...] = ()  # where dataset_info.json and the shards disagree (each episode says so)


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


# Bounds on what dataset_info.json and features.json may declare; beyond them the file is hostile or damaged.
MAX_METADATA_BYTES = 16 << 20
MAX_SPLITS = 1000
MAX_SHARDS = 100_000
MAX_TEMPLATE_CHARS = 1000
MAX_FEATURE_DEPTH = 32
MAX_DIMENSION = 1 << 31
_MIN_RECORD = 16  # the framing of an empty record: length, its CRC, the data's CRC
_NAME = re.compile(r"^(?!\.+$)[A-Za-z0-9_.-]{1,200}$")  # a dataset or split name: no path, no ':' (addresses)
_VERSION = re.compile(r"^\d+(\.\d+)*$")  # TFDS's DATA_DIR/<name>/<version>
_PLACEHOLDER = re.compile(r"\{([^{}]*)\}")
_TEMPLATE_KEYS = ("DATASET", "SPLIT", "FILEFORMAT", "SHARD_X_OF_Y", "SHARD_INDEX", "NUM_SHARDS")
_DEFAULT_TEMPLATE = "{DATASET}-{SPLIT}.{FILEFORMAT}-{SHARD_X_OF_Y}"
_RESTORE = "restore it from the dataset's source"


def _json(path: Path, root: Path) -> Any:
    """A metadata file, read with its size bounded (the directory is not trusted)."""
    if not inside(root, path) or not path.is_file():
        raise ReaderError(f"{path} is not a regular file inside {root} (a symlink out of it?); copy the file there")
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_METADATA_BYTES + 1)
    except OSError as err:
        raise ReaderError(f"{path} could not be read ({err.strerror}); {_RESTORE}") from err
    if len(raw) > MAX_METADATA_BYTES:
        raise ReaderError(f"{path} is larger than {MAX_METADATA_BYTES >> 20} MiB: not TFDS metadata; {_RESTORE}")
    try:
        return json.loads(raw)
    except (ValueError, RecursionError) as err:
        raise ReaderError(f"{path} could not be read as JSON ({one_line(err)}); {_RESTORE}") from err


def _bad(root: Path, file: str, field: str, value: Any, want: str) -> MetadataError:
    return MetadataError(
        f"{root / file}: {field} is {show(value, 200 if isinstance(value, str) else 60)}, {want}; {_RESTORE}"
    )


def _count(value: Any) -> int | None:
    """A non-negative count as TFDS writes it (a JSON number or a string of digits), else None."""
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value if value >= 0 else None
    if isinstance(value, str) and value.isascii() and value.isdigit() and len(value) <= 18:
        return int(value)
    return None


def _dims(shape: Any, where: str, root: Path) -> tuple[int, ...]:
    if shape is None:
        return ()
    dims = shape.get("dimensions", []) if isinstance(shape, dict) else None
    if not isinstance(dims, list) or len(dims) > 8:
        raise _bad(root, "features.json", f"{where} shape", shape, "not a TFDS shape (up to 8 dimensions)")
    out = []
    for d in dims:
        n = _count(d) if d not in (-1, "-1") else -1
        if n is None or n > MAX_DIMENSION:
            want = f"not a TFDS shape (dimensions -1..{MAX_DIMENSION})"
            raise _bad(root, "features.json", f"{where} shape", shape, want)
        out.append(n)
    return tuple(out)


def _walk(node: Any, prefix: str, out: dict[str, Leaf], in_sequence: bool, root: Path, depth: int = 0) -> None:
    where = f"feature {prefix or '(root)'}"
    if not isinstance(node, dict):
        raise _bad(root, "features.json", where, node, "not a feature (a JSON object)")
    if depth > MAX_FEATURE_DEPTH:
        raise MetadataError(f"{root / 'features.json'}: {where} is nested deeper than {MAX_FEATURE_DEPTH}; {_RESTORE}")
    if "featuresDict" in node:
        features = node["featuresDict"].get("features", {}) if isinstance(node["featuresDict"], dict) else None
        if not isinstance(features, dict):
            raise _bad(root, "features.json", f"{where} featuresDict", node["featuresDict"], "not {features: {...}}")
        for name, child in features.items():
            if not name or "/" in name:
                raise _bad(root, "features.json", f"a feature name under {prefix or '(root)'}", name, "not a name")
            _walk(child, f"{prefix}/{name}" if prefix else name, out, in_sequence, root, depth + 1)
    elif "sequence" in node:
        if in_sequence:  # a sequence inside the steps: ragged, not read
            out[prefix] = Leaf(prefix, "unsupported", "", ())
            return
        seq = node["sequence"]
        if not isinstance(seq, dict) or "feature" not in seq:
            raise _bad(root, "features.json", f"{where} sequence", seq, "not {feature: {...}}")
        _walk(seq["feature"], prefix, out, True, root, depth + 1)
    elif "tensor" in node or "image" in node:
        kind = "tensor" if "tensor" in node else "image"
        t = node[kind]
        if not isinstance(t, dict):
            raise _bad(root, "features.json", f"{where} {kind}", t, "not a JSON object")
        dtype = t.get("dtype", "uint8" if kind == "image" else "")
        encoding = t.get("encoding", "none") if kind == "tensor" else (t.get("encodingFormat") or "png")
        if not isinstance(dtype, str) or not isinstance(encoding, str) or len(dtype) > 40 or len(encoding) > 40:
            raise _bad(root, "features.json", f"{where} dtype/encoding", t, "not strings")
        shape = _dims(t.get("shape"), where, root)
        if kind == "image":
            out[prefix] = Leaf(prefix, "image", dtype, shape, encoding)
        else:
            out[prefix] = Leaf(prefix, "text" if dtype == "string" else "tensor", dtype, shape, encoding)
    elif "text" in node:
        out[prefix] = Leaf(prefix, "text", "string", ())
    else:
        out[prefix] = Leaf(prefix, "unsupported", "", ())


def _shard_name(template: str, name: str, split: str, file_format: str, i: int, n: int) -> str:
    return (
        template.replace("{DATASET}", name)
        .replace("{SPLIT}", split)
        .replace("{FILEFORMAT}", file_format)
        .replace("{SHARD_X_OF_Y}", f"{i:05d}-of-{n:05d}")
        .replace("{SHARD_INDEX}", f"{i:05d}")
        .replace("{NUM_SHARDS}", f"{n:05d}")
    )


def _split(root: Path, k: int, sp: Any, name: str, file_format: str) -> Split:
    """Split ``k`` of dataset_info.json, its shards inside ``root`` and its counts checked against the shards."""
    info = "dataset_info.json"
    if not isinstance(sp, dict):
        raise _bad(root, info, f"splits[{k}]", sp, "not a split (a JSON object)")
    split = sp.get("name")
    if not isinstance(split, str) or not _NAME.match(split):
        raise _bad(root, info, f"splits[{k}].name", split, "not a split name (letters, digits, '_', '-', '.')")
    field = f"split {split!r} shardLengths"
    raw = sp.get("shardLengths")
    if not isinstance(raw, list) or len(raw) > MAX_SHARDS:
        raise _bad(root, info, field, raw, f"not a list of up to {MAX_SHARDS} record counts")
    declared = []
    for i, value in enumerate(raw):
        n = _count(value)
        if n is None:
            raise _bad(root, info, f"{field}[{i}]", value, "not a number of records (a whole number >= 0)")
        declared.append(n)
    template = sp.get("filepathTemplate") or _DEFAULT_TEMPLATE
    tfield = f"split {split!r} filepathTemplate"
    if not isinstance(template, str) or len(template) > MAX_TEMPLATE_CHARS:
        raise _bad(root, info, tfield, template, f"not a file name template of up to {MAX_TEMPLATE_CHARS} characters")
    unknown = sorted({key for key in _PLACEHOLDER.findall(template) if key not in _TEMPLATE_KEYS})
    if unknown:
        raise _bad(root, info, tfield, template, f"not a TFDS template (it uses {{{unknown[0]}}})")
    shards: list[Path] = []
    for i in range(len(declared)):
        fname = _shard_name(template, name, split, file_format, i, len(declared))
        if not fname or "\0" in fname or Path(fname).is_absolute() or ".." in Path(fname).parts:
            raise _bad(root, info, tfield, template, f"naming {show(fname, 200)}, outside the dataset directory {root}")
        path = root / fname
        if not inside(root, path):
            raise MetadataError(
                f"{path} (shard {i} of split {split!r}, by its filepathTemplate) resolves to {path.resolve()}, outside "
                f"the dataset directory {root}: shards must lie in the directory; copy the shard there"
            )
        shards.append(path)
    missing = [p.name for p in shards if not p.is_file()]
    if missing:
        raise MetadataError(
            f"{root}: split {split} lists {len(shards)} shards but {len(missing)} are missing or not files "
            f"({', '.join(missing[:3])}{' ...' if len(missing) > 3 else ''}); download them or remove the split"
        )
    lengths, notes = [], []
    for i, (path, want) in enumerate(zip(shards, declared)):
        try:
            found = census(path)
        except TFRecordError as err:  # unreadable (permissions): the dataset fails as one input
            raise MetadataError(str(err)) from err
        if found.damage is None:  # every length field CRC-checked up to the clean end of the file
            if found.records < want:
                raise MetadataError(
                    f"{root / info}: {field}[{i}] says {want} records but {path.name} holds {found.records} (its "
                    f"records end cleanly at byte {found.size}): download the shard again if it was cut off at a "
                    "record boundary, else correct shardLengths"
                )
            if found.records > want:
                notes.append(
                    f"{root / info}: {field}[{i}] says {want} records but {path.name} holds {found.records}, each "
                    "framed and CRC-checked to the end of the file: all are read, and the split's episodes are "
                    "numbered by the records found; correct shardLengths"
                )
            lengths.append(found.records)
            continue
        # damaged at record found.records: the records before it are intact; after it, only the metadata knows
        # how many there were (they are listed, and each fails naming the damage)
        most = found.records + max(1, (found.size - found.stop) // _MIN_RECORD)
        if want > most:
            raise MetadataError(
                f"{root / info}: {field}[{i}] says {want} records but {path.name} ({found.size} bytes, damaged at byte "
                f"{found.stop}) cannot hold more than {most}; correct shardLengths or download the shard again"
            )
        if want <= found.records:  # what the metadata counts is intact; the damage lies after it
            notes.append(
                f"{path.name} is damaged after its {found.records} intact records (no record can be framed from "
                f"byte {found.stop} on) and {root / info} {field}[{i}] counts {want}: the {found.records} are read, "
                "the bytes after them are not"
            )
        lengths.append(max(want, found.records))
    return Split(split, tuple(shards), tuple(lengths), tuple(notes))


@lru_cache(maxsize=16)
def _load(root: Path, _stamp: tuple[int, ...]) -> RldsDataset:
    info = _json(root / "dataset_info.json", root)
    features = _json(root / "features.json", root)
    if not isinstance(info, dict) or not isinstance(features, dict):
        raise ReaderError(f"{root}: dataset_info.json and features.json must be JSON objects")
    file_format = info.get("fileFormat") or "tfrecord"
    if file_format != "tfrecord":
        raise ReaderError(
            f"{root}: its shards are {show(file_format)}; only tfrecord shards are read (convert them first)"
        )
    leaves: dict[str, Leaf] = {}
    if not isinstance(features.get("featuresDict"), dict) or STEPS not in (
        features["featuresDict"].get("features") or {}
    ):
        raise ReaderError(f"{root}/features.json has no 'steps' sequence: it is a TFDS dataset but not RLDS")
    _walk(features, "", leaves, False, root)
    if not any(leaf.in_steps for leaf in leaves.values()):
        raise ReaderError(f"{root}/features.json has no 'steps' sequence: it is a TFDS dataset but not RLDS")
    # from here the directory is an RLDS dataset: what is wrong with it fails it as one input (MetadataError)
    name = info.get("name") or root.parent.name
    if not isinstance(name, str) or not _NAME.match(name):
        raise _bad(root, "dataset_info.json", "name", name, "not a dataset name (letters, digits, '_', '-', '.')")
    version = info.get("version", "")
    if not isinstance(version, str) or len(version) > 100:
        raise _bad(root, "dataset_info.json", "version", version, "not a version string")
    raw_splits = info.get("splits", [])
    if not isinstance(raw_splits, list) or len(raw_splits) > MAX_SPLITS:
        raise _bad(root, "dataset_info.json", "splits", raw_splits, f"not a list of up to {MAX_SPLITS} splits")
    splits: dict[str, Split] = {}
    for k, sp in enumerate(raw_splits):
        split = _split(root, k, sp, name, file_format)
        if split.name in splits:
            raise _bad(root, "dataset_info.json", f"splits[{k}].name", split.name, "a split listed twice")
        splits[split.name] = split
    if not any(sum(sp.lengths) for sp in splits.values()):
        raise MetadataError(
            f"{root / 'dataset_info.json'}: its splits list no records ({', '.join(splits) or 'no splits'}): "
            f"there is no episode to convert; {_RESTORE}"
        )
    return RldsDataset(root, name, version, splits, leaves)


def _stamp(root: Path) -> tuple[int, ...]:
    out: list[int] = []
    for name in ("dataset_info.json", "features.json"):
        try:
            st = (root / name).stat()
        except OSError as err:
            raise ReaderError(f"{root / name} could not be read ({err.strerror})") from err
        out += [st.st_mtime_ns, st.st_size]
    return tuple(out)


def load(root: Path) -> RldsDataset:
    """The dataset at ``root`` (cached per modification time of its metadata). Every shard lies inside ``root``
    (symlinks resolved) and its records are counted against ``shardLengths``: a metadata file that is damaged or
    hostile, or disagrees with the shards, is a :class:`~huron_data.readers.episodic.MetadataError`."""
    root = Path(root)
    return _load(root.resolve(), _stamp(root))


def _trusted(address: EpisodeAddress) -> RldsDataset | None:
    """The dataset of ``address``; None for ``DIR#metadata`` or a dataset whose metadata cannot be trusted: its
    episode's name, size and digests then come from the metadata files, and opening it raises the error."""
    if address.selector == WHOLE_DATASET:
        return None
    try:
        return load(address.directory)
    except MetadataError:
        return None


def _metadata_files(address: EpisodeAddress) -> list[Path]:
    return [Path(address.directory) / n for n in ("dataset_info.json", "features.json")]


def addresses(root: Path) -> list[EpisodeAddress]:
    """Every episode, split by split in file order; a dataset with bad metadata is the one failing episode
    ``DIR#metadata`` (see :class:`~huron_data.readers.episodic.MetadataError`)."""
    try:
        ds = load(root)
    except MetadataError:
        return [EpisodeAddress(Path(root), "rlds", WHOLE_DATASET)]
    return [
        EpisodeAddress(Path(root), "rlds", f"{sp.name}:{i}")
        for sp in ds.splits.values()
        for i in range(sum(sp.lengths))
    ]


def _split_index(address: EpisodeAddress) -> tuple[str, int]:
    split, sep, index = address.selector.rpartition(":")
    if not sep or not index.isascii() or not index.isdigit() or len(index) > 18:
        raise ReaderError(f"{address}: an RLDS episode is addressed DIR#<split>:<index>, e.g. DIR#train:0")
    return split, int(index)


def episode_name(address: EpisodeAddress) -> str:
    ds = _trusted(address)
    if ds is None:
        root = Path(address.directory).resolve()
        label = root.parent.name if _VERSION.match(root.name) else root.name
        if address.selector == WHOLE_DATASET:
            return f"{label}_{WHOLE_DATASET}"
        split, index = _split_index(address)
        return f"{label}_{split}_{index:06d}"
    split, index = _split_index(address)
    return f"{ds.name}_{split}_{index:06d}"


def _record(ds: RldsDataset, address: EpisodeAddress) -> tuple[Path, int]:
    split, index = _split_index(address)
    return ds.locate(split, index)


def _file_size(path: Path) -> int:
    try:
        return path.stat().st_size
    except OSError:
        return 0


def _files(address: EpisodeAddress) -> list[Path]:
    ds = _trusted(address)
    return _metadata_files(address) if ds is None else [_record(ds, address)[0]]


def episode_size(address: EpisodeAddress) -> int:
    """The record's length; for a record that cannot be located (damaged shard) the shard's size, so that
    finding the episodes never fails: reading it does, in its own task, naming the shard."""
    ds = _trusted(address)
    if ds is None:
        return sum(_file_size(p) for p in _metadata_files(address))
    shard, record = _record(ds, address)
    try:
        return locate(shard, record).length
    except TFRecordError:
        return _file_size(shard)


def episode_mtime_ns(address: EpisodeAddress) -> int:
    return newest_mtime_ns(_files(address))


def episode_digest(address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
    """Digests of the record's bytes (of the whole shard when the record is damaged, of the metadata files when
    the dataset's metadata cannot be trusted: its identity for the failure record)."""
    ds = _trusted(address)
    data = b""
    if ds is None:
        for path in _metadata_files(address):
            try:
                with path.open("rb") as f:
                    data += f.read(MAX_METADATA_BYTES + 1)
            except OSError:
                pass
    else:
        shard, record = _record(ds, address)
        try:
            data = read_record(shard, locate(shard, record))
        except TFRecordError:
            try:
                data = shard.read_bytes()
            except OSError:
                pass
    fast = file_hasher()
    fast.update(data)
    sha = hashlib.sha256(data).hexdigest() if sha256 else None
    return len(data), episode_mtime_ns(address), fast.hexdigest(), sha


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
    want = np.float32 if leaf.dtype in _FLOATS else np.int64 if leaf.dtype in _INTS else None
    if want is not None and len(value) and value.dtype != want:  # TFDS: floats in a float_list, ints in an int64_list
        held = "floats" if value.dtype == np.float32 else "integers"
        raise ReaderError(
            f"{where}: feature {leaf.key} ({leaf.dtype}) holds {held}; the record is corrupt: download the shard again"
        )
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
        if leaf.kind == "unsupported":
            continue
        if key not in example:  # TFDS writes every feature of features.json into every record
            raise ReaderError(
                f"{where} lacks feature {key}, which {ds.root}/features.json declares; the record is corrupt: "
                "download the shard again"
            )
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
    """One RLDS episode as a source of decoded values (see :mod:`huron_data.readers.episodic`)."""
    ds = load(address.directory)  # a dataset with bad metadata raises its MetadataError here, in its own task
    if address.selector == WHOLE_DATASET:
        raise ReaderError(
            f"{address}: the dataset's metadata reads now; convert {address.directory} itself to list its episodes"
        )
    split, index = _split_index(address)
    shard, record = ds.locate(split, index)
    where = f"{shard} record {record} (episode {split}:{index})"
    data = read_record(shard, locate(shard, record))
    steps, episode, n = decode_episode(ds, data, where)
    if n == 0:
        raise ReaderError(f"{where} holds no steps; there is nothing to convert (download the shard again)")
    period = spec.period_ns
    times = np.arange(n, dtype=np.int64) * period
    labels = {"source_episode": f"{ds.name}:{split}:{index}"}
    for name, value in episode.items():
        texts = _text(value)
        if len(texts) == 1:
            labels[name] = texts[0]
    warnings: list[str] = list(ds.splits[split].warnings)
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

    def step_values() -> Iterator[tuple[int, str, StepValue]]:
        frames = [(topic, topic.strip("/"), data, fmt) for topic, data, fmt in images]
        for k in range(n):
            t = int(times[k])
            for topic, frame_id, data, fmt in frames:
                yield t, topic, Encoded(t, frame_id, fmt, data[k])
            for topic, xs, ys, yaws in poses:
                yield t, topic, Pose.planar(t, xs[k], ys[k], yaws[k])
            if actions:
                yield t, ACTIONS_TOPIC, Actions(tuple((name, v[k]) for name, v in actions))

    return EpisodeSource(
        Path(str(address)),
        keys,
        EpisodeSteps(times, spec.rate_hz or 1e9 / period, topics, step_values(), labels, warnings),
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


def dataset_name(directory: Path) -> str:
    """dataset_info.json's name, else the directory above the version directory (TFDS's DATA_DIR/<name>/<version>)."""
    try:
        info = json.loads((Path(directory) / "dataset_info.json").read_text())
    except (OSError, ValueError):
        info = {}
    name = info.get("name") if isinstance(info, dict) else None  # the reader says what is wrong with the file
    return str(name or Path(directory).parent.name)


class RldsReader(EpisodeReader):
    """RLDS datasets as TFDS writes them (the episode dataset kind ``rlds``)."""

    kind = "rlds"
    title = "an RLDS dataset"
    builtin_profile = "oxe_sac_son"

    def load(self, directory: Path) -> RldsDataset:
        return load(directory)

    def addresses(self, root: Path) -> list[EpisodeAddress]:
        return addresses(root)

    def dataset_name(self, directory: Path) -> str:
        return dataset_name(directory)

    def episode_name(self, address: EpisodeAddress) -> str:
        return episode_name(address)

    def episode_size(self, address: EpisodeAddress) -> int:
        return episode_size(address)

    def episode_mtime_ns(self, address: EpisodeAddress) -> int:
        return episode_mtime_ns(address)

    def episode_digest(self, address: EpisodeAddress, sha256: bool) -> tuple[int, int, str, str | None]:
        return episode_digest(address, sha256)

    def open_episode(self, address: EpisodeAddress, steps: StepsSpec, keys: _KeyCounter) -> EpisodeSource:
        return open_episode(address, steps, keys)


__all__ = [
    "Leaf",
    "RldsDataset",
    "RldsReader",
    "addresses",
    "dataset_name",
    "decode_episode",
    "iter_episodes",
    "load",
    "open_episode",
]
