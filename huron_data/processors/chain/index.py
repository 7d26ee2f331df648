"""Chained pairs: current frame n_c - n_cr on s_c, subgoal n_g + n_gr on s_g, and their T_gt.

``T_gt = T_oc . T_mc . T_mg^-1 . T_og`` (the paper's appendix), evaluated in the plane:
``T_oc`` is the anchor frame n_c seen from the current frame, ``T_c_g`` the match,
``T_og`` the subgoal frame seen from the anchor frame n_g; the odometry terms come
from the frames table. Offsets follow the paper's signs for a robot driving
forward (current before the anchor on s_c, subgoal after it on s_g), and a pair is
kept only when its subgoal lies ahead: ``T_gt.x > min_ahead_m`` (default 0, strict).

For each anchor the frames at ``k = 0..N_m`` steps of ``1 / rate`` seconds before
(current side) and after (goal side) are found once, by time within a tolerance,
with their relative odometry poses; sampling is then numpy indexing and one SE(2)
composition per pair.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pyarrow as pa

from huron_data.errors import ProcessingError
from huron_data.format.reader import Dataset
from huron_data.geometry import se2_compose_many, se2_relative, se2_to_se3
from huron_data.processors.chain.anchors import nearest_index
from huron_data.processors.chain.compute import ChainParts, compute_parts, episode_frames, stored_chain
from huron_data.processors.chain.options import ChainOptions
from huron_data.runner import Executor

Rng = np.random.Generator | int | None

_CHUNK = 8192


class ChainIndex:
    """Every chained pair of a dataset, sampled uniformly over (match, n_cr, n_gr) with the subgoal ahead.

    ``episodes`` lists the dataset's episode ids; ``*_episode_idx`` index it. Frame
    indices are ``frame_index`` rows of the frames table of (episode, ``camera``).
    """

    def __init__(
        self,
        episodes: Sequence[str],
        anchors: Mapping[str, Any],
        matches: Mapping[str, Any],
        frames: Mapping[str, Mapping[str, np.ndarray]],
        options: ChainOptions,
    ):
        self.options = options
        self.nm, self.rate, self.camera = options.nm, options.rate, options.camera
        self.episodes = list(episodes)
        ep_index = {e: i for i, e in enumerate(self.episodes)}
        K = options.nm + 1
        n_a = len(anchors["anchor_id"])
        row_of = {int(a): i for i, a in enumerate(anchors["anchor_id"])}
        self.anchor_episode_idx = np.asarray([ep_index[e] for e in anchors["episode_id"]], dtype=np.int32).reshape(n_a)
        self.cur_frames = np.full((n_a, K), -1, dtype=np.int32)
        self.goal_frames = np.full((n_a, K), -1, dtype=np.int32)
        self.cur_t_ns = np.zeros((n_a, K), dtype=np.int64)
        self.goal_t_ns = np.zeros((n_a, K), dtype=np.int64)
        self.cur_rel = np.full((n_a, K, 3), np.nan)
        self.goal_rel = np.full((n_a, K, 3), np.nan)
        period = np.round(np.arange(K) * 1e9 / options.rate).astype(np.int64)
        tol = options.frame_tolerance_ns
        ep_codes = np.asarray(anchors["episode_id"], dtype=object)
        for eid in np.unique(ep_codes) if n_a else []:
            rows = np.flatnonzero(ep_codes == eid)
            cam = frames.get(eid)
            if cam is None or not len(cam["t_ns"]):
                continue
            t_anchor = np.asarray(anchors["frame_t_ns"], dtype=np.int64)[rows]
            own = nearest_index(cam["t_ns"], t_anchor, 0)
            ok_anchor = own >= 0
            own = np.where(ok_anchor, own, 0)
            p_anchor = cam["pose"][own]
            for side, sign in (("cur", -1), ("goal", 1)):
                idx = nearest_index(cam["t_ns"], t_anchor[:, None] + sign * period[None, :], tol)
                ok = (idx >= 0) & ok_anchor[:, None]
                safe = np.where(ok, idx, 0)
                p = cam["pose"][safe]
                pa_ = np.broadcast_to(p_anchor[:, None, :], p.shape)
                rel = se2_relative(p, pa_) if side == "cur" else se2_relative(pa_, p)
                rel[~ok] = np.nan
                getattr(self, f"{side}_frames")[rows] = np.where(ok, cam["frame_index"][safe], -1)
                getattr(self, f"{side}_t_ns")[rows] = np.where(ok, cam["t_ns"][safe], 0)
                getattr(self, f"{side}_rel")[rows] = rel
        self.match_id = np.asarray(matches["match_id"], dtype=np.int32)
        self.match_cur = np.asarray([row_of[int(a)] for a in matches["current_anchor_id"]], dtype=np.int64).reshape(-1)
        self.match_goal = np.asarray([row_of[int(a)] for a in matches["goal_anchor_id"]], dtype=np.int64).reshape(-1)
        tag_ids = matches["tag_id"] if "tag_id" in matches else np.zeros(len(self.match_id))
        self.match_tag_id = np.asarray(tag_ids, dtype=np.uint32)
        self.T_c_g = np.stack([np.asarray(matches[c], dtype=float) for c in ("x", "y", "yaw")], axis=-1).reshape(-1, 3)
        self.n_valid = self._count_valid()
        self.usable = np.flatnonzero(self.n_valid > 0)
        self.acceptance = float(self.n_valid[self.usable].sum()) / max(1, len(self.usable) * K * K)

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_dataset(
        cls,
        ds: Dataset,
        nm: int = 18,
        rate: float = 3.0,
        camera: str = "spherical",
        *,
        laps: bool = False,
        options: ChainOptions | None = None,
        progress: bool = False,
        executor: Executor | None = None,
    ) -> ChainIndex:
        """The index of dataset ``ds``: stored chain tables when ``chain`` ran with these options, else computed.

        Computing (nothing is written) runs the per-episode anchors on ``executor`` (default: this process).
        """
        options = options or ChainOptions(nm=nm, rate=rate, camera=camera, laps=laps)
        stored = stored_chain(ds, options)
        if stored is None:
            parts = compute_parts(ds, options, executor=executor, progress=progress)
            parts.raise_first_failure()
            return cls.from_parts(ds.episode_ids, parts, options)
        anchors, matches = stored
        frames = episode_frames(ds, sorted(set(anchors["episode_id"].to_pylist())), options.camera)
        return cls.from_tables(ds.episode_ids, anchors, matches, frames, options)

    @classmethod
    def from_parts(cls, episodes: Sequence[str], parts: ChainParts, options: ChainOptions) -> ChainIndex:
        """From anchors and matches computed in memory (:func:`~.compute.compute_parts`)."""
        return cls.from_tables(episodes, parts.anchors, parts.match_columns(), parts.frames, options)

    @classmethod
    def from_tables(
        cls,
        episodes: Sequence[str],
        anchors: pa.Table,
        matches: pa.Table | Mapping[str, Any],
        frames: Mapping[str, Mapping[str, np.ndarray]],
        options: ChainOptions,
    ) -> ChainIndex:
        """From a ``chain_anchors`` table, matches (table or columns with match_id) and per-episode camera frames."""
        a = {
            "anchor_id": anchors["anchor_id"].to_numpy(),
            "episode_id": np.asarray(anchors["episode_id"].to_pylist(), dtype=object),
            "frame_t_ns": anchors["frame_t_ns"].to_numpy(),
        }
        if isinstance(matches, pa.Table):
            cols = ("match_id", "tag_id", "current_anchor_id", "goal_anchor_id", "x", "y", "yaw")
            m: Mapping[str, Any] = {c: matches[c].to_numpy() for c in cols}
        else:
            m = matches
        return cls(episodes, a, m, frames, options)

    # ---------------------------------------------------------------- geometry
    def _compose(self, m: np.ndarray, kc: np.ndarray, kg: np.ndarray) -> np.ndarray:
        """T_gt (x, y, yaw) [..., 3] of match rows ``m`` at offsets ``kc``, ``kg``: T_oc . T_c_g . T_og."""
        cur, goal = self.cur_rel[self.match_cur[m], kc], self.goal_rel[self.match_goal[m], kg]
        return se2_compose_many(cur, self.T_c_g[m], goal)

    def _count_valid(self) -> np.ndarray:
        K = self.nm + 1
        out = np.zeros(len(self.match_id), dtype=np.int64)
        for s in range(0, len(out), _CHUNK):
            m = np.arange(s, min(s + _CHUNK, len(out)))
            out[m] = self.valid_grid(m).reshape(len(m), K * K).sum(axis=1)
        return out

    def valid_grid(self, m: np.ndarray) -> np.ndarray:
        """[len(m), N_m + 1, N_m + 1] bool: offsets (n_cr, n_gr) with both frames present and the subgoal ahead.

        Only T_gt.x is needed: x = a.x + cos(a.yaw) c.x - sin(a.yaw) c.y with a = T_oc[n_cr] and
        c = T_c_g . T_og[n_gr], so the trigonometry stays on [len(m), N_m + 1].
        """
        m = np.asarray(m)
        a = self.cur_rel[self.match_cur[m]]
        b = self.T_c_g[m][:, None, :]
        g = self.goal_rel[self.match_goal[m]]
        cb, sb = np.cos(b[..., 2]), np.sin(b[..., 2])
        cx = b[..., 0] + cb * g[..., 0] - sb * g[..., 1]
        cy = b[..., 1] + sb * g[..., 0] + cb * g[..., 1]
        ca, sa = np.cos(a[..., 2])[:, :, None], np.sin(a[..., 2])[:, :, None]
        with np.errstate(invalid="ignore"):
            x = a[..., 0][:, :, None] + ca * cx[:, None, :] - sa * cy[:, None, :]
            return x > self.options.min_ahead_m

    # ---------------------------------------------------------------- sampling
    def __len__(self) -> int:
        """Number of distinct chained pairs (match, n_cr, n_gr)."""
        return int(self.n_valid.sum())

    @property
    def n_matches(self) -> int:
        return int(len(self.usable))

    def sample_batch(self, n: int, rng: Rng = None) -> dict[str, np.ndarray]:
        """``n`` pairs drawn uniformly over all chained pairs (with replacement), as numpy arrays."""
        if not len(self.usable):
            raise ProcessingError(
                "no chained pairs: no two passes of one tag in different episodes with frames and a subgoal ahead; "
                "convert more episodes of the same environment (or use laps=True)"
            )
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        K = self.nm + 1
        n = int(n)
        ms, kcs, kgs, poses = [], [], [], []
        have = 0
        for _ in range(10_000):
            if have >= n:
                break
            draw = int((n - have) / max(self.acceptance, 1e-3) * 1.2) + 16
            m = self.usable[rng.integers(0, len(self.usable), draw)]
            kc = rng.integers(0, K, draw)
            kg = rng.integers(0, K, draw)
            with np.errstate(invalid="ignore"):
                pose = self._compose(m, kc, kg)
                ahead = pose[:, 0] > self.options.min_ahead_m
            ok = np.flatnonzero(ahead)[: n - have]
            ms.append(m[ok])
            kcs.append(kc[ok])
            kgs.append(kg[ok])
            poses.append(pose[ok])
            have += len(ok)
        m, kc, kg, pose = (np.concatenate(v) for v in (ms, kcs, kgs, poses))
        ca, ga = self.match_cur[m], self.match_goal[m]
        return {
            "current_episode_idx": self.anchor_episode_idx[ca],
            "current_frame": self.cur_frames[ca, kc],
            "goal_episode_idx": self.anchor_episode_idx[ga],
            "goal_frame": self.goal_frames[ga, kg],
            "T_gt_xyyaw": pose,
            "T_gt": se2_to_se3(pose),
            "match_id": self.match_id[m],
            "n_cr": kc.astype(np.int32),
            "n_gr": kg.astype(np.int32),
        }

    def sample(self, rng: Rng = None) -> dict[str, Any]:
        """One pair: current/goal episode ids and frames, T_gt as (x, y, yaw) and 4x4, and the match id."""
        b = self.sample_batch(1, rng)
        return {
            "current_episode": self.episodes[int(b["current_episode_idx"][0])],
            "current_frame": int(b["current_frame"][0]),
            "goal_episode": self.episodes[int(b["goal_episode_idx"][0])],
            "goal_frame": int(b["goal_frame"][0]),
            "T_gt_xyyaw": b["T_gt_xyyaw"][0],
            "T_gt": b["T_gt"][0],
            "match_id": int(b["match_id"][0]),
            "n_cr": int(b["n_cr"][0]),
            "n_gr": int(b["n_gr"][0]),
        }

    def materialize(self, k: int, rng: Rng = None) -> dict[str, np.ndarray]:
        """Up to ``k`` distinct valid (n_cr, n_gr) per match, drawn without replacement; columns of ``chain_pairs``."""
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        K = self.nm + 1
        parts: dict[str, list[np.ndarray]] = {c: [] for c in ("m", "kc", "kg")}
        for s in range(0, len(self.match_id), _CHUNK):
            m = np.arange(s, min(s + _CHUNK, len(self.match_id)))
            valid = self.valid_grid(m).reshape(len(m), K * K)
            keys = np.where(valid, rng.random(valid.shape, dtype=np.float32), np.float32(np.inf))
            take = min(int(k), K * K)
            if take == 0:
                continue
            if take == 1:
                pick = np.argmin(keys, axis=1)[:, None]
            else:
                if take < K * K:
                    pick = np.argpartition(keys, take - 1, axis=1)[:, :take]
                else:
                    pick = np.tile(np.arange(K * K), (len(m), 1))
                pick = np.take_along_axis(pick, np.argsort(np.take_along_axis(keys, pick, 1), axis=1), 1)
            good = np.isfinite(np.take_along_axis(keys, pick, 1))
            rows = np.broadcast_to(m[:, None], pick.shape)[good]
            flat = pick[good]
            parts["m"].append(rows)
            parts["kc"].append(flat // K)
            parts["kg"].append(flat % K)
        m, kc, kg = (np.concatenate(v).astype(np.int64) if v else np.zeros(0, dtype=np.int64) for v in parts.values())
        pose = self._compose(m, kc, kg).reshape(-1, 3)
        ca, ga = self.match_cur[m], self.match_goal[m]
        return {
            "match_id": self.match_id[m],
            "current_episode_idx": self.anchor_episode_idx[ca],
            "current_frame": self.cur_frames[ca, kc],
            "current_t_ns": self.cur_t_ns[ca, kc],
            "goal_episode_idx": self.anchor_episode_idx[ga],
            "goal_frame": self.goal_frames[ga, kg],
            "goal_t_ns": self.goal_t_ns[ga, kg],
            "n_cr": kc.astype(np.int32),
            "n_gr": kg.astype(np.int32),
            "T_gt_xyyaw": pose,
            "T_gt": se2_to_se3(pose),
        }

    def __repr__(self) -> str:
        return (
            f"ChainIndex(episodes={len(self.episodes)}, anchors={len(self.anchor_episode_idx)}, "
            f"matches={self.n_matches}, pairs={len(self)}, nm={self.nm}, rate={self.rate}, camera={self.camera!r})"
        )
