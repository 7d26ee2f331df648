"""The shape every stage has: ``run_<stage>(dataset, options) -> <Stage>Report``.

- :class:`StageOptions` is the base of every ``<Stage>Options`` dataclass: it
  validates itself on construction (:meth:`StageOptions.validate`, raising
  :class:`OptionError` that names the option, never a CLI flag), serialises to
  JSON and has a ``key`` (a hash of the fields that change results; fields made
  with :func:`how` say *how* to run, e.g. ``workers``, and are left out).
- :class:`StageReport` is the base of every report: one :class:`EpisodeResult`
  per episode (``done``, ``skipped`` or ``failed``), a summary and warnings.
- :func:`run_episode_stage` is the loop that per-episode processors share: pick
  the episodes, skip those already done with the same options, run the rest on
  the one runner (:mod:`huron_data.runner`), record each result in the
  manifest under ``derived.<stage>`` as soon as it is known.

Adding a processor is one options class, one per-episode function and one call
of :func:`run_episode_stage` (see ``tests/test_extension_points.py``).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Generic, Literal, NoReturn, TypeAlias, TypeVar, Union, cast

from huron_data.errors import DiskFullError, ProcessingError, UsageError
from huron_data.options import coerce_choices, option
from huron_data.runner import Executor, Task, make_executor, run_tasks

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset

DatasetLike: TypeAlias = Union["Dataset", str, Path]
"""What a stage takes as its dataset: an open :class:`~huron_data.format.reader.Dataset` or where one is."""

if TYPE_CHECKING:
    from huron_data.format.meta import DerivedEntry, Record

Status = Literal["done", "skipped", "failed"]
OptionsT = TypeVar("OptionsT", bound="StageOptions")
ValueT = TypeVar("ValueT")
SummaryT = TypeVar("SummaryT")
ResultT = TypeVar("ResultT")
ReportT = TypeVar("ReportT", bound="StageReport[Any]")


class OptionError(UsageError):
    """An option of a stage has a value it cannot use; ``option`` is the field name."""

    def __init__(self, option: str, problem: str, owner: str = ""):
        self.option = option
        self.problem = problem
        self.owner = owner
        super().__init__(f"{owner}.{option}: {problem}" if owner else f"option {option}: {problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.option, self.problem, self.owner))


def how(default: Any = MISSING, *, default_factory: Any = MISSING, **spec: Any) -> Any:
    """A field that says how to run, not what to compute: left out of :attr:`StageOptions.key` and ``to_json``.
    ``spec`` declares it for the command line as :func:`huron_data.options.option` does."""
    return option(default, default_factory=default_factory, identity=False, **spec)


@dataclass(frozen=True)
class StageOptions:
    """Base of the options dataclasses of every stage (frozen: options are values)."""

    def __post_init__(self) -> None:
        coerce_choices(self, self.fail)
        self.validate()

    def validate(self) -> None:
        """Raise :class:`OptionError` (via :meth:`fail`) for a value the stage cannot use."""

    def fail(self, option: str, problem: str) -> NoReturn:
        raise OptionError(option, problem, type(self).__name__)

    def to_json(self) -> dict[str, Any]:
        """The options that decide the results, as JSON (nested dataclasses become objects)."""
        out = {}
        for f in fields(self):
            if f.metadata.get("identity", True):
                value = getattr(self, f.name)
                out[f.name] = asdict(value) if hasattr(value, "__dataclass_fields__") else value
        return json.loads(json.dumps(out, default=_jsonable))

    @property
    def key(self) -> str:
        """A short hash of :meth:`to_json`: two runs with equal keys give equal results."""
        return hashlib.sha256(json.dumps(self.to_json(), sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_json(cls: type[OptionsT], d: Mapping[str, Any], **how_fields: Any) -> OptionsT:
        """Options from :meth:`to_json` output (unknown keys are ignored; ``how_fields`` fill the rest)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in known}, **how_fields)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    raise TypeError(f"option value of type {type(obj).__name__} is not JSON serialisable")


def _empty_json() -> Any:
    return {}


