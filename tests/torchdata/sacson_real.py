"""The real HuRoN frame through huron-data's sacson layout, against the authors' released preprocessing.

Shared by ``tests/torchdata/test_sacson_real.py`` and ``benchmarks/bench_sacson_real.py`` (which prints the
figures of docs/TORCH.md). The frame is the authors' sample (``tests/data/theta/sample_cur.png``: the RICOH
THETA S raw dual-fisheye image as the released code preprocessed it, 256x128, pixels outside the released mask
0), upsampled to the recorded 1280x640 (INTER_CUBIC), written as the spherical stream of a real ROS 1 bag
(JPEG quality 95), converted with ``--image-size spherical=256x128`` and read by
``TorchDataset(task="policy", layout="sacson")``.

The released preprocessing (NHirose/SACSoN ``sacson.py``, ``preprocess_image`` and ``callback_360``):
``cv2.resize(cv_img, (256, 128), cv2.INTER_AREA)`` of the BGR frame, ``(x - 127.5) / 127.5``,
``mask * (x + 1) - 1`` with ``utils/mask_360view.csv``, front = columns [0, 128), back = [128, 256), each
BGR -> RGB (``.flip(1)``), stacked front then back. Its third positional argument is OpenCV's ``dst``, not
``interpolation``: the call resizes bilinearly (INTER_LINEAR, OpenCV's default). :func:`released` does either:
``resize="area"`` what the line means (and SPEC says), ``resize="as_called"`` what it does.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

THETA = Path(__file__).resolve().parent.parent / "data" / "theta"
SIZE = (1280, 640)  # the THETA S stream as recorded (W, H)
BAG_JPEG_QUALITY = 95  # what tests/bagfactory.py writes


def released_mask() -> np.ndarray:
    """The released ``utils/mask_360view.csv``: bool [128, 256], True = the scene."""
    return np.loadtxt(THETA / "mask_360view.csv", delimiter=",") > 0.5


def real_frame() -> np.ndarray:
    """The sample's current frame at the recorded size: BGR uint8 [640, 1280, 3]."""
    bgr = cv2.imread(str(THETA / "sample_cur.png"), cv2.IMREAD_COLOR)
    if bgr is None:
        raise FileNotFoundError(THETA / "sample_cur.png")
    return cv2.resize(bgr, SIZE, interpolation=cv2.INTER_CUBIC)


def released(frame_bgr: np.ndarray, mask: np.ndarray, resize: str = "area") -> np.ndarray:
    """The released preprocessing of one BGR frame: float32 [6, 128, 128], front RGB then back RGB.

    ``resize="area"``: INTER_AREA (the released line's intent, SPEC); ``"as_called"``: the released call as it
    runs (``cv2.resize(img, (256, 128), cv2.INTER_AREA)`` passes INTER_AREA as ``dst``: bilinear)."""
    if resize == "area":
        small = cv2.resize(frame_bgr, (256, 128), interpolation=cv2.INTER_AREA)
    elif resize == "as_called":
        small = cv2.resize(frame_bgr, (256, 128))
    else:
        raise ValueError(f"resize must be 'area' or 'as_called', got {resize!r}")
    return released_small(small, mask)


