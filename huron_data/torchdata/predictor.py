"""Predictor samples (pedestrian f_psi): :class:`PredictorDataset`, real samples from the pedestrians tables,
simulated ones from social force.

A sample at time t holds, in the robot frame at t (REP-103, metres):
``ped_past`` / ``robot_past`` [n_past + 1, 2] at t - n_past/rate ... t (oldest first) and
``ped_future`` / ``robot_future`` [n_future, 2] at t + 1/rate ... t + n_future/rate,
laid out by the dataset's layout. Construction computes index arrays only; a sample is
gathered and transformed on access.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import Dataset
from huron_data.geometry import points_to_frame_2d
from huron_data.torchdata.base import Sample, TaskDataset
from huron_data.torchdata.episodes import EpisodeFrames, read_tracks
from huron_data.torchdata.options import PredictorOptions, assign_splits, split_mask
from huron_data.torchdata.sampling import grid_anchors, select_pedestrians, window

SOURCE_REAL, SOURCE_SIM = 0, 1


def window_offsets(opts: PredictorOptions) -> np.ndarray:
    return np.arange(-opts.n_past, opts.n_future + 1)


def robot_frame(pose0: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points [K, 2] of the parent frame in the frame of planar pose ``pose0`` (x, y, yaw), float32."""
    return points_to_frame_2d(pose0, points).astype(np.float32)


class RealPredictorIndex:
    """Every (anchor time, nearest non-stationary pedestrian) of the split's episodes."""

    def __init__(self, ds: Dataset, episode_ids: list[str], opts: PredictorOptions) -> None:
        self.opts = opts
        self.episode_ids = list(episode_ids)
        offsets = window_offsets(opts)
        self.k0 = int(opts.n_past)
        self.poses: list[np.ndarray] = []
        self.track_xy: list[np.ndarray] = []
        keys = ("ep", "anchor", "t_ns", "robot_rows", "ped_rows", "track_id")
        parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        self.missing_tables: list[str] = []
        for e, eid in enumerate(self.episode_ids):
            fr = EpisodeFrames.read(ds, eid, opts.camera)
            tracks = read_tracks(ds, eid)
            self.poses.append(fr.pose)
            self.track_xy.append(tracks.xy if tracks is not None else np.zeros((0, 2)))
            if tracks is None:
                self.missing_tables.append(eid)
                continue
            anchors = grid_anchors(fr.t_ns, opts.period_ns, opts.tolerance_ns)
            rows, ok = window(fr.t_ns, fr.pose_valid, fr.t_ns[anchors], offsets, opts.period_ns, opts.tolerance_ns)
            full = ok.all(axis=1)
            anchors, rows = anchors[full], rows[full]
            if not len(anchors) or not len(tracks):
                continue
            tid, ped_rows, found = select_pedestrians(
                tracks,
                fr.t_ns[anchors],
                fr.pose[anchors, :2],
                offsets,
                opts.period_ns,
                opts.tolerance_ns,
                opts.ped_max_distance,
                opts.min_displacement,
                opts.min_speed,
            )
            n = int(found.sum())
            parts["ep"].append(np.full(n, e, dtype=np.int32))
            parts["anchor"].append(anchors[found].astype(np.int32))
            parts["t_ns"].append(fr.t_ns[anchors[found]])
            parts["robot_rows"].append(rows[found].astype(np.int32))
            parts["ped_rows"].append(ped_rows[found].astype(np.int32))
            parts["track_id"].append(tid[found])
        k = len(offsets)

        def cat(key: str, empty: np.ndarray) -> np.ndarray:
            return np.concatenate(parts[key]) if parts[key] else empty

        self.ep = cat("ep", np.zeros(0, dtype=np.int32))
        self.anchor = cat("anchor", np.zeros(0, dtype=np.int32))
        self.t_ns = cat("t_ns", np.zeros(0, dtype=np.int64))
        self.robot_rows = cat("robot_rows", np.zeros((0, k), dtype=np.int32))
        self.ped_rows = cat("ped_rows", np.zeros((0, k), dtype=np.int32))
        self.track_id = cat("track_id", np.zeros(0, dtype=np.int64))

    def __len__(self) -> int:
        return len(self.ep)

    def get(self, i: int) -> dict[str, Any]:
        e = int(self.ep[i])
        robot = self.poses[e][self.robot_rows[i]]
        ped = self.track_xy[e][self.ped_rows[i]]
        pose0 = robot[self.k0]
        r = robot_frame(pose0, robot[:, :2])
        h = robot_frame(pose0, ped)
        k0 = self.k0
        return {
            "ped_past": h[: k0 + 1],
            "ped_future": h[k0 + 1 :],
            "robot_past": r[: k0 + 1],
            "robot_future": r[k0 + 1 :],
            "source": SOURCE_REAL,
            "episode_idx": e,
            "scenario": -1,
            "track_id": int(self.track_id[i]),
            "frame_index": int(self.anchor[i]),
            "t_ns": int(self.t_ns[i]),
        }


