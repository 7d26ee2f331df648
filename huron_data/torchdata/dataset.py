"""``huron_data.TorchDataset``: map-style PyTorch datasets for the SACSoN pedestrian predictor and policy.

::

    tds = TorchDataset("out", task="predictor", split="train", sim_root="sim")   # real + social force
    loader = DataLoader(tds, batch_sampler=tds.batch_sampler(80), num_workers=4)  # half of each per batch

    tds = TorchDataset("out", task="policy", layout="sacson")                     # 48 x 128 x 128 images
    loader = DataLoader(tds, batch_sampler=tds.batch_sampler(80), num_workers=4)  # half chained goals

Construction reads the frames (and pedestrians) tables once and keeps numpy index
arrays; a sample is a few array lookups plus, for the policy, one ``pread`` and one
JPEG decode per image of the stored training-size copies. The object pickles without
file handles (the underlying :class:`~huron_data.Dataset` reopens per process), so it
works with any number of workers, any start method and ``DistributedSampler``.
"""

from __future__ import annotations

import cv2
import numpy as np
import torch
import torch.utils.data
from torch.utils.data import default_collate

from huron_data.errors import DatasetError, UsageError
from huron_data.format.reader import Dataset
from huron_data.torchdata import layouts
from huron_data.torchdata.mixing import MixedBatchSampler
from huron_data.torchdata.options import LAYOUTS, SPLITS, TASKS, assign_splits, make_options, verify_str_arg
from huron_data.torchdata.policy import PolicyIndex
from huron_data.torchdata.predictor import RealPredictorIndex, SimPredictorIndex, warn_missing_pedestrians


IMAGE_KEYS = ("image", "context", "goal_image")


def scale_images(x: torch.Tensor, layout: str) -> torch.Tensor:
    """uint8 images of ``image_dtype="uint8"`` as the float32 values of ``layout`` (on any device)."""
    scale, offset = layouts.IMAGE_SCALING[verify_str_arg(layout, "layout", LAYOUTS)]
    return x.to(torch.float32).mul_(scale).add_(offset)


def _scaled_stack(items: list[torch.Tensor], scale: float, offset: float) -> torch.Tensor:
    shape = (len(items), *items[0].shape)
    if torch.utils.data.get_worker_info() is not None:
        elem = torch.empty(0, dtype=torch.float32)
        storage = elem._typed_storage()._new_shared(int(np.prod(shape)), device="cpu")
        out = elem.new(storage).resize_(*shape)
    else:
        out = torch.empty(shape, dtype=torch.float32)
    for o, t in zip(out, items):
        torch.mul(t, scale, out=o)
        if offset:
            o.add_(offset)
    return out


