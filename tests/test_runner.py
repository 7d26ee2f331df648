"""The one runner: outcomes in completion order, errors as values, cancellation, progress, on both paths."""

from __future__ import annotations

import os
import time

import pytest

from huron_data.errors import ConvertError, UsageError
from huron_data.runner import LocalExecutor, Outcome, Task, make_executor, run_tasks


def square_after(i: int, delay: float, progress=None) -> dict:
    for _ in range(4):
        time.sleep(delay / 4)
        if progress is not None:
            progress(1)
    if i == 3:
        raise ConvertError(f"recording {i} is broken")
    return {"i": i, "square": i * i, "pid": os.getpid()}


def crash(i: int) -> int:
    raise RuntimeError("a bug, not a user error")


def _tasks(delays):
    return [Task(f"t{i}", square_after, (i, d), weight=4, reports_progress=True) for i, d in enumerate(delays)]


@pytest.mark.parametrize("workers", [1, 2])
def test_every_task_gives_one_outcome_and_errors_are_values(workers):
    outs = list(run_tasks(_tasks([0.02] * 5), LocalExecutor(workers), progress=False))
    assert sorted(o.key for o in outs) == [f"t{i}" for i in range(5)]
    by_key = {o.key: o for o in outs}
    assert isinstance(by_key["t3"].error, ConvertError) and "recording 3 is broken" in str(by_key["t3"].error)
    assert by_key["t3"].value is None and not by_key["t3"].ok
    assert [by_key[f"t{i}"].value["square"] for i in (0, 1, 2, 4)] == [0, 1, 4, 16]
    pids = {o.value["pid"] for o in outs if o.ok}
    assert (pids == {os.getpid()}) == (workers == 1)  # in-process only when serial


def test_the_pool_streams_outcomes_in_completion_order():
    outs = list(run_tasks(_tasks([0.8, 0.05, 0.05]), LocalExecutor(2), progress=False))
    keys = [o.key for o in outs]
    assert keys.index("t1") < keys.index("t0") and keys.index("t2") < keys.index("t0")


def mark_after(path: str, delay: float) -> str:
    time.sleep(delay)
    open(path, "w").close()
    return path


def test_closing_the_iterator_cancels_what_has_not_started(tmp_path):
    tasks = [Task(f"t{i}", mark_after, (str(tmp_path / f"done_{i}"), 0.3)) for i in range(12)]
    it = run_tasks(tasks, LocalExecutor(2), progress=False)
    first = next(it)
    it.close()  # returns once the pool has shut down: what was in flight finished, the rest never started
    assert isinstance(first, Outcome) and first.ok
    ran = len(list(tmp_path.glob("done_*")))
    assert 1 <= ran <= 4  # the first, plus at most the 2 x workers that were in flight


def test_progress_reaches_the_total_once(capsys):
    list(run_tasks(_tasks([0.01] * 3), LocalExecutor(2), desc="demo", unit="step", progress=True))
    err = capsys.readouterr().err
    assert "demo" in err and "12/12" in err and "13/12" not in err


def test_bugs_are_not_swallowed():
    with pytest.raises(RuntimeError, match="a bug"):
        list(run_tasks([Task("x", crash, (1,))], LocalExecutor(1), progress=False))


def test_bad_executor_arguments_are_clear():
    with pytest.raises(UsageError, match="unknown executor 'slurm'; executors: local"):
        make_executor("slurm")
    with pytest.raises(UsageError, match="workers must be a whole number of at least 1, not 0"):
        LocalExecutor(0)
    with pytest.raises(UsageError, match="task keys must be unique"):
        list(run_tasks([Task("a", crash, (1,)), Task("a", crash, (2,))], progress=False))
