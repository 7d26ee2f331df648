"""The arithmetic of benchmarks/bench_projection.py (no stage runs, no timing)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import pytest

PATH = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_projection.py"


@pytest.fixture(scope="module")
def bp():
    spec = importlib.util.spec_from_file_location("bench_projection_under_test", PATH)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # its dataclasses look their module up
    try:
        spec.loader.exec_module(mod)
        yield mod
    finally:
        sys.modules.pop(spec.name, None)


def _square(x: int) -> int:
    return x * x


def test_waves_and_power_law(bp):
    assert bp.waves_wall(120, 2, 10.0) == 600.0
    assert bp.waves_wall(120, 32, 10.0) == 40.0  # 4 rounds, not 3.75
    assert bp.waves_wall(120, 128, 10.0) == 10.0  # more cores than episodes: the longest episode
    a, b = bp.power_law([1.0, 10.0, 20.0], [5.0, 1.0, 4.0])  # the last two points only
    assert b == pytest.approx(2.0)
    assert a * 40.0**b == pytest.approx(16.0)


def test_chain_global_measured_or_extrapolated(bp):
    sizes = [{"frames": 100.0, "cpu_s": 1.0, "wall_s": 2.0}, {"frames": 200.0, "cpu_s": 4.0, "wall_s": 8.0}]
    assert bp.chain_global_s(sizes, 200.0, "cpu") == pytest.approx((4.0, 2.0))
    assert bp.chain_global_s(sizes, 400.0, "cpu")[0] == pytest.approx(16.0)
    assert bp.chain_global_s(sizes, 400.0, "wall")[0] == pytest.approx(32.0)
    assert bp.chain_global_s(sizes[:1], 300.0, "cpu") == pytest.approx((3.0, 1.0))


def test_efficiency_and_costs(bp):
    base = bp.Timed(1, wall_s=12.0, cpu_s=11.0, load=0.0, task_wall_s=10.0, task_cpu_s=10.0, tasks=2)
    par = bp.Timed(2, wall_s=9.0, cpu_s=14.0, load=0.0, task_wall_s=16.0, task_cpu_s=12.5, tasks=2)
    assert bp.efficiency(base, par, "cpu") == pytest.approx(0.8)
    assert bp.efficiency(base, par, "wall") == pytest.approx(10.0 / 16.0)
    faster = bp.Timed(2, wall_s=5.0, cpu_s=9.0, load=0.0, task_wall_s=8.0, task_cpu_s=8.0, tasks=2)
    assert bp.efficiency(base, faster, "cpu") == 1.0  # capped
    assert bp.task_cost(base, "cpu") == 10.0 and bp.task_cost(base, "wall") == 10.0
    assert bp.driver_cost(base, "cpu") == pytest.approx(1.0) and bp.driver_cost(base, "wall") == pytest.approx(2.0)


def test_project_stage(bp):
    a = bp.Assumptions(hours=1.0, episodes=4, here_cores=2, node_cores=4, ray_nodes=2, ray_start_s=30.0)
    a.node_disk_mbps, a.shared_storage_mbps, a.ray_task_ms, a.ray_probe_ms = 100.0, 50.0, 1000.0, 0.0
    m = bp.StageModel(
        name="x",
        work=3600.0,  # recorded s
        core_s_per_unit=0.5,  # 2x real time per core
        eff=0.8,
        serial_s=10.0,
        serial_measured_s=20.0,
        measured_s_per_unit=0.3,
        startup_s=1.0,
        moved_mb=10_000.0,
        tasks=4,
        per_episode=True,
    )
    task_s = 900.0 * 0.5 / 0.8  # one episode on one worker
    here, bound = bp.project_stage(m, a, "here_model")
    assert here == pytest.approx(2 * task_s + 10.0 + 1.0) and bound == "cores"
    node, bound = bp.project_stage(m, a, "node")  # 4 cores, 4 episodes: one round; disk 10 000 MB / 100 = 100 s
    assert node == pytest.approx(task_s + 10.0 + 1.0) and bound == "longest episode"
    ray, bound = bp.project_stage(m, a, "ray")  # 8 cores: the longest episode; storage 200 s; 4 tasks x 1 s
    assert ray == pytest.approx(task_s + 10.0 + 1.0 + 4.0) and bound == "longest episode"
    slow_storage = bp.StageModel(**{**m.__dict__, "moved_mb": 100_000.0})
    ray, bound = bp.project_stage(slow_storage, a, "ray")
    assert ray == pytest.approx(2000.0 + 15.0) and bound == "storage"
    measured, _ = bp.project_stage(m, a, "here_measured")
    assert measured == pytest.approx(3600.0 * 0.3 + 20.0 + 1.0)
    segments = bp.StageModel(**{**m.__dict__, "per_episode": False, "moved_mb": 0.0})
    assert bp.project_stage(segments, a, "node")[0] == pytest.approx(3600.0 * 0.5 / (4 * 0.8) + 11.0)
    table = bp.project([m], a)
    assert table["ray"]["total_hours"] == pytest.approx(bp.project_stage(m, a, "ray")[0] / 3600.0 + 30.0 / 3600.0)
    assert table["node"]["total_hours"] == pytest.approx(node / 3600.0)


def test_task_clock_counts_and_unwraps(bp):
    from huron_data.runner import Task, run_tasks

    clock = bp.TaskClock(1)
    outs = list(run_tasks([Task(f"t{i}", _square, (i,)) for i in range(3)], clock, progress=False))
    assert sorted(o.value for o in outs) == [0, 1, 4]
    assert clock.tasks == 3 and clock.task_wall_s >= 0.0 and math.isfinite(clock.task_cpu_s)


def test_work_wall_floors_at_the_tasks(bp):
    run = bp.Timed(2, wall_s=5.0, cpu_s=0.0, load=0.0, task_wall_s=4.0, task_cpu_s=0.0, tasks=2)
    assert bp.work_wall(run, startup_s=1.0) == pytest.approx(4.0)
    assert bp.work_wall(run, startup_s=4.5) == pytest.approx(2.0)  # the start-up timed apart came out too long
    one = bp.Timed(1, wall_s=5.0, cpu_s=0.0, load=0.0, task_wall_s=4.0, task_cpu_s=0.0, tasks=2)
    assert bp.work_wall(one, startup_s=3.0, driver_s=0.5) == pytest.approx(4.5)  # no pool: no start-up
