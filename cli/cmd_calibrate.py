"""huron-data calibrate DATASET --camera spherical: measure a dual-fisheye camera's lens circles from its frames."""

from __future__ import annotations

import json
from dataclasses import fields

import click
import numpy as np

from huron_data.cameras.models import PROJECTIONS, Lens
from huron_data.errors import UsageError

# what calibration does not measure: the lens model's own defaults (the THETA S lenses)
LENS_DEFAULTS = {f.name: f.default for f in fields(Lens)}


@click.command("calibrate")
@click.argument("dataset", type=click.Path())
@click.option("--camera", default="spherical", show_default=True, help="The dual-fisheye camera to measure.")
@click.option("--episode", "episodes", multiple=True, help="Episodes to take frames from [default: all].")
@click.option("--frames", "n_frames", default=60, show_default=True, help="Frames to use, spread over the episodes.")
@click.option(
    "--fov",
    "fov_deg",
    default=LENS_DEFAULTS["fov_deg"],
    show_default=True,
    help="Field of view of each lens (not measured).",
)
@click.option(
    "--projection",
    type=click.Choice(PROJECTIONS),
    default=LENS_DEFAULTS["projection"],
    show_default=True,
    help="Lens projection (not measured).",
)
def command(
    dataset: str, camera: str, episodes: tuple[str, ...], n_frames: int, fov_deg: float, projection: str
) -> None:
    """Fit the lens circles and the robot-body occlusion of CAMERA from the stored frames; print the camera
    declaration for a profile (YAML) and how it compares with the model the dataset has (docs/CAMERAS.md)."""
    import yaml

    from huron_data.cameras.calibrate import fit_dual_fisheye, mask_iou
    from huron_data.format.reader import Dataset

    if n_frames < 2:
        raise UsageError(f"--frames must be at least 2, got {n_frames}")
    ds = Dataset(dataset)
    eps = list(episodes) or [e for e in ds.episode_ids if camera in ds.cameras(e)]
    if not eps:
        raise UsageError(
            f"{dataset}: no episode has a camera {camera!r} (cameras: {', '.join(ds.cameras()) or 'none'})"
        )
    picks = []
    for e in eps:
        count = ds.frames(e, camera).num_rows
        picks += [(e, i) for i in range(count)]
    if not picks:
        raise UsageError(f"{dataset}: camera {camera!r} has no frames in {', '.join(eps)}")
    chosen = [picks[int(k)] for k in np.linspace(0, len(picks) - 1, min(n_frames, len(picks)))]
    frames = (ds.image(e, camera, i, decode=True)[:, :, ::-1] for e, i in chosen)
    try:
        model, report = fit_dual_fisheye(frames, fov_deg=fov_deg, projection=projection)
    except ValueError as err:
        raise UsageError(f"{dataset}: camera {camera!r}: {err}") from err
    current = ds.camera_model(chosen[0][0], camera)
    decl: dict[str, object] = {
        "model": "dual_fisheye",
        "width": model.width,
        "height": model.height,
        "frame_id": current.frame_id,
    }
    decl.update({k: _rounded(v) for k, v in model.to_json().items()})
    click.echo(f"# {camera} of {dataset}: {report['frames']} frames, {model.width}x{model.height}")
    click.echo(f"# lens circle fit rms (px): {json.dumps(report['lenses'])}; occlusion found: {report['occlusion']}")
    if current.model == "dual_fisheye":
        iou = mask_iou(current.geometry(), model.valid_mask())
        click.echo(f"# mask IoU with the dataset's model ({current.model}): {iou:.3f}")
    click.echo(yaml.safe_dump({"cameras": {camera: decl}}, sort_keys=False, default_flow_style=None, width=110))


def _rounded(value: object) -> object:
    """Fractions to 4 decimals (0.03 px at 1920 wide): what a person puts in a profile."""
    if isinstance(value, float):
        return round(value, 4)
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    return value
