"""Declared table schemas: loading ``schemas/tables/*.yaml`` and checking tables against them.

A declaration lists fields with a type string, nullability, unit and description.
Type strings: ``bool``, ``int8..int64``, ``uint8..uint64``, ``float32``, ``float64``,
``string``, ``binary``, ``list<T>``, ``map<K, V>`` (e.g. frames per camera),
``fixed_size_list<T>[N]`` where ``N`` may be ``*`` when the size is fixed per table
but depends on the recording (scan beams).

The tables huron-data writes are declared in ``schemas/tables``; a table of an
extension (a new role writer, a new processor) is declared with
:func:`register_table_spec`, e.g. ``register_table_spec(load_table_spec("notes.yaml"))``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pyarrow as pa
import yaml

from huron_data.errors import SchemaError
from huron_data.resources import schemas_root, table_schema_path

_BASE = {
    "bool": pa.bool_(),
    "int8": pa.int8(),
    "int16": pa.int16(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "uint8": pa.uint8(),
    "uint16": pa.uint16(),
    "uint32": pa.uint32(),
    "uint64": pa.uint64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "string": pa.string(),
    "binary": pa.binary(),
}
_LIST = re.compile(r"^list<(.+)>$")
_MAP = re.compile(r"^map<(.+)>$")
_FIXED = re.compile(r"^fixed_size_list<(.+)>\[(\*|\d+)\]$")


@dataclass(frozen=True)
class FieldSpec:
    name: str
    type: str
    nullable: bool
    unit: str
    description: str


@dataclass(frozen=True)
class TableSpec:
    name: str
    description: str
    fields: tuple[FieldSpec, ...]

    @property
    def names(self) -> list[str]:
        return [f.name for f in self.fields]

    def arrow_schema(self, **list_sizes: int) -> pa.Schema:
        """The Arrow schema; ``list_sizes`` gives the size of each ``[*]`` field by name."""
        return pa.schema(
            [pa.field(f.name, _arrow_type(f.type, list_sizes.get(f.name)), nullable=f.nullable) for f in self.fields]
        )


def _map_parts(type_str: str) -> tuple[str, str] | None:
    """``(K, V)`` of ``map<K, V>`` (split at the top-level comma), else None."""
    m = _MAP.match(type_str)
    if not m:
        return None
    inner, depth = m.group(1), 0
    for i, ch in enumerate(inner):
        depth += {"<": 1, ">": -1}.get(ch, 0)
        if ch == "," and depth == 0:
            return inner[:i].strip(), inner[i + 1 :].strip()
    raise SchemaError(f"type {type_str!r} needs a key and a value type, like map<string, int64>")


def _arrow_type(type_str: str, size: int | None = None) -> pa.DataType:
    type_str = type_str.strip()
    if type_str in _BASE:
        return _BASE[type_str]
    m = _FIXED.match(type_str)
    if m:
        n = m.group(2)
        if n == "*":
            if size is None:
                raise SchemaError(f"type {type_str} needs its list size at write time")
            return pa.list_(_arrow_type(m.group(1)), int(size))
        return pa.list_(_arrow_type(m.group(1)), int(n))
    kv = _map_parts(type_str)
    if kv is not None:
        return pa.map_(_arrow_type(kv[0]), _arrow_type(kv[1]))
    m = _LIST.match(type_str)
    if m:
        return pa.list_(_arrow_type(m.group(1)))
    raise SchemaError(f"unknown type string {type_str!r} in a schema declaration")


_REGISTERED: dict[str, TableSpec] = {}


def load_table_spec(path: Path | str) -> TableSpec:
    """A table declaration read from a YAML file (the format of ``schemas/tables/*.yaml``)."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
        fields = tuple(
            FieldSpec(
                name=f["name"],
                type=f["type"],
                nullable=bool(f.get("nullable", False)),
                unit=str(f.get("unit", "")),
                description=str(f.get("description", "")),
            )
            for f in doc["fields"]
        )
    except (OSError, yaml.YAMLError, KeyError, TypeError) as err:
        problem = f"{type(err).__name__}: {err}"
        raise SchemaError(f"table declaration {path} is unreadable ({problem}); fix the file") from err
    spec = TableSpec(name=doc.get("name", path.stem), description=doc.get("description", ""), fields=fields)
    for f in spec.fields:
        if "[*]" not in f.type:
            _arrow_type(f.type)  # an unknown type string fails here, naming itself
    return spec


def register_table_spec(spec: TableSpec) -> TableSpec:
    """Declare a table of an extension (in this process); a name huron-data already declares is refused."""
    declared = {p.stem for p in (schemas_root() / "tables").glob("*.yaml")}
    if spec.name in declared:
        raise SchemaError(f"table {spec.name!r} is declared by huron-data (schemas/tables); choose another name")
    _REGISTERED[spec.name] = spec
    return spec


def table_spec(name: str) -> TableSpec:
    """The declared schema of table ``name``: ``schemas/tables/<name>.yaml`` or one registered by an extension."""
    if name in _REGISTERED:
        return _REGISTERED[name]
    return _shipped_spec(name)


@cache
def _shipped_spec(name: str) -> TableSpec:
    return load_table_spec(table_schema_path(name))


def _type_matches(declared: str, actual: pa.DataType) -> bool:
    m = _FIXED.match(declared)
    if m:
        return (
            pa.types.is_fixed_size_list(actual)
            and (m.group(2) == "*" or actual.list_size == int(m.group(2)))
            and _type_matches(m.group(1), actual.value_type)
        )
    kv = _map_parts(declared)
    if kv is not None:
        return (
            pa.types.is_map(actual) and _type_matches(kv[0], actual.key_type) and _type_matches(kv[1], actual.item_type)
        )
    m = _LIST.match(declared)
    if m:
        return pa.types.is_list(actual) and _type_matches(m.group(1), actual.value_type)
    if declared == "string":
        return (
            pa.types.is_string(actual)
            or pa.types.is_large_string(actual)
            or (pa.types.is_dictionary(actual) and pa.types.is_string(actual.value_type))
        )
    return _BASE[declared] == actual


def schema_problems(schema: pa.Schema, name: str, where: str = "") -> list[str]:
    """Every mismatch between ``schema`` and the declaration of table ``name`` (empty if none)."""
    spec = table_spec(name)
    label = f"{where}: " if where else ""
    problems = []
    actual = {f.name: f for f in schema}
    for f in spec.fields:
        if f.name not in actual:
            problems.append(f"{label}table {name!r} lacks declared column {f.name!r}")
            continue
        if not _type_matches(f.type, actual[f.name].type):
            problems.append(f"{label}table {name!r} column {f.name!r} is {actual[f.name].type}, declared {f.type}")
    for extra in set(actual) - set(spec.names):
        problems.append(f"{label}table {name!r} has undeclared column {extra!r}")
    return problems


def parquet_problems(path: Path | str, name: str, where: str = "") -> list[str]:
    """Schema mismatches and nulls in non-nullable columns of a Parquet file, read from its
    footer (schema and row-group statistics) without loading the data."""
    import pyarrow.parquet as pq

    pf = pq.ParquetFile(path)
    problems = schema_problems(pf.schema_arrow, name, where)
    label = f"{where}: " if where else ""
    spec = table_spec(name)
    required = {f.name for f in spec.fields if not f.nullable}
    meta = pf.metadata
    for rg in range(meta.num_row_groups):
        group = meta.row_group(rg)
        for ci in range(group.num_columns):
            col = group.column(ci)
            top = col.path_in_schema.split(".")[0]
            stats = col.statistics
            nulls = stats is not None and stats.has_null_count and stats.null_count
            if top in required and nulls and "." not in col.path_in_schema:
                problems.append(f"{label}table {name!r} column {top!r} has nulls but is declared non-nullable")
    return sorted(set(problems))


def check_table(table: pa.Table, name: str, where: str = "") -> None:
    """Raise :class:`SchemaError` listing every mismatch between ``table`` and its declaration."""
    problems = schema_problems(table.schema, name, where)
    spec = table_spec(name)
    for f in spec.fields:
        if not f.nullable and f.name in table.column_names and table.column(f.name).null_count:
            label = f"{where}: " if where else ""
            problems.append(f"{label}table {name!r} column {f.name!r} has nulls but is declared non-nullable")
    if problems:
        raise SchemaError("; ".join(problems))


def empty_table(name: str, **list_sizes: int) -> pa.Table:
    """A zero-row table with the declared schema (``[*]`` lists default to size 0)."""
    spec = table_spec(name)
    sizes = {f.name: list_sizes.get(f.name, 0) for f in spec.fields if "[*]" in f.type}
    return spec.arrow_schema(**sizes).empty_table()


__all__ = [
    "FieldSpec",
    "TableSpec",
    "check_table",
    "empty_table",
    "load_table_spec",
    "parquet_problems",
    "register_table_spec",
    "schema_problems",
    "table_spec",
]
