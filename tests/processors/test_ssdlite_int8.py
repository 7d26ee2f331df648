"""The int8 SSDLite model the project writes itself: it loads and fuses in ONNX Runtime, finds the float model's
boxes on the real images, and the stage records and keys on the precision."""

from __future__ import annotations

import collections
import json
import math
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

import huron_data.processors.pedestrians as pedestrians_package
from cli.main import main
from huron_data.convert import ConvertOptions, run_convert
from huron_data.errors import ProcessingError, UsageError
from huron_data.format.meta import PedestriansSummary
from huron_data.format.reader import Dataset
from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians
from huron_data.processors.pedestrians.calibrate_int8 import (
    CALIBRATION_FRAMES,
    CALIBRATION_PHOTOS,
    gate_interval,
    panorama_of,
    read_rgb,
    theta_camera,
    theta_frames,
)
from huron_data.processors.pedestrians.detectors import (
    SSDLITE_PRECISIONS,
    SsdLiteDetector,
    ssdlite_graph_path,
    ssdlite_graph_sha256,
    ssdlite_onnx_graph,
    ssdlite_onnx_model,
)
from huron_data.processors.pedestrians.int8_ranges import RANGES_FILE, Int8Ranges, ranges_path
from huron_data.processors.pedestrians.tfgraph import iter_fields
from huron_data.processors.pedestrians.views import gated_views, min_view_fov_deg, render_views, sphere_views
from huron_data.stage import OptionError
from tests.bagfactory import BagSpec, write_ros1_bag

DATA = Path(__file__).resolve().parents[1] / "data"
MATCH_IOU = 0.5


def _op_types(model: bytes) -> collections.Counter[str]:
    """Node op types of an ONNX model, read with the project's own protobuf reader (ModelProto.graph = 7,
    GraphProto.node = 1, NodeProto.op_type = 4)."""
    graph = next(value for num, _, value in iter_fields(model) if num == 7)
    ops: collections.Counter[str] = collections.Counter()
    for num, _, node in iter_fields(graph):
        if num == 1:
            ops[next(v.decode() for k, _, v in iter_fields(node) if k == 4)] += 1
    return ops


def _iou(a, b) -> float:
    iw = max(0.0, min(a.u1, b.u1) - max(a.u0, b.u0))
    ih = max(0.0, min(a.v1, b.v1) - max(a.v0, b.v0))
    inter = iw * ih
    return inter / (a.area + b.area - inter) if a.area + b.area - inter > 0 else 0.0


@pytest.fixture(scope="module")
def detectors() -> dict[str, SsdLiteDetector]:
    return {p: SsdLiteDetector(threads=1, tiling="centred", precision=p) for p in SSDLITE_PRECISIONS}


def test_the_int8_model_is_written_deterministically_and_fused_by_onnx_runtime(tmp_path):
    import onnxruntime as ort

    pb = ssdlite_graph_path()
    model, outputs = ssdlite_onnx_model(pb, "int8")
    assert ssdlite_onnx_model(pb, "int8")[0] == model  # weight scales from the weights, ranges from the table
    graph = ssdlite_onnx_graph(pb)
    ops = _op_types(model)
    # QDQ around every Conv but the first (which reads the float image) and around every Add
    assert ops["QuantizeLinear"] == len(graph.activations) == 98
    assert ops["Conv"] == 88 and ops["Add"] == 10 and ops["Clip"] == 1
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.optimized_model_filepath = str(tmp_path / "optimised.onnx")
    session = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
    fused = _op_types((tmp_path / "optimised.onnx").read_bytes())
    assert fused["QLinearConv"] == 87 and fused["QLinearAdd"] == 10 and fused["Conv"] == 1  # integer kernels
    photo = read_rgb(DATA / "images" / "vtest_0150.jpg")  # held out of the calibration
    blob = cv2.dnn.blobFromImage(photo, 1.0 / 127.5, (300, 300), (127.5, 127.5, 127.5))
    float_session = ort.InferenceSession(graph.float_model(), providers=["CPUExecutionProvider"])
    for a, b in zip(session.run(outputs, {"input": blob}), float_session.run(outputs, {"input": blob})):
        assert a.shape == b.shape and np.all(np.isfinite(a))


