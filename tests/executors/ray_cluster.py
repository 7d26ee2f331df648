"""The cluster side of ``test_ray_executor.py``: one real two-node Ray cluster, every scenario on it.

Run as ``python ray_cluster.py SPEC.json`` inside a network namespace that has only
loopback (and a pid namespace, so nothing outlives it); the test starts it that way.
It starts a head and a worker node (1 CPU each) with ``ray.cluster_utils.Cluster``,
runs the scenarios one after another and writes what happened to ``SPEC["results"]``
for the test to check. The cluster is shut down whatever happens.

Scenarios: the runner's contract on Ray (``runner``); every stage through the ``ray`` executor (``stages``); the
worker node killed while it runs a convert task, then a pedestrians task (``kill``); an input
in a directory a third node cannot see (``private``); a second driver on a dataset
that a first one (the CLI, as a separate process) is writing (``two_drivers``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

NODE = {"num_cpus": 1, "object_store_memory": 80 * 2**20}


class Context:
    def __init__(self, spec: dict[str, Any], cluster: Any) -> None:
        self.spec = spec
        self.work = Path(spec["work"])
        self.bags = [Path(b) for b in spec["bags"]]
        self.cluster = cluster
        self.worker = cluster.add_node(**NODE)
        self.extra: list[subprocess.Popen] = []

    def executor(self, **settings: Any) -> Any:
        from huron_data.ray_executor import RayExecutor

        return RayExecutor(address=self.cluster.address, **settings)

    def cli(self, *args: str) -> list[str]:
        return [sys.executable, "-m", "cli.main", *args]

    def replace_worker(self) -> None:
        """A fresh worker node for the next scenario, with its worker process started (imports done)."""
        import ray
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        self.worker = self.cluster.add_node(**NODE)
        self.cluster.wait_for_nodes()
        warm = ray.remote(_warm_up).options(
            num_cpus=1, scheduling_strategy=NodeAffinitySchedulingStrategy(self.worker.node_id, soft=False)
        )
        ray.get(warm.remote(), timeout=120)


def _warm_up() -> int:
    import huron_data.convert.task  # noqa: F401
    import huron_data.processors.pedestrians.pipeline  # noqa: F401

    return os.getpid()


# ---------------------------------------------------------------------------------------------------- scenarios


def square(i: int) -> int:
    return i * i


def broken(i: int) -> int:
    from huron_data.errors import ConvertError

    raise ConvertError(f"recording {i} is broken")


def bug(i: int) -> int:
    raise RuntimeError(f"a bug in task {i}")


def slow(i: int) -> int:
    time.sleep(3.0)
    return i


def runner(ctx: Context) -> dict[str, Any]:
    """The runner's contract on Ray: outcomes as values, bugs propagate, a task lost past its retries is an error."""
    from huron_data.runner import Task, run_tasks

    ex = ctx.executor()
    outcomes = list(run_tasks([Task(f"t{i}", square, (i,)) for i in range(5)] + [Task("b", broken, (7,))], ex))
    out: dict[str, Any] = {
        "values": {o.key: o.value for o in outcomes if o.ok},
        "errors": {o.key: [type(o.error).__name__, str(o.error)] for o in outcomes if not o.ok},
    }
    try:
        list(run_tasks([Task("bug", bug, (1,))], ex, progress=False))
        out["bug"] = None
    except RuntimeError as err:
        out["bug"] = [type(err).__name__, str(err).splitlines()[-1] if str(err) else ""]
    lost = [Task(f"slow{i}", slow, (i,)) for i in range(2)]
    killed: list[str | None] = []
    killer = threading.Thread(target=lambda: killed.append(kill_when_running(ctx, [t.key for t in lost])))
    killer.start()
    outcomes = list(run_tasks(lost, ctx.executor(max_retries=0), progress=False))
    killer.join()
    ctx.replace_worker()
    out["lost"] = {
        "killed_task": killed[0],
        "outcomes": {o.key: [type(o.error).__name__, str(o.error)] if o.error else o.value for o in outcomes},
    }
    return out


