"""Session data for the torch adapter tests: a synthetic dataset with a pedestrians table and a simulation.

The pedestrians table is written through the dataset's own writer from the synthetic
ground truth (world frame -> odom frame through the episode's T_world_odom), so the
tests exercise real converted data end to end.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from huron_data.format.reader import Dataset
from huron_data.sim.synth import synthesize
from tests.torchdata.helpers import pedestrians_from_truth

N_EPISODES = 3
MINUTES = 1.0


@pytest.fixture(scope="session")
def synth_dataset(tmp_path_factory) -> Path:
    from huron_data.convert import ConvertOptions, run_convert

    base = tmp_path_factory.mktemp("torch_synth")
    bags = synthesize(
        base / "synth", episodes=N_EPISODES, minutes=MINUTES, seed=0, fmt="ros1", workers=2, progress=False
    )
    root = base / "ds"
    sizes = {"spherical": (256, 128), "fisheye": (160, 120)}
    report = run_convert(root, ConvertOptions(inputs=bags, image_sizes=sizes, workers=2), progress=False)
    if not report.ok:
        raise RuntimeError(f"synthetic conversion failed: {[o.reason for o in report.failed]}")
    ds = Dataset(root)
    for eid in ds.episode_ids:
        truth_dir = base / "synth" / f"{eid}.truth"
        ds.write_table("pedestrians", pedestrians_from_truth(ds, eid, truth_dir), eid)
    return root


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory) -> Path:
    from huron_data.sim.simulate import SimulateOptions, run_simulate

    out = tmp_path_factory.mktemp("torch_sim")
    run_simulate(out, SimulateOptions(n_scenarios=200, seed=0), progress=False)
    return out


@pytest.fixture(scope="session")
def bare_dataset(tmp_path_factory) -> Path:
    """One short episode, converted without a pedestrians table (so also without chained pairs)."""
    from huron_data.convert import ConvertOptions, run_convert

    base = tmp_path_factory.mktemp("torch_bare")
    bags = synthesize(base / "synth", episodes=1, minutes=0.4, seed=1, fmt="ros1", workers=1, progress=False)
    root = base / "ds"
    report = run_convert(root, ConvertOptions(inputs=bags, image_sizes={"spherical": (256, 128)}), progress=False)
    if not report.ok:
        raise RuntimeError(f"synthetic conversion failed: {[o.reason for o in report.failed]}")
    return root
