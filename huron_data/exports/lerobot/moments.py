"""Streaming statistics of a feature, merged across episodes: what ``meta/stats.json`` holds (min, max, mean, std,
count and the quantiles q01 q10 q50 q90 q99 from fixed-bin histograms), without holding any episode twice."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

QUANTILES = (0.01, 0.10, 0.50, 0.90, 0.99)
BINS = 2048
FIELDS = ("count", "sum", "sumsq", "min", "max", "lo", "hi", "hist")


class Moments:
    """Min / max / mean / std and histogram quantiles of a [n, d] feature; histograms of ``bins`` bins over
    [``lo``, ``hi``] per dimension (the feature's range over the whole export, so they merge)."""

    def __init__(self, dims: int, lo: np.ndarray, hi: np.ndarray, bins: int = BINS) -> None:
        self.count = 0
        self.sum = np.zeros(dims)
        self.sumsq = np.zeros(dims)
        self.min = np.full(dims, np.inf)
        self.max = np.full(dims, -np.inf)
        self.lo, self.hi = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
        self.hist = np.zeros((dims, bins), dtype=np.int64)

    @classmethod
    def of(cls, values: np.ndarray, lo: Any, hi: Any) -> Moments:
        """The moments of ``values`` [n, d] with histograms over [``lo``, ``hi``]."""
        m = cls(values.shape[1], np.asarray(lo), np.asarray(hi))
        m.update(values)
        return m

    def update(self, values: np.ndarray) -> None:
        v = np.asarray(values, dtype=np.float64).reshape(len(values), -1)
        self.count += len(v)
        self.sum += v.sum(0)
        self.sumsq += (v * v).sum(0)
        self.min = np.minimum(self.min, v.min(0))
        self.max = np.maximum(self.max, v.max(0))
        bins = self.hist.shape[1]
        width = np.where(self.hi > self.lo, self.hi - self.lo, 1.0)
        idx = np.clip(((v - self.lo) / width * bins).astype(np.int64), 0, bins - 1)
        for d in range(v.shape[1]):
            self.hist[d] += np.bincount(idx[:, d], minlength=bins)

    def merge(self, other: Moments) -> None:
        self.count += other.count
        self.sum += other.sum
        self.sumsq += other.sumsq
        self.min = np.minimum(self.min, other.min)
        self.max = np.maximum(self.max, other.max)
        self.hist += other.hist

    def stats(self, shape: tuple[int, ...] = ()) -> dict[str, Any]:
        n = max(self.count, 1)
        mean = self.sum / n
        std = np.sqrt(np.maximum(self.sumsq / n - mean * mean, 0.0))
        out = {"min": self.min, "max": self.max, "mean": mean, "std": std}
        bins = self.hist.shape[1]
        cum = np.cumsum(self.hist, axis=1)
        for q in QUANTILES:
            values = []
            for d in range(self.hist.shape[0]):
                k = int(np.searchsorted(cum[d], q * cum[d, -1], side="left"))
                values.append(self.lo[d] + (self.hi[d] - self.lo[d]) * (min(k, bins - 1) + 0.5) / bins)
            out[f"q{int(round(q * 100)):02d}"] = np.clip(np.asarray(values), self.min, self.max)
        shaped = {k: np.asarray(v).reshape(shape or v.shape).tolist() for k, v in out.items()}
        shaped["count"] = [int(self.count)]
        return shaped


def merge_into(merged: dict[str, Moments], key: str, m: Moments) -> None:
    """Add ``m`` to ``merged[key]`` (the first becomes it)."""
    if key in merged:
        merged[key].merge(m)
    else:
        merged[key] = m


def save_moments(path: Path, moments: dict[str, Moments]) -> None:
    """``moments`` as one ``.npz`` (``<key>|<field>`` arrays)."""
    np.savez(path, **{f"{k}|{a}": getattr(m, a) for k, m in moments.items() for a in FIELDS})


def load_moments(path: Path) -> dict[str, Moments]:
    """What :func:`save_moments` wrote, by key (sorted)."""
    out: dict[str, Moments] = {}
    with np.load(path) as z:
        for key in sorted({k.split("|")[0] for k in z.files}):
            m = Moments(1, np.zeros(1), np.ones(1))
            for a in FIELDS:
                value = z[f"{key}|{a}"]
                setattr(m, a, int(value) if a == "count" else value)
            out[key] = m
    return out


__all__ = ["BINS", "QUANTILES", "Moments", "load_moments", "merge_into", "save_moments"]
