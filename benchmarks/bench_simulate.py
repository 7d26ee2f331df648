"""Time huron_data.sim.simulate against PySocialForce on the SACSoN social force scenarios.

    python benchmarks/bench_simulate.py [--scenarios 10000] [--steps 80] [--psf-sample 200] [--repeat 3]

huron-data simulates all scenarios at once (vectorised numpy, in batches of
``--batch-size``). PySocialForce (``pip install pysocialforce``) simulates one
scene at a time, so it runs a loop over the first ``--psf-sample`` scenarios, one
2-agent scene each, and its time is extrapolated linearly to all scenarios (the
per-scene cost does not depend on the scenario). Pass ``--psf-sample`` equal to
``--scenarios`` to time it on every scenario. Two PySocialForce set-ups are timed:
its default simulator (desired force + Moussaid social force + obstacle force;
groups off) and the Helbing-Molnar 1995 forces it also ships (desired force +
PedRepulsiveForce, the elliptical potential our model uses; in PySocialForce
1.1.2 it raises a ValueError, which the table notes). Both use step_width = dt.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from huron_data.sim.simulate import SimulateOptions, initial_states  # noqa: E402
from huron_data.sim.social_force import simulate  # noqa: E402


def _time_ours(config: SimulateOptions, repeat: int):
    pos0, vel0, goal, speed, _ = initial_states(config)
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        parts = [
            simulate(
                pos0[a : a + config.batch_size],
                vel0[a : a + config.batch_size],
                goal[a : a + config.batch_size],
                speed[a : a + config.batch_size],
                config.steps,
                config.dt,
                config.force,
            )[0]
            for a in range(0, config.n_scenarios, config.batch_size)
        ]
        best = min(best, time.perf_counter() - t)
        out = np.concatenate(parts, axis=1)
    return best, out


def _import_psf(workdir: str):
    """Import pysocialforce from ``workdir`` (it opens ./file.log at import) and quieten its root-level logging."""
    import matplotlib  # imported first, so its import is not logged at PySocialForce's DEBUG level

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401

    here = os.getcwd()
    os.chdir(workdir)
    try:
        import pysocialforce as psf
    finally:
        os.chdir(here)
    logging.getLogger().setLevel(logging.WARNING)
    return psf


def psf_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pysocialforce")
    except PackageNotFoundError:
        return "unknown"


def _psf_config(workdir: str, dt: float) -> str:
    path = Path(workdir) / "bench.toml"
    path.write_text(
        f"[scene]\nenable_group = false\nstep_width = {dt!r}\nmax_speed_multiplier = 1.3\ntau = 0.5\n"
        "[desired_force]\nrelaxation_time = 0.5\ngoal_threshold = 0.2\n"
    )
    return str(path)


def _time_psf(psf, config_file: str, config: SimulateOptions, sample: int, hm1995: bool):
    from pysocialforce import forces

    class HM1995Simulator(psf.Simulator):
        def make_forces(self, force_configs):
            force_list = [forces.DesiredForce(), forces.PedRepulsiveForce()]
            for force in force_list:
                force.init(self, force_configs)
            return force_list

    cls = HM1995Simulator if hm1995 else psf.Simulator
    pos0, vel0, goal, _, _ = initial_states(config)
    paths = np.empty((config.steps + 1, sample, 2, 2))
    t = time.perf_counter()
    for i in range(sample):
        state = np.concatenate([pos0[i], vel0[i], goal[i]], axis=-1)
        sim = cls(state, groups=None, obstacles=None, config_file=config_file)
        sim.step(config.steps)
        paths[:, i] = sim.get_states()[0][:, :, 0:2]
    return time.perf_counter() - t, paths


def _min_gap(paths: np.ndarray) -> np.ndarray:
    return np.min(np.linalg.norm(paths[:, :, 0] - paths[:, :, 1], axis=-1), axis=0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=10000)
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--psf-sample", type=int, default=200, help="PySocialForce scenes actually run (then extrapolated)")
    ap.add_argument("--repeat", type=int, default=3, help="best of N for huron-data")
    ap.add_argument("--batch-size", type=int, default=2000)
    args = ap.parse_args(argv)
    if not 1 <= args.psf_sample <= args.scenarios:
        ap.error("--psf-sample must lie in [1, --scenarios]")

    config = SimulateOptions(n_scenarios=args.scenarios, steps=args.steps, batch_size=args.batch_size)
    ours_s, ours_paths = _time_ours(config, args.repeat)

    rows = [
        (
            "huron-data simulate (numpy, vectorised)",
            args.scenarios,
            ours_s,
            ours_s,
            _min_gap(ours_paths[:, : args.psf_sample]),
        )
    ]
    notes = []
    with tempfile.TemporaryDirectory() as workdir:
        try:
            psf = _import_psf(workdir)
        except ImportError as err:
            print(f"PySocialForce not available ({err}); `pip install pysocialforce` to compare")
            psf = None
        if psf is not None:
            cfg = _psf_config(workdir, config.dt)
            for label, hm in (("PySocialForce default forces", False), ("PySocialForce HM1995 forces", True)):
                try:
                    _time_psf(psf, cfg, config, min(3, args.psf_sample), hm1995=hm)  # numba JIT warm-up, not timed
                except ValueError as err:
                    notes.append(f"{label}: fails in PySocialForce {psf_version()} ({type(err).__name__}: {err})")
                    continue
                secs, paths = _time_psf(psf, cfg, config, args.psf_sample, hm1995=hm)
                rows.append((label, args.psf_sample, secs, secs * args.scenarios / args.psf_sample, _min_gap(paths)))

    print(f"social force benchmark: {args.scenarios} scenarios x {args.steps} steps, 2 agents, dt = {config.dt:.4f} s")
    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{platform.machine()} {platform.processor() or ''}".rstrip()
    )
    head = (
        f"{'simulator':42s} {'scenes run':>10s} {'time run [s]':>12s} {'time all [s]':>13s} "
        f"{'ours faster by':>14s} {'median min gap [m]':>19s}"
    )
    print(head)
    print("-" * len(head))
    for label, n_run, secs, full, gaps in rows:
        ratio = full / ours_s
        print(f"{label:42s} {n_run:10d} {secs:12.3f} {full:13.2f} {ratio:13.1f}x {np.median(gaps):19.3f}")
    print(
        f"(PySocialForce times are for {args.psf_sample} scenes run one by one, "
        f"scaled by {args.scenarios}/{args.psf_sample};"
        f" 'median min gap' is over the first {args.psf_sample} scenarios)"
    )
    for note in notes:
        print(note)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
