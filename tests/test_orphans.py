"""A killed driver's workers die with it and never commit (issue 20: orphaned workers)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from huron_data import Dataset
from huron_data.convert import convert
from huron_data.format.io import FAULT_ENV
from huron_data.sim.synth import synthesize


def _children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        out.extend(int(x) for x in text)
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc to find the workers")
def test_workers_of_a_killed_driver_die_and_commit_nothing(tmp_path):
    bags = synthesize(tmp_path / "rec", episodes=2, minutes=0.2, seed=3, progress=False)
    root = tmp_path / "ds"
    assert convert(bags, root, progress=False).ok
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file()}
    env = {**os.environ, FAULT_ENV: "slow:4"}  # every commit waits 4 s: the driver is killed meanwhile
    driver = subprocess.Popen(
        [sys.executable, "-c", "from cli.main import main; main()", "pedestrians", str(root), "--detector", "lidar"]
        + ["-j", "2", "--no-progress"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    workers: list[int] = []
    deadline = time.monotonic() + 60
    while len(workers) < 2 and time.monotonic() < deadline and driver.poll() is None:
        workers = [c for c in _children(driver.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()]
        time.sleep(0.05)
    assert len(workers) == 2, "the driver started no two workers"
    time.sleep(1.0)  # the workers are at work (each commit of theirs waits 4 s)
    driver.send_signal(signal.SIGKILL)
    driver.wait(timeout=10)
    gone_by = time.monotonic() + 3
    while any(_alive(w) for w in workers) and time.monotonic() < gone_by:
        time.sleep(0.05)
    assert not any(_alive(w) for w in workers), "a worker outlived its driver"
    time.sleep(4.5)  # past the commit a surviving worker would have made
    after = {p: p.stat().st_mtime_ns for p in root.rglob("*") if p.is_file() and not p.name.startswith(".")}
    new = sorted(str(p.relative_to(root)) for p in after if p not in before or after[p] != before[p])
    assert new == [], f"written after the driver died: {new}"
    ds = Dataset(root)
    assert "pedestrians" not in ds.manifest.derived
    assert not any(ds.has_table("pedestrians", e) for e in ds.episode_ids)
