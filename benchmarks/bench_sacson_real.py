"""The sacson layout on the one real HuRoN frame against the authors' released preprocessing (docs/TORCH.md).

    python benchmarks/bench_sacson_real.py [--out DIR]

The authors' sample frame (tests/data/theta/sample_cur.png, the RICOH THETA S raw dual-fisheye image) is
upsampled to the recorded 1280x640, written as the spherical stream of a real ROS 1 bag (JPEG quality 95),
converted with ``--image-size spherical=256x128`` and read by ``TorchDataset(task="policy", layout="sacson")``.
Printed: the mean absolute difference (MAD, on the [-1, 1] scale) of the current frame's 6 channels from the
released preprocessing of the recorded frame, with where it comes from (the same computation as
tests/torchdata/test_sacson_real.py: tests/torchdata/sacson_real.py), and the same frame converted as an
equirectangular camera (the split huron-data applied to every spherical camera before issue 19).
"""

from __future__ import annotations

import sys as _sys
from pathlib import Path as _Path

_sys.path.insert(0, str(_Path(__file__).resolve().parent.parent))  # measure this checkout (and its tests/ helpers)

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from tests.torchdata.sacson_real import convert_real_frame, measure, policy_dataset, real_frame, released, released_mask

TARGET = 0.03  # issue 19: sacson tensors on the real frame vs the released preprocessing


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="keep the bag and the datasets here (default: a temporary directory)")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out) if args.out else Path(tmp)
        t0 = time.perf_counter()
        root = convert_real_frame(out)
        tds = policy_dataset(root)
        f = measure(tds)
        equi = policy_dataset(convert_real_frame(out, camera_model="equirectangular"))
        ref = released(real_frame(), released_mask())
        mad_equi = float(np.abs(equi[0]["image"].numpy()[:6] - ref).mean())
        seconds = time.perf_counter() - t0
    print(f"real HuRoN frame (NHirose/SACSoN sample), 1280x640 -> bag (JPEG 95) -> convert 256x128 ({seconds:.1f} s)")
    print(f"camera model: dual_fisheye, {tds.camera_prepared[0]!r}, IoU with the released mask {f['mask_iou']:.4f}")
    print("MAD of the sacson tensors (current frame, 6 x 128 x 128) on the [-1, 1] scale:")
    rows = [
        ("vs the released preprocessing (INTER_AREA, released mask)", f["mad"]),
        ("  front half (front lens) / back half (back lens)", None),
        ("vs the released call as it runs (cv2.resize's 3rd argument is dst: bilinear)", f["mad_as_called"]),
        ("halves swapped (a wrong split)", f["mad_halves_swapped"]),
        ("the equirectangular split of the same frame (before issue 19)", mad_equi),
    ]
    for name, value in rows:
        if value is None:
            print(f"  {name:80s} {f['mad_front']:.4f} / {f['mad_back']:.4f}")
        else:
            print(f"  {name:80s} {value:.4f}")
    print("where it comes from (MAD between successive stages; the parts overlap, they do not add up):")
    for name, key in (
        ("mask boundary: released mask -> the camera model's mask", "part_mask"),
        ("the recording's JPEG (quality 95)", "part_bag_jpeg"),
        ("the converter's 256x128 copy, all of it", "part_copy"),
        ("  its resize (JPEG decoded at 1/4 size, then INTER_AREA) vs one INTER_AREA", "part_copy_resize"),
        ("  its JPEG (copy_jpeg_quality)", "part_copy_jpeg"),
        ("INTER_AREA -> the released call's bilinear resize (no JPEG)", "part_resize_as_called"),
    ):
        print(f"  {name:80s} {f[key]:.4f}")
    ok = f["mad"] <= TARGET
    print(f"target MAD <= {TARGET}: {'met' if ok else 'NOT met'} ({f['mad']:.4f})")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
