"""synth and simulate killed at every commit point: what is there is whole, and a rerun completes it."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from huron_data.errors import DatasetError
from huron_data.format.io import FAULT_ENV, is_leftover_temp
from huron_data.sim.simulate import load_simulation
from huron_data.sim.synth import load_truth

CLI = [sys.executable, "-c", "from cli.main import main; main()"]


def _run(args: list[str], fault: str | None = None) -> int:
    env = {**os.environ, **({FAULT_ENV: fault} if fault else {})}
    env.pop(FAULT_ENV, None) if fault is None else None
    return subprocess.run([*CLI, *args], env=env, capture_output=True, timeout=300).returncode


def _files(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != ".writer.lock"
    }


def _count_commits(args: list[str], tmp_path: Path) -> int:
    log = tmp_path / "commits.log"
    assert _run(args, f"log:{log}") == 0
    return len(log.read_text().splitlines())


SYNTH = ["synth", "--episodes", "2", "--minutes", "0.05", "--seed", "2", "--no-progress"]
SIMULATE = ["simulate", "--scenarios", "12", "--seed", "1", "--no-progress"]


@pytest.mark.parametrize("command", ["synth", "simulate"])
def test_killed_at_every_commit_then_rerun(command, tmp_path):
    base = SYNTH if command == "synth" else SIMULATE
    clean = tmp_path / "clean"
    n = _count_commits([*base, "-o", str(clean)], tmp_path)
    assert n >= 3
    want = _files(clean)
    for k in range(1, n + 1):
        out = tmp_path / f"k{k}"
        assert _run([*base, "-o", str(out)], f"rename:{k}") == -9, f"no commit {k} of {n}"
        if command == "synth":  # every recording there has its truth, both whole
            for bag in out.glob("episode_*.bag"):
                truth = out / f"{bag.stem}.truth"
                assert truth.is_dir(), f"{bag.name} without its truth after a kill at commit {k}"
                load_truth(truth)
                assert _files(out)[bag.name] == want[bag.name]
        else:  # the simulation reads as the new one, or says it is not whole
            try:
                table, _ = load_simulation(out)
                assert table.num_rows > 0
            except DatasetError as err:
                assert "regenerate it with `huron-data simulate" in str(err)
        assert _run([*base, "-o", str(out)]) == 0, f"the rerun after a kill at commit {k} of {n} failed"
        got = _files(out)
        assert not [f for f in got if is_leftover_temp(Path(f).name) or ".partial_" in f], got
        if command == "synth":
            assert got == want, f"rerun after commit {k}: {sorted(set(got.items()) ^ set(want.items()))[:4]}"
        else:
            assert {f: h for f, h in got.items() if not f.endswith(".png")} == {
                f: h for f, h in want.items() if not f.endswith(".png")
            }
