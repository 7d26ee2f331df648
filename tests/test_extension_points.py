"""A new stage written against the public API alone: options, one per-episode function, the shared loop.

This is what adding a processor costs (docs/FORMAT.md, "Adding a stage"): it proves that
the options base, the one runner, the manifest's typed ``derived`` entries and the report
shape are enough, serially and on the process pool.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from huron_data.errors import ProcessingError
from huron_data.format.meta import DerivedEntry
from huron_data.format.reader import Dataset
from huron_data.runner import LocalExecutor
from huron_data.stage import EpisodeStage, OptionError, StageOptions, StageReport, how, run_episode_stage


@dataclass(frozen=True)
class SpeedOptions(StageOptions):
    """Mean and peak forward speed of every episode above ``min_speed``."""

    min_speed: float = 0.0
    workers: int = how(1)

    def validate(self) -> None:
        if not self.min_speed >= 0:
            self.fail("min_speed", f"must be >= 0 m/s, got {self.min_speed}")


@dataclass
class SpeedReport(StageReport):
    stage = "speed"


def speed_of_episode(root: str, episode_id: str, options: SpeedOptions) -> dict:
    frames = Dataset(root).table("frames", episode_id, columns=["v"]).drop_null()
    if frames.num_rows < 2:
        raise ProcessingError(f"episode {episode_id!r} has no frames with a speed to measure")
    v = np.abs(frames["v"].to_numpy())
    v = v[v >= options.min_speed]
    return {"mean_mps": float(v.mean()) if len(v) else 0.0, "max_mps": float(v.max()) if len(v) else 0.0}


SPEED = EpisodeStage(
    name="speed",
    work=speed_of_episode,
    is_done=lambda ds, eid: True,
    summarize=lambda eps: {"episodes": len(eps), "max_mps": max((e["max_mps"] for e in eps.values()), default=0.0)},
)


def run_speed(dataset, options: SpeedOptions, *, progress: bool = False, force: bool = False) -> SpeedReport:
    return run_episode_stage(
        SPEED,
        dataset,
        options,
        SpeedReport(Dataset(dataset).root),
        force=force,
        executor=LocalExecutor(options.workers),
        progress=progress,
    )


def test_a_new_stage_runs_records_and_skips(tiny_dataset):
    report = run_speed(tiny_dataset, SpeedOptions())
    assert report.ok and len(report.done) == 2 and not report.skipped
    ds = Dataset(tiny_dataset)
    entry = ds.manifest.derived["speed"]
    assert isinstance(entry, DerivedEntry) and entry.options == {"min_speed": 0.0}
    assert set(entry.episodes) == set(ds.episode_ids)
    for eid in ds.episode_ids:
        v = np.abs(ds.table("frames", eid)["v"].drop_null().to_numpy())
        assert entry.episodes[eid]["max_mps"] == pytest.approx(float(v.max()))
    assert entry.summary["max_mps"] == pytest.approx(max(e["max_mps"] for e in entry.episodes.values()))

    again = run_speed(tiny_dataset, SpeedOptions())
    assert len(again.skipped) == 2 and not again.done
    pooled = run_speed(tiny_dataset, SpeedOptions(workers=2), force=True)
    assert {r.episode_id: r.value for r in pooled.done} == {r.episode_id: r.value for r in report.done}

    other = run_speed(tiny_dataset, SpeedOptions(min_speed=0.1))
    assert len(other.done) == 2  # other options: redone, and the manifest holds the new ones only
    assert Dataset(tiny_dataset).manifest.derived["speed"].options == {"min_speed": 0.1}


def test_a_new_stage_names_its_option_and_keys_only_what_changes_results():
    with pytest.raises(OptionError, match="min_speed: must be >= 0"):
        SpeedOptions(min_speed=-1.0)
    assert "workers" not in SpeedOptions(workers=2).to_json()
    assert SpeedOptions(workers=2).key == SpeedOptions().key


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    from huron_data.convert import convert
    from tests.bagfactory import BagSpec, write_ros1_bag

    base = tmp_path_factory.mktemp("extension")
    bags = [write_ros1_bag(base / f"run{i}.bag", BagSpec(duration_s=3.0)) for i in range(2)]
    report = convert(bags, base / "ds", progress=False)
    assert report.ok
    return base / "ds"
