"""The package ships its schemas, and the architecture rules hold."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import yaml

import huron_data
from huron_data.format.schema import table_spec
from huron_data.resources import msg_dir, profile_path, schemas_root

PACKAGE = Path(huron_data.__file__).resolve().parent


def test_schemas_profiles_and_msgs_are_shipped():
    root = schemas_root()
    tables = sorted(p.stem for p in (root / "tables").glob("*.yaml"))
    for name in ("odometry", "scan", "bumper", "ar_detections", "cmd_vel", "frames", "episodes", "pedestrians"):
        assert name in tables
    for name in tables:
        assert table_spec(name).fields, name
    assert (msg_dir() / "ca_msgs" / "Bumper.msg").read_text().startswith("Header header")
    assert "AlvarMarker[] markers" in (msg_dir() / "ar_track_alvar_msgs" / "AlvarMarkers.msg").read_text()
    assert yaml.safe_load(profile_path("huron").read_text())["roles"]["odometry"]
    assert (root / "manifest.schema.json").is_file()
    if "site-packages" in str(PACKAGE):  # installed from the wheel: everything inside the package
        assert str(root).startswith(str(PACKAGE))


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_torch_adapters_import_torch_and_nothing_imports_the_cli():
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(PACKAGE).as_posix()
        imported = _imports(path)
        assert "cli" not in imported, f"{rel} imports the CLI"
        if not rel.startswith("torchdata/"):
            assert "torch" not in imported, f"{rel} imports torch"


def test_importing_the_package_and_converting_need_no_torch():
    code = (
        "import sys, huron_data, huron_data.convert, huron_data.readers, huron_data.format.reader\n"
        "import cli.main\n"
        "assert 'torch' not in sys.modules, 'torch was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
