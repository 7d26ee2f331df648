"""Run a script of tests/peers in the peers venv (.venv-peers, made by .ci/setup) and return its JSON."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
PEERS_PYTHON = ROOT / ".venv-peers" / "bin" / "python"
SCRIPTS = Path(__file__).resolve().parent


def run_peer(script: str, *args: str, tmp_path: Path, pythonpath: str = "", timeout: int = 300) -> Any:
    """``.venv-peers/bin/python tests/peers/<script> ARGS --json FILE``; the test fails if the venv is missing."""
    if not PEERS_PYTHON.exists():
        pytest.fail(
            f"the peers venv {PEERS_PYTHON.parent.parent} is missing: run `bash .ci/setup` (it installs "
            "tensorflow-datasets and lerobot-dataset there for the interop checks)"
        )
    out = tmp_path / f"{Path(script).stem}.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(SCRIPTS), pythonpath) if p)}
    env.pop("PYTHONHOME", None)
    proc = subprocess.run(
        [str(PEERS_PYTHON), str(SCRIPTS / script), *args, "--json", str(out)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-4000:])
        pytest.fail(f"{script} failed in the peers venv (exit {proc.returncode}): {proc.stderr.strip()[-800:]}")
    return json.loads(out.read_text())