class TorchDataset(torch.utils.data.Dataset):
    """Predictor or policy samples of a converted dataset, as dicts of tensors.

    Args:
        root: the dataset directory (``huron-data convert -o``).
        task: ``"predictor"`` (pedestrian trajectories, f_psi) or ``"policy"`` (images and labels).
        split: ``"train"``, ``"val"``, ``"test"`` (by episode, seeded) or ``"all"``.
        layout: ``"default"`` (REP-103, channels-first images in [0, 1]) or ``"sacson"``
            (the tensors of the authors' released code; see docs/TORCH.md).
        transform: called on every sample dict (after the layout), returns the dict to use.
        **options: see :class:`~huron_data.torchdata.options.TorchOptions` (rate, tolerance,
            n_past, n_future, context, goal_range, chain_ratio, split_fractions, seed,
            sim_root, sim_ratio, camera, ...).

    Indices [0, n_a) are the first source (real pedestrians / same-trajectory goals), [n_a, n_a + n_b)
    the second (social force / chained goals); :meth:`batch_sampler` mixes them per batch.
    """

    def __init__(self, root, task: str = "policy", split: str = "train", layout: str = "default", transform=None,
                 **options):
        self.task = verify_str_arg(task, "task", TASKS)
        self.split = verify_str_arg(split, "split", SPLITS)
        self.layout = verify_str_arg(layout, "layout", LAYOUTS)
        if transform is not None and not callable(transform):
            raise UsageError(f"transform must be callable (sample dict -> sample dict), got {type(transform).__name__}")
        self.transform = transform
        self.options = make_options(self.task, self.layout, options)
        self.ds = root if isinstance(root, Dataset) else Dataset(root)
        self.root = self.ds.root
        opts = self.options
        all_ids = self.ds.episode_ids
        if not all_ids:
            raise DatasetError(f"dataset {self.root} has no complete episode; convert recordings with `huron-data convert`")
        cameras = self.ds.cameras()
        verify_str_arg(opts.camera, "camera", cameras)
        self.episode_splits = dict(zip(all_ids, (SPLITS[s] for s in assign_splits(len(all_ids), opts.split_fractions, opts.seed))))
        self.episode_ids = [e for e in all_ids if split == "all" or self.episode_splits[e] == split]
        self.episode_ids = [e for e in self.episode_ids if opts.camera in self.ds.episode_meta(e).get("cameras", {})]
        if not self.episode_ids:
            raise UsageError(
                f"split {split!r} of {self.root} has no episode with camera {opts.camera!r} "
                f"({len(all_ids)} episodes, split_fractions={opts.split_fractions}, seed={opts.seed}); "
                "choose other split_fractions or split='all'"
            )
        self.notes: list[str] = []
        if self.task == "predictor":
            self._build_predictor()
        else:
            self._build_policy(all_ids)
        if len(self) == 0:
            raise DatasetError(f"{self!r}\nholds no samples: {self._why_empty()}")

    # ------------------------------------------------------------------ construction
    def _build_predictor(self) -> None:
        opts = self.options
        self.real = RealPredictorIndex(self.ds, self.episode_ids, opts)
        if len(self.real.missing_tables) == len(self.episode_ids) and opts.sim_root is None:
            raise DatasetError(
                f"no episode of split {self.split!r} of {self.root} has a pedestrians table; "
                f"run `huron-data pedestrians {self.root}` first (or pass sim_root= for simulated samples only)"
            )
        warn_missing_pedestrians(self.root, self.real.missing_tables, len(self.episode_ids))
        self.sim = SimPredictorIndex(opts.sim_root, self.split, opts) if opts.sim_root is not None else None
        self.lengths = (len(self.real), len(self.sim) if self.sim is not None else 0)
        self.mix_ratio = opts.sim_ratio if self.sim is not None else 0.0

    def _build_policy(self, all_ids) -> None:
        opts = self.options
        if self.layout == "sacson":
            for eid in self.episode_ids:
                model = self.ds.camera_model(eid, opts.camera).get("model")
                if model != "equirectangular":
                    raise UsageError(
                        f"layout='sacson' needs an equirectangular (spherical) camera; camera {opts.camera!r} of "
                        f"episode {eid!r} is {model!r}: pass camera='spherical' or layout='default'"
                    )
        sizes = {}
        for eid in self.episode_ids:
            # a training-size copy is required; this also warms the reader's frame index so workers inherit it
            self.ds.image_location(eid, opts.camera, 0, "small")
            sizes[eid] = tuple(self.ds.camera_model(eid, opts.camera).get("small_size") or ())
        want = {layouts.SACSON_SIZE} if self.layout == "sacson" else {next(iter(sizes.values()))}
        wrong = {e: s for e, s in sizes.items() if s not in want}
        if wrong:
            eid, size = next(iter(wrong.items()))
            w, h = next(iter(want))
            raise UsageError(
                f"layout={self.layout!r} reads the training-size copies at {w}x{h}, but episode {eid!r} camera "
                f"{opts.camera!r} stores {'x'.join(map(str, size)) or 'none'} ({len(wrong)} episodes differ); "
                f"re-convert with --image-size {opts.camera}={w}x{h}"
            )
        self.policy = PolicyIndex(self.ds, self.episode_ids, all_ids, opts)
        self.notes.extend(self.policy.notes)
        self.lengths = (self.policy.n_same, self.policy.n_chained)
        self.mix_ratio = opts.chain_ratio if self.policy.n_chained else 0.0

    def _why_empty(self) -> str:
        o = self.options
        if self.task == "predictor":
            return (f"no instant has a non-stationary pedestrian within {o.ped_max_distance} m tracked over "
                    f"{o.n_past} past and {o.n_future} future steps at {o.rate} samples/s (tolerance {o.tolerance} s)")
        return f"no frame has {o.n_future} future poses at {o.rate} samples/s within the tolerance {o.tolerance} s"

    # ------------------------------------------------------------------ map-style access
    def __len__(self) -> int:
        return int(sum(self.lengths))

    def source_of(self, i: int) -> int:
        """0 for the first source (real / same-trajectory), 1 for the second (simulated / chained)."""
        return int(i >= self.lengths[0])

    def __getitem__(self, i):
        i = int(i)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"index {i} out of range for a TorchDataset of {len(self)} samples")
        sample = self._predictor_sample(i) if self.task == "predictor" else self._policy_sample(i)
        if self.transform is not None:
            sample = self.transform(sample)
        return sample

    def _predictor_sample(self, i: int) -> dict:
        n_real = self.lengths[0]
        s = self.real.get(i) if i < n_real else self.sim.get(i - n_real)
        traj = ("ped_past", "ped_future", "robot_past", "robot_future")
        if self.layout == "sacson":
            out = {k: torch.from_numpy(layouts.flatten_xz(s[k][::-1] if k.endswith("past") else s[k])) for k in traj}
        else:
            out = {k: torch.from_numpy(np.ascontiguousarray(s[k])) for k in traj}
        for k in ("source", "episode_idx", "scenario", "track_id", "frame_index", "t_ns"):
            out[k] = torch.tensor(s[k], dtype=torch.int64)
        return out

    def _read_images(self, episode: str, rows) -> list:
        """BGR arrays of the training-size copies (one pread and one decode each)."""
        cam = self.options.camera
        out = []
        for r in rows:
            img = cv2.imdecode(np.frombuffer(self.ds.image(episode, cam, int(r), size="small"), np.uint8), cv2.IMREAD_COLOR)
            if img is None:
                raise DatasetError(f"image {episode}/{cam}/{int(r)} (training-size copy) could not be decoded; "
                                   f"run `huron-data validate {self.root}`")
            out.append(img)
        return out

    def _policy_sample(self, i: int) -> dict:
        lab = self.policy.labels(i)
        ids = self.policy.episode_ids
        bgr = self._read_images(ids[lab["episode"]], lab["context_rows"])
        bgr += self._read_images(ids[lab["goal_episode"]], [lab["goal_row"]])
        out: dict = {}
        if self.layout == "sacson":
            out["image"] = torch.from_numpy(layouts.sacson_images(bgr, self.options.image_dtype))
            out["goal_pose"] = torch.from_numpy(layouts.pose_to_camera_4x4(lab["goal_pose"]))
            out["future_traj"] = torch.from_numpy(layouts.flatten_xz(lab["future_poses"][:, :2]))
            out["vw"] = torch.from_numpy(np.ascontiguousarray(lab["velocities"].reshape(-1)))
            out["ped_past"] = torch.from_numpy(layouts.flatten_xz(lab["ped_past"][::-1]))
            out["robot_past"] = torch.from_numpy(layouts.flatten_xz(lab["robot_past"][::-1]))
        else:
            imgs = layouts.default_images(bgr, self.options.image_dtype)
            out["context"] = torch.from_numpy(imgs[:-1])
            out["goal_image"] = torch.from_numpy(imgs[-1])
            out["goal_pose"] = torch.from_numpy(lab["goal_pose"])
            out["future_poses"] = torch.from_numpy(lab["future_poses"])
            out["velocities"] = torch.from_numpy(lab["velocities"])
            out["ped_past"] = torch.from_numpy(lab["ped_past"])
            out["robot_past"] = torch.from_numpy(lab["robot_past"])
        out["context_mask"] = torch.from_numpy(np.ascontiguousarray(lab["context_mask"]))
        out["ped_mask"] = torch.tensor(lab["ped_mask"])
        out["bumper"] = torch.tensor(lab["bumper"])
        out["bumper_future"] = torch.from_numpy(lab["bumper_future"])
        out["bumper_valid"] = torch.tensor(lab["bumper_valid"])
        out["goal_chained"] = torch.tensor(bool(lab["goal_chained"]))
        for k, src in (("episode_idx", "episode"), ("frame_index", "frame_index"), ("goal_episode_idx", "goal_episode"),
                       ("goal_frame_index", "goal_row"), ("goal_steps", "goal_steps"), ("track_id", "track_id"),
                       ("match_id", "match_id"), ("t_ns", "t_ns")):
            out[k] = torch.tensor(lab[src], dtype=torch.int64)
        return out

    # ------------------------------------------------------------------ batching
    def batch_sampler(self, batch_size: int = 80, seed: int | None = None, num_batches: int | None = None,
                      num_replicas: int = 1, rank: int = 0) -> MixedBatchSampler:
        """A :class:`MixedBatchSampler` that puts ``sim_ratio`` / ``chain_ratio`` of every batch in the second source."""
        return MixedBatchSampler(self.lengths[0], self.lengths[1], batch_size, ratio=self.mix_ratio,
                                 seed=self.options.seed if seed is None else seed, num_batches=num_batches,
                                 num_replicas=num_replicas, rank=rank)

    def collate(self, samples: list[dict]) -> dict:
        """``default_collate``, and with ``image_dtype="uint8"`` the images scaled to float32 once per batch.

        ``DataLoader(tds, batch_sampler=..., collate_fn=tds.collate)`` then yields the same float
        tensors as ``image_dtype="float32"`` while each sample carries a quarter of the bytes; in a
        worker the float batch is written straight into shared memory, as ``default_collate`` does.
        """
        keys = [k for k in IMAGE_KEYS if samples and k in samples[0]] if self.options.image_dtype == "uint8" else []
        images = {k: [s[k] for s in samples] for k in keys}
        batch = default_collate([{k: v for k, v in s.items() if k not in images} for s in samples])
        for k, items in images.items():
            batch[k] = _scaled_stack(items, *layouts.IMAGE_SCALING[self.layout])
        return batch

    # ------------------------------------------------------------------ description
    def __repr__(self) -> str:
        o = self.options
        head = f"TorchDataset {self.task} ({self.layout} layout)"
        lines = [f"Number of samples: {len(self)}"]
        if self.task == "predictor":
            lines.append(f"  real (pedestrians tables): {self.lengths[0]}")
            if o.sim_root is not None:
                lines.append(f"  social force ({o.sim_root}): {self.lengths[1]}; {o.sim_ratio:.0%} of each batch")
        else:
            lines.append(f"  same-trajectory goals (k in {list(o.goal_range)} steps): {self.lengths[0]}")
            lines.append(f"  chained goals (N_m={o.chain_nm}): {self.lengths[1]}; {self.mix_ratio:.0%} of each batch")
        lines += [
            f"Root location: {self.root}",
            f"Split: {self.split} ({len(self.episode_ids)} episodes, fractions {o.split_fractions}, seed {o.seed})",
            f"Sampling: {o.rate} samples/s, tolerance {o.tolerance} s, camera {o.camera!r}",
        ]
        if self.task == "predictor":
            lines.append(f"Windows: {o.n_past} past + now, {o.n_future} future steps; nearest non-stationary pedestrian "
                         f"(>= {o.min_displacement} m or > {o.min_speed} m/s) within {o.ped_max_distance} m")
        else:
            lines.append(f"Context: now + {o.context} past images; {o.n_future} future poses")
        if self.transform is not None:
            lines.append(f"Transform: {self.transform!r}")
        lines += [f"Note: {n}" for n in self.notes]
        return "\n".join([head] + ["    " + line for line in lines])
