"""Options of the torch datasets: names, the paper's defaults, validation, episode splits.

:class:`TorchOptions` holds the options every task takes; :class:`PredictorOptions`
and :class:`PolicyOptions` add those of one task. Every option is checked once, on
construction; an invalid value raises :class:`~huron_data.errors.UsageError` naming
the option and listing the valid values (the torchvision ``verify_str_arg`` idiom).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from huron_data.errors import UsageError

SPLITS = ("train", "val", "test", "all")
IMAGE_DTYPES = ("float32", "uint8")


def verify_str_arg(value: Any, name: str, valid: Sequence[str]) -> str:
    """``value`` if it is one of ``valid``; otherwise a UsageError that lists them."""
    if not isinstance(value, str) or value not in valid:
        raise UsageError(f"unknown {name} {value!r}; valid values: {', '.join(repr(v) for v in valid)}")
    return value


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(float(v))


@dataclass(frozen=True)
class TorchOptions:
    """Options of every torch dataset, defaults from the SACSoN paper (SPEC.md); validated on construction."""

    rate: float = 3.0  # samples per second: one step of every window (the paper's control rate)
    tolerance: float = 0.1  # s: a wanted time t + k/rate takes the nearest frame / track row within this
    n_past: int = 7  # alpha = N_s - 1: past steps of the trajectories (n_past + 1 points including now)
    n_future: int = 8  # beta = N_s: future steps (poses, velocities, predictor targets)
    split_fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)  # train / val / test, by episode (sim: scenario)
    seed: int = 0  # split assignment and every construction-time draw (goal offsets, chain pool)
    camera: str = "spherical"
    ped_max_distance: float = 10.0  # m: pedestrians farther from the robot are ignored (released code clamps at 10 m)
    min_displacement: float = 0.3  # m over the window: a pedestrian moving less ...
    min_speed: float = 0.2  # m/s mean speed over the window: ... and slower than this is stationary

    def __post_init__(self) -> None:
        self._normalize()
        problems = self.problems()
        if problems:
            raise UsageError("invalid TorchDataset options: " + "; ".join(problems))

    @classmethod
    def names(cls) -> list[str]:
        """The option names, in declaration order."""
        return [f.name for f in fields(cls)]

    def _normalize(self) -> None:
        """Containers as tuples (frozen: through ``object.__setattr__``); type errors that stop validation."""
        f = self.split_fractions
        if not isinstance(f, (tuple, list)):
            raise UsageError(f"split_fractions must be three fractions (train, val, test), got {f!r}")
        object.__setattr__(self, "split_fractions", tuple(float(v) if _is_real(v) else v for v in f))

    def problems(self) -> list[str]:
        """Every invalid value, as a sentence naming the option."""
        problems = []
        if not _is_real(self.rate) or self.rate <= 0:
            problems.append(f"rate must be a positive number of samples per second (the paper: 3.0), got {self.rate!r}")
        elif not _is_real(self.tolerance) or not 0 < self.tolerance <= 0.5 / self.rate:
            bound = 0.5 / self.rate
            problems.append(f"tolerance must be in (0, 0.5/rate = {bound:.3g}] seconds, got {self.tolerance!r}")
        for name, lo in (("n_past", 0), ("n_future", 1)):
            v = getattr(self, name)
            if not _is_int(v) or v < lo:
                problems.append(f"{name} must be an integer >= {lo}, got {v!r}")
        f = self.split_fractions
        if len(f) != 3 or any(not _is_real(v) or v < 0 for v in f) or abs(sum(f) - 1.0) > 1e-6:
            problems.append(f"split_fractions must be three fractions >= 0 (train, val, test) summing to 1, got {f!r}")
        if not _is_int(self.seed):
            problems.append(f"seed must be an integer, got {self.seed!r}")
        for name in ("ped_max_distance", "min_displacement", "min_speed"):
            v = getattr(self, name)
            if not _is_real(v) or v < 0:
                problems.append(f"{name} must be a number >= 0, got {v!r}")
        if not isinstance(self.camera, str):
            problems.append(f"camera must be a camera role such as 'spherical', got {self.camera!r}")
        return problems

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.rate))

    @property
    def tolerance_ns(self) -> int:
        return int(round(self.tolerance * 1e9))


def _check_ratio(options: TorchOptions, name: str) -> list[str]:
    v = getattr(options, name)
    return [] if _is_real(v) and 0.0 <= v <= 1.0 else [f"{name} must be in [0, 1], got {v!r}"]


@dataclass(frozen=True)
class PredictorOptions(TorchOptions):
    """Options of :class:`~huron_data.torchdata.predictor.PredictorDataset`: the social force source."""

    sim_root: str | None = None  # social force simulation directory (`huron-data simulate -o`)
    sim_ratio: float = 0.5  # share of simulated samples in each batch when sim_root is given

    def _normalize(self) -> None:
        super()._normalize()
        if self.sim_root is not None:
            object.__setattr__(self, "sim_root", str(self.sim_root))

    def problems(self) -> list[str]:
        return super().problems() + _check_ratio(self, "sim_ratio")


@dataclass(frozen=True)
class PolicyOptions(TorchOptions):
    """Options of :class:`~huron_data.torchdata.policy.PolicyDataset`: image context, goals, chaining, pixels."""

    context: int = 5  # N_p: past images besides the current one; a dataset given none takes its layout's (5, 6 sacson)
    goal_range: tuple[int, int] = (2, 20)  # same-trajectory subgoal k steps ahead, k uniform in [lo, hi]
    chain_ratio: float = 0.5  # share of chained (cross-trajectory) goals in each policy batch
    chain_nm: int = 18  # N_m of the chaining
    chain_samples: int | None = None  # size of the chained-goal pool; None = as many as same-trajectory samples
    image_dtype: str = "float32"  # "float32" (scaled) or "uint8" (scaled later: collate / scale_images)

    def _normalize(self) -> None:
        super()._normalize()
        if not isinstance(self.goal_range, (tuple, list)):
            raise UsageError(f"goal_range must be a pair (lo, hi) of steps, got {self.goal_range!r}")
        object.__setattr__(self, "goal_range", tuple(self.goal_range))

    def problems(self) -> list[str]:
        problems = super().problems()
        for name in ("context", "chain_nm"):
            v = getattr(self, name)
            if not _is_int(v) or v < 0:
                problems.append(f"{name} must be an integer >= 0, got {v!r}")
        g = self.goal_range
        if len(g) != 2 or not all(_is_int(v) for v in g) or not 1 <= g[0] <= g[1]:
            problems.append(f"goal_range must be integers (lo, hi) with 1 <= lo <= hi steps, got {g!r}")
        problems += _check_ratio(self, "chain_ratio")
        if self.chain_samples is not None and (not _is_int(self.chain_samples) or self.chain_samples < 0):
            problems.append(f"chain_samples must be None or an integer >= 0, got {self.chain_samples!r}")
        if self.image_dtype not in IMAGE_DTYPES:
            valid = ", ".join(map(repr, IMAGE_DTYPES))
            problems.append(f"image_dtype must be one of {valid}, got {self.image_dtype!r}")
        return problems


def split_counts(n: int, fractions: Sequence[float]) -> list[int]:
    """Items per split (train, val, test): largest remainder, and at least one for each split with a
    positive fraction while there are enough items (train first, then val, then test)."""
    frac = np.asarray(fractions, dtype=float)
    raw = frac * n
    counts = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - counts), kind="stable")[: n - counts.sum()]:
        counts[i] += 1
    for i in range(3):
        if frac[i] > 0 and counts[i] == 0:
            donors = [j for j in range(3) if counts[j] > 1]
            if donors:
                j = max(donors, key=lambda k: counts[k])
                counts[j] -= 1
                counts[i] += 1
    return [int(c) for c in counts]


def assign_splits(n: int, fractions: Sequence[float], seed: int) -> np.ndarray:
    """Split label (0 train, 1 val, 2 test) of items 0..n-1: a seeded permutation cut by ``split_counts``."""
    order = np.random.default_rng([int(seed), 0x5EED]).permutation(n)
    labels = np.empty(n, dtype=np.int8)
    start = 0
    for label, count in enumerate(split_counts(n, fractions)):
        labels[order[start : start + count]] = label
        start += count
    return labels


def split_mask(labels: np.ndarray, split: str) -> np.ndarray:
    """Which items of ``labels`` (from :func:`assign_splits`) belong to ``split``."""
    if split == "all":
        return np.ones(len(labels), dtype=bool)
    return labels == SPLITS.index(split)
