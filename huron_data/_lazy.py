"""Lazy re-exports for the package ``__init__`` files: names resolve to their module on first use.

Each ``__init__.py`` declares ``_LAZY = {"Name": "huron_data.module"}`` and ends with
``__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())``, so importing a package
never imports its heavy parts (torch, OpenCV, Ray) until a name that needs them is used.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any


def lazy_exports(
    package: str, table: Mapping[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module-level ``__getattr__`` and ``__dir__`` of ``package`` for the names in ``table``."""

    def __getattr__(name: str) -> Any:
        if name in table:
            value = getattr(import_module(table[name]), name)
            namespace[name] = value  # resolved once
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__


def skip_pandas_probe() -> None:
    """Answer pyarrow's one "is pandas installed?" look without importing pandas, in processes huron-data owns.

    pyarrow imports pandas the first time it builds an array from Python or NumPy values, only to check whether
    they are pandas objects: 0.2-0.4 s, about a fifth of converting a 1 GB bag, in every process where pandas is
    installed (it usually is, beside Ray or Rerun). huron-data never hands pyarrow pandas objects. So, unless
    pandas is imported already, the look is made here with ``import pandas`` failing, and then pandas is
    importable again: pyarrow looks again, and imports it, when pandas is really asked for (``to_pandas``,
    ``Table.from_pandas``). Called by the command line and by the runner's worker processes, never inside a
    user's own process."""
    import sys

    if "pandas" in sys.modules:
        return
    import pyarrow as pa

    blocker = _Unimportable("pandas")
    sys.meta_path.insert(0, blocker)
    try:
        pa.array([0])  # the look
    finally:
        sys.meta_path.remove(blocker)


class _Unimportable:
    """A meta path finder under which importing one top-level module raises ``ModuleNotFoundError``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> None:
        if fullname == self.name:
            raise ModuleNotFoundError(f"{fullname} is not imported for pyarrow's probe", name=fullname)
        return None
