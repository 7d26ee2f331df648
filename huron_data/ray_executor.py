"""The ``ray`` executor: the one runner's tasks on a Ray cluster (``--executor ray``).

Each :class:`~huron_data.runner.Task` (one episode, one recording, one export
segment) becomes one Ray task; outcomes come back as they finish
(``ray.wait``), errors that are :class:`~huron_data.errors.HuronError` come
back as values exactly as on the local pool, and a task whose worker process or
node dies is retried by Ray up to ``max_retries`` times (a task that still
fails is an outcome whose error is an :class:`~huron_data.errors.ExecutorError`).
Partial progress that tasks report is not forwarded: the progress bar moves as
tasks finish.

The dataset and the inputs must live on storage that every node sees at the
same paths (a shared POSIX filesystem): tasks read and write there directly, the
driver alone writes the manifest. Before the first task, :meth:`RayExecutor.prepare`
runs one probe per node that checks it can read the inputs and sees the
driver's output directories (a file the driver wrote there) and can write in
them, and that it runs the same huron-data; a node that cannot gets one error
naming it and the path. See ``docs/CLUSTER.md``.

Ray is imported when a :class:`RayExecutor` is made, never by the rest of the package.
"""

from __future__ import annotations

import logging
import os
import socket
import uuid
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from huron_data.errors import ExecutorError, UsageError
from huron_data.runner import Executor, Outcome, Task, call_task

INSTALL_HINT = "pip install 'huron-data[ray]'"
PROBE_PREFIX = ".huron-probe-"


