"""Projected wall time of the whole HuRoN pipeline (convert, pedestrians, chain, GNM export) from rates measured here.

    python benchmarks/bench_projection.py [--episodes 2] [--minutes 2] [--workers 1 2] [--keep DIR]
                                          [--dataset DIR] [--json FILE] [--huron-gb 500] [--basis cpu|wall]

1. synthesizes ``--episodes`` HuRoN-like recordings of ``--minutes`` each (``huron-data synth``: the huron
   profile's THETA S 1280x640 dual fisheye and 640x480 fisheye at 3 fps, 720-beam scan at 10 Hz, odometry at
   20 Hz, bumper, AR tags; even episodes busy, odd ones quiet), kept in ``--keep DIR`` and reused from there;
2. runs each stage on them with each ``--workers`` count (default 1 and 2) and times it: wall and CPU seconds
   of the run (this process and its finished workers) and of its tasks (each clocked in the process that ran
   it, through an executor wrapping the local pool): convert (durable defaults: sha256 + fsync, no
   training-size copies), pedestrians (the fused default detector, one OpenCV / ONNX Runtime thread per
   worker), chain and ``export --format gnm`` (fisheye, 160x120 resized from the full-size frames); the
   start-up of a process pool (spawn + importing the stage) is timed apart; a core's cost is what the tasks
   cost on one worker, the parallel efficiency what they cost on one worker over what they cost on more, the
   rest of a one-worker run is the driver's own (serial) part; ``--dataset DIR`` runs pedestrians, chain and
   the export on (a copy of) that converted dataset instead;
3. times the global part of the chain (matches, index, pairs, writing the three tables), which grows with the
   square of the episodes per environment, on HuRoN-shaped tables in memory (benchmarks/bench_chain.py's
   generator: 5 environments x 20 tags, 37.5-minute episodes) at ``--chain-sizes`` episodes per environment,
   the largest being all of HuRoN;
4. projects 75 recorded hours of HuRoN onto this machine (as measured, and as 2 free cores), one 32-core
   node and a 4-node Ray cluster of 32-core nodes; prints the measured rates, the table (hours) and every
   assumption as a ``# assume:`` line; ``--json FILE`` writes all of it.

The machine this runs on is shared with other work: the load average is printed with every measurement, and
the default ``--basis cpu`` projects from CPU seconds (what the work costs a core) rather than wall seconds.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

BENCH = Path(__file__).resolve().parent
REPO = BENCH.parent
for _p in (str(REPO), str(BENCH)):  # measure this checkout; the sibling benchmarks' helpers (also in pool workers)
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_pedestrians import cpu_seconds  # noqa: E402  # this process + its finished workers (the pools')

from huron_data.runner import Executor, LocalExecutor, Outcome, Task  # noqa: E402

HOUR = 3600.0
STAGES = ("convert", "pedestrians", "chain", "export_gnm")
# the module each stage's pool workers import: what a pool start-up costs besides spawning Python
STAGE_MODULES = {
    "convert": "huron_data.convert.task",
    "pedestrians": "huron_data.processors.pedestrians.pipeline",
    "chain": "huron_data.processors.chain.compute",
    "export_gnm": "huron_data.exports.gnm.export",
}
MIN_TASK_S = 1.0  # shorter tasks on one worker: their efficiency is not measurable (see stage_models)
SETTINGS = ("here_measured", "here_model", "node", "ray")


# ----------------------------------------------------------------------------------------------- assumptions
@dataclass
class Assumptions:
    """What the projection takes as given (each printed as a ``# assume:`` line)."""

    hours: float = 75.0  # the paper: "over 75 hours" (Table I: 75.0 h, 58.7 km)
    episodes: int = 120  # an estimate: 5 environments x 24 sessions; the paper gives no bag count
    environments: int = 5  # the paper: 5 environments, 3 buildings, 24 days
    tags_per_env: int = 20  # AR tags ~10 m apart (the paper) on bench_chain.py's 200 m loop
    huron_gb: float = 500.0  # docs/CLUSTER.md's figure; the paper gives no size
    here_cores: int = 2
    node_cores: int = 32
    ray_nodes: int = 4
    node_disk_mbps: float = 2000.0  # a node's local NVMe, read + write together
    shared_storage_mbps: float = 2000.0  # the cluster's shared filesystem, aggregate read + write
    ray_task_ms: float = 1.06  # docs/BENCHMARKS.md / docs/CLUSTER.md: scheduling cost per task on Ray
    ray_probe_ms: float = 15.0  # docs/CLUSTER.md: the probe of every node + one round trip, per stage run
    ray_start_s: float = 60.0  # docs/CLUSTER.md: "a minute or two for KubeRay pods or a Slurm allocation"
    basis: str = "cpu"  # what a core's cost and the efficiency are measured in: cpu or wall seconds

    @property
    def recorded_s(self) -> float:
        return self.hours * HOUR

    @property
    def episode_s(self) -> float:
        return self.recorded_s / self.episodes

    @property
    def ray_cores(self) -> int:
        return self.ray_nodes * self.node_cores


# ----------------------------------------------------------------------------------------------- measuring
@dataclass
class Timed:
    """One run of a stage: wall and CPU seconds (this process + its finished workers), and its tasks' own."""

    workers: int
    wall_s: float
    cpu_s: float
    load: float  # 1-minute load average when it started
    task_wall_s: float = 0.0  # summed over the tasks, each clocked inside the process that ran it
    task_cpu_s: float = 0.0
    tasks: int = 0


@dataclass
class StageSample:
    """One stage on the sample: its runs, the pool start-up of the multi-worker runs, what it worked on."""

    name: str
    runs: list[Timed] = field(default_factory=list)
    startup_wall_s: float = 0.0  # a pool of the largest worker count: spawn + import, no work
    startup_cpu_s: float = 0.0
    work_units: float = 0.0  # recorded seconds (MB of input for convert) of the sample
    unit: str = "s"
    tasks: int = 0  # tasks the sample gave (episodes; segments for the export)


@dataclass
class _Clocked:
    value: Any
    wall_s: float
    cpu_s: float


def _clocked_call(fn: Callable[..., Any], args: tuple, kwargs: dict, wants_progress: bool, progress=None) -> _Clocked:
    """Run a stage's task function and clock it (wall, and CPU of the process running it: its threads too)."""
    kw = {**kwargs, **({"progress": progress} if wants_progress else {})}
    c0, t0 = time.process_time(), time.perf_counter()
    value = fn(*args, **kw)
    return _Clocked(value, time.perf_counter() - t0, time.process_time() - c0)


class TaskClock(Executor):
    """The local pool (or this process, one worker), adding up how long the stage's tasks themselves take:
    the work without the pool's start-up, the driver's own part (planning, commits) and idle workers."""

    name = "local"

    def __init__(self, workers: int = 1) -> None:
        self.inner = LocalExecutor(workers)
        self.task_wall_s = self.task_cpu_s = 0.0
        self.tasks = 0

    @property
    def parallelism(self) -> int:
        return self.inner.parallelism

    def prepare(self, reads: Sequence[Path], writes: Sequence[Path]) -> None:
        self.inner.prepare(reads, writes)

    def submit_all(self, tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        wrapped = [
            Task(
                t.key,
                _clocked_call,
                (t.fn, t.args, dict(t.kwargs), t.reports_progress),
                weight=t.weight,
                reports_progress=t.reports_progress,
            )
            for t in tasks
        ]
        for out in self.inner.submit_all(wrapped, on_progress):
            if isinstance(out.value, _Clocked):
                self.task_wall_s += out.value.wall_s
                self.task_cpu_s += out.value.cpu_s
                self.tasks += 1
                out = Outcome(out.key, out.value.value, out.error, out.seconds)
            yield out


def timed(workers: int, fn: Callable[[], Any], clock: TaskClock | None = None) -> tuple[Timed, Any]:
    load = os.getloadavg()[0]
    cpu0 = cpu_seconds()
    t0 = time.perf_counter()
    value = fn()
    wall = time.perf_counter() - t0
    t = Timed(workers, wall, cpu_seconds() - cpu0, load)
    if clock is not None:
        t.task_wall_s, t.task_cpu_s, t.tasks = clock.task_wall_s, clock.task_cpu_s, clock.tasks
    return t, value


def _import_module(name: str) -> int:
    """A pool task doing nothing but import ``name``: what is left of its time is the pool's start-up."""
    importlib.import_module(name)
    return os.getpid()


def pool_startup(module: str, workers: int) -> Timed:
    """Wall and CPU seconds of starting a local pool of ``workers`` processes that import ``module``."""
    from huron_data.runner import run_tasks

    tasks = [Task(f"start{i}", _import_module, (module,)) for i in range(workers)]

    def go() -> None:
        for out in run_tasks(tasks, LocalExecutor(workers), progress=False):
            if out.error is not None:
                raise out.error

    return timed(workers, go)[0]


def best(runs: Sequence[Timed]) -> Timed:
    """The run least disturbed by the machine's other work (the fastest), of runs with one worker count."""
    return min(runs, key=lambda r: r.wall_s)


def efficiency(base: Timed, par: Timed, basis: str) -> float:
    """Parallel efficiency of ``par.workers`` workers against ``base.workers``: what the tasks cost with one
    worker over what they cost with more (cpu or wall seconds summed over the tasks, clocked where they ran;
    so the pool's start-up, idle workers and the driver's part are not in it). Capped at 1, floored at 0.05."""
    key = "task_cpu_s" if basis == "cpu" else "task_wall_s"
    return min(1.0, max(0.05, getattr(base, key) / max(getattr(par, key), 1e-9)))


def work_wall(run: Timed, startup_s: float, driver_s: float = 0.0) -> float:
    """Wall seconds of ``run`` without its pool's start-up (timed apart: ``startup_s``) and the driver's own part;
    at least the tasks' own wall seconds shared among the workers (the start-up, timed apart on a loaded
    machine, can come out longer than it was in the run)."""
    rest = run.wall_s - (startup_s if run.workers > 1 else 0.0) - driver_s
    return max(rest, run.task_wall_s / run.workers, 1e-9)


def task_cost(base: Timed, basis: str) -> float:
    """Core-seconds the tasks of a one-worker run cost (cpu or wall, summed over the tasks)."""
    return base.task_cpu_s if basis == "cpu" else base.task_wall_s


def driver_cost(base: Timed, basis: str) -> float:
    """Seconds of a one-worker run spent outside the tasks (the driver: planning, commits, manifest)."""
    return max(0.0, (base.cpu_s - base.task_cpu_s) if basis == "cpu" else (base.wall_s - base.task_wall_s))


# ----------------------------------------------------------------------------------------------- projecting
def waves_wall(episodes: int, slots: int, task_s: float) -> float:
    """Wall seconds of ``episodes`` equal tasks of ``task_s`` each on ``slots`` workers."""
    return math.ceil(episodes / max(1, slots)) * task_s


def power_law(x: Sequence[float], y: Sequence[float]) -> tuple[float, float]:
    """(a, b) of y = a x^b through the last two points (the local exponent where the projection goes)."""
    (x0, y0), (x1, y1) = (x[-2], y[-2]), (x[-1], y[-1])
    b = math.log(y1 / y0) / math.log(x1 / x0)
    return y1 / x1**b, b


def chain_global_s(sizes: Sequence[dict[str, float]], frames: float, basis: str) -> tuple[float, float]:
    """Seconds of the chain's global part at ``frames`` camera frames (measured at the largest size when it is
    that size; else the local power law of the two largest) and the exponent."""
    key = "cpu_s" if basis == "cpu" else "wall_s"
    pts = sorted(sizes, key=lambda s: s["frames"])
    if len(pts) == 1:
        return pts[0][key] * frames / pts[0]["frames"], 1.0
    a, b = power_law([p["frames"] for p in pts], [p[key] for p in pts])
    if abs(pts[-1]["frames"] - frames) <= 0.005 * frames:
        return pts[-1][key], b
    return a * frames**b, b


@dataclass
class StageModel:
    """What the projection of one stage needs, per unit of HuRoN work (recorded s; MB for convert)."""

    name: str
    work: float  # units of HuRoN work (recorded seconds, or MB of input for convert)
    core_s_per_unit: float  # core-seconds of the tasks per unit on one worker
    eff: float  # parallel efficiency (1 -> more workers)
    serial_s: float  # seconds of the driver's own part (planning, commits) over all of HuRoN: not parallel
    serial_measured_s: float  # the same in wall seconds as measured here
    measured_s_per_unit: float  # wall s per unit at the fastest worker count here (no start-up, no driver part)
    startup_s: float  # wall seconds of a pool's start-up (paid once per stage run)
    moved_mb: float  # MB read + written over the whole of HuRoN
    tasks: int  # tasks of the whole of HuRoN
    per_episode: bool  # one task per episode (else many small tasks: the export's segments)
    global_s: float = 0.0  # serial seconds after the tasks (the chain's matches, index and tables)
    global_measured_s: float = 0.0  # the same in wall seconds, as measured here


def project_stage(m: StageModel, a: Assumptions, setting: str) -> tuple[float, str]:
    """Wall seconds of stage ``m`` over all of HuRoN in ``setting`` and what bounds it."""
    if setting == "here_measured":
        return m.work * m.measured_s_per_unit + m.serial_measured_s + m.startup_s + m.global_measured_s, "measured"
    slots = {"here_model": a.here_cores, "node": a.node_cores, "ray": a.ray_cores}[setting]
    bandwidth = {"here_model": None, "node": a.node_disk_mbps, "ray": a.shared_storage_mbps}[setting]
    if m.per_episode:
        task_s = (m.work / a.episodes) * m.core_s_per_unit / m.eff
        compute = waves_wall(a.episodes, slots, task_s)
        bound = "longest episode" if slots >= a.episodes else "cores"
    else:
        compute = m.work * m.core_s_per_unit / (slots * m.eff)
        bound = "cores"
    io = m.moved_mb / bandwidth if bandwidth else 0.0
    if io > compute:
        bound = "storage" if setting == "ray" else "disk"
    overhead = m.startup_s + m.serial_s
    if setting == "ray":
        overhead += m.tasks * a.ray_task_ms / 1e3 + a.ray_probe_ms / 1e3
    if m.global_s:
        bound += " + serial global part"
    return max(compute, io) + overhead + m.global_s, bound


def project(models: Sequence[StageModel], a: Assumptions) -> dict[str, dict[str, Any]]:
    """Per setting: per stage (hours, bound), the total in hours (the Ray cluster's start-up included once)."""
    out: dict[str, dict[str, Any]] = {}
    for setting in SETTINGS:
        stages = {}
        for m in models:
            s, bound = project_stage(m, a, setting)
            stages[m.name] = {"hours": s / HOUR, "bound": bound}
        total = sum(v["hours"] for v in stages.values()) + (a.ray_start_s / HOUR if setting == "ray" else 0.0)
        out[setting] = {"stages": stages, "total_hours": total}
    return out


# ----------------------------------------------------------------------------------------------- the sample
def _dir_bytes(path: Path, pattern: str = "*") -> int:
    return sum(p.stat().st_size for p in path.rglob(pattern) if p.is_file())


def build_sample(work: Path, episodes: int, minutes: float, seed: int, workers: int) -> list[Path]:
    """The synthetic recordings (reused when ``work/synth`` holds them for these options)."""
    from huron_data.sim.synth import synthesize

    synth = work / "synth"
    stamp = synth / "bench_projection.json"
    want = {"episodes": episodes, "minutes": minutes, "seed": seed}
    if synth.is_dir() and not (stamp.is_file() and json.loads(stamp.read_text()) == want):
        shutil.rmtree(synth)  # made with other options (or cut off): make it again
    if not stamp.is_file():
        synthesize(synth, episodes=episodes, minutes=minutes, seed=seed, workers=workers, progress=False)
        stamp.write_text(json.dumps(want))
    return sorted(synth.glob("episode_*.bag"))


def dataset_facts(root: Path) -> dict[str, float]:
    """Recorded seconds, episodes and bytes by kind of a converted dataset."""
    from huron_data.format.reader import Dataset

    ds = Dataset(root)
    eps = root / "episodes"
    return {
        "episodes": len(ds.episode_ids),
        "recorded_s": sum(ds.episode_meta(e).duration_s for e in ds.episode_ids),
        "spherical_bytes": _dir_bytes(eps, "spherical.mcap"),
        "fisheye_bytes": _dir_bytes(eps, "fisheye.mcap"),
        "scan_bytes": _dir_bytes(eps, "scan.parquet"),
        # what the chain reads of each episode
        "chain_table_bytes": sum(_dir_bytes(eps, f"{t}.parquet") for t in ("odometry", "frames", "ar_detections")),
        "dataset_bytes": _dir_bytes(root),
    }


def measure_stage(
    name: str, workers: Sequence[int], run: Callable[[Executor], Any], repeat: int, prepare: Callable[[], None]
) -> tuple[StageSample, Any]:
    """``run(executor)`` timed ``repeat`` times per worker count (``prepare()`` before each, untimed)."""
    sample = StageSample(name)
    last = None
    for w in workers:
        for k in range(repeat):
            prepare()
            clock = TaskClock(w)
            t, last = timed(w, partial(run, clock), clock)
            sample.runs.append(t)
            print(
                f"  {name}: {w} worker(s), run {k + 1}: {t.wall_s:.2f} s wall, {t.cpu_s:.2f} s CPU; its {t.tasks} "
                f"tasks {t.task_wall_s:.2f} s / {t.task_cpu_s:.2f} s CPU; load {t.load:.2f}",
                flush=True,
            )
    if max(workers) > 1:
        s = pool_startup(STAGE_MODULES[name], max(workers))
        sample.startup_wall_s, sample.startup_cpu_s = s.wall_s, s.cpu_s
        print(f"  {name}: start-up of a {max(workers)}-process pool: {s.wall_s:.2f} s wall, {s.cpu_s:.2f} s CPU")
    return sample, last


def chain_global_part(anchors: Any, env_of: dict[str, str], episodes: dict[str, Any], options: Any) -> tuple[int, int]:
    """What ``huron-data chain`` does after the per-episode anchors: matches, the index, one pair per match, and
    writing the three tables (to a temporary directory). Returns (matches, pairs)."""
    import numpy as np
    import pyarrow.parquet as pq

    from huron_data.processors.chain import ChainIndex, match_anchors
    from huron_data.processors.chain.anchors import camera_frames
    from huron_data.processors.chain.matches import matches_table
    from huron_data.processors.chain.pipeline import pairs_table

    result = match_anchors(anchors, env_of, options)
    frames = {eid: camera_frames(f) for eid, (_, f, _) in episodes.items()}
    index = ChainIndex(
        sorted(episodes),
        {
            "anchor_id": anchors["anchor_id"].to_numpy(),
            "episode_id": np.asarray(anchors["episode_id"].to_pylist(), dtype=object),
            "frame_t_ns": anchors["frame_t_ns"].to_numpy(),
        },
        {"match_id": np.arange(len(result)), **result.columns},
        frames,
        options,
    )
    pairs = pairs_table(index, options.materialize, np.random.default_rng(options.seed))
    with tempfile.TemporaryDirectory(prefix="bench_projection_chain_") as tmp:
        pq.write_table(anchors, f"{tmp}/chain_anchors.parquet")
        pq.write_table(matches_table(result, index.n_valid), f"{tmp}/chain_matches.parquet")
        pq.write_table(pairs, f"{tmp}/chain_pairs.parquet")
    return len(result), pairs.num_rows


def chain_scaling(a: Assumptions, sizes: Sequence[int], seed: int = 0) -> list[dict[str, float]]:
    """The chain's global part on HuRoN-shaped tables (bench_chain.py's) at ``sizes`` episodes per environment."""
    import numpy as np
    from bench_chain import make_episode, make_tags

    from huron_data.processors.chain import ChainOptions, episode_anchors
    from huron_data.processors.chain.anchors import ANCHOR_COLUMNS, anchors_table

    options = ChainOptions()
    minutes = a.episode_s / 60.0
    tags = make_tags(a.tags_per_env)
    out = []
    for per_env in sizes:
        rng = np.random.default_rng(seed)
        episodes, env_of = {}, {}
        t0 = time.perf_counter()
        for e in range(a.environments):
            for k in range(per_env):
                eid = f"env{e}_episode_{k:03d}"
                episodes[eid] = make_episode(rng, tags, minutes)
                env_of[eid] = f"env{e}"
        built = time.perf_counter() - t0
        cols: dict[str, list] = {c: [] for c in ANCHOR_COLUMNS}
        cpu0, t0 = cpu_seconds(), time.perf_counter()
        for eid, (odometry, frames, ar) in episodes.items():
            got = episode_anchors(eid, ar, odometry, frames, options)
            for c in ANCHOR_COLUMNS:
                cols[c].extend(got[c])
        anchors = anchors_table(cols)
        anchors_wall, anchors_cpu = time.perf_counter() - t0, cpu_seconds() - cpu0
        t, (n_matches, n_pairs) = timed(1, partial(chain_global_part, anchors, env_of, episodes, options))
        row = {
            "episodes_per_env": per_env,
            "episodes": len(episodes),
            "frames": float(sum(f.num_rows for _, f, _ in episodes.values())),
            "anchors": anchors.num_rows,
            "matches": n_matches,
            "pairs": n_pairs,
            "anchors_wall_s": anchors_wall,
            "anchors_cpu_s": anchors_cpu,
            "wall_s": t.wall_s,
            "cpu_s": t.cpu_s,
            "load": t.load,
        }
        out.append(row)
        print(
            f"  chain tables: {len(episodes)} episodes, {row['frames']:.0f} frames (built in {built:.1f} s): "
            f"{n_matches} matches; anchors {anchors_wall:.2f} s, global part {t.wall_s:.2f} s wall / "
            f"{t.cpu_s:.2f} s CPU, load {t.load:.2f}",
            flush=True,
        )
        del episodes, anchors
    return out


# ----------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=2, help="synthetic episodes of the sample (even: busy)")
    ap.add_argument("--minutes", type=float, default=2.0, help="recorded minutes per sample episode")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts measured (1 and 2)")
    ap.add_argument("--repeat", type=int, default=2, help="runs per worker count of convert, chain, export (best)")
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep it (reused by a later run)")
    ap.add_argument("--dataset", type=Path, default=None, help="run pedestrians, chain, export on a copy of this")
    ap.add_argument("--json", type=Path, default=None, help="write every figure here")
    ap.add_argument("--chain-sizes", type=int, nargs="+", default=None, help="episodes per environment timed")
    ap.add_argument("--basis", choices=("cpu", "wall"), default="cpu", help="cost of a core from CPU or wall s")
    ap.add_argument("--hours", type=float, default=Assumptions.hours)
    ap.add_argument("--huron-episodes", type=int, default=Assumptions.episodes)
    ap.add_argument("--huron-gb", type=float, default=Assumptions.huron_gb, help="HuRoN's bags in GB (assumed)")
    ap.add_argument("--node-cores", type=int, default=Assumptions.node_cores)
    ap.add_argument("--ray-nodes", type=int, default=Assumptions.ray_nodes)
    ap.add_argument("--node-disk-mbps", type=float, default=Assumptions.node_disk_mbps)
    ap.add_argument("--shared-storage-mbps", type=float, default=Assumptions.shared_storage_mbps)
    ap.add_argument("--ray-start-s", type=float, default=Assumptions.ray_start_s)
    args = ap.parse_args(argv)
    workers = sorted(set(args.workers))
    a = Assumptions(
        hours=args.hours,
        episodes=args.huron_episodes,
        huron_gb=args.huron_gb,
        here_cores=os.cpu_count() or 1,
        node_cores=args.node_cores,
        ray_nodes=args.ray_nodes,
        node_disk_mbps=args.node_disk_mbps,
        shared_storage_mbps=args.shared_storage_mbps,
        ray_start_s=args.ray_start_s,
        basis=args.basis,
    )
    per_env = max(1, round(a.episodes / a.environments))
    sizes = sorted(set(args.chain_sizes or [s for s in (per_env // 8, per_env // 4, per_env // 2) if s] + [per_env]))
    started = time.perf_counter()
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench_projection_"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        result = _measure_and_project(args, a, workers, sizes, work)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    result["run_s"] = time.perf_counter() - started
    print(f"\n(whole run {result['run_s']:.0f} s; load average {os.getloadavg()[0]:.2f} at the end)")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=float))
        print(f"figures written to {args.json}")
    return result


def _measure_and_project(
    args: argparse.Namespace, a: Assumptions, workers: list[int], sizes: list[int], work: Path
) -> dict[str, Any]:
    from bench_convert import warm_page_cache

    from huron_data.convert import convert
    from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
    from huron_data.processors.chain import ChainOptions
    from huron_data.processors.chain.pipeline import run_chain
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians

    print(f"bench_projection: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; work in {work}", flush=True)
    print(f"[1/6] synthesize {args.episodes} x {args.minutes:g} min (huron profile) ...", flush=True)
    t0 = time.perf_counter()
    bags = build_sample(work, args.episodes, args.minutes, args.seed, max(workers))
    bag_bytes = sum(p.stat().st_size for p in bags)
    print(f"  {len(bags)} bags, {bag_bytes / 1e6:.1f} MB ({time.perf_counter() - t0:.1f} s)", flush=True)
    for bag in bags:
        warm_page_cache(bag)  # every convert run starts from a warm page cache

    print("[2/6] convert (durable defaults) ...", flush=True)
    conv_out = work / "convert_out"

    def conv_prepare() -> None:
        shutil.rmtree(conv_out, ignore_errors=True)
        os.sync()  # no writeback of an earlier run disturbs this one

    def conv_run(executor: Executor) -> Any:
        report = convert(bags, conv_out, executor=executor, progress=False)
        report.raise_for_failures()
        return report

    conv, _ = measure_stage("convert", workers, conv_run, args.repeat, conv_prepare)
    conv_facts = dataset_facts(conv_out)  # what convert worked on and wrote
    conv.work_units, conv.unit, conv.tasks = bag_bytes / 1e6, "MB", len(bags)
    ds_root = work / "dataset"
    if args.dataset is not None and args.dataset.resolve() == ds_root.resolve():
        print(f"  pedestrians, chain and export run on {ds_root} (kept by an earlier run)", flush=True)
        shutil.rmtree(conv_out, ignore_errors=True)
    elif args.dataset is not None:
        print(f"  pedestrians, chain and export run on a copy of {args.dataset}", flush=True)
        shutil.rmtree(ds_root, ignore_errors=True)
        shutil.copytree(args.dataset, ds_root, ignore=shutil.ignore_patterns(".writer.lock", ".lock"))
        shutil.rmtree(conv_out, ignore_errors=True)
    else:
        shutil.rmtree(ds_root, ignore_errors=True)
        os.replace(conv_out, ds_root)
    facts = dataset_facts(ds_root)

    print("[3/6] pedestrians (fused, one thread per worker) ...", flush=True)

    def ped_run(executor: Executor) -> Any:
        options = PedestriansOptions(detector="fused", threads=1, force=True)
        report = run_pedestrians(ds_root, options, executor=executor, progress=False)
        report.raise_for_failures()
        return report

    ped, ped_report = measure_stage("pedestrians", workers, ped_run, 1, lambda: None)
    ped.work_units, ped.tasks = facts["recorded_s"], int(facts["episodes"])
    ran = "; ".join(ped_report.summary.tracks_from) or "unknown"
    print(f"  detector that ran: {ran}", flush=True)

    print("[4/6] chain (the stage on the sample) ...", flush=True)

    def chain_run(executor: Executor) -> Any:
        report = run_chain(ds_root, ChainOptions(), executor=executor, progress=False)
        report.raise_for_failures()
        return report

    chain, chain_report = measure_stage("chain", workers, chain_run, args.repeat, lambda: None)
    chain.work_units, chain.tasks = facts["recorded_s"], int(facts["episodes"])
    print(
        f"  chain summary: {json.dumps({k: getattr(chain_report.summary, k) for k in ('anchors', 'matches', 'pairs')})}"
    )

    print("[5/6] export --format gnm (fisheye, 160x120 from full size) ...", flush=True)
    gnm_out = work / "gnm_out"

    def gnm_run(executor: Executor) -> Any:
        return run_export_gnm(ds_root, GnmExportOptions(out=gnm_out), executor=executor, progress=False)

    gnm, gnm_report = measure_stage(
        "export_gnm", workers, gnm_run, args.repeat, lambda: shutil.rmtree(gnm_out, ignore_errors=True)
    )
    gnm.work_units, gnm.tasks = facts["recorded_s"], gnm_report.n_segments
    gnm_out_bytes = _dir_bytes(gnm_out)
    print(
        f"  {gnm_report.frames} images in {gnm_report.n_segments} segments at {gnm_report.rate_hz:g} Hz, "
        f"{gnm_report.image_size[0]}x{gnm_report.image_size[1]}",
        flush=True,
    )

    print(f"[6/6] chain's global part on HuRoN-shaped tables, {sizes} episodes per environment ...", flush=True)
    scaling = chain_scaling(a, sizes, args.seed)

    samples = {s.name: s for s in (conv, ped, chain, gnm)}
    run_facts = {
        "detector": ran,
        "gnm_rate_hz": gnm_report.rate_hz,
        "gnm_image_size": list(gnm_report.image_size),
        "gnm_images": gnm_report.frames,
        "gnm_out_bytes": gnm_out_bytes,
        "bag_bytes": bag_bytes,
        "dataset": str(args.dataset) if args.dataset else None,
    }
    return _report(a, samples, facts, conv_facts, scaling, run_facts, args, sizes)


def stage_models(
    a: Assumptions,
    samples: dict[str, StageSample],
    facts: dict[str, float],
    conv_facts: dict[str, float],
    bag_bytes: float,
    gnm_out_bytes: float,
    scaling: list[dict[str, float]],
) -> tuple[list[StageModel], dict[str, Any]]:
    """The per-stage models of the projection, from the sample's measurements, and the derived figures.

    ``facts``: the dataset pedestrians, chain and the export ran on; ``conv_facts``: the one convert wrote from
    the ``bag_bytes`` of recordings (the same dataset unless ``--dataset``).
    """
    rec_s = facts["recorded_s"]
    scale_s = a.recorded_s / rec_s  # HuRoN's recorded seconds over the sample's
    sample_mb_per_s = bag_bytes / 1e6 / conv_facts["recorded_s"]
    huron_mb = a.huron_gb * 1e3
    k = huron_mb / (sample_mb_per_s * a.recorded_s)  # HuRoN's bytes per recorded second over the sample's
    write_ratio = conv_facts["dataset_bytes"] / bag_bytes  # dataset bytes convert writes per input byte
    # HuRoN's dataset bytes over what the measured dataset holds per recorded second (k itself for the sample)
    k_ds = huron_mb * write_ratio / (facts["dataset_bytes"] / 1e6 / rec_s * a.recorded_s)
    frames_h = a.recorded_s * 3.0  # the spherical camera's frames at 3 fps
    global_s, exponent = chain_global_s(scaling, frames_h, a.basis)
    global_wall, _ = chain_global_s(scaling, frames_h, "wall")
    moved = {  # MB read + written over all of HuRoN: image bytes scale with k, tables with recorded seconds
        "convert": huron_mb * (1.0 + write_ratio),
        "pedestrians": (k_ds * facts["spherical_bytes"] + facts["scan_bytes"]) * scale_s / 1e6,
        "chain": facts["chain_table_bytes"] * scale_s / 1e6,
        "export_gnm": (k_ds * facts["fisheye_bytes"] + gnm_out_bytes) * scale_s / 1e6,
    }
    models, derived = [], {}
    lows, pars, effs = {}, {}, {}
    for name in STAGES:
        s = samples[name]
        top, low = max(r.workers for r in s.runs), min(r.workers for r in s.runs)
        lows[name] = best([r for r in s.runs if r.workers == low])
        pars[name] = best([r for r in s.runs if r.workers == top])
        effs[name] = efficiency(lows[name], pars[name], a.basis) if top > low else 1.0
    # tasks shorter than this are mostly the first-task costs of a fresh worker process (imports, models):
    # their efficiency says nothing about running many at once; such stages take the lowest measurable one
    measurable = {n: lows[n].task_wall_s / max(1, lows[n].tasks) >= MIN_TASK_S for n in STAGES}
    fallback = min([effs[n] for n in STAGES if measurable[n]], default=1.0)
    for name in STAGES:
        s, base, par = samples[name], lows[name], pars[name]
        other = "wall" if a.basis == "cpu" else "cpu"
        eff = effs[name] if measurable[name] else fallback
        eff_other = efficiency(base, par, other) if par.workers > base.workers else 1.0
        sample_eps = conv_facts["episodes"] if name == "convert" else facts["episodes"]
        sample_rec = conv_facts["recorded_s"] if name == "convert" else rec_s
        # the driver's own part: commits and the manifest per episode (convert, pedestrians), planning that
        # reads every episode's frames (export); the chain's is its global part, projected on its own
        per = {"convert": a.episodes / sample_eps, "pedestrians": a.episodes / sample_eps, "chain": 0.0}
        driver_scale = per.get(name, a.recorded_s / sample_rec)
        # as measured: the fastest worker count here, its pool's start-up and the driver's part taken out
        as_measured = []
        for w in sorted({r.workers for r in s.runs}):
            r = best([x for x in s.runs if x.workers == w])
            as_measured.append((work_wall(r, s.startup_wall_s, driver_cost(base, "wall")) / s.work_units, w))
        measured_per_unit, measured_workers = min(as_measured)
        work = huron_mb if name == "convert" else a.recorded_s
        models.append(
            StageModel(
                name=name,
                work=work,
                core_s_per_unit=task_cost(base, a.basis) / s.work_units,
                eff=eff,
                serial_s=driver_cost(base, a.basis) * driver_scale,
                serial_measured_s=driver_cost(base, "wall") * driver_scale,
                measured_s_per_unit=measured_per_unit,
                startup_s=s.startup_wall_s,
                moved_mb=moved[name],
                tasks=a.episodes if name != "export_gnm" else math.ceil(s.tasks * scale_s),
                per_episode=name != "export_gnm",
                global_s=global_s if name == "chain" else 0.0,
                global_measured_s=global_wall if name == "chain" else 0.0,
            )
        )
        derived[name] = {
            "base": asdict(base),
            "parallel": asdict(par),
            "efficiency_measured": effs[name],
            "efficiency_measurable": measurable[name],
            "efficiency": eff,
            "efficiency_other_basis": eff_other,
            "measured_workers": measured_workers,
            "startup_wall_s": s.startup_wall_s,
            "startup_cpu_s": s.startup_cpu_s,
            "work_units": s.work_units,
            "unit": s.unit,
        }
    # convert's bracket: its tasks' cost going with recorded seconds (messages) instead of bytes; I/O by bytes
    conv = next(m for m in models if m.name == "convert")
    derived["convert_by_seconds"] = replace(
        conv,
        name="convert_by_seconds",
        work=a.recorded_s,
        core_s_per_unit=conv.core_s_per_unit * samples["convert"].work_units / conv_facts["recorded_s"],
        measured_s_per_unit=conv.measured_s_per_unit * samples["convert"].work_units / conv_facts["recorded_s"],
    )
    derived["bytes_ratio_k"] = k
    derived["bytes_ratio_dataset"] = k_ds
    derived["write_ratio"] = write_ratio
    derived["sample_mb_per_recorded_s"] = sample_mb_per_s
    derived["chain_global_s"] = global_s
    derived["chain_global_exponent"] = exponent
    derived["huron_frames"] = frames_h
    return models, derived


def _fmt_h(h: float) -> str:
    return f"{h:.2f} h" if h >= 1 else f"{h:.3f} h ({h * 60:.1f} min)"


def _report(
    a: Assumptions,
    samples: dict[str, StageSample],
    facts: dict[str, float],
    conv_facts: dict[str, float],
    scaling: list[dict[str, float]],
    run_facts: dict[str, Any],
    args: argparse.Namespace,
    sizes: Sequence[int],
) -> dict[str, Any]:
    bag_bytes, gnm_out_bytes = run_facts["bag_bytes"], run_facts["gnm_out_bytes"]
    models, derived = stage_models(a, samples, facts, conv_facts, bag_bytes, gnm_out_bytes, scaling)
    proj = project(models, a)
    rec_s = facts["recorded_s"]
    k = derived["bytes_ratio_k"]
    lo, hi = min(args.workers), max(args.workers)

    print(
        f"\nmeasured here (sample: {conv_facts['recorded_s']:.0f} recorded s in {int(conv_facts['episodes'])} "
        f"episodes, {bag_bytes / 1e6:.1f} MB of bags)"
    )
    print(
        f"{'stage':<12} {'workers':>7} {'wall s':>7} {'CPU s':>7} {'tasks':>5} {'task s':>7} {'task CPU':>8} "
        f"{'x real time':>11} {'x rt*':>7} {'MB/s*':>6} {'load':>5}"
    )
    for name in STAGES:
        s = samples[name]
        for w in sorted({r.workers for r in s.runs}):
            r = best([x for x in s.runs if x.workers == w])
            wall = work_wall(r, s.startup_wall_s)
            rec = conv_facts["recorded_s"] if name == "convert" else rec_s
            mbps = f"{bag_bytes / 1e6 / wall:6.1f}" if name == "convert" else f"{'':6}"
            print(
                f"{name:<12} {w:>7} {r.wall_s:7.2f} {r.cpu_s:7.2f} {r.tasks:>5} {r.task_wall_s:7.2f} "
                f"{r.task_cpu_s:8.2f} {rec / r.wall_s:11.1f} {rec / wall:7.1f} {mbps} {r.load:5.2f}"
            )
    print(
        "(best run per worker count; x real time: the sample's recorded s over wall s; *: with the pool's start-up "
        "taken out, at most down to the tasks' own wall s shared among the workers (MB/s*: convert's input); task s: "
        "summed over the tasks, clocked in the process that ran each)"
    )
    for m in models:
        d = derived[m.name]
        per_core = 1.0 / m.core_s_per_unit
        if m.name == "convert":
            rate = f"{per_core:.1f} MB per core-s ({per_core / derived['sample_mb_per_recorded_s']:.0f}x real time)"
        else:
            rate = f"{per_core:.1f}x real time per core"
        if d["efficiency_measurable"]:
            eff = f"efficiency {hi} vs {lo} workers {d['efficiency']:.2f}"
        else:
            eff = (
                f"efficiency {hi} vs {lo} workers {d['efficiency_measured']:.2f}, not measurable (tasks under "
                f"{MIN_TASK_S:g} s: a fresh worker's first-task costs), taken as {d['efficiency']:.2f}"
            )
        driver = (
            "driver: the global part below"
            if m.name == "chain"
            else f"driver's own part {m.serial_s:.0f} s ({a.basis}) for HuRoN"
        )
        print(
            f"{m.name}: tasks {rate} ({a.basis}); {eff} ({d['efficiency_other_basis']:.2f} on the "
            f"{'wall' if a.basis == 'cpu' else 'cpu'} clock); {driver}; pool start-up {d['startup_wall_s']:.2f} s "
            f"wall / {d['startup_cpu_s']:.2f} s CPU"
        )
    print("chain's global part (matches, index, 1 pair per match, the three tables written), one core:")
    print(f"{'episodes':>8} {'frames':>9} {'anchors':>8} {'matches':>9} {'anchors s':>9} {'global s':>9} {'CPU s':>8}")
    for r in scaling:
        print(
            f"{r['episodes']:>8} {r['frames']:>9.0f} {r['anchors']:>8} {r['matches']:>9} {r['anchors_wall_s']:>9.2f} "
            f"{r['wall_s']:>9.2f} {r['cpu_s']:>8.2f}"
        )
    print(
        f"at HuRoN's {derived['huron_frames']:.0f} frames: {derived['chain_global_s']:.1f} s ({a.basis}); it grows "
        f"as frames^{derived['chain_global_exponent']:.2f} between the two largest sizes"
    )

    print(
        f"\nprojected wall time for {a.hours:g} recorded hours of HuRoN ({a.episodes} episodes, "
        f"{a.huron_gb:g} GB of bags)\n"
    )
    titles = {
        "here_measured": "here, as measured",
        "here_model": f"here, {a.here_cores} free cores",
        "node": f"1 node x {a.node_cores} cores",
        "ray": f"Ray, {a.ray_nodes} x {a.node_cores} cores",
    }
    print("| stage | " + " | ".join(titles[s] for s in SETTINGS) + " | bound (node / Ray) |")
    print("|---" * (len(SETTINGS) + 2) + "|")
    for m in models:
        cells = [_fmt_h(proj[s]["stages"][m.name]["hours"]) for s in SETTINGS]
        bounds = f"{proj['node']['stages'][m.name]['bound']} / {proj['ray']['stages'][m.name]['bound']}"
        print(f"| {m.name} | " + " | ".join(cells) + f" | {bounds} |")
    print("| **total** | " + " | ".join(_fmt_h(proj[s]["total_hours"]) for s in SETTINGS) + " | |")
    by_s = derived.pop("convert_by_seconds")
    alt = {s: project_stage(by_s, a, s)[0] / HOUR for s in SETTINGS}
    print(
        "convert if its cost went with recorded seconds (messages) rather than bytes (the other end of the bracket "
        "for frames larger than the sample's): " + ", ".join(f"{titles[s]} {_fmt_h(alt[s])}" for s in SETTINGS)
    )
    derived["convert_by_seconds_hours"] = alt

    w, h = run_facts["gnm_image_size"]
    assume = [
        f"HuRoN = {a.hours:g} recorded hours (the paper), {a.episodes} episodes of {a.episode_s / 60:.1f} min "
        f"(an estimate: the paper gives 5 environments and 24 days, no bag count; {a.environments} environments x "
        f"{a.episodes // a.environments} sessions, the shape benchmarks/bench_chain.py builds); bags split by "
        "`rosbag record --split` are joined into one episode by convert, so a stage has one task per episode",
        "HuRoN's streams run at the sample's rates (SPEC / the huron profile: THETA S dual fisheye 1280x640 and "
        "fisheye 640x480 at 3 fps, 720-beam scan at 10 Hz, odometry at 20 Hz, bumper at 10 Hz, AR tags at the "
        "fisheye's rate; the paper gives no rates)",
        f"HuRoN's bags = {a.huron_gb:g} GB (docs/CLUSTER.md's figure; the paper gives no size): "
        f"{a.huron_gb * 1e3 / a.recorded_s:.2f} MB per recorded s, {k:.1f}x the synthetic sample's "
        f"{derived['sample_mb_per_recorded_s']:.2f} MB/s (JPEG q85 of a rendered world: "
        f"{conv_facts['spherical_bytes'] / conv_facts['recorded_s'] / 3 / 1e3:.0f} KB a spherical frame, "
        f"{conv_facts['fisheye_bytes'] / conv_facts['recorded_s'] / 3 / 1e3:.0f} KB a fisheye frame; frames of "
        "real scenes are larger); --huron-gb changes it",
        "convert scales by bytes at the sample's cost per byte (an upper bound where HuRoN's extra bytes are "
        "larger frames: bench_convert.py's 1920x960 JPEGs convert at 278-383 MB/s on one worker here); "
        "pedestrians, chain and the export scale by recorded seconds at the sample's cost per frame (larger real "
        "JPEGs cost more to decode: not modelled); the image bytes they read scale with the bytes ratio",
        f"a core of a {a.node_cores}-core node is as fast as one here; a unit of work costs a core what the tasks "
        f"of the {lo}-worker run cost ({a.basis} seconds clocked in the task; pedestrians with 1 thread per "
        "worker; convert's own helper threads count); the parallel efficiency is what the tasks cost with "
        f"{lo} worker(s) over what they cost with {hi} here ({a.basis} basis) and holds at {a.node_cores} "
        "workers; where the 1-worker tasks are shorter than "
        f"{MIN_TASK_S:g} s the measured efficiency is a fresh worker's first-task costs (imports, models) and the "
        "lowest measurable one stands in; the driver's own part (planning, commits, the manifest) is serial, at the "
        "1-worker rate"
        + (
            "; CPU seconds leave out waits for the disk (convert's fsync): the bandwidth lines below bound those"
            if a.basis == "cpu"
            else ""
        ),
        "the episodes are equally long and each task holds one core: a stage takes ceil(episodes / cores) "
        "rounds of one episode's time; the export's tasks are its segments, "
        f"{math.ceil(samples['export_gnm'].tasks * a.recorded_s / rec_s)} for HuRoN at the sample's rate",
        f"a node's local disk moves {a.node_disk_mbps:g} MB/s (read + write); convert reads every byte and writes "
        f"{derived['write_ratio']:.2f}x as many, pedestrians reads the spherical images and the scans, the export "
        "the fisheye images (and writes its small JPEGs); here the sample sat in the page cache",
        f"the Ray cluster: {a.ray_nodes} nodes x {a.node_cores} cores, shared storage {a.shared_storage_mbps:g} "
        f"MB/s aggregate (read + write), {a.ray_task_ms:g} ms of scheduling per task (docs/BENCHMARKS.md, a "
        f"2-node local cluster), a {a.ray_probe_ms:g} ms probe per stage run, {a.ray_start_s:g} s to start the "
        "cluster, once (in the total); the driver's core is as fast as one here",
        f"the chain's global part (matches, index, pairs, the three tables) runs on the driver after the anchors: "
        f"timed on {a.environments} environments x {a.tags_per_env} tags of {a.episode_s / 60:.1f}-min episodes "
        f"at {', '.join(map(str, sizes))} episodes per environment (benchmarks/bench_chain.py's tables, no "
        "Parquet reads); the per-episode part (anchors, with the table reads) at the sample's rate",
        f"every stage run pays one pool start-up as timed here ({hi} processes spawning and importing the stage); "
        "the Ray cluster's workers likewise on their first tasks",
        "'here, as measured' is the wall clock of the faster worker count here ("
        + ", ".join(f"{m.name} {derived[m.name]['measured_workers']}" for m in models)
        + "), with the machine's other load at the time, scaled linearly; the other columns are the model above",
        "stages at their defaults: convert durable (sha256 + fsync, no training-size copies), pedestrians "
        f"fused ({run_facts['detector']}), chain (recorded AR detections, N_m 18 at 3 fps), export gnm of the "
        f"fisheye at {run_facts['gnm_rate_hz']:g} Hz, {w}x{h} resized from the full-size frames",
    ]
    if run_facts["dataset"]:
        assume.append(f"pedestrians, chain and the export were measured on {run_facts['dataset']}")
    print()
    for line in assume:
        print(f"# assume: {line}")
    print(
        f"# note: this machine is shared with other work (load average {os.getloadavg()[0]:.2f} now): wall "
        "figures carry tens of percent of noise; CPU seconds are less sensitive to it"
    )
    return {
        "assumptions": asdict(a),
        "assume_lines": assume,
        "sample": {"minutes": args.minutes, "dataset": facts, "converted": conv_facts, **run_facts},
        "stages": {name: {"runs": [asdict(r) for r in samples[name].runs], **derived[name]} for name in STAGES},
        "models": [asdict(m) for m in models],
        "chain_scaling": scaling,
        "derived": {key: v for key, v in derived.items() if key not in STAGES},
        "projection": proj,
    }


if __name__ == "__main__":
    main()