def _calls_on_the_real_images() -> list[tuple[str, np.ndarray, list | None]]:
    """(image name, detector input, regions) of the study's detector calls: every labelled photograph as it is, in
    a panorama made of it, and that panorama gated on each person alone; every view of the real THETA frames with a
    released pedestrian position (the 12 horizon views and the gated view)."""
    labels = json.loads((DATA / "images" / "people.json").read_text())
    calls: list[tuple[str, np.ndarray, list | None]] = []
    for name, people in ((k, v) for k, v in labels.items() if k.endswith(".jpg")):
        img = read_rgb(DATA / "images" / name)
        pano, to_pano = panorama_of(img)
        calls += [(name, img, None), (name, pano, None)]
        calls += [(name, pano, [gate_interval(box)]) for p in people for box in to_pano(p)]
    model, height_m = theta_camera()
    for name, (big, pos) in theta_frames(DATA / "theta").items():
        if pos is not None:
            gated = gated_views(np.array([pos]), height_m, min_fov_deg=min_view_fov_deg(model))
            views = [*sphere_views().views, *gated.views]
            calls += [(name, view, None) for view in render_views(big, model, views)]
    return calls


def test_int8_finds_the_float_boxes_on_the_real_images(detectors):
    found = {"all": [0, 0], "held out": [0, 0]}  # float boxes found again by int8 in the same call, of
    for name, image, regions in _calls_on_the_real_images():
        int8 = detectors["int8"].detect(image, regions=regions)
        for b in detectors["float"].detect(image, regions=regions):
            hit = max((_iou(b, c) for c in int8), default=0.0) >= MATCH_IOU
            for key in ("all",) if name in (*CALIBRATION_PHOTOS, *CALIBRATION_FRAMES) else ("all", "held out"):
                found[key][0] += hit
                found[key][1] += 1
    assert found["all"][1] >= 100 and found["held out"][1] >= 50, found
    assert found["all"][0] >= 0.95 * found["all"][1], found
    assert found["held out"][0] >= 0.95 * found["held out"][1], found


def test_the_table_ships_inside_the_package_and_fits_the_installed_weights():
    path = ranges_path()
    assert path.name == RANGES_FILE and path.is_file()
    assert path.resolve().parent == Path(pedestrians_package.__file__).resolve().parent  # package data, in the wheel
    table = Int8Ranges.read(path)
    assert table.graph_sha256 == ssdlite_graph_sha256(ssdlite_graph_path())
    assert list(table.ranges) == ssdlite_onnx_graph(ssdlite_graph_path()).activations
    assert table.calibration["tiles"] == 89
    assert table.calibration["images"]["photographs"] == [f"images/{n}" for n in CALIBRATION_PHOTOS]
    assert table.calibration["images"]["theta"] == [f"theta/{n}" for n in CALIBRATION_FRAMES]


def test_a_table_for_other_weights_or_a_broken_one_is_refused(real_frame_ds, tmp_path, monkeypatch):
    shipped = Int8Ranges.read(ranges_path())
    other = tmp_path / RANGES_FILE
    Int8Ranges("0" * 64, shipped.ranges, shipped.calibration).write(other)
    monkeypatch.setattr("huron_data.processors.pedestrians.int8_ranges.ranges_path", lambda: other)
    with pytest.raises(ProcessingError, match="calibrated on the SSDLite graph 0000000000000000, but the installed"):
        ssdlite_onnx_model(ssdlite_graph_path(), "int8")
    with pytest.raises(ProcessingError, match="calibrated on the SSDLite graph"):
        run_pedestrians(real_frame_ds, PedestriansOptions(ssdlite_precision="int8"), progress=False)
    other.write_text('{"format": "something else"}')
    with pytest.raises(ProcessingError, match="not a table of .*calibrate_int8"):
        Int8Ranges.read(other)
    other.write_text("{")
    with pytest.raises(ProcessingError, match="cannot read the int8 activation ranges"):
        Int8Ranges.read(other)


