"""The ``ray`` executor on a real two-node Ray cluster (never a mock).

Every stage through Ray gives the local backend's outputs (tables equal, image and
other files identical, the same manifest apart from times); a worker node killed
while it runs a convert task and a pedestrians task costs nothing; an input that a
node cannot see is one clear error; a second driver on a dataset being written is
one clear error and the first run loses nothing.

The cluster runs in ``ray_cluster.py`` inside a network namespace that has only
loopback (Ray binds to the machine's interface address otherwise) and a pid
namespace (whatever happens, nothing of it outlives the run). One cluster serves
the whole module: the scenarios run once, the tests below check what they left.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow.parquet as pq
import pytest

from huron_data.errors import UsageError
from huron_data.stage import OptionError

HELPER = Path(__file__).with_name("ray_cluster.py")
EPISODES, MINUTES, SEED = 4, 0.3, 7
SIMULATE = ["--scenarios", "600", "--batch-size", "200", "--seed", str(SEED)]  # three tasks
NAMESPACE = ["unshare", "--net", "--pid", "--fork", "--mount-proc", "--kill-child"]
TIME_KEYS = {
    "seconds",
    "created_ns",
    "updated_ns",
    "finished_ns",
    "written_ns",
    "options_key",
    "run",
}  # key: of paths; run: a token


def _namespace_problem() -> str | None:
    """Why a loopback-only namespace cannot be made here (None when it can)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return "unshare or ip (util-linux, iproute2) not installed: no loopback-only namespace for the Ray cluster"
    probe = subprocess.run(
        [*NAMESPACE, "sh", "-c", "ip link set lo up && unshare --mount true"], capture_output=True, text=True
    )
    if probe.returncode != 0:
        return (
            "network/pid/mount namespaces are not permitted here (unshare: "
            f"{probe.stderr.strip() or probe.returncode}); the Ray cluster must stay on loopback"
        )
    return None


@dataclass
class ClusterRun:
    work: Path
    bags: list[Path]
    results: dict[str, Any]

    def scenario(self, name: str) -> dict[str, Any]:
        got = self.results.get(name)
        assert got is not None, f"scenario {name} did not run"
        assert "crash" not in got, got["crash"]
        return got


@pytest.fixture(scope="module")
def cluster_run(tmp_path_factory: pytest.TempPathFactory) -> ClusterRun:
    pytest.importorskip("ray", reason="Ray is not installed: pip install 'huron-data[ray]'")
    why = _namespace_problem()
    if why is not None:
        pytest.skip(why)
    from huron_data.sim.synth import synthesize

    work = tmp_path_factory.mktemp("ray")
    bags = synthesize(work / "rec", episodes=EPISODES, minutes=MINUTES, seed=SEED, workers=1, progress=False)
    private = work / "private"
    private.mkdir()
    shutil.copy(bags[0], private / bags[0].name)
    _local_baseline(work / "local", bags)
    spec = {
        "work": str(work),
        "bags": [str(b) for b in bags],
        "private": str(private),
        "minutes": MINUTES,
        "seed": SEED,
        "simulate": SIMULATE,
        "results": str(work / "results.json"),
    }
    (work / "spec.json").write_text(json.dumps(spec))
    proc = subprocess.run(
        [
            *NAMESPACE,
            "sh",
            "-c",
            'ip link set lo up && exec "$0" "$1" "$2"',
            sys.executable,
            HELPER,
            work / "spec.json",
        ],
        cwd=work,
        capture_output=True,
        text=True,
        timeout=600,
    )
    if not (work / "results.json").is_file():
        pytest.fail(f"the cluster run failed (exit {proc.returncode}):\n{proc.stderr[-4000:]}")
    return ClusterRun(work, bags, json.loads((work / "results.json").read_text()))


