"""Policy samples (:class:`PolicyDataset`): image context, subgoal image and labels (goal pose, future poses,
velocities, bumper, pedestrian).

Two sources, mixed per batch by :class:`~huron_data.torchdata.mixing.MixedBatchSampler`:
``same`` (subgoal k steps ahead on the same trajectory, the goal pose from odometry) and
``chained`` (subgoal on another trajectory through the chaining, the goal pose T_gt).
Construction computes index arrays only; images are read (one pread each) and labels
computed on access.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import cv2
import numpy as np
import torch
import torch.utils.data

from huron_data.errors import DatasetError, ProcessingError, UsageError
from huron_data.format.reader import Dataset
from huron_data.geometry import points_to_frame_2d, se2_relative, wrap_angle
from huron_data.torchdata.base import Sample, TaskDataset
from huron_data.torchdata.episodes import EpisodeFrames, read_tracks
from huron_data.torchdata.layouts import lut_scale, pixel_lut
from huron_data.torchdata.options import PolicyOptions
from huron_data.torchdata.sampling import Tracks, grid_anchors, select_pedestrians, window
from huron_data.torchdata.slots import BufferPool, InSlot, SlotRing

_NO_CHAIN_WARNED: set[tuple[str, str]] = set()


def velocities_between(poses: np.ndarray, dt: float) -> np.ndarray:
    """(v, omega) [N, 2] of the unicycle arcs joining consecutive planar poses [N + 1, 3] in ``dt`` each.

    omega = dyaw / dt; v is the chord projected on the mid-arc heading divided by
    dt * sinc(dyaw / 2), so integrating (v, omega) along arcs reproduces the poses
    (exactly when the motion between them is an arc; v < 0 when reversing).
    """
    rel = se2_relative(poses[:-1], poses[1:])
    dyaw = wrap_angle(rel[:, 2])
    half = dyaw / 2.0
    proj = rel[:, 0] * np.cos(half) + rel[:, 1] * np.sin(half)
    v = proj / (dt * np.sinc(half / np.pi))
    return np.stack([v, dyaw / dt], axis=-1)


class _EpisodeRows:
    """Per-anchor rows of one episode: context, future, robot past and the pedestrian."""

    def __init__(self, fr: EpisodeFrames, tracks: Tracks | None, anchors: np.ndarray, opts: PolicyOptions) -> None:
        p, tol = opts.period_ns, opts.tolerance_ns
        t = fr.t_ns[anchors]
        fut, fut_ok = window(fr.t_ns, fr.pose_valid, t, np.arange(1, opts.n_future + 1), p, tol)
        keep = fut_ok.all(axis=1) & fr.pose_valid[anchors]
        self.keep = keep
        self.anchors, t, fut = anchors[keep], t[keep], fut[keep]
        self.future = fut
        ctx, ctx_ok = window(fr.t_ns, np.ones(len(fr.t_ns), bool), t, -np.arange(opts.context + 1), p, tol)
        ctx[:, 0], ctx_ok[:, 0] = self.anchors, True
        # a missing past frame repeats the next newer one (as the released code fills its history at start)
        for k in range(1, ctx.shape[1]):
            ctx[:, k] = np.where(ctx_ok[:, k], ctx[:, k], ctx[:, k - 1])
        self.context, self.context_ok = ctx, ctx_ok
        past_off = np.arange(-opts.n_past, 1)
        past, past_ok = window(fr.t_ns, fr.pose_valid, t, past_off, p, tol)
        self.robot_past = past
        n = len(self.anchors)
        self.track_id = np.full(n, -1, dtype=np.int64)
        self.ped_rows = np.zeros((n, len(past_off)), dtype=np.int64)
        self.ped_ok = np.zeros(n, dtype=bool)
        full = past_ok.all(axis=1)
        if tracks is not None and len(tracks) and full.any():
            sel = np.flatnonzero(full)
            tid, rows, found = select_pedestrians(
                tracks,
                t[sel],
                fr.pose[self.anchors[sel], :2],
                past_off,
                p,
                tol,
                opts.ped_max_distance,
                opts.min_displacement,
                opts.min_speed,
            )
            self.track_id[sel], self.ped_rows[sel], self.ped_ok[sel] = tid, rows, found


class PolicyIndex:
    """Same-trajectory and chained samples of the split's episodes."""

    def __init__(self, ds: Dataset, episode_ids: list[str], opts: PolicyOptions) -> None:
        self.opts = opts
        self.episode_ids = list(episode_ids)
        rng = np.random.default_rng([int(opts.seed), 0x601])
        self.frames: list[EpisodeFrames] = []
        self.track_xy: list[np.ndarray] = []
        self.notes: list[str] = []
        same: dict[str, list[np.ndarray]] = {k: [] for k in ("ep", "row", "goal_row", "goal_k")}
        self.rows: list[_EpisodeRows] = []
        lo, hi = opts.goal_range
        ks = np.arange(lo, hi + 1)
        for e, eid in enumerate(self.episode_ids):
            fr = EpisodeFrames.read(ds, eid, opts.camera)
            tracks = read_tracks(ds, eid)
            self.frames.append(fr)
            self.track_xy.append(tracks.xy if tracks is not None else np.zeros((0, 2)))
            anchors = grid_anchors(fr.t_ns, opts.period_ns, opts.tolerance_ns)
            er = _EpisodeRows(fr, tracks, anchors, opts)
            self.rows.append(er)
            g, g_ok = window(fr.t_ns, fr.pose_valid, fr.t_ns[er.anchors], ks, opts.period_ns, opts.tolerance_ns)
            count = g_ok.sum(axis=1)
            have = np.flatnonzero(count > 0)
            pick = np.floor(rng.random(len(have)) * count[have]).astype(np.int64)
            rank = np.cumsum(g_ok[have], axis=1) - 1
            col = np.argmax((rank == pick[:, None]) & g_ok[have], axis=1)
            same["ep"].append(np.full(len(have), e, dtype=np.int32))
            same["row"].append(have.astype(np.int32))
            same["goal_row"].append(g[have, col].astype(np.int32))
            same["goal_k"].append(ks[col].astype(np.int32))
        cat = {k: np.concatenate(v) if v else np.zeros(0, dtype=np.int32) for k, v in same.items()}
        self.same_ep, self.same_row, self.same_goal_row, self.same_goal_k = (
            cat["ep"],
            cat["row"],
            cat["goal_row"],
            cat["goal_k"],
        )
        self._build_chained(ds, rng)

    # -------------------------------------------------------------- chained goals
    def _build_chained(self, ds: Dataset, rng: np.random.Generator) -> None:
        opts = self.opts
        n_want = len(self.same_ep) if opts.chain_samples is None else int(opts.chain_samples)
        self.chain: dict[str, np.ndarray] = {
            k: np.zeros(0, dtype=np.int32) for k in ("ep", "cur_row", "goal_ep", "goal_row", "match_id")
        }
        self.chain["T_gt_xyyaw"] = np.zeros((0, 3))
        self.chain["T_gt"] = np.zeros((0, 4, 4))
        if opts.chain_ratio == 0 or n_want == 0:
            return
        from huron_data.processors.chain import ChainIndex, ChainOptions
        from huron_data.processors.chain.compute import stored_chain

        if ds.remote and stored_chain(ds, ChainOptions(nm=opts.chain_nm, rate=opts.rate, camera=opts.camera)) is None:
            # computing the chain runs its stage's tasks on the dataset's files, which needs them on a local disk
            self._note_no_chain(
                ds,
                f"the dataset holds no chain tables made with chain_nm={opts.chain_nm}, rate={opts.rate}, "
                f"camera={opts.camera!r}, and a dataset on object storage is not chained on the fly: run "
                "`huron-data chain` with those options on the local copy before uploading it",
            )
            return
        index = ChainIndex.from_dataset(ds, nm=opts.chain_nm, rate=opts.rate, camera=opts.camera)
        if index.n_matches == 0:
            self._note_no_chain(ds, "the dataset has no chained pairs (no AR tag seen on two trajectories)")
            return
        local = {eid: i for i, eid in enumerate(self.episode_ids)}
        to_local = np.array([local.get(eid, -1) for eid in index.episodes], dtype=np.int64)
        keys = ("ep", "cur_row", "goal_ep", "goal_row", "match_id", "T_gt_xyyaw", "T_gt")
        got: dict[str, list[np.ndarray]] = {k: [] for k in keys}
        have = 0
        for _ in range(20):
            try:
                b = index.sample_batch(max(4 * (n_want - have), 256), rng)
            except ProcessingError as err:
                self._note_no_chain(ds, str(err))
                return
            ce, ge = to_local[b["current_episode_idx"]], to_local[b["goal_episode_idx"]]
            ok = (ce >= 0) & (ge >= 0)
            sel = np.flatnonzero(ok)
            cur_rows = np.asarray(b["current_frame"])[sel]
            keep = np.zeros(len(sel), dtype=bool)
            for e in np.unique(ce[sel]):
                m = ce[sel] == e
                keep[m] = _EpisodeRows(self.frames[e], None, cur_rows[m].astype(np.int64), opts).keep
            sel = sel[keep][: n_want - have]
            got["ep"].append(ce[sel])
            got["goal_ep"].append(ge[sel])
            for key, src in (
                ("cur_row", "current_frame"),
                ("goal_row", "goal_frame"),
                ("match_id", "match_id"),
                ("T_gt_xyyaw", "T_gt_xyyaw"),
                ("T_gt", "T_gt"),
            ):
                got[key].append(np.asarray(b[src])[sel])
            have += len(sel)
            if have >= n_want:
                break
        if have == 0:
            why = f"no chained pair has both trajectories in this split ({len(self.episode_ids)} episodes)"
            self._note_no_chain(ds, why)
            return
        self.chain = {k: np.concatenate(v) for k, v in got.items()}
        for k in ("ep", "cur_row", "goal_ep", "goal_row", "match_id"):
            self.chain[k] = self.chain[k].astype(np.int32)
        # context, robot past and pedestrian rows of the chained current frames
        self.chain_rows = {}
        for e in np.unique(self.chain["ep"]):
            m = np.flatnonzero(self.chain["ep"] == e)
            fr = self.frames[e]
            tracks = read_tracks(ds, self.episode_ids[e])
            cur = self.chain["cur_row"][m].astype(np.int64)
            er = _EpisodeRows(fr, tracks, cur, opts)
            self.chain_rows[int(e)] = (m, er)
        self._chain_lookup = np.zeros((len(self.chain["ep"]), 2), dtype=np.int64)
        for e, (m, _) in self.chain_rows.items():
            self._chain_lookup[m, 0] = e
            self._chain_lookup[m, 1] = np.arange(len(m))

    def _note_no_chain(self, ds: Dataset, why: str) -> None:
        msg = f"{ds.root}: {why}; policy goals come from the same trajectory only (sample['goal_chained'] is 0)"
        self.notes.append(msg)
        key = (str(ds.root), why)
        if key not in _NO_CHAIN_WARNED:
            _NO_CHAIN_WARNED.add(key)
            warnings.warn(msg, stacklevel=4)

    # -------------------------------------------------------------- access
    @property
    def n_same(self) -> int:
        return len(self.same_ep)

    @property
    def n_chained(self) -> int:
        return len(self.chain["ep"])

    def __len__(self) -> int:
        return self.n_same + self.n_chained

    def image_rows(self, i: int) -> tuple[int, np.ndarray, int, int]:
        """The images sample ``i`` reads, as :meth:`labels` gives them: (episode, context rows, goal episode, goal
        row), without computing the labels."""
        if i < self.n_same:
            e, r = int(self.same_ep[i]), int(self.same_row[i])
            return e, self.rows[e].context[r], e, int(self.same_goal_row[i])
        j = i - self.n_same
        e, r = (int(v) for v in self._chain_lookup[j])
        return e, self.chain_rows[e][1].context[r], int(self.chain["goal_ep"][j]), int(self.chain["goal_row"][j])

    def labels(self, i: int) -> dict[str, Any]:
        """Everything of sample ``i`` but the images: rows to read and the labels (REP-103, robot frame at t)."""
        opts = self.opts
        if i < self.n_same:
            e, r = int(self.same_ep[i]), int(self.same_row[i])
            er = self.rows[e]
            fr = self.frames[e]
            goal_ep, goal_row = e, int(self.same_goal_row[i])
            pose0 = fr.pose[er.anchors[r]]
            goal_pose = se2_relative(pose0, fr.pose[goal_row])
            chained, goal_k, match_id = 0, int(self.same_goal_k[i]), -1
        else:
            j = i - self.n_same
            e, r = (int(v) for v in self._chain_lookup[j])
            er = self.chain_rows[e][1]
            fr = self.frames[e]
            goal_ep, goal_row = int(self.chain["goal_ep"][j]), int(self.chain["goal_row"][j])
            pose0 = fr.pose[er.anchors[r]]
            goal_pose = self.chain["T_gt_xyyaw"][j]
            chained, goal_k, match_id = 1, -1, int(self.chain["match_id"][j])
        anchor = int(er.anchors[r])
        future = se2_relative(pose0, fr.pose[er.future[r]])
        path = np.concatenate([np.zeros((1, 3)), future])
        vel = velocities_between(path, 1.0 / opts.rate)
        ped_ok = bool(er.ped_ok[r])
        if ped_ok:
            ped_past = points_to_frame_2d(pose0, self.track_xy[e][er.ped_rows[r]])
            robot_past = points_to_frame_2d(pose0, fr.pose[er.robot_past[r], :2])
        else:
            ped_past = np.zeros((opts.n_past + 1, 2))
            robot_past = np.zeros((opts.n_past + 1, 2))
        fut_rows = er.future[r]
        return {
            "episode": e,
            "context_rows": er.context[r],
            "context_mask": er.context_ok[r],
            "goal_episode": goal_ep,
            "goal_row": goal_row,
            "goal_pose": np.asarray(goal_pose, dtype=np.float32),
            "future_poses": future.astype(np.float32),
            "velocities": vel.astype(np.float32),
            "bumper": np.float32(fr.bumper[anchor]),
            "bumper_future": fr.bumper[fut_rows].astype(np.float32),
            "bumper_valid": bool(fr.bumper_valid[anchor] and fr.bumper_valid[fut_rows].all()),
            "ped_past": ped_past.astype(np.float32),
            "robot_past": robot_past.astype(np.float32),
            "ped_mask": ped_ok,
            "track_id": int(er.track_id[r]) if ped_ok else -1,
            "goal_chained": chained,
            "goal_steps": goal_k,
            "match_id": match_id,
            "frame_index": anchor,
            "t_ns": int(fr.t_ns[anchor]),
        }


