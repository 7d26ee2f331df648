"""A small synthetic world for the viewer tests: 2 episodes x 30 s, converted, with pedestrians (LiDAR + HOG camera
boxes), chains and the graph; and a copy taken right after conversion (no processor outputs) for the bad-input tests.

Rerun's usage analytics are turned off before any test runs; the web-viewer test's browser resolves no host but
127.0.0.1, so nothing leaves the machine.
"""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest


def rerun_cli() -> str:
    import rerun_cli

    return str(Path(rerun_cli.__file__).parent / "rerun")


@pytest.fixture(scope="session", autouse=True)
def rerun_analytics_off() -> None:
    if importlib.util.find_spec("rerun_cli") is None:
        return  # no Rerun here: its tests skip themselves
    done = subprocess.run([rerun_cli(), "analytics", "disable"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    config = subprocess.run([rerun_cli(), "analytics", "config"], capture_output=True, text=True, timeout=60)
    assert '"analytics_enabled": false' in config.stdout, config.stdout


@pytest.fixture(scope="session")
def converted_world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The synthetic recordings, converted (the huron profile: its spherical camera model, dual fisheye unless the
    profile changes); nothing processed yet. Tests read the camera model from the dataset."""
    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.sim.synth import synthesize

    base = tmp_path_factory.mktemp("viewer_world")
    bags = synthesize(base / "recordings", episodes=2, minutes=0.5, seed=0, fmt="ros1", workers=1, progress=False)
    root = base / "converted"
    sizes = {"spherical": (256, 128), "fisheye": (160, 120)}
    report = run_convert(root, ConvertOptions(inputs=bags, image_sizes=sizes, workers=1), progress=False)
    assert report.ok, report.results
    return {"converted": root, "recordings": base / "recordings", "base": base}


@pytest.fixture(scope="session")
def viewer_world(converted_world: dict[str, Path]) -> dict[str, Path]:
    from huron_data.processors.chain.options import ChainOptions
    from huron_data.processors.chain.pipeline import run_chain
    from huron_data.processors.graph import GraphOptions, run_graph
    from huron_data.processors.pedestrians.options import PedestriansOptions
    from huron_data.processors.pedestrians.pipeline import run_pedestrians

    base = converted_world["base"]
    root = base / "dataset"
    shutil.copytree(converted_world["converted"], root)
    bare = base / "bare_dataset"
    shutil.copytree(converted_world["converted"], bare)
    peds = run_pedestrians(
        root,
        PedestriansOptions(detector="fused", camera_detector="hog", frame_step=6, camera_gate_m=0.0),
        progress=False,
    )
    peds.raise_for_failures()
    run_chain(root, ChainOptions(materialize=2), progress=False).raise_for_failures()
    run_graph(root, GraphOptions(), progress=False).raise_for_failures()
    return {"dataset": root, "bare": bare, "recordings": converted_world["recordings"]}


# people placed around the camera for the panorama tests: (track id, bearing CCW from the camera's +x, degrees)
PLACED = ((1, 0.0), (2, 180.0), (3, 80.0), (4, -135.0))


def placed_box(model, bearing_deg: float) -> tuple[float, float, float, float]:
    """A person-sized box (30 deg tall, 12 deg wide) around a point 5 deg below the horizon at ``bearing_deg``, in
    pixels of ``model``'s image: the bounding box of the outline's pixels through the model (a dual fisheye: the
    lens that sees its centre; an equirectangular camera: columns unwrapped, so a box behind it runs past the seam
    as the detectors store it)."""
    import numpy as np

    az = np.radians(bearing_deg + np.linspace(-6.0, 6.0, 9))
    el = np.radians(-5.0 + np.linspace(-15.0, 15.0, 9))
    a, e = np.meshgrid(az, el)
    rays = np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)], axis=-1)
    if model.name == "dual_fisheye":
        b, c = np.radians(bearing_deg), np.radians(-5.0)
        centre = np.array([np.cos(c) * np.cos(b), np.cos(c) * np.sin(b), np.sin(c)])
        lens = int(model.project_with_lens(centre)[3])
        u, v, _ = model.project_lens(rays, lens)
    else:
        _, v, _ = model.project(rays)
        u = model.width / 2.0 - a * model.width / (2 * np.pi)
    return float(u.min()), float(v.min()), float(u.max()), float(v.max())


@pytest.fixture(scope="session")
def placed_world(converted_world: dict[str, Path]):
    """``placed_world(model)``: the first recording converted with its spherical camera declared as ``model``
    (``dual_fisheye``: the huron profile's THETA S lenses; ``equirectangular``), and a hand-made ``detections``
    table: on every spherical frame the boxes of :data:`PLACED` in the stored image's pixels, placed through the
    dataset's own camera model, one track each. For the panorama tests: where a detector finds people is the
    pedestrians stage's business; these boxes are where the geometry says."""
    import numpy as np
    import pyarrow as pa

    from huron_data.convert import ConvertOptions, run_convert
    from huron_data.format.reader import Dataset

    made: dict[str, dict[str, object]] = {}

    def make(model_name: str) -> dict[str, object]:
        if model_name in made:
            return made[model_name]
        root = converted_world["base"] / f"placed_{model_name}"
        bag = sorted(p for p in converted_world["recordings"].rglob("*.bag"))[0]
        options = ConvertOptions(
            inputs=(bag,), image_sizes={"spherical": (256, 128)}, camera_models={"spherical": model_name}, workers=1
        )
        report = run_convert(root, options, progress=False)
        assert report.ok, report.results
        ds = Dataset(root)
        ep = ds.episode_ids[0]
        cam = ds.episode_meta(ep).cameras["spherical"]
        assert cam.model == model_name
        model = cam.geometry()
        frames = ds.frames(ep, "spherical")
        boxes = {tid: placed_box(model, b) for tid, b in PLACED}
        t_ns = np.repeat(frames["t_ns"].to_numpy(), len(PLACED))
        fidx = np.repeat(frames["frame_index"].to_numpy(), len(PLACED))
        tids = np.tile([tid for tid, _ in PLACED], frames.num_rows)
        box = np.asarray([boxes[int(t)] for t in tids], dtype=np.float32).reshape(-1, 4)
        n = len(t_ns)
        nulls = pa.nulls(n, pa.float64())
        table = pa.table(
            {
                "t_ns": pa.array(t_ns, pa.int64()),
                "sensor": pa.array(["spherical"] * n, pa.string()),
                "frame_index": pa.array(fidx, pa.int32()),
                "scan_index": pa.nulls(n, pa.int32()),
                "detector": pa.array(["placed"] * n, pa.string()),
                "kind": pa.array(["person"] * n, pa.string()),
                **{f"box_{k}": pa.array(box[:, i], pa.float32()) for i, k in enumerate(("u0", "v0", "u1", "v1"))},
                "score": pa.array(np.ones(n, np.float32)),
                "bearing": pa.array(np.radians([dict(PLACED)[int(t)] for t in tids]), pa.float64()),
                "range": nulls,
                "range_source": pa.array(["none"] * n, pa.string()),
                "x_base": nulls,
                "y_base": nulls,
                "x": nulls,
                "y": nulls,
                "track_id": pa.array(tids, pa.int32()),
            }
        )
        ds.write_table("detections", table, ep)
        made[model_name] = {"dataset": root, "episode": ep, "boxes": boxes}
        return made[model_name]

    return make