def _local_baseline(run: Path, bags: list[Path]) -> None:
    """The same stages with the same options on the local backend (in this process)."""
    from cli.main import main
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
    from huron_data.processors.chain import ChainOptions, run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
    from huron_data.processors.tags import TagsOptions, run_tags

    root = run / "ds"
    run_convert(root, ConvertOptions(inputs=bags), progress=False).raise_for_failures()
    run_pedestrians(root, PedestriansOptions(detector="lidar"), progress=False).raise_for_failures()
    run_chain(root, ChainOptions(), progress=False).raise_for_failures()
    run_graph(root, GraphOptions(export_dir=run / "graph"), progress=False).raise_for_failures()
    run_export_gnm(root, GnmExportOptions(out=run / "gnm", min_length=3), progress=False)
    run_tags(root, TagsOptions(camera="fisheye", tag_size=0.2, frame_step=10), progress=False).raise_for_failures()
    with pytest.raises(SystemExit) as done:  # the command line, as on the cluster
        main(["simulate", "-o", str(run / "sim"), *SIMULATE, "--no-progress"])
    assert done.value.code == 0


# ------------------------------------------------------------------------------------------------ comparing


def _normalized(value: Any, runs: dict[str, str]) -> Any:
    """JSON with the time keys dropped and run directories replaced by a placeholder."""
    if isinstance(value, dict):
        return {k: _normalized(v, runs) for k, v in value.items() if k not in TIME_KEYS}
    if isinstance(value, list):
        return [_normalized(v, runs) for v in value]
    if isinstance(value, str):
        for run, name in runs.items():
            value = value.replace(run, name)
    return value


def differences(a: Path, b: Path, runs: dict[str, str], skip: Any = lambda rel: False) -> list[str]:
    """What differs between the visible files below ``a`` and ``b`` (hidden names: locks, staging, temps)."""

    def files(root: Path) -> set[str]:
        return {
            p.relative_to(root).as_posix()
            for p in root.rglob("*")
            if p.is_file() and not any(part.startswith(".") for part in p.relative_to(root).parts)
        }

    fa = {f for f in files(a) if not skip(f)}
    fb = {f for f in files(b) if not skip(f)}
    found = [f"only in {a}: {f}" for f in sorted(fa - fb)] + [f"only in {b}: {f}" for f in sorted(fb - fa)]
    for rel in sorted(fa & fb):
        pa, pb = a / rel, b / rel
        if pa.suffix == ".parquet":  # the same bytes, or equal tables (NaN != NaN in Table.equals)
            same = pa.read_bytes() == pb.read_bytes() or pq.read_table(pa).equals(pq.read_table(pb))
        elif pa.suffix == ".json":
            same = _normalized(json.loads(pa.read_text()), runs) == _normalized(json.loads(pb.read_text()), runs)
        elif pa.suffix in (".md", ".yaml", ".txt"):
            same = _normalized(pa.read_text(), runs) == _normalized(pb.read_text(), runs)
        else:
            same = pa.read_bytes() == pb.read_bytes()
        if not same:
            found.append(f"differs: {rel}")
    return found


def _runs(cr: ClusterRun, *names: str) -> dict[str, str]:
    return {str(cr.work / n): "<RUN>" for n in names}


# ------------------------------------------------------------------------------------------------ on the cluster


def test_outcomes_errors_and_lost_tasks_on_ray(cluster_run: ClusterRun) -> None:
    got = cluster_run.scenario("runner")
    assert got["values"] == {f"t{i}": i * i for i in range(5)}
    assert got["errors"] == {"b": ["ConvertError", "recording 7 is broken"]}  # an error is a value
    assert got["bug"] is not None and "RuntimeError" in got["bug"][0], got["bug"]  # a bug propagates, as itself
    assert "a bug in task 1" in got["bug"][1]
    lost = got["lost"]
    assert lost["killed_task"] in ("slow0", "slow1"), "the node was not killed while it ran a task"
    assert lost["outcomes"][lost["killed_task"]][0] == "ExecutorError"
    assert "lost on the cluster after 0 retries" in lost["outcomes"][lost["killed_task"]][1]
    other = "slow1" if lost["killed_task"] == "slow0" else "slow0"
    assert lost["outcomes"][other] == int(other[-1])


