"""The SACSoN social force dataset: one robot and one pedestrian per scenario.

Following the paper's appendix ("Simulation dataset from social force model"):
the robot (agent 0, nominal 0.3 m/s) starts at a random angle on a circle of
radius 2.0 m, the pedestrian (agent 1, nominal 0.8 m/s) at an independent random
angle on a circle of radius 5.3 m = 0.8 / 0.3 * 2.0 m, both centred at the origin,
so both reach the origin after about 6.6 s and usually meet there. Each goal is
the opposite point of the agent's circle and each agent starts at its nominal
speed toward it. The robot's goal is then shortened: with probability
``shorten_fraction`` (default 1, every scenario) it is moved to
``start + f * (goal - start)`` with ``f ~ U(shorten_range)`` (default U(0.3, 1.0)),
so the robot stops on its chord before the original goal, often before the
origin, to emulate giving way. Both agents obey the social force model
(:mod:`huron_data.sim.social_force`); the robot is an ordinary agent with desired
speed 0.3 m/s.

On disk (``write_simulation``)::

    OUT/
      social_force.parquet       table ``sim_social_force`` (schemas/tables/sim_social_force.yaml)
      social_force.json          every parameter, the seed, the format version and the counts
      social_force_examples.png  a few scenarios' paths, robot vs pedestrian
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from collections.abc import Callable
from contextlib import closing
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from huron_data import __version__
from huron_data.errors import DatasetError, HuronError, SchemaError, UsageError
from huron_data.format.images import file_checksum
from huron_data.format.io import TEMP_SUFFIX, commit_rename, fsync_file, remove_leftover_temps
from huron_data.format.manifest import writer_lock
from huron_data.format.paths import check_output_dir
from huron_data.format.schema import check_table, table_spec
from huron_data.format.versions import SIMULATION
from huron_data.runner import Executor, ProgressFn, Task, make_executor, run_tasks
from huron_data.sim.options import SimulateOptions
from huron_data.sim.social_force import SocialForceParams, simulate
from huron_data.stage import StageReport

TABLE_NAME = "sim_social_force"
PARQUET_NAME = "social_force.parquet"
SIDECAR_NAME = "social_force.json"
PLOT_NAME = "social_force_examples.png"
ROBOT, PEDESTRIAN = 0, 1


@dataclass
class SimulateReport(StageReport):
    """What a simulation wrote: the table (``table``), its sidecar, and the robot-pedestrian distances.

    ``summary`` holds ``scenarios``, ``steps``, ``rows`` and ``min_distance_m`` ({min, median, max} of the
    per-scenario minimum robot-pedestrian distance); there are no per-episode results.
    """

    stage: ClassVar[str] = "simulate"

    table: pa.Table | None = field(default=None, repr=False)
    sidecar: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    def lines(self) -> list[str]:
        s = self.summary
        d = s["min_distance_m"]
        return [
            f"simulated {s['scenarios']} scenarios x {s['steps']} steps: {s['rows']} rows in {self.dataset}; "
            f"min robot-pedestrian distance [m] min {d['min']:.3f} / median {d['median']:.3f} / max {d['max']:.3f}; "
            f"{self.seconds:.2f} s"
        ]


def run_simulate(
    out_dir: str | Path, options: SimulateOptions, *, executor: Executor | None = None, progress: bool = True
) -> SimulateReport:
    """Simulate the scenarios of ``options`` (one task per batch on ``executor``, default a local pool of
    ``options.workers``) and write them into ``out_dir`` (:func:`write_simulation`)."""
    check_output_dir(out_dir)  # under a file, /proc or /sys, not writable: one clear line before simulating
    start = time.perf_counter()
    table = simulate_config(options, progress=progress, executor=executor)
    sidecar = write_simulation(out_dir, table, options)
    d = min_robot_ped_distance(table)
    summary = {
        "scenarios": options.n_scenarios,
        "steps": options.steps,
        "rows": len(table),
        "min_distance_m": {"min": float(d.min()), "median": float(np.median(d)), "max": float(d.max())},
    }
    return SimulateReport(
        dataset=Path(out_dir), summary=summary, table=table, sidecar=sidecar, seconds=time.perf_counter() - start
    )


def initial_states(
    config: SimulateOptions,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Initial (pos, vel, goal, desired_speed, original_robot_goal) for every scenario, [S, 2, ...].

    All randomness is drawn here, up front, from ``numpy.random.default_rng(seed)``,
    so the result does not depend on the batch size.
    """
    rng = np.random.default_rng(config.seed)
    s = config.n_scenarios
    theta = rng.uniform(0.0, 2.0 * np.pi, size=(s, 2))  # column 0 robot, 1 pedestrian
    shorten = rng.random(s) < config.shorten_fraction
    factor = np.where(shorten, rng.uniform(config.shorten_range[0], config.shorten_range[1], size=s), 1.0)

    radius = np.array([config.robot_radius_circle, config.ped_radius_circle])
    speed = np.array([config.robot_speed, config.ped_speed])
    unit = np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # [S, 2, 2]
    pos = radius[None, :, None] * unit
    goal = -pos
    vel = -speed[None, :, None] * unit
    original_robot_goal = goal[:, ROBOT].copy()
    goal[:, ROBOT] = pos[:, ROBOT] + factor[:, None] * (goal[:, ROBOT] - pos[:, ROBOT])
    desired = np.broadcast_to(speed, (s, 2)).copy()
    return pos, vel, goal, desired, original_robot_goal


