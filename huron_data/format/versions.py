"""The format-version policy: every on-disk document huron-data writes says what it is and which version.

One :class:`DocumentFormat` per kind of output (the dataset manifest, the
social-force simulation, the synthetic world's truth, an export marker). A
writer stamps ``{"format": NAME, "format_version": CURRENT}``; a reader calls
:meth:`DocumentFormat.check`, which accepts the versions in ``readable`` and
otherwise raises one error that names the file, the version found, the versions
this huron-data reads and what to do.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from huron_data import __version__
from huron_data.errors import DatasetError


@dataclass(frozen=True)
class DocumentFormat:
    """A named, versioned document kind."""

    name: str
    current: int
    readable: frozenset[int]
    remedy: str  # what to do with a document this version cannot read, e.g. "re-convert it with ..."

    def stamp(self) -> dict[str, Any]:
        """The two fields every document of this kind starts with."""
        return {"format": self.name, "format_version": self.current}

    def check(self, doc: Any, where: Path | str) -> int:
        """The version of ``doc`` (a parsed JSON object), or a :class:`DatasetError` saying why it cannot be read."""
        if not isinstance(doc, Mapping) or doc.get("format") != self.name:
            found = doc.get("format") if isinstance(doc, Mapping) else type(doc).__name__
            raise DatasetError(
                f"{where} is not a {self.name} document (field 'format' is {found!r}, not {self.name!r})"
            )
        version = doc.get("format_version")
        if isinstance(version, int) and not isinstance(version, bool) and version in self.readable:
            return version
        readable = ", ".join(f"v{v}" for v in sorted(self.readable))
        if isinstance(version, int) and not isinstance(version, bool) and version > max(self.readable):
            raise DatasetError(
                f"{where} is {self.name} v{version}, newer than huron-data {__version__} reads ({readable}); "
                "upgrade with `pip install -U huron-data`"
            )
        raise DatasetError(
            f"{where} is {self.name} version {version!r}; huron-data {__version__} reads {readable}: {self.remedy}"
        )


DATASET = DocumentFormat("huron-dataset", 2, frozenset({2}), "re-convert it with `huron-data convert`")
SIMULATION = DocumentFormat("huron-sim", 1, frozenset({1}), "regenerate it with `huron-data simulate`")
SYNTH_TRUTH = DocumentFormat("huron-synth", 2, frozenset({2}), "regenerate it with `huron-data synth`")
EXPORT = DocumentFormat("huron-export", 1, frozenset({1}), "export again into a new directory")

__all__ = ["DATASET", "EXPORT", "SIMULATION", "SYNTH_TRUTH", "DocumentFormat"]
