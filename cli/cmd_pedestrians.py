"""huron-data pedestrians DATASET"""

from __future__ import annotations

import click

from cli.common import echo_stage_notes, executor_options, workers_option
from huron_data.runner import Executor

# options fields whose flag is not the field name (cli.main maps option errors to these)
OPTION_FLAGS = {
    "score_threshold": "--score",
    "camera_gate_m": "--camera-gate",
    "onnx": "--onnx",
    "episodes": "--episode",
}


@click.command("pedestrians")
@click.argument("dataset", type=click.Path())
@click.option(
    "--detector",
    type=click.Choice(["fused", "lidar", "ssdlite", "hog", "yolo", "onnx", "ssdlite-or-hog"]),
    default="fused",
    show_default=True,
    help="fused = camera boxes + LiDAR legs; lidar = LiDAR only; others = that camera detector only.",
)
@click.option(
    "--camera",
    type=click.Choice(["spherical", "fisheye", "both"]),
    default="spherical",
    show_default=True,
    help="Camera(s) the image detector runs on.",
)
@click.option(
    "--camera-detector",
    type=click.Choice(["ssdlite", "hog", "yolo", "onnx", "ssdlite-or-hog"]),
    default="ssdlite",
    show_default=True,
    help="Image detector of --detector fused (ssdlite stops when its weights are not installed; "
    "ssdlite-or-hog uses hog then).",
)
@click.option("--weights", type=click.Path(), default=None, help="ultralytics weights (.pt) for the yolo detector.")
@click.option(
    "--onnx", "onnx_path", type=click.Path(), default=None, help="YOLO-style ONNX model for the onnx detector."
)
@click.option("--score", type=float, default=None, help="Camera detector score threshold (default per detector).")
@click.option(
    "--frame-step",
    type=click.IntRange(1, 1000),
    default=1,
    show_default=True,
    help="Run the image detector on every n-th frame.",
)
@click.option(
    "--camera-gate",
    "camera_gate",
    type=click.FloatRange(min=0.0),
    default=8.0,
    show_default=True,
    help="fused: run the image detector only where the LiDAR sees a person candidate within this many "
    "metres of the camera (0 = on every frame, everywhere).",
)
@click.option(
    "--ssdlite-precision",
    type=click.Choice(["float", "int8"]),
    default="float",
    show_default=True,
    help="Arithmetic of the ssdlite network: int8 runs the static int8 model on ONNX Runtime (about 2x faster a "
    "pass; 0.97 of the float model's boxes on the real images).",
)
@click.option("--episode", "episodes", multiple=True, help="Only these episodes (repeatable).")
@workers_option
@executor_options
@click.option("--force", is_flag=True, help="Redo episodes already processed with the same options.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
def command(
    dataset: str,
    detector: str,
    camera: str,
    camera_detector: str,
    weights: str | None,
    onnx_path: str | None,
    score: float | None,
    frame_step: int,
    camera_gate: float,
    ssdlite_precision: str,
    episodes: tuple[str, ...],
    workers: int,
    force: bool,
    no_progress: bool,
    executor: Executor | None,
) -> None:
    """Pedestrian tracks (the paper's Table IV metrics and interaction count) for every episode."""
    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians

    options = PedestriansOptions(
        detector=detector,
        camera=camera,
        camera_detector=camera_detector,
        weights=weights,
        onnx=onnx_path,
        score_threshold=score,
        frame_step=frame_step,
        camera_gate_m=camera_gate,
        ssdlite_precision=ssdlite_precision,
        episodes=tuple(episodes),
        force=force,
        workers=workers,
    )
    report = run_pedestrians(dataset, options, executor=executor, progress=not no_progress)
    echo_stage_notes(report)
    s = report.summary
    m = s.get("metrics", {})

    def fmt(v: float | None, spec: str) -> str:
        return "n/a" if v is None else format(v, spec)

    click.echo(
        f"episodes {s.get('episodes', 0)}  tracks {s.get('tracks', 0)}  "
        f"interactions {s.get('interactions', 0)}  sources {', '.join(s.get('sources', [])) or 'none'}"
    )
    click.echo(
        f"Table IV  distance {fmt(m.get('mean_distance_m'), '.2f')} m  "
        f"area {fmt(m.get('box_area_px2'), '.0f')} px^2  offset {fmt(m.get('center_offset_px'), '.1f')} px"
    )