def simulate_config(config: SimulateOptions, progress: bool = False, executor: Executor | None = None) -> pa.Table:
    """Run the scenarios of ``config`` in vectorised batches, one task each on ``executor`` (default: a local pool
    of ``config.workers``); the long-form ``sim_social_force`` table, the same for any batch size or executor."""
    pos0, vel0, goal, desired, _ = initial_states(config)
    s, t1 = config.n_scenarios, config.steps + 1
    pos = np.empty((s, t1, 2, 2))
    vel = np.empty((s, t1, 2, 2))
    batches = {f"scenarios {a}-{min(a + config.batch_size, s) - 1}": a for a in range(0, s, config.batch_size)}
    tasks = []
    for key, a in batches.items():
        b = min(a + config.batch_size, s)
        args = (pos0[a:b], vel0[a:b], goal[a:b], desired[a:b], config.steps, config.dt, config.force)
        tasks.append(Task(key, simulate_batch, args, weight=config.steps, reports_progress=True))
    runs = run_tasks(
        tasks, executor or make_executor("local", config.workers), desc="social force", unit="step", progress=progress
    )
    with closing(runs):
        for outcome in runs:
            if outcome.error is not None:
                raise outcome.error
            a = batches[outcome.key]
            p, v = outcome.value
            pos[a : a + p.shape[0]] = p
            vel[a : a + v.shape[0]] = v
    return _to_table(pos, vel, goal, config.dt)