def released_small(small: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """The released preprocessing after its resize, of a 256x128 BGR image."""
    x = np.array([small.transpose(2, 0, 1)], dtype=np.float32)
    x = (x - 127.5) / 127.5
    x = mask.reshape(1, 1, 128, 256).astype(np.float32) * (x + 1.0) - 1.0
    front, back = x[:, :, :, :128], x[:, :, :, 128:]
    return np.concatenate([front[:, ::-1], back[:, ::-1]], axis=1)[0]


def convert_real_frame(out: Path, camera_model: str | None = None, name: str = "real") -> Path:
    """A bag whose spherical stream shows the real frame (6 s at 3 frames/s), converted to ``out/ds_<model>``."""
    import huron_data
    from tests.bagfactory import BagSpec, write_ros1_bag

    out.mkdir(parents=True, exist_ok=True)
    bag = out / f"{name}.bag"
    if not bag.exists():
        write_ros1_bag(bag, BagSpec(spherical_images=(real_frame(),), duration_s=6.0))
    root = out / f"ds_{camera_model or 'profile'}"
    models = {"spherical": camera_model} if camera_model else {}
    options = huron_data.ConvertOptions(inputs=(bag,), image_sizes={"spherical": (256, 128)}, camera_models=models)
    report = huron_data.run_convert(root, options, progress=False)
    if not report.ok:
        raise RuntimeError(f"conversion of the real frame failed: {[o.reason for o in report.failed]}")
    return root


def policy_dataset(root: Path, **options: Any):
    """``TorchDataset(root, task="policy", layout="sacson", split="all")``, its no-chained-pairs warning swallowed
    (a single recording has no AR tag seen on two trajectories)."""
    import huron_data

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no chained pairs.*")
        return huron_data.TorchDataset(root, task="policy", split="all", layout="sacson", **options)


def _mad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)).mean())


def measure(tds) -> dict[str, float]:
    """The current frame's 6 channels of sample 0 against the released preprocessing of the recorded frame, and
    where the difference comes from (each part the MAD between two successive stages, all on the [-1, 1] scale).

    - ``mad`` (``mad_front``, ``mad_back``): vs the released preprocessing with INTER_AREA and the released mask;
    - ``mad_as_called``: vs the released call as it runs (bilinear resize);
    - ``mad_halves_swapped``: our back half against the released front and vice versa (a wrong split);
    - ``part_mask``: the released mask -> the camera model's mask (the mask boundary), no JPEG;
    - ``part_bag_jpeg``: the recording's JPEG (quality 95) before the released preprocessing;
    - ``part_copy``: the converter's training-size copy (reduced JPEG decode, INTER_AREA, JPEG quality of the
      conversion) against the released resize of the decoded recording, with the model's mask; of it
      ``part_copy_resize`` (the copy's resize: JPEG decoded at 1/4 size, then INTER_AREA, against one INTER_AREA)
      and ``part_copy_jpeg`` (the copy's JPEG encoding);
    - ``part_resize_as_called``: INTER_AREA -> the bilinear resize of the released call, no JPEG.
    """
    from huron_data.torchdata.layouts import SacsonSplit

    split = tds.camera_prepared[0]
    assert isinstance(split, SacsonSplit)
    ours = tds[0]["image"].numpy()[:6]
    frame, rmask, omask = real_frame(), released_mask(), split.mask
    ok, jpg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, BAG_JPEG_QUALITY])
    decoded = cv2.imdecode(jpg, cv2.IMREAD_COLOR)
    # the training-size copy before its JPEG encoding, made as huron_data.convert.images.small_copy makes it
    unencoded = cv2.resize(cv2.imdecode(jpg, cv2.IMREAD_REDUCED_COLOR_4), (256, 128), interpolation=cv2.INTER_AREA)
    ref = released(frame, rmask)
    return {
        "mad": _mad(ours, ref),
        "mad_front": _mad(ours[:3], ref[:3]),
        "mad_back": _mad(ours[3:], ref[3:]),
        "mad_as_called": _mad(ours, released(frame, rmask, "as_called")),
        "mad_halves_swapped": _mad(np.concatenate([ours[3:], ours[:3]]), ref),
        "part_mask": _mad(released(frame, omask), ref),
        "part_bag_jpeg": _mad(released(decoded, omask), released(frame, omask)),
        "part_copy": _mad(ours, released(decoded, omask)),
        "part_copy_resize": _mad(released_small(unencoded, omask), released(decoded, omask)),
        "part_copy_jpeg": _mad(ours, released_small(unencoded, omask)),
        "part_resize_as_called": _mad(released(frame, omask, "as_called"), released(frame, omask)),
        "mask_iou": float((omask & rmask).sum() / (omask | rmask).sum()),
    }