def stages(ctx: Context) -> dict[str, Any]:
    """Convert, pedestrians (lidar), chain, graph (with node images), GNM export, and synth and simulate through the
    CLI."""
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from huron_data.processors.tags import TagsOptions, run_tags

    ex = ctx.executor()
    root = ctx.work / "ray" / "ds"
    reports = {
        "convert": run_convert(root, ConvertOptions(inputs=ctx.bags), executor=ex, progress=False),
        "pedestrians": run_pedestrians(root, PedestriansOptions(detector="lidar"), executor=ex, progress=False),
        "chain": run_chain(root, ChainOptions(), executor=ex, progress=False),
        "graph": run_graph(root, GraphOptions(export_dir=ctx.work / "ray" / "graph"), executor=ex, progress=False),
        "gnm": run_export_gnm(
            root, GnmExportOptions(out=ctx.work / "ray" / "gnm", min_length=3), executor=ex, progress=False
        ),
        "tags": run_tags(root, TagsOptions(camera="fisheye", tag_size=0.2, frame_step=10), executor=ex, progress=False),
    }
    synth = subprocess.run(
        ctx.cli(
            "synth",
            "-o",
            str(ctx.work / "ray" / "synth"),
            "--episodes",
            "2",
            "--minutes",
            str(ctx.spec["minutes"]),
            "--seed",
            str(ctx.spec["seed"]),
            "--executor",
            "ray",
            "--ray-address",
            ctx.cluster.address,
            "--no-progress",
        ),
        capture_output=True,
        text=True,
        cwd=ctx.work,
        timeout=300,
    )
    simulate = subprocess.run(
        ctx.cli(
            "simulate",
            "-o",
            str(ctx.work / "ray" / "sim"),
            *ctx.spec["simulate"],
            "--executor",
            "ray",
            "--ray-address",
            ctx.cluster.address,
            "--no-progress",
        ),
        capture_output=True,
        text=True,
        cwd=ctx.work,
        timeout=300,
    )
    return {
        "statuses": {name: [(r.episode_id, r.status, r.reason) for r in rep.results] for name, rep in reports.items()},
        "parallelism": ex.parallelism,
        "synth": {"rc": synth.returncode, "stderr": synth.stderr[-2000:]},
        "simulate": {"rc": simulate.returncode, "stdout": simulate.stdout, "stderr": simulate.stderr[-2000:]},
    }


def kill(ctx: Context) -> dict[str, Any]:
    """The worker node dies while it runs a convert task, and again (a fresh one) during a pedestrians run."""
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.format.validate import validate_dataset
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians

    ex = ctx.executor(max_retries=2)
    root = ctx.work / "kill" / "ds"
    keys = [b.stem for b in ctx.bags]
    out: dict[str, Any] = {}
    runs: list[tuple[str, Callable[[], Any]]] = [
        ("convert", lambda: run_convert(root, ConvertOptions(inputs=ctx.bags), executor=ex, progress=False)),
        (
            "pedestrians",
            lambda: run_pedestrians(root, PedestriansOptions(detector="lidar"), executor=ex, progress=False),
        ),
    ]
    for name, run in runs:
        killed: list[str | None] = []
        killer = threading.Thread(target=lambda into=killed: into.append(kill_when_running(ctx, keys)))
        killer.start()
        t0 = time.perf_counter()
        report = run()
        seconds = time.perf_counter() - t0
        killer.join()
        out[name] = {
            "killed_task": killed[0],
            "statuses": [(r.episode_id, r.status, r.reason) for r in report.results],
            "seconds": seconds,
        }
        ctx.replace_worker()
    out["validate"] = validate_dataset(root)
    return out


def kill_when_running(ctx: Context, keys: list[str], timeout: float = 120.0) -> str | None:
    """Wait until the worker node runs a task named one of ``keys``, then kill the node (its workers first)."""
    node = ctx.worker
    raylet = node.all_processes["raylet"][0].process.pid
    titles = {f"ray::{k}" for k in keys}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        children = _children(raylet)
        running = [title for _, title in children if title in titles]
        if running:
            for pid, _ in children:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            ctx.cluster.remove_node(node, allow_graceful=False)
            return running[0].removeprefix("ray::")
        time.sleep(0.005)
    return None


def _children(parent: int) -> list[tuple[int, str]]:
    """(pid, process title) of the children of ``parent``."""
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            title = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == parent:
            found.append((int(entry), title.strip()))
    return found


