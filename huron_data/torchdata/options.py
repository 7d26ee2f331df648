"""Options of :class:`huron_data.TorchDataset`: names, the paper's defaults, validation, episode splits.

Every option is checked once at construction; an invalid value raises
:class:`~huron_data.errors.UsageError` naming the option and listing the valid
values (the torchvision ``verify_str_arg`` idiom).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from huron_data.errors import UsageError

TASKS = ("predictor", "policy")
SPLITS = ("train", "val", "test", "all")
LAYOUTS = ("default", "sacson")


def verify_str_arg(value, name: str, valid) -> str:
    """``value`` if it is one of ``valid``; otherwise a UsageError that lists them."""
    if not isinstance(value, str) or value not in valid:
        raise UsageError(f"unknown {name} {value!r}; valid values: {', '.join(repr(v) for v in valid)}")
    return value


@dataclass(frozen=True)
class TorchOptions:
    """Named options of :class:`huron_data.TorchDataset`, defaults from the SACSoN paper (SPEC.md)."""

    rate: float = 3.0  # samples per second: one step of every window (the paper's control rate)
    tolerance: float = 0.1  # s: a wanted time t + k/rate takes the nearest frame / track row within this
    n_past: int = 7  # alpha = N_s - 1: past steps of the trajectories (n_past + 1 points including now)
    n_future: int = 8  # beta = N_s: future steps (poses, velocities, predictor targets)
    context: int | None = None  # N_p: past images besides the current one; None = 5 (default) / 6 (sacson)
    goal_range: tuple = (2, 20)  # same-trajectory subgoal k steps ahead, k uniform in [lo, hi]
    chain_ratio: float = 0.5  # share of chained (cross-trajectory) goals in each policy batch
    chain_nm: int = 18  # N_m of the chaining
    chain_samples: int | None = None  # size of the chained-goal pool; None = as many as same-trajectory samples
    split_fractions: tuple = (0.8, 0.1, 0.1)  # train / val / test, by episode (and by scenario for sim)
    seed: int = 0  # split assignment and every construction-time draw (goal offsets, chain pool)
    sim_root: str | None = None  # predictor only: social force simulation directory (`huron-data simulate -o`)
    sim_ratio: float = 0.5  # predictor: share of simulated samples in each batch when sim_root is given
    camera: str = "spherical"
    image_dtype: str = "float32"  # policy images: "float32" (scaled) or "uint8" (scaled later: collate / scale_images)
    ped_max_distance: float = 10.0  # m: pedestrians farther from the robot are ignored (released code clamps at 10 m)
    min_displacement: float = 0.3  # m over the window: a pedestrian moving less ...
    min_speed: float = 0.2  # m/s mean speed over the window: ... and slower than this is stationary

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.rate))

    @property
    def tolerance_ns(self) -> int:
        return int(round(self.tolerance * 1e9))


PREDICTOR_ONLY = {"sim_root", "sim_ratio"}
POLICY_ONLY = {"context", "goal_range", "chain_ratio", "chain_nm", "chain_samples", "image_dtype"}
IMAGE_DTYPES = ("float32", "uint8")


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(float(v))


def make_options(task: str, layout: str, options: dict) -> TorchOptions:
    """Validated :class:`TorchOptions` from keyword options; unknown names list the valid ones."""
    names = [f.name for f in fields(TorchOptions)]
    for key in options:
        if key not in names:
            valid = [n for n in names if n not in (POLICY_ONLY if task == "predictor" else PREDICTOR_ONLY)]
            raise UsageError(f"unknown option {key!r} for task={task!r}; valid options: {', '.join(valid)}")
        if task == "predictor" and key in POLICY_ONLY:
            raise UsageError(f"option {key!r} applies to task='policy' only, not task='predictor'")
        if task == "policy" and key in PREDICTOR_ONLY:
            raise UsageError(f"option {key!r} applies to task='predictor' only, not task='policy'")
    opts = dict(options)
    if opts.get("context") is None:
        opts["context"] = 6 if layout == "sacson" else 5
    if "goal_range" in opts and not isinstance(opts["goal_range"], (tuple, list)):
        raise UsageError(f"goal_range must be a pair (lo, hi) of steps, got {opts['goal_range']!r}")
    if "goal_range" in opts:
        opts["goal_range"] = tuple(opts["goal_range"])
    if "split_fractions" in opts:
        if not isinstance(opts["split_fractions"], (tuple, list)):
            raise UsageError(f"split_fractions must be three fractions (train, val, test), got {opts['split_fractions']!r}")
        opts["split_fractions"] = tuple(float(f) for f in opts["split_fractions"])
    if opts.get("sim_root") is not None:
        opts["sim_root"] = str(opts["sim_root"])
    o = TorchOptions(**opts)

    problems = []
    if not _is_real(o.rate) or o.rate <= 0:
        problems.append(f"rate must be a positive number of samples per second (the paper: 3.0), got {o.rate!r}")
    elif not _is_real(o.tolerance) or not 0 < o.tolerance <= 0.5 / o.rate:
        problems.append(f"tolerance must be in (0, 0.5/rate = {0.5 / o.rate:.3g}] seconds, got {o.tolerance!r}")
    for name, lo in (("n_past", 0), ("n_future", 1), ("context", 0), ("chain_nm", 0)):
        v = getattr(o, name)
        if not _is_int(v) or v < lo:
            problems.append(f"{name} must be an integer >= {lo}, got {v!r}")
    g = o.goal_range
    if len(g) != 2 or not all(_is_int(v) for v in g) or not 1 <= g[0] <= g[1]:
        problems.append(f"goal_range must be integers (lo, hi) with 1 <= lo <= hi steps, got {g!r}")
    for name in ("chain_ratio", "sim_ratio"):
        v = getattr(o, name)
        if not _is_real(v) or not 0.0 <= v <= 1.0:
            problems.append(f"{name} must be in [0, 1], got {v!r}")
    if o.chain_samples is not None and (not _is_int(o.chain_samples) or o.chain_samples < 0):
        problems.append(f"chain_samples must be None or an integer >= 0, got {o.chain_samples!r}")
    f = o.split_fractions
    if len(f) != 3 or any(not _is_real(v) or v < 0 for v in f) or abs(sum(f) - 1.0) > 1e-6:
        problems.append(f"split_fractions must be three fractions >= 0 (train, val, test) summing to 1, got {f!r}")
    if not _is_int(o.seed):
        problems.append(f"seed must be an integer, got {o.seed!r}")
    for name in ("ped_max_distance", "min_displacement", "min_speed"):
        v = getattr(o, name)
        if not _is_real(v) or v < 0:
            problems.append(f"{name} must be a number >= 0, got {v!r}")
    if o.image_dtype not in IMAGE_DTYPES:
        problems.append(f"image_dtype must be one of {', '.join(map(repr, IMAGE_DTYPES))}, got {o.image_dtype!r}")
    if not isinstance(o.camera, str):
        problems.append(f"camera must be a camera role such as 'spherical', got {o.camera!r}")
    if problems:
        raise UsageError("invalid TorchDataset options: " + "; ".join(problems))
    return o


def split_counts(n: int, fractions) -> list[int]:
    """Items per split (train, val, test): largest remainder, and at least one for each split with a
    positive fraction while there are enough items (train first, then val, then test)."""
    fractions = np.asarray(fractions, dtype=float)
    raw = fractions * n
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    for i in range(3):
        if fractions[i] > 0 and counts[i] == 0:
            donors = [j for j in range(3) if counts[j] > 1]
            if donors:
                j = max(donors, key=lambda k: counts[k])
                counts[j] -= 1
                counts[i] += 1
    return [int(c) for c in counts]


def assign_splits(n: int, fractions, seed: int) -> np.ndarray:
    """Split label (0 train, 1 val, 2 test) of items 0..n-1: a seeded permutation cut by ``split_counts``."""
    order = np.random.default_rng([int(seed), 0x5EED]).permutation(n)
    labels = np.empty(n, dtype=np.int8)
    start = 0
    for label, count in enumerate(split_counts(n, fractions)):
        labels[order[start : start + count]] = label
        start += count
    return labels


def split_mask(labels: np.ndarray, split: str) -> np.ndarray:
    if split == "all":
        return np.ones(len(labels), dtype=bool)
    return labels == SPLITS.index(split)