LABEL_IDS = (
    ("episode_idx", "episode"),
    ("frame_index", "frame_index"),
    ("goal_episode_idx", "goal_episode"),
    ("goal_frame_index", "goal_row"),
    ("goal_steps", "goal_steps"),
    ("track_id", "track_id"),
    ("match_id", "match_id"),
    ("t_ns", "t_ns"),
)


class PolicyDataset(TaskDataset):
    """Images and labels for the navigation policy: same-trajectory goals, then chained goals.

    ``PolicyDataset(root, split="train", layout="default", transform=None, **options)``, options
    from :class:`~huron_data.torchdata.options.PolicyOptions`. Indices [0, n_same) have a subgoal
    on the same trajectory, [n_same, n_same + n_chained) one chained from another trajectory;
    :meth:`batch_sampler` puts ``chain_ratio`` of every batch in the chained part.
    """

    task = "policy"
    options_type = PolicyOptions
    options: PolicyOptions

    def _option_defaults(self) -> dict[str, Any]:
        return {"context": self.layout.context}

    def _build(self) -> None:
        opts = self.options
        sizes = {}
        # what the layout needs of each episode's camera (sacson: its split and mask), once per episode, by index
        self.camera_prepared: list[Any] = []
        for eid in self.episode_ids:
            camera = self.ds.camera_model(eid, opts.camera)
            self.camera_prepared.append(self.layout.prepare_camera(camera, eid, opts.camera))
            # a training-size copy is required; this also warms the reader's frame index so workers inherit it
            self.ds.image_location(eid, opts.camera, 0, "small")
            sizes[eid] = tuple(camera.small_size or ())
        want = self.layout.image_size or next(iter(sizes.values()))
        wrong = {e: s for e, s in sizes.items() if s != want}
        if wrong:
            eid, size = next(iter(wrong.items()))
            w, h = want
            raise UsageError(
                f"layout={self.layout.name!r} reads the training-size copies at {w}x{h}, but episode {eid!r} camera "
                f"{opts.camera!r} stores {'x'.join(map(str, size)) or 'none'} ({len(wrong)} episodes differ); "
                f"re-convert with `huron-data convert --image-size {opts.camera}={w}x{h}`"
            )
        self.sample_image_dtype = opts.image_dtype  # of the samples' images; the loader's workers carry uint8
        self.policy = PolicyIndex(self.ds, self.episode_ids, opts)
        self.notes.extend(self.policy.notes)
        unprocessed = [e for e in self.episode_ids if not self.ds.table_written("pedestrians", e)]
        if unprocessed:
            msg = (
                f"{len(unprocessed)} of {len(self.episode_ids)} episodes of {self.root} have no pedestrian tracks "
                f"({', '.join(unprocessed[:5])}{', ...' if len(unprocessed) > 5 else ''}): their samples' "
                f"ped_past and ped_future are empty (ped_mask 0). Run `huron-data pedestrians {self.root}`"
            )
            self.notes.append(msg)
            warnings.warn(msg, stacklevel=4)
        self.lengths = (self.policy.n_same, self.policy.n_chained)
        self.mix_ratio = opts.chain_ratio if self.policy.n_chained else 0.0

    def _read_images(self, episode: str, rows: Iterable[int]) -> list[np.ndarray]:
        """BGR arrays of the training-size copies (one pread and one decode each)."""
        cam = self.options.camera
        out = []
        for r in rows:
            data = np.frombuffer(self.ds.image(episode, cam, int(r), size="small"), np.uint8)
            img = cv2.imdecode(data, cv2.IMREAD_COLOR)
            if img is None:
                raise DatasetError(
                    f"image {episode}/{cam}/{int(r)} (training-size copy) could not be decoded; "
                    f"run `huron-data validate {self.root}`"
                )
            out.append(img)
        return out

    def _frames_of(self, indices: Sequence[int]) -> list[tuple[str, str, int, str]]:
        """The training-size copies the samples ``indices`` read: (episode, camera, frame, "small") each."""
        ids, cam = self.policy.episode_ids, self.options.camera
        out: list[tuple[str, str, int, str]] = []
        for i in indices:
            e, context, goal_e, goal_row = self.policy.image_rows(int(i))
            out.extend((ids[e], cam, int(r), "small") for r in context)
            out.append((ids[goal_e], cam, goal_row, "small"))
        return out

    def _sample(self, i: int) -> Sample:
        lab = self.policy.labels(i)
        ids = self.policy.episode_ids
        bgr = self._read_images(ids[lab["episode"]], lab["context_rows"])
        bgr += self._read_images(ids[lab["goal_episode"]], [lab["goal_row"]])
        prep = self.camera_prepared
        cameras = [prep[lab["episode"]]] * (len(bgr) - 1) + [prep[lab["goal_episode"]]]
        lay = self.layout
        arrays = {
            **lay.images(bgr, self.sample_image_dtype, cameras),
            **lay.motion(lab["goal_pose"], lab["future_poses"], lab["velocities"]),
            "ped_past": lay.past(lab["ped_past"]),
            "robot_past": lay.past(lab["robot_past"]),
            "context_mask": np.ascontiguousarray(lab["context_mask"]),
        }
        out = {k: torch.from_numpy(v) for k, v in arrays.items()}
        out["ped_mask"] = torch.tensor(lab["ped_mask"])
        out["bumper"] = torch.tensor(lab["bumper"])
        out["bumper_future"] = torch.from_numpy(lab["bumper_future"])
        out["bumper_valid"] = torch.tensor(lab["bumper_valid"])
        out["goal_chained"] = torch.tensor(bool(lab["goal_chained"]))
        for k, src in LABEL_IDS:
            out[k] = torch.tensor(lab[src], dtype=torch.int64)
        return out

    def collate(self, samples: list[Sample]) -> dict[str, torch.Tensor]:
        """``default_collate``, and with ``image_dtype="uint8"`` the images scaled to float32 once per batch.

        ``DataLoader(tds, batch_sampler=..., collate_fn=tds.collate)`` then yields the same float
        tensors as ``image_dtype="float32"`` while each sample carries a quarter of the bytes; in a
        worker the float batch is written straight into shared memory, as ``default_collate`` does.
        """
        if self.options.image_dtype != "uint8" or not samples:
            return super().collate(samples)
        keys = [k for k in self.layout.image_keys if k in samples[0]]
        images = {k: [s[k] for s in samples] for k in keys}
        batch = super().collate([{k: v for k, v in s.items() if k not in images} for s in samples])
        for k, items in images.items():
            batch[k] = _scaled_stack(items, pixel_lut(self.layout))
        return batch

    def _for_workers(self) -> PolicyDataset:
        """A copy whose samples carry uint8 images (a quarter of the bytes through the workers' shared memory);
        :meth:`_finisher` scales them once per batch. Not with a ``transform``, which sees the float images."""
        if self.options.image_dtype != "float32" or self.transform is not None:
            return self
        light = copy.copy(self)
        light.sample_image_dtype = "uint8"
        return light

    def _finisher(self, pin_memory: bool = False) -> Callable[[Sample, SlotRing | None], Sample]:
        """uint8 images of :meth:`_for_workers` (in the batch, or in a shared-memory slot) scaled to the float32 of
        ``image_dtype="float32"`` (same values), into buffers reused once the batches that held them are gone
        (:class:`~huron_data.torchdata.slots.BufferPool`, page-locked with ``pin_memory``)."""
        if self.options.image_dtype != "float32" or self.transform is not None:
            return super()._finisher(pin_memory)
        keys = self.layout.image_keys
        lut = pixel_lut(self.layout)
        buffers = BufferPool(pin=pin_memory)

        def finish(batch: Sample, ring: SlotRing | None) -> Sample:
            for k in keys:
                x: Any = batch.get(k)
                if isinstance(x, InSlot) and ring is not None:
                    src = ring.view(k, x)
                elif isinstance(x, torch.Tensor) and x.dtype == torch.uint8:
                    src = x.numpy()
                else:
                    continue
                out = buffers.take(src.shape, np.float32)
                lut_scale(src, lut, out)
                batch[k] = torch.from_numpy(out)
            return batch

        return finish

    def _why_empty(self) -> str:
        o = self.options
        return f"no frame has {o.n_future} future poses at {o.rate} samples/s within the tolerance {o.tolerance} s"

    def extra_repr(self) -> str:
        o = self.options
        return "\n".join(
            [
                f"Source 0, same-trajectory goals (k in {list(o.goal_range)} steps): {self.lengths[0]}",
                f"Source 1, chained goals (N_m={o.chain_nm}): {self.lengths[1]}; {self.mix_ratio:.0%} of each batch",
                f"Context: now + {o.context} past images; {o.n_future} future poses",
            ]
        )


def _scaled_stack(items: list[torch.Tensor], lut: np.ndarray) -> torch.Tensor:
    """The uint8 ``items`` stacked and scaled by the layout's table (:func:`lut_scale`) as float32, written into
    shared memory inside a worker (as ``default_collate`` does)."""
    shape = (len(items), *items[0].shape)
    if torch.utils.data.get_worker_info() is not None:
        elem = torch.empty(0, dtype=torch.float32)
        storage = elem._typed_storage()._new_shared(int(np.prod(shape)), device="cpu")
        out = elem.new(storage).resize_(*shape)
    else:
        out = torch.empty(shape, dtype=torch.float32)
    dst = out.numpy()
    for j, t in enumerate(items):
        lut_scale(np.ascontiguousarray(t.numpy()), lut, dst[j])
    return out
