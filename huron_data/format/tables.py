"""Streaming Parquet writers for declared tables: rows are buffered per column and
flushed in row groups, so memory stays flat however long the recording is."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from huron_data.errors import SchemaError
from huron_data.format.schema import table_spec


class TableWriter:
    """Append rows (dicts) or columns to a declared table; ``close()`` finishes the file.

    Fields typed ``fixed_size_list<T>[*]`` take their size from the first row; a
    later row of another size raises :class:`SchemaError` naming the field.
    """

    def __init__(self, path: Path, name: str, row_group_rows: int = 4096, compression: str = "zstd"):
        self.path = Path(path)
        self.name = name
        self.spec = table_spec(name)
        self.row_group_rows = row_group_rows
        self.compression = compression
        self._cols: dict[str, list[Any]] = {f.name: [] for f in self.spec.fields}
        self._list_fields = {f.name for f in self.spec.fields if "[*]" in f.type}
        self._list_sizes: dict[str, int] = {}
        self._writer: pq.ParquetWriter | None = None
        self._schema: pa.Schema | None = None
        self.rows = 0
        self._pending = 0

    def append(self, row: dict[str, Any]) -> None:
        for name in self._list_fields:
            n = len(row[name])
            size = self._list_sizes.setdefault(name, n)
            if n != size:
                raise SchemaError(
                    f"{self.name}.{name}: row {self.rows} has {n} elements, earlier rows {size}; "
                    "a stream must keep its size within one recording"
                )
        for name, col in self._cols.items():
            col.append(row.get(name))
        self.rows += 1
        self._pending += 1
        if self._pending >= self.row_group_rows:
            self.flush()

    def _schema_now(self) -> pa.Schema:
        if self._schema is None:
            sizes = {name: self._list_sizes.get(name, 0) for name in self._list_fields}
            self._schema = self.spec.arrow_schema(**sizes)
        return self._schema

    def flush(self) -> None:
        """Write the buffered rows as one row group."""
        if self._pending == 0 and self._writer is not None:
            return
        schema = self._schema_now()
        arrays = []
        for field in schema:
            values = self._cols[field.name]
            if pa.types.is_fixed_size_list(field.type):
                size = field.type.list_size
                flat = (
                    np.concatenate([np.asarray(v, dtype=field.type.value_type.to_pandas_dtype()) for v in values])
                    if values
                    else np.empty(0, dtype=np.float32)
                )
                arrays.append(pa.FixedSizeListArray.from_arrays(pa.array(flat, type=field.type.value_type), size))
            else:
                arrays.append(pa.array(values, type=field.type))
        batch = pa.Table.from_arrays(arrays, schema=schema)
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, schema, compression=self.compression, write_page_checksum=True)
        self._writer.write_table(batch)
        for col in self._cols.values():
            col.clear()
        self._pending = 0

    def close(self) -> int:
        """Write what is buffered and finish the file (an empty table when no row came); returns the rows."""
        self.flush()
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        return self.rows

    def abort(self) -> None:
        """Close the file after an error (the caller removes it)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