@dataclass
class EpisodeResult(Generic[ValueT]):
    """What a stage did with one episode (or recording, segment set, ...).

    ``value`` is what the work gave for it: a per-episode stage's result (its ``result_type``, a
    :class:`~huron_data.format.meta.Record`; None for an episode skipped without one), or for a stage with no
    declared type a JSON object (empty when there is none).
    """

    episode_id: str
    status: Status
    reason: str = ""
    seconds: float = 0.0
    value: ValueT = field(default_factory=_empty_json)


@dataclass
class StageReport(Generic[SummaryT]):
    """What a run of a stage did: per-episode results, a summary, warnings.

    ``summary`` is the stage's summary type (a per-episode stage's ``summary_type``: a report of one declares
    the field with its type and default), or a JSON object for a stage that declares none.
    """

    stage: ClassVar[str] = ""

    dataset: Path
    results: list[EpisodeResult[Any]] = field(default_factory=list)
    summary: SummaryT = field(default_factory=_empty_json)
    warnings: list[str] = field(default_factory=list)

    def _with(self, status: Status) -> list[EpisodeResult[Any]]:
        return [r for r in self.results if r.status == status]

    @property
    def done(self) -> list[EpisodeResult[Any]]:
        return self._with("done")

    @property
    def skipped(self) -> list[EpisodeResult[Any]]:
        return self._with("skipped")

    @property
    def failed(self) -> list[EpisodeResult[Any]]:
        return self._with("failed")

    @property
    def ok(self) -> bool:
        return not self.failed

    def lines(self) -> list[str]:
        """What the run did, as the lines the command line prints on stdout (warnings and failures go to stderr
        separately); each stage's report says its own figures."""
        return [
            f"{self.stage or 'stage'}: {len(self.done)} done, {len(self.skipped)} skipped, {len(self.failed)} failed"
        ]

    def summary_json(self) -> dict[str, Any]:
        """:attr:`summary` as the JSON object the manifest records (for code that shows any stage's summary)."""
        summary: Any = self.summary
        return dict(summary.to_json() if hasattr(summary, "to_json") else summary)

    def raise_for_failures(self) -> None:
        """One :class:`ProcessingError` naming the first failure, when any episode failed."""
        if self.failed:
            first = self.failed[0]
            raise ProcessingError(
                f"{self.stage or 'stage'}: {len(self.failed)} episode(s) failed, "
                f"e.g. {first.episode_id}: {first.reason}"
            )


def check_episodes(ds: Dataset, episodes: Sequence[str] | None) -> list[str]:
    """``episodes`` (default: every complete one) after checking each exists; the error lists what does."""
    chosen = list(episodes) if episodes else list(ds.episode_ids)
    unknown = [e for e in chosen if e not in ds.episode_ids]
    if unknown:
        shown = ", ".join(ds.episode_ids[:10]) or "none"
        raise UsageError(f"dataset {ds.root} has no complete episode {unknown[0]!r}; episodes: {shown}")
    return chosen


def _count_episodes(results: Any) -> Any:
    return {"episodes": len(results)}


