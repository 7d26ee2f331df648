"""Make the int8 SSDLite activation-range table (:mod:`.int8_ranges`) from the repository's photographs.

    python -m huron_data.processors.pedestrians.calibrate_int8 [--data tests/data] [--out FILE]

Run it in the huron-data checkout (the photographs are test data, not part of the wheel; ``--out``
defaults to the table shipped in this package directory). The float model runs with every activation
(:attr:`.onnxgraph.SsdOnnxGraph.activations`) exposed as a graph output, on the network inputs the
stage's own detector cuts (:class:`~.detectors.SsdLiteDetector`, centred tiling, perspective views)
from the calibration images, and each activation's smallest and largest value over them is written
(MinMax calibration, the choice of benchmarks/bench_ssdlite_quant.py, which measures the result).
Rerunning it writes the same file, byte for byte (one thread; the tiles and the model are fixed).

The calibration images, the split of that study (its other images are held out to measure the int8
model), chosen so the tiles span what the stage feeds the network:

* ``images/vtest_0000.jpg``: as it is (one resized tile), in a 960x480 panorama made of it (the
  photograph twice at 0.625 scale: people 50-95 px tall, as at 1-10 m on the panorama camera; three
  tiles) and each labelled person alone in the tile the LiDAR gate would choose;
* every photograph in ``tags/`` (scenes without people, so the background's ranges are covered), as it
  is and in such a panorama;
* the THETA S frames ``theta/sample_goal.png`` and ``sample_past4.png`` to ``sample_past6.png`` of the
  authors' released sample (upsampled to 1280x640): the 12 horizon views and the view gated on the
  released pedestrian position (the goal image: the position in the current frame).
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from huron_data.cameras.models import CameraModel
from huron_data.errors import HuronError, UsageError
from huron_data.processors.pedestrians.detectors import (
    Detector,
    SsdLiteDetector,
    ssdlite_graph_path,
    ssdlite_graph_sha256,
    ssdlite_onnx_graph,
)
from huron_data.processors.pedestrians.int8_ranges import CALIBRATE_COMMAND, RANGES_FILE, Int8Ranges
from huron_data.processors.pedestrians.onnxgraph import SsdOnnxGraph

CALIBRATION_PHOTOS = ("vtest_0000.jpg",)
CALIBRATION_FRAMES = ("sample_goal.png", "sample_past4.png", "sample_past5.png", "sample_past6.png")
THETA_SIZE = (1280, 640)  # the released 256x128 frames upsampled to the recorded THETA S size
PANORAMA_SIZE = (960, 480)
DEFAULT_DATA = Path("tests") / "data"

Xyxy = tuple[float, float, float, float]


def read_rgb(path: Path) -> np.ndarray:
    """An image file as a contiguous RGB uint8 array; a missing or unreadable file is a :class:`UsageError`."""
    import cv2

    bgr = cv2.imread(str(path))
    if bgr is None:
        raise UsageError(f"{path}: no such image (or not one OpenCV reads)")
    return np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))


def panorama_of(img: np.ndarray, scale: float = 0.625, top: int = 60) -> tuple[np.ndarray, Callable[..., list[Xyxy]]]:
    """The photograph twice side by side in a grey 960x480 panorama, and the map of a box into it (one box per
    copy that fits)."""
    import cv2

    small = cv2.resize(img, (round(img.shape[1] * scale), round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    width, height = PANORAMA_SIZE
    pano = np.full((height, width, 3), 128, np.uint8)
    h, w = small.shape[:2]
    pano[top : top + h, :w] = small
    pano[top : top + h, w:] = small[:, : width - w]

    def to_pano(b: Xyxy) -> list[Xyxy]:
        return [
            (b[0] * scale + du, b[1] * scale + top, b[2] * scale + du, b[3] * scale + top)
            for du in (0, w)
            if b[2] * scale + du <= width
        ]

    return pano, to_pano


def gate_interval(box: Xyxy) -> tuple[float, float]:
    """Where the LiDAR gate would send the detector for a person boxed ``box``: its centre +- its width + 8 px."""
    c, half = 0.5 * (box[0] + box[2]), 0.8 * (box[2] - box[0]) + 8
    return c - half, c + half


def theta_camera() -> tuple[CameraModel, float]:
    """The THETA S of the huron profile at :data:`THETA_SIZE`, and its height above the floor (m)."""
    from huron_data.readers.profile import load_profile

    spec = load_profile("huron").cameras["spherical"]
    return spec.geometry(*THETA_SIZE), float(spec.mount_height_m or 0.0)


def theta_frames(theta_dir: Path) -> dict[str, tuple[np.ndarray, tuple[float, float] | None]]:
    """The released sample's frames (current, past 1-6, goal) at :data:`THETA_SIZE`, each with the pedestrian's
    released position in the camera frame (x forward, y left; None for the goal image)."""
    import cv2

    sample = json.loads((theta_dir / "sample.json").read_text())
    px, pz = sample["ped_traj"][:8], sample["ped_traj"][8:]
    out: dict[str, tuple[np.ndarray, tuple[float, float] | None]] = {}
    for k, name in enumerate([*sample["frames"], sample["goal"]]):
        big = cv2.resize(read_rgb(theta_dir / name), THETA_SIZE, interpolation=cv2.INTER_CUBIC)
        out[name] = (np.ascontiguousarray(big), (pz[k], -px[k]) if k < len(sample["frames"]) else None)
    return out


def run_calibration_images(detector: Detector, data: Path) -> None:
    """Every detector call whose network inputs are the calibration tiles (the images of the module docstring)."""
    from huron_data.processors.pedestrians.views import detect_in_views, gated_views, min_view_fov_deg, sphere_views

    labels = json.loads((data / "images" / "people.json").read_text())
    for name in CALIBRATION_PHOTOS:
        img = read_rgb(data / "images" / name)
        pano, to_pano = panorama_of(img)
        detector.detect(img)
        detector.detect(pano)
        for person in labels[name]:
            for box in to_pano(person):
                detector.detect(pano, regions=[gate_interval(box)])
    for path in sorted(p for p in (data / "tags").iterdir() if p.suffix in (".jpg", ".png")):
        img = read_rgb(path)
        detector.detect(img)
        detector.detect(panorama_of(img, scale=min(0.625, 360 / img.shape[0]))[0])
    model, height_m = theta_camera()
    frames = theta_frames(data / "theta")
    current = next(pos for _, pos in frames.values() if pos is not None)
    for name in CALIBRATION_FRAMES:
        big, pos = frames[name]
        gated = gated_views(np.array([pos or current]), height_m, min_fov_deg=min_view_fov_deg(model))
        for plan in (sphere_views(), gated):
            detect_in_views(detector, big, model, plan)


class _RangeRecorder:
    """An :class:`~.detectors.SsdNet` running the float model with every activation exposed: it gives the
    detector the predictor outputs and widens each activation's (min, max) by what this blob made of it."""

    def __init__(self, graph: SsdOnnxGraph, threads: int):
        import onnxruntime as ort

        self.activations = graph.activations
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        self.session = ort.InferenceSession(
            graph.float_model(expose=self.activations), so, providers=["CPUExecutionProvider"]
        )
        self.outputs = list(graph.outputs)
        self.version = f"onnxruntime {ort.__version__}"
        self.ranges: dict[str, tuple[float, float]] = {}
        self.blobs = 0

    def forward(self, blob: np.ndarray) -> list[np.ndarray]:
        values = self.session.run([*self.outputs, *self.activations], {"input": blob})
        for name, value in zip(self.activations, values[len(self.outputs) :]):
            lo, hi = self.ranges.get(name, (math.inf, -math.inf))
            self.ranges[name] = (min(lo, float(value.min())), max(hi, float(value.max())))
        self.blobs += 1
        return values[: len(self.outputs)]


