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