def test_every_stage_on_ray_gives_the_local_outputs(cluster_run: ClusterRun) -> None:
    got = cluster_run.scenario("stages")
    for stage, results in got["statuses"].items():
        assert results and all(status in ("done", "skipped") for _, status, _ in results), (stage, results)
    assert got["parallelism"] == 2  # two nodes of one CPU
    runs = _runs(cluster_run, "ray", "local")
    for part in ("ds", "graph", "gnm"):
        assert differences(cluster_run.work / "local" / part, cluster_run.work / "ray" / part, runs) == [], part
    assert got["synth"]["rc"] == 0, got["synth"]["stderr"]
    assert got["simulate"]["rc"] == 0, got["simulate"]["stderr"]
    assert got["simulate"]["stdout"].startswith("simulated 600 scenarios x 80 steps: 97200 rows in ")
    assert differences(cluster_run.work / "local" / "sim", cluster_run.work / "ray" / "sim", runs) == []
    for name in ("social_force.parquet", "social_force.json", "social_force_examples.png"):  # byte for byte
        assert (cluster_run.work / "local" / "sim" / name).read_bytes() == (
            cluster_run.work / "ray" / "sim" / name
        ).read_bytes(), name
    later = {f"episode_{i:03d}" for i in range(2, EPISODES)}
    assert (
        differences(cluster_run.work / "rec", cluster_run.work / "ray" / "synth", {}, lambda rel: rel[:11] in later)
        == []
    )


def test_a_worker_node_killed_mid_run_costs_nothing(cluster_run: ClusterRun) -> None:
    from huron_data.format.validate import validate_dataset

    got = cluster_run.scenario("kill")
    keys = {b.stem for b in cluster_run.bags}
    for stage in ("convert", "pedestrians"):
        assert got[stage]["killed_task"] in keys, f"{stage}: the node was not killed while it ran a task"
        assert [s for _, s, _ in got[stage]["statuses"]] == ["done"] * EPISODES, got[stage]["statuses"]
    assert got["validate"] == []
    kill_ds = cluster_run.work / "kill" / "ds"
    assert validate_dataset(kill_ds) == []

    def not_made_by_the_kill_run(rel: str) -> bool:  # the local run went on to chain, graph and tags
        return (
            rel.startswith("derived/")
            or "/graph_" in rel
            or rel.endswith(("outputs.json", "/tag_detections.parquet"))
            or rel == "manifest.json"
        )

    local_ds = cluster_run.work / "local" / "ds"
    runs = _runs(cluster_run, "kill", "local")
    assert differences(local_ds, kill_ds, runs, not_made_by_the_kill_run) == []

    def read(path: Path) -> Any:
        return _normalized(json.loads(path.read_text()), runs)

    local, killed = read(local_ds / "manifest.json"), read(kill_ds / "manifest.json")
    assert killed["episodes"] == local["episodes"]
    assert killed["derived"]["pedestrians"] == local["derived"]["pedestrians"]
    for eid in killed["episodes"]:  # the provenance of the tables the kill run wrote
        here, there = (read(d / "episodes" / eid / "outputs.json") for d in (kill_ds, local_ds))
        there["files"] = {
            name: entry for name, entry in there["files"].items() if not name.startswith(("graph_", "tag_detections"))
        }
        assert here == there, eid


def test_an_input_a_node_cannot_see_is_one_clear_error(cluster_run: ClusterRun) -> None:
    got = cluster_run.scenario("private")
    hidden = cluster_run.work / "private" / cluster_run.bags[0].name
    assert got["type"] == "ExecutorError", got
    message = got["error"]
    assert "\n" not in message
    assert message.startswith("executor ray: node 127.0.0.1 (")
    assert f"input {hidden} not found there" in message
    assert "shared filesystem" in message and "more problem" not in message
    assert got["episodes_dir"] == []  # refused before any work