@dataclass(frozen=True)
class EpisodeStage(Generic[ResultT, SummaryT]):
    """A per-episode processor as :func:`run_episode_stage` drives it.

    ``work(root, episode_id, options)`` is a module-level function that processes
    one episode (writing its tables through :class:`~huron_data.Dataset`) and
    returns its result; ``is_done(ds, episode_id)`` says whether an episode's
    outputs are present; ``summarize(results)`` pools the per-episode results (episode
    id -> result, in id order); ``applies(ds, episode_id, options)`` returns why an
    episode is skipped (or None); ``reads(options)`` and ``writes(options)`` name the
    files the work reads and the directories it writes in besides the dataset (model
    weights, an export directory), for the executor to check where the work will run.

    ``result_type`` and ``summary_type`` are the :class:`~huron_data.format.meta.Record` classes of the result
    and the summary (``derived.<name>.episodes.<id>`` and ``derived.<name>.summary`` of the manifest); a stage
    that declares none works with JSON objects.
    """

    name: str
    work: Callable[..., ResultT]
    is_done: Callable[[Any, str], bool]
    summarize: Callable[[dict[str, ResultT]], SummaryT] = _count_episodes
    applies: Callable[[Any, str, Any], str | None] = lambda ds, eid, options: None
    weight: Callable[[Any, str], float] = lambda ds, eid: 1.0
    unit: str = "episode"
    reads: Callable[[Any], Sequence[str | Path]] = lambda options: ()
    writes: Callable[[Any], Sequence[str | Path]] = lambda options: ()
    result_type: type[Record] | None = None
    summary_type: type[Record] | None = None

    def results_in(self, entry: DerivedEntry) -> dict[str, ResultT]:
        """The results ``entry`` records, episode id -> result, in id order (what :attr:`summarize` takes)."""
        if self.result_type is None:
            return cast("dict[str, ResultT]", dict(sorted(entry.episodes.items())))
        return cast("dict[str, ResultT]", dict(sorted(entry.results(self.result_type).items())))

    def result_in(self, entry: DerivedEntry, episode: str) -> ResultT:
        if self.result_type is None:
            return cast(ResultT, entry.episodes[episode])
        return cast(ResultT, entry.result(episode, self.result_type))

    def summary_in(self, entry: DerivedEntry | None) -> SummaryT:
        """The summary ``entry`` records (with no entry: that of no episode, or for a stage without a summary
        type an empty object)."""
        if entry is None:
            return self.summarize({}) if self.summary_type is not None else cast(SummaryT, {})
        return cast(SummaryT, entry.summary_as(self.summary_type) if self.summary_type is not None else entry.summary)


def _json_of(value: Any) -> Record | dict[str, Any]:
    """A result or summary as :meth:`~huron_data.format.meta.DerivedEntry.put` takes it: a record, or the JSON
    object of a stage without types."""
    return cast("Record | dict[str, Any]", value)


def run_episode_stage(
    stage: EpisodeStage[ResultT, SummaryT],
    dataset: DatasetLike,
    options: StageOptions,
    report: ReportT,
    *,
    episodes: Sequence[str] | None = None,
    force: bool = False,
    executor: Executor | None = None,
    workers: int = 1,
    progress: bool = True,
    extra_args: tuple[Any, ...] = (),
) -> ReportT:
    """Run ``stage`` over the episodes of ``dataset``; fills and returns ``report``.

    The run holds the dataset's writer lock (a second writer is refused at once). Episodes
    already done with the same options key are skipped unless ``force``; the episodes to be
    redone stop being listed under ``derived.<name>`` before their tables change, and each
    result is written there as it arrives, so an interrupted run keeps what finished and a
    rerun redoes what did not. A full disk stops the run with one :class:`DiskFullError`.
    ``report.results`` hold the stage's results (None for an episode skipped without one) and
    ``report.summary`` the summary recorded at the end.
    """
    from huron_data.format.manifest import writer_lock
    from huron_data.format.meta import Manifest
    from huron_data.format.reader import Dataset

    ds = dataset if isinstance(dataset, Dataset) else Dataset(dataset)
    with writer_lock(ds.root, stage.name) as writer:
        ds.manifest = Manifest.load(ds.root)  # as the lock found it (and healed it)
        _run_episode_stage(
            stage, ds, options, report, episodes, force, executor, workers, progress, extra_args, writer.token
        )
    return report


