"""Benchmark of the executors: the same convert and pedestrians work on the local pool and on a local Ray cluster.

    python benchmarks/bench_executor.py [--episodes 6] [--minutes 0.5] [--detector fused] [--rounds 3]
                                        [--noop 400] [--out DIR] [--no-namespace]

1. synthesizes ``--episodes`` recordings (once, kept in ``--out``);
2. starts a Ray cluster of two nodes with one CPU each (``ray.cluster_utils.Cluster``), so both
   backends have 2 workers, its task workers at nice 0 like the local pool's (Ray's default is 15),
   inside a network namespace that has only loopback (Ray would bind to the machine's interface
   address otherwise; ``--no-namespace`` runs it as it is, for a machine where that is fine);
3. runs convert and pedestrians (``--detector``) into fresh datasets: first on Ray cold (the cluster
   just started: its worker processes start and import on the first tasks), then ``--rounds`` times
   alternating the local pool (``workers=2``; it spawns its processes on every run, which is what the
   local backend does) and Ray warm (a running cluster, as in production); the ratio compares the best
   round of each (the one least disturbed on a shared machine) and the medians;
4. the cost of scheduling: ``--noop`` no-op tasks through the one runner on each backend (ms per task);
5. prints a table and writes everything to ``OUT/bench_executor.json``, with the per-episode costs
   (task seconds per recorded minute) that docs/CLUSTER.md turns into an estimate for the whole of HuRoN.

Target: Ray within 15% of the local pool at 2 workers (ratio Ray / local <= 1.15).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout

import argparse
import json
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

NODE = {"num_cpus": 1, "object_store_memory": 100 * 2**20}
NAMESPACE = ["unshare", "--net", "--pid", "--fork", "--mount-proc", "--kill-child"]


def noop(i: int) -> int:
    """A task that does nothing: what is left of its time is the executor's."""
    return i


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--minutes", type=float, default=0.5)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--detector", default="fused", help="pedestrians detector (fused, lidar, ...)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of local pool + Ray warm")
    ap.add_argument("--noop", type=int, default=400, help="no-op tasks for the scheduling cost")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-namespace", action="store_true", help="run Ray without a loopback-only namespace")
    ap.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)  # the namespaced half
    a = ap.parse_args(argv)
    work = a.out or Path(tempfile.mkdtemp(prefix="bench_executor_"))
    if a.inside:
        measure(a, work)
        return

    from huron_data.sim.synth import synthesize

    synth = work / "synth"
    if not synth.is_dir():
        synthesize(synth, episodes=a.episodes, minutes=a.minutes, seed=a.seed, workers=2, progress=False)
    me = [_sys.executable, str(Path(__file__).resolve()), *(argv or _sys.argv[1:]), "--out", str(work), "--inside"]
    checkout = str(Path(__file__).resolve().parent.parent)  # the Ray nodes' workers import this checkout too
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [checkout, os.environ.get("PYTHONPATH")]))}
    if a.no_namespace:
        subprocess.run(me, check=True, env=env)
    else:
        subprocess.run([*NAMESPACE, "sh", "-c", 'ip link set lo up && exec "$@"', "sh", *me], check=True, env=env)
    report(json.loads((work / "bench_executor.json").read_text()))