class RayExecutor(Executor):
    """Tasks on the Ray cluster at ``address``, each with ``task_cpus`` CPUs and ``task_gpus`` GPUs.

    ``address``: ``host:port`` of the head (or ``ray://host:10001``, or ``local`` for a new one-machine Ray);
    default the ``RAY_ADDRESS`` environment variable, else ``auto`` (the cluster this machine is part of).
    When this process is already connected (``ray.init`` called before), that connection is used.
    ``workers`` caps how many tasks are in flight (default: all; the cluster's resources decide how many run).
    ``max_retries``: how often a task is rerun after its worker or node died.
    """

    name = "ray"

    def __init__(
        self,
        workers: int | None = None,
        *,
        address: str | None = None,
        task_cpus: float = 1.0,
        task_gpus: float = 0.0,
        max_retries: int = 3,
        probe_timeout_s: float = 120.0,
    ) -> None:
        from huron_data.stage import OptionError

        owner = type(self).__name__
        if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 1):
            raise OptionError("workers", f"must be a whole number of at least 1 (or None), not {workers!r}", owner)
        if not task_cpus > 0:
            raise OptionError("task_cpus", f"must be > 0 CPUs per task, got {task_cpus!r}", owner)
        if not task_gpus >= 0:
            raise OptionError("task_gpus", f"must be >= 0 GPUs per task, got {task_gpus!r}", owner)
        if not isinstance(max_retries, int) or isinstance(max_retries, bool) or max_retries < 0:
            raise OptionError("max_retries", f"must be a whole number >= 0, got {max_retries!r}", owner)
        if not probe_timeout_s > 0:
            raise OptionError("probe_timeout_s", f"must be > 0 s, got {probe_timeout_s!r}", owner)
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or "auto"
        self.task_cpus = float(task_cpus)
        self.task_gpus = float(task_gpus)
        self.max_retries = max_retries
        self.probe_timeout_s = float(probe_timeout_s)
        self._ray = import_ray()

    def __repr__(self) -> str:
        return (
            f"RayExecutor(address={self.address!r}, task_cpus={self.task_cpus:g}, task_gpus={self.task_gpus:g}, "
            f"max_retries={self.max_retries})"
        )

    # -- the cluster ----------------------------------------------------------------------------------------------

    def connect(self) -> Any:
        """Connect this process to the cluster (once); returns the ``ray`` module."""
        ray = self._ray
        if not ray.is_initialized():
            hint = (
                "start one with `ray start --head`, or give the head's HOST:PORT (ray_address, --ray-address, "
                "RAY_ADDRESS); see docs/CLUSTER.md"
            )
            unreachable = _unreachable(self.address)
            if unreachable is not None:  # ray.init would retry for minutes
                raise ExecutorError(f"executor ray: no Ray cluster answers at {self.address} ({unreachable}); {hint}")
            try:
                ray.init(address=self.address, logging_level=logging.WARNING)
            except ConnectionError as err:
                raise ExecutorError(
                    f"executor ray: no Ray cluster at address {self.address!r} ({_first_sentence(err)}); {hint}"
                ) from err
        return ray

    def task_nodes(self) -> list[dict[str, Any]]:
        """The alive nodes that have the resources of one task (``ray.nodes()`` entries)."""
        ray = self.connect()
        return [
            n
            for n in ray.nodes()
            if n.get("Alive")
            and n["Resources"].get("CPU", 0.0) >= self.task_cpus
            and n["Resources"].get("GPU", 0.0) >= self.task_gpus
        ]

    @property
    def parallelism(self) -> int:
        if self.workers is not None:
            return self.workers
        total = self.connect().cluster_resources()
        slots = int(total.get("CPU", 0.0) // self.task_cpus)
        if self.task_gpus:
            slots = min(slots, int(total.get("GPU", 0.0) // self.task_gpus))
        return max(1, slots)

    # -- before any work: every node sees the data --------------------------------------------------------------

    def prepare(self, reads: Sequence[Path], writes: Sequence[Path]) -> None:
        from huron_data import __version__

        ray = self.connect()
        nodes = self.task_nodes()
        if not nodes:
            raise ExecutorError(
                f"executor ray: no alive node of the cluster at {self.address!r} has {self.task_cpus:g} CPU(s)"
                + (f" and {self.task_gpus:g} GPU(s)" if self.task_gpus else "")
                + " for a task; lower task_cpus/task_gpus or add nodes (an autoscaling cluster needs one worker up)"
            )
        token = uuid.uuid4().hex
        marker = f"{PROBE_PREFIX}{token}"
        expected = _as_the_driver_sees(reads)
        written: list[Path] = []
        found: dict[str, list[str]] = {}  # problem -> the nodes that have it
        try:
            for d in writes:
                try:
                    d.mkdir(parents=True, exist_ok=True)
                    (d / marker).write_text(token)
                except OSError as err:
                    raise ExecutorError(
                        f"executor ray: the driver cannot write in {d} ({err.strerror or err})"
                    ) from err
                written.append(d / marker)
            probe = ray.remote(probe_node)
            refs = {
                probe.options(
                    num_cpus=0, max_retries=0, name="huron-data probe", scheduling_strategy=_on_node(n["NodeID"])
                ).remote(expected, [str(d) for d in writes], marker, token, __version__): _node_name(n)
                for n in nodes
            }
            ready, late = ray.wait(list(refs), num_returns=len(refs), timeout=self.probe_timeout_s)
            for ref in late:
                ray.cancel(ref, force=True)
                found.setdefault(f"no answer to the probe within {self.probe_timeout_s:g} s", []).append(refs[ref])
            for ref in ready:
                try:
                    answer = ray.get(ref)
                except ray.exceptions.RayError as err:
                    answer = [f"the probe failed ({type(err).__name__}: {_first_sentence(err)})"]
                for problem in answer:
                    found.setdefault(problem, []).append(refs[ref])
        finally:
            for f in written:
                f.unlink(missing_ok=True)
        if found:
            problem, where = next(iter(found.items()))
            who = f"node {where[0]}" if len(where) == 1 else f"nodes {', '.join(where)}"
            more = f" (and {len(found) - 1} more problem(s))" if len(found) > 1 else ""
            raise ExecutorError(
                f"executor ray: {who}: {problem}{more}; every node must see the inputs and the dataset at the same "
                "paths, on a shared filesystem (docs/CLUSTER.md)"
            )

    # -- the work -------------------------------------------------------------------------------------------------

    def submit_all(self, tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        ray = self.connect()
        remote = ray.remote(run_on_node)
        cap = self.workers or len(tasks)
        waiting = list(reversed(tasks))
        pending: dict[Any, Task] = {}
        try:
            while waiting or pending:
                while waiting and len(pending) < cap:
                    task = waiting.pop()
                    ref = remote.options(
                        num_cpus=self.task_cpus,
                        num_gpus=self.task_gpus,
                        max_retries=self.max_retries,
                        retry_exceptions=False,
                        name=task.key,
                    ).remote(task)
                    pending[ref] = task
                ready, _ = ray.wait(list(pending), num_returns=1)
                for ref in ready:
                    yield self._outcome(ray, ref, pending.pop(ref))
        finally:
            for ref in pending:
                ray.cancel(ref)  # a running task gets KeyboardInterrupt and cleans its staging up

    def _outcome(self, ray: Any, ref: Any, task: Task) -> Outcome:
        try:
            outcome: Outcome = ray.get(ref)
        except ray.exceptions.RayTaskError as err:
            raise err.as_instanceof_cause() from None  # a bug in the task: its own exception, as on the local pool
        except ray.exceptions.RayError as err:
            return Outcome(
                task.key,
                error=ExecutorError(
                    f"task {task.key}: lost on the cluster after {self.max_retries} retries "
                    f"({type(err).__name__}: {_first_sentence(err)}); raise max_retries or look at the nodes' logs"
                ),
            )
        return outcome


def import_ray() -> Any:
    """The ``ray`` module, or one :class:`UsageError` saying how to install it."""
    try:
        import ray
    except ImportError as err:
        raise UsageError(f"the ray executor needs Ray, which is not installed: {INSTALL_HINT}") from err
    return ray


def run_on_node(task: Task) -> Outcome:
    """One task, in a Ray worker (partial progress is not forwarded)."""
    return call_task(task, _no_progress)


def _no_progress(increment: float) -> None:
    """Partial progress of a task on the cluster is dropped: the bar moves as tasks finish."""


def probe_node(
    reads: list[tuple[str, int | None]], writes: list[str], marker: str, token: str, version: str
) -> list[str]:
    """On one node: what is wrong there with the run's paths and software (empty when nothing is).

    ``reads`` are ``(path, size)`` as the driver sees them (``size`` None for a directory); each directory of
    ``writes`` holds the file ``marker`` with ``token`` that the driver wrote, so a node with a local directory of
    the same name is told apart from one that sees the shared one; ``version`` is the driver's huron-data.
    """
    from huron_data import __version__

    problems = []
    if __version__ != version:
        problems.append(f"huron-data {__version__} there, {version} on the driver; install the same version everywhere")
    for path, size in reads:
        try:
            if size is None:
                os.listdir(path)
            else:
                seen = os.stat(path).st_size
                if seen != size:
                    problems.append(f"input {path} is another file there ({seen} bytes, {size} on the driver)")
                    continue
                with open(path, "rb") as f:
                    f.read(1)
        except FileNotFoundError:
            problems.append(f"input {path} not found there")
        except OSError as err:
            problems.append(f"input {path} not readable there ({err.strerror or err})")
    for d in writes:
        own = Path(d) / f"{marker}.{os.getpid()}"
        try:
            if not os.path.isdir(d):
                problems.append(f"directory {d} not found there")
                continue
            if (Path(d) / marker).read_text() != token:
                problems.append(f"directory {d} there is not the driver's (its probe file differs)")
                continue
            own.write_bytes(b"probe")
            own.unlink()
        except FileNotFoundError:
            problems.append(f"directory {d} there is not the driver's (a local directory of the same name?)")
        except OSError as err:
            problems.append(f"directory {d} not writable there ({err.strerror or err})")
    return problems


def _as_the_driver_sees(reads: Sequence[Path]) -> list[tuple[str, int | None]]:
    """``(path, size)`` of the inputs (``size`` None for a directory); one the driver cannot see itself is left
    to the stage (a model name a library resolves, say)."""
    seen: list[tuple[str, int | None]] = []
    for p in reads:
        try:
            seen.append((str(p), None if p.is_dir() else p.stat().st_size))
        except OSError:
            continue
    return seen


def _unreachable(address: str) -> str | None:
    """Why nothing listens at a ``host:port`` address (None when something does, or for ``auto``, ``local``,
    ``ray://...``, which Ray resolves itself)."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return None
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=10):
            return None
    except OSError as err:
        return err.strerror or str(err)


def _on_node(node_id: str) -> Any:
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    return NodeAffinitySchedulingStrategy(node_id, soft=False)


def _node_name(node: dict[str, Any]) -> str:
    host = node.get("NodeManagerHostname") or "?"
    return f"{node.get('NodeManagerAddress', '?')} ({host}, id {node['NodeID'][:12]})"


def _first_sentence(err: BaseException) -> str:
    """The first sentence of an error's message (Ray's go on with advice for its own tools)."""
    text = str(err).strip().splitlines()[0] if str(err).strip() else ""
    head, dot, _ = text.partition(". ")
    return head + "." if dot else text


__all__ = ["INSTALL_HINT", "RayExecutor", "import_ray", "probe_node", "run_on_node"]
