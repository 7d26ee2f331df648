"""A small synthetic world for the viewer tests: 2 episodes x 30 s, converted, with pedestrians (LiDAR + HOG camera
boxes), chains and the graph; and a copy taken right after conversion (no processor outputs) for the bad-input tests.

Rerun's usage analytics are turned off before any test runs; the web-viewer test's browser resolves no host but
127.0.0.1, so nothing leaves the machine.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest


def rerun_cli() -> str:
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


@pytest.fixture(scope="session", autouse=True)
def rerun_analytics_off() -> None:
    if importlib.util.find_spec("rerun_cli") is None:
        return  # no Rerun here: its tests skip themselves
    done = subprocess.run([rerun_cli(), "analytics", "disable"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    config = subprocess.run([rerun_cli(), "analytics", "config"], capture_output=True, text=True, timeout=60)
    assert '"analytics_enabled": false' in config.stdout, config.stdout


@pytest.fixture(scope="session")
def viewer_world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    from huron_data.convert import convert
    from huron_data.processors.chain.options import ChainOptions
    from huron_data.processors.chain.pipeline import run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians.options import PedestriansOptions
    from huron_data.processors.pedestrians.pipeline import run_pedestrians
    from huron_data.sim.synth import synthesize

    base = tmp_path_factory.mktemp("viewer_world")
    bags = synthesize(base / "recordings", episodes=2, minutes=0.5, seed=0, fmt="ros1", workers=1, progress=False)
    root = base / "dataset"
    report = convert(
        bags, str(root), image_sizes={"spherical": (256, 128), "fisheye": (160, 120)}, workers=1, progress=False
    )
    assert report.ok, report.results
    bare = base / "bare_dataset"
    shutil.copytree(root, bare)
    peds = run_pedestrians(
        root,
        PedestriansOptions(detector="fused", camera_detector="hog", frame_step=6, camera_gate_m=0.0),
        progress=False,
    )
    peds.raise_for_failures()
    run_chain(root, ChainOptions(materialize=2), progress=False).raise_for_failures()
    run_graph(root, GraphOptions(), progress=False).raise_for_failures()
    return {"dataset": root, "bare": bare, "recordings": base / "recordings"}