def measure(a: argparse.Namespace, work: Path) -> None:
    import ray
    from ray.cluster_utils import Cluster

    from huron_data.convert import convert
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from huron_data.ray_executor import RayExecutor
    from huron_data.runner import LocalExecutor, Task, run_tasks

    bags = sorted((work / "synth").glob("episode_*.bag"))
    recorded_min = a.minutes * len(bags)
    t0 = time.perf_counter()
    # Ray starts its task workers at nice 15 (worker_niceness): harmless on a node of its own, but on a machine
    # shared with other work it hands the CPUs to everything else; the local pool runs at nice 0
    head = {**NODE, "include_dashboard": False, "node_ip_address": "127.0.0.1"}
    cluster = Cluster(initialize_head=True, head_node_args={**head, "_system_config": {"worker_niceness": 0}})
    try:
        cluster.add_node(**NODE)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, logging_level="warning")
        out: dict[str, Any] = {
            "episodes": len(bags),
            "recorded_minutes": recorded_min,
            "detector": a.detector,
            "cluster_start_s": time.perf_counter() - t0,
            "cpus": os.cpu_count(),
            "load_before": os.getloadavg(),
            "runs": [],
        }
        ex_ray = RayExecutor(address=cluster.address)
        backends = {"local": lambda: LocalExecutor(2), "ray": lambda: ex_ray}
        rounds = [("ray", "ray cold")] + [("local", "local"), ("ray", "ray warm")] * a.rounds
        for n, (backend, label) in enumerate(rounds):
            root = work / f"ds_{n}"
            shutil.rmtree(root, ignore_errors=True)
            started = time.perf_counter()
            conv = convert(bags, root, executor=backends[backend](), progress=False)
            conv_s = time.perf_counter() - started
            conv.raise_for_failures()
            started = time.perf_counter()
            ped = run_pedestrians(
                root, PedestriansOptions(detector=a.detector), executor=backends[backend](), progress=False
            )
            ped_s = time.perf_counter() - started
            ped.raise_for_failures()
            out["runs"].append(
                {
                    "backend": label,
                    "convert_s": conv_s,
                    "pedestrians_s": ped_s,
                    "convert_task_s": sum(r.seconds for r in conv.done),
                    "pedestrians_task_s": sum(r.seconds for r in ped.done),
                }
            )
            shutil.rmtree(root, ignore_errors=True)
        tasks = [Task(f"noop{i}", noop, (i,)) for i in range(a.noop)]
        for label, executor in (("local", LocalExecutor(2)), ("ray", ex_ray)):
            started = time.perf_counter()
            for _ in run_tasks(tasks, executor, progress=False):
                pass
            out[f"noop_ms_{label}"] = (time.perf_counter() - started) / a.noop * 1e3
        started = time.perf_counter()
        list(run_tasks(tasks[:1], ex_ray, progress=False))
        out["ray_one_task_ms"] = (time.perf_counter() - started) * 1e3  # probe of each node + one round trip
        out["load_after"] = os.getloadavg()
    finally:
        ray.shutdown()
        cluster.shutdown()
    (work / "bench_executor.json").write_text(json.dumps(out, indent=1))


def report(r: dict[str, Any]) -> None:
    runs = r["runs"]
    for x in runs:
        x["total_s"] = x["convert_s"] + x["pedestrians_s"]
    by = {label: [x for x in runs if x["backend"] == label] for label in ("local", "ray warm", "ray cold")}
    print(
        f"{r['episodes']} episodes, {r['recorded_minutes']:g} recorded min, detector {r['detector']}; "
        f"cluster start {r['cluster_start_s']:.1f} s; load {r['load_before'][0]:.1f} -> {r['load_after'][0]:.1f} "
        f"on {r['cpus']} CPUs"
    )
    print(f"{'backend':<10} {'rounds':>6} {'convert s (best / median)':>26} {'pedestrians s (best / median)':>30}")
    for label, xs in by.items():
        cells = [
            f"{min(x[k] for x in xs):.2f} / {statistics.median(x[k] for x in xs):.2f}"
            for k in ("convert_s", "pedestrians_s")
        ]
        print(f"{label:<10} {len(xs):>6} {cells[0]:>26} {cells[1]:>30}")
    for how, pick in (("best", min), ("median", statistics.median)):
        ratios = {
            k: pick(x[k] for x in by["ray warm"]) / pick(x[k] for x in by["local"])
            for k in ("convert_s", "pedestrians_s", "total_s")
        }
        print(
            f"Ray warm / local pool ({how} rounds): convert {ratios['convert_s']:.2f}, pedestrians "
            f"{ratios['pedestrians_s']:.2f}, both {ratios['total_s']:.2f} (target <= 1.15)"
        )
    print(
        f"scheduling: {r['noop_ms_local']:.2f} ms per no-op task on the local pool, {r['noop_ms_ray']:.2f} ms on Ray; "
        f"one task on Ray (with the probe of each node) {r['ray_one_task_ms']:.0f} ms"
    )
    for label in ("local", "ray warm"):
        best = min(by[label], key=lambda x: x["total_s"])
        per_min = {k: best[f"{k}_task_s"] / r["recorded_minutes"] for k in ("convert", "pedestrians")}
        print(
            f"task seconds per recorded minute ({label}, best round, 2 at once): "
            + ", ".join(f"{k} {v:.2f}" for k, v in per_min.items())
        )


if __name__ == "__main__":
    main()
