"""The one runner: every stage's per-episode (or per-recording) work goes through it.

A stage describes its work as :class:`Task` objects (a picklable module-level
function and its arguments, with a weight for the progress bar) and hands them
to :func:`run_tasks`, which runs them on an :class:`Executor` and yields an
:class:`Outcome` per task **in completion order**. A task that raises a
:class:`~huron_data.errors.HuronError` yields an outcome that carries the
error as a value, so one bad episode never stops the others; the caller decides
whether to go on (closing the iterator cancels what has not started).

Executors are a table (:data:`EXECUTORS`); stages never know which one runs
them. ``local`` runs tasks in this process when ``workers`` is 1 and otherwise on
a pool of ``spawn``-started processes (a forked child of a process that already
used OpenCV's thread pool can deadlock); ``ray`` runs them on a Ray cluster
(:mod:`huron_data.ray_executor`, imported only when chosen). A backend is one
class with :meth:`Executor.submit_all` and one line in the table.

A stage names the paths its tasks read and the directories they write
(``run_tasks(..., reads=, writes=)``); before the first task the executor's
:meth:`Executor.prepare` may check that every place tasks run sees them.

::

    tasks = [Task(eid, work_on_episode, (root, eid, options), weight=n_frames) for eid in ids]
    for outcome in run_tasks(tasks, make_executor("local", workers=2), desc="pedestrians", unit="frame"):
        if outcome.error is not None: ...
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_mod
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Generator, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

from huron_data._lazy import skip_pandas_probe
from huron_data.errors import HuronError, UsageError

ProgressFn = Callable[[float], None]
"""Called by a task with an increment of its own progress, in the units of its weight."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args, **kwargs)``, ``fn`` a module-level function (it may run in another process).

    ``weight`` is what the task counts for on the progress bar (bytes, frames,
    episodes). With ``reports_progress`` the function is also given
    ``progress=`` a :data:`ProgressFn` to report partial progress; the runner
    tops the bar up to ``weight`` when the task ends.
    """

    key: str
    fn: Callable[..., Any]
    args: tuple[Any, ...] = ()
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    weight: float = 1.0
    reports_progress: bool = False


@dataclass
class Outcome:
    """What one task gave: its ``value``, or the :class:`HuronError` it raised (``error``), and how long it ran."""

    key: str
    value: Any = None
    error: HuronError | None = None
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


def call_task(task: Task, progress: ProgressFn | None) -> Outcome:
    """Run one task here, turning a :class:`HuronError` into an outcome (other exceptions are bugs and propagate)."""
    t0 = time.perf_counter()
    kwargs = dict(task.kwargs)
    if task.reports_progress:
        kwargs["progress"] = progress
    try:
        value = task.fn(*task.args, **kwargs)
    except HuronError as err:
        return Outcome(task.key, error=err, seconds=time.perf_counter() - t0)
    return Outcome(task.key, value=value, seconds=time.perf_counter() - t0)


class Executor(ABC):
    """Where tasks run. :meth:`submit_all` yields outcomes as tasks finish; ``on_progress(key, increment)`` is
    called (in this process) with the partial progress that tasks report."""

    name: str = ""

    @abstractmethod
    def __init__(self, workers: int = 1) -> None:
        """``workers``: how many tasks may run at once (a backend may read more settings of its own)."""

    @abstractmethod
    def submit_all(self, tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        """Run ``tasks``; yield one outcome each, in completion order. Closing the iterator cancels the rest."""

    @property
    def parallelism(self) -> int:
        """How many tasks run at once."""
        return 1

    @abstractmethod
    def prepare(self, reads: Sequence[Path], writes: Sequence[Path]) -> None:
        """Before any task runs: check that where tasks run, ``reads`` (inputs: files or directories) can be read
        and files can be made in the directories ``writes``; raise one clear error otherwise."""


class LocalExecutor(Executor):
    """This machine: in-process with ``workers=1``, else a pool of ``workers`` spawned processes."""

    name = "local"

    def __init__(self, workers: int = 1, *, max_in_flight: int | None = None) -> None:
        if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
            raise UsageError(f"workers must be a whole number of at least 1, not {workers!r}")
        self.workers = workers
        self.max_in_flight = max_in_flight or 2 * workers

    @property
    def parallelism(self) -> int:
        return self.workers

    def prepare(self, reads: Sequence[Path], writes: Sequence[Path]) -> None:
        """Nothing to check: tasks run on this machine, where the stage has already looked at its paths."""

    def submit_all(self, tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        if self.workers == 1 or len(tasks) <= 1:
            yield from self._serial(tasks, on_progress)
        else:
            yield from self._pool(tasks, on_progress)

    @staticmethod
    def _serial(tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        for task in tasks:

            def report(inc: float, key: str = task.key) -> None:
                on_progress(key, inc)

            yield call_task(task, report)

    def _pool(self, tasks: list[Task], on_progress: Callable[[str, float], None]) -> Iterator[Outcome]:
        ctx = multiprocessing.get_context("spawn")
        progress_queue = ctx.Queue() if any(t.reports_progress for t in tasks) else None
        pool = ProcessPoolExecutor(
            max_workers=min(self.workers, len(tasks)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(progress_queue, os.getpid()),
        )
        waiting = list(reversed(tasks))
        pending: dict[Future[Outcome], Task] = {}
        try:
            while waiting or pending:
                while waiting and len(pending) < self.max_in_flight:
                    task = waiting.pop()
                    pending[pool.submit(_call_in_worker, task)] = task
                done, _ = wait(
                    pending, timeout=0.1 if progress_queue is not None else None, return_when=FIRST_COMPLETED
                )
                if progress_queue is not None:
                    _drain(progress_queue, on_progress)
                for fut in done:
                    task = pending.pop(fut)
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()
            pool.shutdown(wait=True, cancel_futures=True)
            if progress_queue is not None:
                _drain(progress_queue, on_progress)
                progress_queue.close()


_WORKER_QUEUE: Any = None


def _init_worker(progress_queue: Any, parent_pid: int) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = progress_queue
    die_with_parent(parent_pid)
    skip_pandas_probe()


def die_with_parent(parent_pid: int) -> None:
    """End this worker process when its driver ``parent_pid`` dies, however it dies: on Linux the kernel sends
    SIGKILL (``PR_SET_PDEATHSIG``); elsewhere a thread watches for the process being reparented. A worker never
    outlives the run it belongs to (and, through ``check_writer``, never commits after it)."""
    import signal
    import threading

    if sys.platform.startswith("linux"):
        import ctypes

        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(1, signal.SIGKILL, 0, 0, 0) == 0:  # PR_SET_PDEATHSIG
                if os.getppid() != parent_pid:  # it died before we asked
                    os._exit(1)
                return
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


def _call_in_worker(task: Task) -> Outcome:
    q = _WORKER_QUEUE
    report = (lambda inc: q.put((task.key, float(inc)))) if q is not None else None
    return call_task(task, report)


def _drain(q: Any, on_progress: Callable[[str, float], None]) -> None:
    while True:
        try:
            key, inc = q.get_nowait()
        except queue_mod.Empty:
            return
        on_progress(key, inc)


EXECUTORS: dict[str, str] = {
    "local": "huron_data.runner:LocalExecutor",
    "ray": "huron_data.ray_executor:RayExecutor",
}
"""Executor name -> ``module:class``, imported when chosen (so ``local`` never imports Ray)."""


def executor_class(name: str) -> type[Executor]:
    """The executor class called ``name`` in :data:`EXECUTORS`."""
    if name not in EXECUTORS:
        raise UsageError(f"unknown executor {name!r}; executors: {', '.join(sorted(EXECUTORS))}")
    module, _, cls = EXECUTORS[name].partition(":")
    found: type[Executor] = getattr(import_module(module), cls)
    return found


def make_executor(name: str | Executor = "local", workers: int | None = None, **settings: Any) -> Executor:
    """The executor called ``name`` (``local``, ``ray``), or ``name`` itself when it already is one.

    ``workers`` is how many tasks run at once (local: the pool size, default 1; ray: a cap, default none, the
    cluster's resources decide); ``settings`` are the backend's own (see :class:`~huron_data.ray_executor.RayExecutor`).
    """
    if isinstance(name, Executor):
        return name
    cls = executor_class(name)
    return cls(workers=workers, **settings) if workers is not None else cls(**settings)


def run_tasks(
    tasks: Iterable[Task],
    executor: Executor | None = None,
    *,
    desc: str = "",
    unit: str = "task",
    progress: bool = True,
    unit_scale: bool = False,
    reads: Iterable[str | Path] = (),
    writes: Iterable[str | Path] = (),
) -> Generator[Outcome, None, None]:
    """Run ``tasks`` on ``executor`` (default: in this process) with a progress bar; yield outcomes as they finish.

    ``reads`` are the inputs the tasks read (files or directories) and ``writes`` the directories they write in:
    the executor checks them where the tasks will run before the first one starts (:meth:`Executor.prepare`).
    """
    from tqdm import tqdm

    tasks = list(tasks)
    executor = executor or LocalExecutor(1)
    by_key = {t.key: t for t in tasks}
    if len(by_key) != len(tasks):
        raise UsageError("task keys must be unique within one run")
    if tasks:
        executor.prepare([Path(p) for p in reads], [Path(p) for p in writes])
    reported: dict[str, float] = {}
    total: float = float(sum(t.weight for t in tasks))
    if total.is_integer():
        total = int(total)
    bar = tqdm(
        total=total,
        desc=desc,
        unit=unit,
        disable=not progress,
        leave=True,
        unit_scale=unit_scale,
        unit_divisor=1024 if unit == "B" else 1000,
    )

    def advance(step: float) -> None:
        bar.update(int(step) if float(step).is_integer() else step)

    def on_progress(key: str, inc: float) -> None:
        room = by_key[key].weight - reported.get(key, 0.0)
        step = max(0.0, min(float(inc), room))
        if step:
            reported[key] = reported.get(key, 0.0) + step
            advance(step)

    try:
        for outcome in executor.submit_all(tasks, on_progress):
            rest = by_key[outcome.key].weight - reported.get(outcome.key, 0.0)
            reported[outcome.key] = by_key[outcome.key].weight
            if rest > 0:
                advance(rest)
            yield outcome
    finally:
        bar.close()


__all__ = [
    "EXECUTORS",
    "Executor",
    "LocalExecutor",
    "Outcome",
    "ProgressFn",
    "Task",
    "call_task",
    "executor_class",
    "make_executor",
    "run_tasks",
]