def _run_episode_stage(
    stage: EpisodeStage[ResultT, SummaryT],
    ds: Dataset,
    options: StageOptions,
    report: StageReport[Any],
    episodes: Sequence[str] | None,
    force: bool,
    executor: Executor | None,
    workers: int,
    progress: bool,
    extra_args: tuple[Any, ...],
    token: str,
) -> None:
    from huron_data.format.layout import MANIFEST
    from huron_data.format.meta import DerivedEntry, ResultStamp

    chosen = check_episodes(ds, episodes)
    prev: DerivedEntry | None = ds.manifest.derived.get(stage.name)
    same_options = prev is not None and prev.options_key == options.key
    todo: list[str] = []
    for eid in chosen:
        why = stage.applies(ds, eid, options)
        if why is not None:
            report.results.append(EpisodeResult(eid, "skipped", why, value=None))
        elif not force and prev is not None and same_options and eid in prev.episodes and stage.is_done(ds, eid):
            done = stage.result_in(prev, eid)
            report.results.append(EpisodeResult(eid, "skipped", "already processed with these options", value=done))
        else:
            todo.append(eid)

    if prev is not None and any(eid in prev.episodes for eid in todo):
        with ds.manifest_transaction() as m:
            cur = m.derived[stage.name]
            for eid in todo:
                cur.episodes.pop(eid, None)
            cur.put_summary(_json_of(stage.summarize(stage.results_in(cur))))  # the same whatever finished first

    def record(eid: str, value: ResultT | None) -> None:
        with ds.manifest_transaction() as m:
            cur = m.derived.get(stage.name)
            entry = DerivedEntry(options=options.to_json(), options_key=options.key)
            if cur is not None and cur.options_key == options.key:
                entry.episodes = cur.episodes
            if value is not None:  # ``run``: the tables written for it carry the same (format.outputs.stage_run)
                entry.put(eid, _json_of(value), ResultStamp(options.key, token))
            entry.put_summary(_json_of(stage.summarize(stage.results_in(entry))))
            m.derived[stage.name] = entry

    tasks = [
        Task(
            eid,
            guarded_stage_work,
            (stage.name, token, stage.work, str(ds.root), eid, options, *extra_args),
            weight=stage.weight(ds, eid),
        )
        for eid in todo
    ]
    runs = run_tasks(
        tasks,
        executor or make_executor("local", workers),
        desc=stage.name,
        unit=stage.unit,
        progress=progress,
        reads=[ds.root / MANIFEST, *stage.reads(options)],
        writes=[ds.root, *stage.writes(options)],
    )
    with closing(runs):
        for out in runs:
            if isinstance(out.error, DiskFullError):
                raise out.error
            if out.error is not None:
                report.results.append(EpisodeResult(out.key, "failed", str(out.error), out.seconds, value=None))
            else:
                record(out.key, out.value)
                report.results.append(EpisodeResult(out.key, "done", seconds=out.seconds, value=out.value))
    if not todo and same_options:
        record("", None)  # refresh the summary of what is there
    report.summary = stage.summary_in(ds.manifest.derived.get(stage.name))


def run_options_stage(
    stage: EpisodeStage[ResultT, SummaryT],
    dataset: DatasetLike,
    options: StageOptions,
    report: ReportT,
    *,
    executor: Executor | None = None,
    progress: bool = True,
) -> ReportT:
    """:func:`run_episode_stage` with the how-fields a per-episode stage's options carry: ``episodes``,
    ``force`` and ``workers`` (when the options have them)."""
    return run_episode_stage(
        stage,
        dataset,
        options,
        report,
        episodes=getattr(options, "episodes", ()) or None,
        force=bool(getattr(options, "force", False)),
        executor=executor,
        workers=int(getattr(options, "workers", 1)),
        progress=progress,
    )


def threads_per_worker(executor: Executor) -> int:
    """The CPUs of this machine shared out over the executor's parallel workers (at least one each)."""

    return max(1, (os.cpu_count() or 1) // max(1, executor.parallelism))


def guarded_stage_work(stage: str, token: str, work: Callable[..., ResultT], root: str, *args: Any) -> ResultT:
    """:func:`guarded_work`, with the tables the work writes listed as part of run ``token`` of ``stage``."""
    from huron_data.format.outputs import stage_run

    with stage_run(stage, token):
        return guarded_work(token, work, root, *args)


def guarded_work(token: str, work: Callable[..., ResultT], root: str, *args: Any) -> ResultT:
    """``work(root, *args)`` on behalf of the writer holding the lock with ``token``: refused, and every commit
    of the work refused, once that writer is gone (a worker a killed writer left running)."""
    from huron_data.format.io import commit_guard
    from huron_data.format.manifest import check_writer

    check_writer(root, token)
    with commit_guard(lambda: check_writer(root, token)):
        return work(root, *args)


__all__ = [
    "EpisodeResult",
    "EpisodeStage",
    "OptionError",
    "StageOptions",
    "StageReport",
    "check_episodes",
    "guarded_stage_work",
    "guarded_work",
    "how",
    "run_episode_stage",
    "run_options_stage",
    "threads_per_worker",
]
