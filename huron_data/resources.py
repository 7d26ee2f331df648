"""Access to the files shipped in ``schemas/`` (installed as ``huron_data._schemas``).

Works from a source checkout, an editable install and a wheel alike.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from huron_data.errors import UsageError


def schemas_root() -> Path:
    """The directory that holds the declared tables, message definitions and profiles."""
    try:
        root = resources.files("huron_data._schemas")
    except ModuleNotFoundError:  # a bare source tree that was never installed
        root = Path(__file__).resolve().parent.parent / "schemas"
    return Path(str(root))


def table_schema_path(name: str) -> Path:
    path = schemas_root() / "tables" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (schemas_root() / "tables").glob("*.yaml"))
        raise UsageError(f"no declared table schema {name!r}; known tables: {', '.join(known)}")
    return path


def manifest_schema_path() -> Path:
    """The JSON Schema of ``manifest.json``."""
    return schemas_root() / "manifest.schema.json"


def msg_dir() -> Path:
    """Root of the shipped ``.msg`` files, laid out as ``<package>/<Type>.msg``."""
    return schemas_root() / "msg"


def profile_path(name_or_path: str | Path) -> Path:
    """A profile given by built-in name (``huron``) or by file path."""
    candidate = Path(name_or_path)
    if candidate.suffix in {".yaml", ".yml"} or candidate.exists():
        if not candidate.is_file():
            raise UsageError(f"profile file {candidate} does not exist; pass a YAML profile or a built-in name")
        return candidate
    path = schemas_root() / "profiles" / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (schemas_root() / "profiles").glob("*.yaml"))
        raise UsageError(
            f"unknown profile {name_or_path!r}; built-in profiles: {', '.join(known)}; or give a YAML profile's path"
        )
    return path