def simulate_batch(
    pos0: np.ndarray,
    vel0: np.ndarray,
    goal: np.ndarray,
    desired: np.ndarray,
    steps: int,
    dt: float,
    force: SocialForceParams,
    progress: ProgressFn | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """One batch of scenarios (a task of :func:`simulate_config`): their (pos, vel) [B, T+1, 2, 2]."""
    p, v = simulate(
        pos0, vel0, goal, desired, steps, dt, force, on_step=(lambda _k: progress(1)) if progress is not None else None
    )
    return np.moveaxis(p, 0, 1), np.moveaxis(v, 0, 1)


def generate_scenarios(*, progress: bool = False, **fields: Any) -> pa.Table:
    """The paper's social force dataset as a ``sim_social_force`` table (see the module docstring); ``fields``
    are those of :class:`SimulateOptions` (its defaults: the paper's setting)."""
    return simulate_config(SimulateOptions(**fields), progress=progress)


def _to_table(pos: np.ndarray, vel: np.ndarray, goal: np.ndarray, dt: float) -> pa.Table:
    s, t1, n, _ = pos.shape
    scenario = np.repeat(np.arange(s, dtype=np.int32), t1 * n)
    step = np.tile(np.repeat(np.arange(t1, dtype=np.int16), n), s)
    agent = np.tile(np.arange(n, dtype=np.int8), s * t1)
    goal_rows = np.broadcast_to(goal[:, None], (s, t1, n, 2)).reshape(-1, 2)
    flat_pos, flat_vel = pos.reshape(-1, 2), vel.reshape(-1, 2)
    columns = {
        "scenario": scenario,
        "step": step,
        "t_s": step.astype(np.float64) * dt,
        "agent": agent,
        "x": flat_pos[:, 0],
        "y": flat_pos[:, 1],
        "vx": flat_vel[:, 0],
        "vy": flat_vel[:, 1],
        "goal_x": np.ascontiguousarray(goal_rows[:, 0]),
        "goal_y": np.ascontiguousarray(goal_rows[:, 1]),
    }
    schema = table_spec(TABLE_NAME).arrow_schema()
    return pa.Table.from_arrays([pa.array(columns[f.name], type=f.type) for f in schema], schema=schema)


def simulation_arrays(table: pa.Table) -> dict[str, np.ndarray]:
    """Dense arrays from a ``sim_social_force`` table, for building predictor samples.

    Returns ``pos`` and ``vel`` [S, T+1, N, 2], ``goal`` [S, N, 2] and ``t_s`` [T+1];
    agent 0 is the robot (robot_past / robot_future), agent 1 the pedestrian.
    """
    check_table(table, TABLE_NAME)
    scen = table.column("scenario").to_numpy()
    step = table.column("step").to_numpy()
    agent = table.column("agent").to_numpy()
    s, t1, n = int(scen.max()) + 1, int(step.max()) + 1, int(agent.max()) + 1
    if len(table) != s * t1 * n:
        raise SchemaError(f"table {TABLE_NAME!r} has {len(table)} rows, expected {s} x {t1} x {n}; it is incomplete")
    order = np.lexsort((agent, step, scen))
    expect_scen = np.repeat(np.arange(s), t1 * n)
    expect_step = np.tile(np.repeat(np.arange(t1), n), s)
    expect_agent = np.tile(np.arange(n), s * t1)
    if not (
        np.array_equal(scen[order], expect_scen)
        and np.array_equal(step[order], expect_step)
        and np.array_equal(agent[order], expect_agent)
    ):
        raise SchemaError(f"table {TABLE_NAME!r} does not hold exactly one row per (scenario, step, agent)")

    def col(name: str) -> np.ndarray:
        return table.column(name).to_numpy()[order].reshape(s, t1, n)

    pos = np.stack([col("x"), col("y")], axis=-1)
    vel = np.stack([col("vx"), col("vy")], axis=-1)
    goal = np.stack([col("goal_x")[:, 0], col("goal_y")[:, 0]], axis=-1)
    t_s = col("t_s")[0, :, 0]
    return {"pos": pos, "vel": vel, "goal": goal, "t_s": t_s}


def min_robot_ped_distance(table: pa.Table) -> np.ndarray:
    """Minimum robot-pedestrian distance of every scenario [S], in metres."""
    pos = simulation_arrays(table)["pos"]
    return np.min(np.linalg.norm(pos[:, :, ROBOT] - pos[:, :, PEDESTRIAN], axis=-1), axis=1)


def _atomic_write(path: Path, write: Callable[[Path], object]) -> None:
    """``write(tmp)`` to a temporary name beside ``path`` (``.<name>.<random>.tmp``, which a later run removes
    when a kill left it), then one commit rename over ``path``."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=TEMP_SUFFIX, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        fsync_file(Path(tmp))
        commit_rename(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def write_simulation(
    out_dir: str | Path, table: pa.Table, params: SimulateOptions, n_examples: int = 6
) -> dict[str, Any]:
    """Write the table, its JSON sidecar and an example plot into ``out_dir``; returns the sidecar.

    Each file is written to a temporary name and moved into place, so readers never
    see a half-written file.
    """
    if not isinstance(params, SimulateOptions):
        raise UsageError(
            f"params must be the SimulateOptions the table was generated with, got {type(params).__name__}"
        )
    check_table(table, TABLE_NAME, where="write_simulation")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UsageError(f"output {out} exists and is not a directory; choose a directory")
    out.mkdir(parents=True, exist_ok=True)
    n_scen = len(np.unique(table.column("scenario").to_numpy()))
    sidecar = {
        **SIMULATION.stamp(),
        "huron_data_version": __version__,
        "table": TABLE_NAME,
        "file": PARQUET_NAME,
        "model": "Helbing & Molnar 1995 social force, elliptical agent potential with step v_b*dt, "
        "field-of-view weight, semi-implicit Euler",
        "agents": {str(ROBOT): "robot", str(PEDESTRIAN): "pedestrian"},
        "seed": params.seed,
        "generator": {k: v for k, v in params.to_dict().items() if k != "force"},
        "social_force": asdict(params.force),
        "counts": {"scenarios": n_scen, "steps": params.steps, "agents": 2, "rows": len(table)},
    }
    with writer_lock(out, "simulate", heal=False):
        remove_leftover_temps(out)  # of a run killed mid-write: only a writer holding the lock may
        _atomic_write(out / PARQUET_NAME, lambda p: pq.write_table(table, p))
        # the sidecar names the table it describes: a reader refuses a table and sidecar of two runs
        parquet = out / PARQUET_NAME
        sidecar["file_size"], sidecar["file_xxh3_128"] = parquet.stat().st_size, file_checksum(parquet)
        _atomic_write(out / SIDECAR_NAME, lambda p: p.write_text(json.dumps(sidecar, indent=2) + "\n"))
        _atomic_write(out / PLOT_NAME, lambda p: plot_examples(table, params, p, n_examples))
    return sidecar


def plot_examples(table: pa.Table, params: SimulateOptions, path: str | Path, n_examples: int = 6) -> None:
    """A grid of the first ``n_examples`` scenarios: paths, starts, goals and the two circles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    arrays = simulation_arrays(table.filter(pc.less(table.column("scenario"), n_examples)))
    pos, goal = arrays["pos"], arrays["goal"]
    k = pos.shape[0]
    cols = min(3, k)
    rows = math.ceil(k / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 4 * rows), squeeze=False)
    circle = np.linspace(0, 2 * np.pi, 200)
    lim = 1.1 * max(params.ped_radius_circle, params.robot_radius_circle)
    for i, ax in enumerate(axes.ravel()):
        if i >= k:
            ax.axis("off")
            continue
        for radius in (params.robot_radius_circle, params.ped_radius_circle):
            ax.plot(radius * np.cos(circle), radius * np.sin(circle), color="0.85", lw=0.8, ls="--")
        for agent, colour, label in ((ROBOT, "tab:blue", "robot"), (PEDESTRIAN, "tab:orange", "pedestrian")):
            xy = pos[i, :, agent]
            ax.plot(xy[:, 0], xy[:, 1], "-", color=colour, lw=1.5, label=label)
            ax.plot(xy[::3, 0], xy[::3, 1], ".", color=colour, ms=3)
            ax.plot(xy[0, 0], xy[0, 1], "o", color=colour)
            ax.plot(goal[i, agent, 0], goal[i, agent, 1], "x", color=colour, ms=8, mew=2)
        ax.plot(-pos[i, 0, ROBOT, 0], -pos[i, 0, ROBOT, 1], "x", color="tab:blue", alpha=0.35, ms=8, mew=2)
        d = np.min(np.linalg.norm(pos[i, :, ROBOT] - pos[i, :, PEDESTRIAN], axis=-1))
        ax.set_title(f"scenario {i}: min distance {d:.2f} m", fontsize=9)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        ax.grid(True, lw=0.3)
        if i == 0:
            ax.legend(loc="upper right", fontsize=7)
    fig.suptitle(
        "social force scenarios (o start, x goal, faded x original robot goal; "
        f"dots every 1 s at dt={params.dt:.3g} s)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, format="png", dpi=110)
    plt.close(fig)


def load_simulation(out_dir: str | Path) -> tuple[pa.Table, dict[str, Any]]:
    """Read a directory written by :func:`write_simulation`: (table, sidecar parameters)."""
    out = Path(out_dir)
    parquet, sidecar_path = out / PARQUET_NAME, out / SIDECAR_NAME
    if not out.is_dir():
        raise DatasetError(f"simulation directory {out} does not exist; create it with `huron-data simulate -o {out}`")
    for path in (parquet, sidecar_path):
        if not path.is_file():
            raise DatasetError(
                f"{path} is missing: {out} is not a social force simulation; "
                f"regenerate it with `huron-data simulate -o {out}`"
            )
    try:
        sidecar = json.loads(sidecar_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DatasetError(
            f"{sidecar_path} is not valid JSON ({err}); regenerate it with `huron-data simulate`"
        ) from err
    SIMULATION.check(sidecar, sidecar_path)
    try:
        table = pq.read_table(parquet)
    except (OSError, pa.ArrowException) as err:
        raise DatasetError(
            f"{parquet} could not be read as Parquet ({err}); regenerate it with `huron-data simulate`"
        ) from err
    try:
        check_table(table, TABLE_NAME, where=str(parquet))
    except HuronError as err:
        raise DatasetError(f"{err}; regenerate it with `huron-data simulate`") from err
    if "file_size" in sidecar and (
        parquet.stat().st_size != sidecar["file_size"] or file_checksum(parquet) != sidecar.get("file_xxh3_128")
    ):
        raise DatasetError(
            f"{parquet} is not the table {sidecar_path} describes (a run killed between the two, or a file "
            f"replaced); regenerate it with `huron-data simulate -o {out}`"
        )
    rows = sidecar.get("counts", {}).get("rows")
    if rows != len(table):
        raise DatasetError(
            f"{parquet} has {len(table)} rows but {sidecar_path} records {rows}; the files do not belong together"
        )
    return table, sidecar