def test_a_bad_precision_is_one_line(tmp_path, capsys):
    with pytest.raises(OptionError) as err:
        PedestriansOptions(ssdlite_precision="fp16")
    assert str(err.value) == "PedestriansOptions.ssdlite_precision: must be one of float, int8, got 'fp16'"
    with pytest.raises(OptionError, match="'int8' runs on ONNX Runtime only"):
        PedestriansOptions(ssdlite_precision="int8", ssdlite_runtime="opencv")
    with pytest.raises(UsageError, match="ssdlite precision must be one of float, int8, got 'int4'"):
        SsdLiteDetector(precision="int4")
    with pytest.raises(SystemExit) as exit_:
        main(["pedestrians", str(tmp_path / "ds"), "--ssdlite-precision", "fp16"])
    assert exit_.value.code == 2
    err_lines = capsys.readouterr().err.strip().splitlines()
    assert "Invalid value for '--ssdlite-precision': 'fp16' is not one of 'float', 'int8'." in err_lines[-1]


def test_the_cli_offers_the_precisions_the_options_take():
    from cli.cmd_pedestrians import command

    flag = next(p for p in command.params if p.name == "ssdlite_precision")
    assert tuple(flag.type.choices) == SSDLITE_PRECISIONS and flag.default == PedestriansOptions().ssdlite_precision


@pytest.fixture(scope="module")
def real_frame_ds(tmp_path_factory) -> Path:
    """The real THETA frame (a person behind the robot), upsampled to 1280x640, as a 10 s spherical stream."""
    tmp = tmp_path_factory.mktemp("int8_real")
    frame = cv2.resize(cv2.imread(str(DATA / "theta" / "sample_cur.png")), (1280, 640), interpolation=cv2.INTER_CUBIC)
    bag = write_ros1_bag(tmp / "theta.bag", BagSpec(duration_s=10.0, spherical_images=(frame,)))
    run_convert(tmp / "ds", ConvertOptions(inputs=(str(bag),), image_sizes={"spherical": (256, 128)}), progress=False)
    return tmp / "ds"


def test_the_stage_records_the_precision_and_reruns_when_it_changes(real_frame_ds, tmp_path):
    import onnxruntime

    root = tmp_path / "ds"
    shutil.copytree(real_frame_ds, root)
    float_opts = PedestriansOptions(detector="ssdlite", frame_step=5)
    int8_opts = PedestriansOptions(detector="ssdlite", frame_step=5, ssdlite_precision="int8")
    assert int8_opts.key != float_opts.key and int8_opts.to_json()["ssdlite_precision"] == "int8"
    first = run_pedestrians(root, float_opts, progress=False)
    again = run_pedestrians(root, int8_opts, progress=False)
    assert first.ok and len(first.done) == 1 and again.ok and len(again.done) == 1  # redone, not skipped
    e = Dataset(root).episode_ids[0]
    what = f"ssdlite: ssdlite int8 (onnxruntime {onnxruntime.__version__})"
    assert again.episodes[e].tracks_from == what and again.episodes[e].image_detector == "ssdlite"
    entry = Dataset(root).manifest.derived["pedestrians"]
    assert entry.options["ssdlite_precision"] == "int8" and again.summary.tracks_from == {what: 1}
    assert entry.summary_as(PedestriansSummary) == again.summary
    assert first.episodes[e].tracks_from == f"ssdlite: ssdlite (onnxruntime {onnxruntime.__version__})"
    assert run_pedestrians(root, int8_opts, progress=False).skipped  # the same precision: nothing to redo
    # int8 finds the person behind the robot where float does (bearing -177.6 degrees)
    bearings = [math.degrees(b) for b in Dataset(root).table("detections", e).to_pydict()["bearing"]]
    assert bearings and all(abs((b + 177.6 + 180.0) % 360.0 - 180.0) <= 10.0 for b in bearings)