def calibrate(data: Path, threads: int = 1) -> Int8Ranges:
    """The activation ranges of the installed SSDLite graph over the calibration tiles cut from ``data``."""
    needed = (data / "images" / "people.json", data / "tags", data / "theta" / "sample.json")
    missing = [p for p in needed if not p.exists()]
    if missing:
        raise UsageError(
            f"{missing[0]}: calibration images expected there (run in the huron-data checkout, or give --data)"
        )
    pb = ssdlite_graph_path()
    detector = SsdLiteDetector(threads=threads, runtime="onnxruntime", tiling="centred")
    recorder = _RangeRecorder(ssdlite_onnx_graph(pb), threads)
    detector.net = recorder
    run_calibration_images(detector, data)
    calibration = {
        "command": CALIBRATE_COMMAND,
        "method": "min/max over every calibration tile",
        "images": {
            "photographs": [f"images/{n}" for n in CALIBRATION_PHOTOS],
            "tags": "every .jpg and .png in tags/",
            "theta": [f"theta/{n}" for n in CALIBRATION_FRAMES],
        },
        "tiles": recorder.blobs,
        "onnxruntime": recorder.version.split()[-1],
    }
    return Int8Ranges(ssdlite_graph_sha256(pb), recorder.ranges, calibration)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(prog=CALIBRATE_COMMAND, description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the test data folder (default: %(default)s)")
    shipped = Path(__file__).with_name(RANGES_FILE)
    ap.add_argument("--out", type=Path, default=shipped, help="the table to write (default: the shipped one)")
    a = ap.parse_args(argv)
    try:
        table = calibrate(a.data)
        table.write(a.out)
    except HuronError as err:
        raise SystemExit(f"{CALIBRATE_COMMAND}: error: {err}") from err
    print(f"{a.out}: {len(table.ranges)} activation ranges over {table.calibration['tiles']} calibration tiles")


if __name__ == "__main__":
    main()