def test_a_second_driver_on_one_dataset_is_one_clear_error(cluster_run: ClusterRun) -> None:
    from huron_data.format.validate import validate_dataset

    got = cluster_run.scenario("two_drivers")
    assert got["held_seen"], "the first driver was never seen holding the writer lock"
    assert got["second"]["type"] == "DatasetBusyError", got
    assert "is being written by pedestrians (pid" in got["second"]["error"]
    assert got["first"]["rc"] == 0, got["first"]["stderr"]
    assert validate_dataset(cluster_run.work / "ray" / "ds") == []  # and its outputs equal the local ones (above)


# ------------------------------------------------------------------------------------------------ without a cluster


def _cli_in_subprocess(tmp_path: Path, prelude: str, args: list[str]) -> dict[str, Any]:
    code = (
        f"import json, sys\n{prelude}\nfrom cli.main import main\n"
        f"try:\n    main({args!r})\nexcept SystemExit as e:\n    rc = e.code\n"
        "print(json.dumps({'rc': rc, 'ray': 'ray' in sys.modules}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    return {**json.loads(proc.stdout.strip().splitlines()[-1]), "stderr": proc.stderr}


def test_the_local_executor_never_imports_ray(tmp_path: Path) -> None:
    synth = ["synth", "-o", str(tmp_path / "s"), "--episodes", "1", "--minutes", "0.05", "--no-progress"]
    got = _cli_in_subprocess(tmp_path, "", [*synth, "--executor", "local"])
    assert got["rc"] == 0, got["stderr"]
    assert not got["ray"]


def test_without_ray_the_ray_executor_says_how_to_install_it(tmp_path: Path) -> None:
    synth = ["synth", "-o", str(tmp_path / "s"), "--episodes", "1", "--minutes", "0.05", "--no-progress"]
    got = _cli_in_subprocess(tmp_path, "sys.modules['ray'] = None", [*synth, "--executor", "ray"])
    assert got["rc"] == 2
    assert got["stderr"].strip() == (
        "huron-data: error: the ray executor needs Ray, which is not installed: pip install 'huron-data[ray]'"
    )
    assert not (tmp_path / "s").exists()


def test_ray_settings_are_checked_and_named() -> None:
    from huron_data.ray_executor import RayExecutor

    with pytest.raises(OptionError, match=r"RayExecutor\.task_cpus: must be > 0 CPUs per task, got 0"):
        RayExecutor(task_cpus=0)
    with pytest.raises(OptionError, match=r"RayExecutor\.max_retries: must be a whole number >= 0, got -1"):
        RayExecutor(max_retries=-1)
    from cli.common import build_executor

    with pytest.raises(UsageError, match=r"--task-cpus, --max-retries apply to --executor ray only"):
        build_executor("local", task_cpus=2.0, max_retries=1)
    assert build_executor("local") is None


def test_no_cluster_at_the_address_is_one_clear_error() -> None:
    pytest.importorskip("ray", reason="Ray is not installed: pip install 'huron-data[ray]'")
    from huron_data.errors import ExecutorError
    from huron_data.ray_executor import RayExecutor

    with pytest.raises(ExecutorError, match=r"no Ray cluster answers at 127\.0\.0\.1:1 \(Connection refused\); start"):
        RayExecutor(address="127.0.0.1:1").connect()  # loopback, where nothing listens: refused at once


@pytest.mark.parametrize("name", ["convert", "pedestrians", "chain", "graph", "export", "synth", "simulate"])
def test_every_stage_command_has_the_executor_options(name: str) -> None:
    import importlib

    params = {p.name for p in importlib.import_module(f"cli.cmd_{name}").command.params}
    assert {"executor", "ray_address", "task_cpus", "task_gpus", "max_retries", "workers"} <= params