def robot_headings(pos: np.ndarray, vel: np.ndarray, min_speed: float = 0.02) -> np.ndarray:
    """Heading [S, T] of the simulated robot: its velocity direction, held while it stands still.

    The social force robot is a holonomic agent without an orientation; its heading is the
    direction of its velocity, carried forward through stops (and backward before it first moves,
    falling back to the direction of its goal when it never moves).
    """
    speed = np.linalg.norm(vel, axis=-1)
    heading = np.arctan2(vel[..., 1], vel[..., 0])
    moving = speed >= min_speed
    s, t = heading.shape
    idx = np.where(moving, np.arange(t)[None, :], -1)
    last = np.maximum.accumulate(idx, axis=1)
    first = np.where(moving.any(axis=1), np.argmax(moving, axis=1), -1)
    fill = np.where(last >= 0, last, first[:, None])
    out = np.take_along_axis(heading, np.maximum(fill, 0), axis=1)
    never = first < 0
    if never.any():
        raise DatasetError("a simulated robot never moves; regenerate the simulation with `huron-data simulate`")
    return out


class SimPredictorIndex:
    """Every valid (scenario, step) of the split's social force scenarios (robot = agent 0)."""

    def __init__(self, sim_root: str | Path, split: str, opts: PredictorOptions) -> None:
        from huron_data.sim.simulate import load_simulation, simulation_arrays

        self.opts = opts
        self.root = str(sim_root)
        table, _ = load_simulation(sim_root)
        arr = simulation_arrays(table)
        pos, vel, t_s = arr["pos"], arr["vel"], arr["t_s"]
        if len(t_s) < 2:
            raise DatasetError(
                f"simulation {sim_root} has a single step; "
                "regenerate it with more steps (`huron-data simulate --steps N`)"
            )
        self.dt = float(t_s[1] - t_s[0])
        period = 1.0 / opts.rate
        stride = int(round(period / self.dt))
        if stride < 1 or abs(stride * self.dt - period) > 0.05 * period:
            raise UsageError(
                f"simulation {sim_root} has dt = {self.dt:.4g} s, which does not divide the dataset period 1/rate = "
                f"{period:.4g} s; regenerate it with `huron-data simulate --dt {period:.6g}` "
                f"or choose rate = {1 / self.dt:.6g}"
            )
        self.stride = stride
        self.robot_xy = pos[:, :, 0].astype(np.float64)
        self.ped_xy = pos[:, :, 1].astype(np.float64)
        self.heading = robot_headings(pos[:, :, 0], vel[:, :, 0])
        n_s, n_t = pos.shape[0], pos.shape[1]
        self.split_labels = assign_splits(n_s, opts.split_fractions, opts.seed)
        scen = np.flatnonzero(split_mask(self.split_labels, split))
        self.offsets = window_offsets(opts) * stride
        steps = np.arange(opts.n_past * stride, n_t - opts.n_future * stride)
        self.k0 = int(opts.n_past)
        if not len(steps) or not len(scen):
            self.scenario = np.zeros(0, dtype=np.int32)
            self.step = np.zeros(0, dtype=np.int32)
            return
        win = steps[:, None] + self.offsets[None, :]  # [T', K]
        speed = np.linalg.norm(vel[:, :, 1], axis=-1)  # [S, T]
        keep_s, keep_t = [], []
        for a in range(0, len(scen), 2048):
            sc = scen[a : a + 2048]
            ped = self.ped_xy[sc]
            moved = np.linalg.norm(ped[:, win[:, -1]] - ped[:, win[:, 0]], axis=-1)
            ped_speed = speed[sc][:, win].mean(axis=-1)
            dist = np.linalg.norm(ped[:, steps] - self.robot_xy[sc][:, steps], axis=-1)
            ok = ((moved >= opts.min_displacement) | (ped_speed > opts.min_speed)) & (dist <= opts.ped_max_distance)
            si, ti = np.nonzero(ok)
            keep_s.append(sc[si])
            keep_t.append(steps[ti])
        self.scenario = np.concatenate(keep_s).astype(np.int32)
        self.step = np.concatenate(keep_t).astype(np.int32)

    def __len__(self) -> int:
        return len(self.scenario)

    def get(self, i: int) -> dict[str, Any]:
        s, st = int(self.scenario[i]), int(self.step[i])
        steps = st + self.offsets
        robot = self.robot_xy[s, steps]
        pose0 = np.array([robot[self.k0, 0], robot[self.k0, 1], self.heading[s, st]])
        r = robot_frame(pose0, robot)
        h = robot_frame(pose0, self.ped_xy[s, steps])
        k0 = self.k0
        return {
            "ped_past": h[: k0 + 1],
            "ped_future": h[k0 + 1 :],
            "robot_past": r[: k0 + 1],
            "robot_future": r[k0 + 1 :],
            "source": SOURCE_SIM,
            "episode_idx": -1,
            "scenario": s,
            "track_id": 1,
            "frame_index": st,
            "t_ns": int(round(st * self.dt * 1e9)),
        }