def private(ctx: Context) -> dict[str, Any]:
    """A third node whose view of the private input directory is an empty tmpfs: the run is refused."""
    import ray

    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.errors import HuronError

    hidden = Path(ctx.spec["private"])
    ray_cli = Path(sys.executable).parent / "ray"
    start = (
        f"mount -t tmpfs tmpfs {hidden} && exec {ray_cli} start --address {ctx.cluster.address} --num-cpus 1 "
        f"--object-store-memory {NODE['object_store_memory']} --node-ip-address 127.0.0.1 --block"
    )
    node = subprocess.Popen(
        ["unshare", "-m", "--propagation", "private", "sh", "-c", start],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ctx.extra.append(node)
    t0 = time.perf_counter()
    deadline = time.monotonic() + 120
    while sum(n["Alive"] for n in ray.nodes()) < 3:
        if time.monotonic() > deadline or node.poll() is not None:
            return {"crash": f"the third node did not come up (rc {node.poll()})"}
        time.sleep(0.2)
    up = time.perf_counter() - t0
    root = ctx.work / "private_ds"  # on the shared disk: only the input is hidden
    result: dict[str, Any] = {"error": None}
    try:
        options = ConvertOptions(inputs=sorted(hidden.glob("*.bag")))
        run_convert(root, options, executor=ctx.executor(), progress=False)
    except HuronError as err:
        result = {"error": str(err), "type": type(err).__name__}
    result["episodes_dir"] = sorted(p.name for p in (root / "episodes").glob("*")) if root.is_dir() else []
    refused = time.perf_counter() - t0 - up
    stop_node(node)
    ctx.extra.remove(node)
    return {**result, "node_up_seconds": up, "refused_seconds": refused}


def two_drivers(ctx: Context) -> dict[str, Any]:
    """Driver A (the CLI, another process) reruns pedestrians on the stages' dataset; driver B starts meanwhile."""
    from huron_data.errors import HuronError
    from huron_data.format.manifest import WRITER_LOCK_FILE, WriterRecord
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians

    root = ctx.work / "ray" / "ds"
    first = subprocess.Popen(
        ctx.cli(
            "pedestrians",
            str(root),
            "--detector",
            "lidar",
            "--force",
            "--executor",
            "ray",
            "--ray-address",
            ctx.cluster.address,
            "--no-progress",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ctx.work,
    )
    held = False
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and first.poll() is None:
        record = WriterRecord.read(root / WRITER_LOCK_FILE)
        if record is not None and record.pid == first.pid:
            held = True
            break
        time.sleep(0.005)
    second: dict[str, Any] = {"error": None}
    if held:
        try:
            run_pedestrians(
                root, PedestriansOptions(detector="lidar", force=True), executor=ctx.executor(), progress=False
            )
        except HuronError as err:
            second = {"error": str(err), "type": type(err).__name__}
    out, err = first.communicate(timeout=300)
    return {"held_seen": held, "first": {"rc": first.returncode, "stdout": out, "stderr": err}, "second": second}


def stop_node(proc: subprocess.Popen) -> None:
    """Stop a node started with ``ray start --block`` (its process group)."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=40)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    except ProcessLookupError:
        pass


SCENARIOS: dict[str, Callable[[Context], dict[str, Any]]] = {
    "runner": runner,
    "stages": stages,
    "kill": kill,
    "private": private,
    "two_drivers": two_drivers,
}


def main(spec_path: str) -> None:
    spec = json.loads(Path(spec_path).read_text())
    import ray
    from ray.cluster_utils import Cluster

    results: dict[str, Any] = {}
    t0 = time.perf_counter()
    cluster = Cluster(
        initialize_head=True, head_node_args={**NODE, "include_dashboard": False, "node_ip_address": "127.0.0.1"}
    )
    ctx = None
    try:
        ctx = Context(spec, cluster)
        cluster.wait_for_nodes()
        ray.init(address=cluster.address, logging_level="warning")
        results["startup_seconds"] = time.perf_counter() - t0
        for name in spec.get("scenarios", list(SCENARIOS)):
            started = time.perf_counter()
            try:
                results[name] = SCENARIOS[name](ctx)
            except Exception:  # a crash is the test's failure to report; the next scenarios still run
                results[name] = {"crash": traceback.format_exc()}
            results[name]["scenario_seconds"] = time.perf_counter() - started
    finally:
        for proc in ctx.extra if ctx is not None else ():
            stop_node(proc)
        ray.shutdown()
        cluster.shutdown()
        results["total_seconds"] = time.perf_counter() - t0
        Path(spec["results"]).write_text(json.dumps(results, indent=1, default=str))


if __name__ == "__main__":
    main(sys.argv[1])