TRAJECTORIES = ("ped_past", "ped_future", "robot_past", "robot_future")
IDS = ("source", "episode_idx", "scenario", "track_id", "frame_index", "t_ns")


class PredictorDataset(TaskDataset):
    """Pedestrian trajectories for the predictor f_psi: real (pedestrians tables) then social force samples.

    ``PredictorDataset(root, split="train", layout="default", transform=None, **options)``, options
    from :class:`~huron_data.torchdata.options.PredictorOptions` (``sim_root=`` adds the simulated
    source, ``sim_ratio`` of every batch). Indices [0, n_real) are real samples, then simulated ones.
    """

    task = "predictor"
    options_type = PredictorOptions
    options: PredictorOptions

    def _build(self) -> None:
        opts = self.options
        self.real = RealPredictorIndex(self.ds, self.episode_ids, opts)
        if len(self.real.missing_tables) == len(self.episode_ids) and opts.sim_root is None:
            raise DatasetError(
                f"no episode of split {self.split!r} of {self.root} has a pedestrians table; "
                f"run `huron-data pedestrians {self.root}` first (or pass sim_root= for simulated samples only)"
            )
        missing, total = self.real.missing_tables, len(self.episode_ids)
        if missing and len(missing) < total:
            warnings.warn(
                f"{len(missing)} of {total} episodes of {self.root} have no pedestrians table ({', '.join(missing[:5])}"
                f"{', ...' if len(missing) > 5 else ''}); they give no predictor samples. "
                f"Run `huron-data pedestrians {self.root}`",
                stacklevel=4,
            )
        self.sim = SimPredictorIndex(opts.sim_root, self.split, opts) if opts.sim_root is not None else None
        self.lengths = (len(self.real), len(self.sim) if self.sim is not None else 0)
        self.mix_ratio = opts.sim_ratio if self.sim is not None else 0.0

    def _sample(self, i: int) -> Sample:
        n_real = self.lengths[0]
        s = self.real.get(i) if i < n_real or self.sim is None else self.sim.get(i - n_real)
        lay = self.layout
        out = {k: torch.from_numpy(lay.past(s[k]) if k.endswith("past") else lay.future(s[k])) for k in TRAJECTORIES}
        for k in IDS:
            out[k] = torch.tensor(s[k], dtype=torch.int64)
        return out

    def _why_empty(self) -> str:
        o = self.options
        return (
            f"no instant has a non-stationary pedestrian within {o.ped_max_distance} m tracked over "
            f"{o.n_past} past and {o.n_future} future steps at {o.rate} samples/s (tolerance {o.tolerance} s)"
        )

    def extra_repr(self) -> str:
        o = self.options
        lines = [f"Source 0, real (pedestrians tables): {self.lengths[0]}"]
        if o.sim_root is not None:
            lines.append(f"Source 1, social force ({o.sim_root}): {self.lengths[1]}; {o.sim_ratio:.0%} of each batch")
        lines.append(
            f"Windows: {o.n_past} past + now, {o.n_future} future steps; nearest non-stationary pedestrian "
            f"(>= {o.min_displacement} m or > {o.min_speed} m/s) within {o.ped_max_distance} m"
        )
        return "\n".join(lines)
