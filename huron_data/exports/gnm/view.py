"""What one exported image of a 360 degree camera is: GNM / ViNT / NoMaD train on one forward image.

Their loader centre-crops every image to 4:3 and resizes it. That is right for a forward camera (the HuRoN
fisheye, the camera the GNM authors took for ``sacson``) and for an equirectangular panorama (bearing 0 at the
centre column: the crop keeps the front 240 degrees), but the centre 4:3 of a RICOH THETA's raw dual-fisheye frame
cuts across both lenses: the right part of the front lens beside the left part of the back lens, black corners
between them, the seam in the middle. So the export draws a forward image from the camera model (``view``):

- ``raw``: the stored frame, resized (any camera; the default for everything but dual fisheye);
- ``front``: an undistorted, upright perspective view (a pinhole, square pixels, ``hfov_deg`` wide, 4:3 by default)
  looking along the robot's forward direction (base_link +x, taken into the camera frame through the episode's
  extrinsics; the camera's +x when they do not connect the two), rendered through the camera model from the
  full-size frame (the default for dual fisheye; also for equirectangular cameras on request);
- ``front_lens``: the raw circle of the lens that looks forward, cropped square (a fisheye image like the HuRoN
  fisheye stream; dual fisheye only).

:func:`resolve_view` turns ``auto`` into one of them for a dataset; :func:`episode_view` fixes the direction per
episode; :func:`render` makes one image. Everything here is picklable data or a pure function (the runner ships
it to its workers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from huron_data.errors import DatasetError, ProcessingError, UsageError
from huron_data.options import Choice


class View(Choice):
    """What each exported image of a camera is (see the module docstring)."""

    AUTO = "auto"
    RAW = "raw"
    FRONT = "front"
    FRONT_LENS = "front_lens"


VIEWS = View.values()

if TYPE_CHECKING:
    from huron_data.format.reader import Dataset
VIEW_MODELS = {"front": ("dual_fisheye", "equirectangular"), "front_lens": ("dual_fisheye",)}
DEFAULT_VIEW_SIZES = {"front": (160, 120), "front_lens": (128, 128)}
DEFAULT_HFOV_DEG = 120.0
SUPERSAMPLE = 4  # a front view is rendered at up to this many times its size, then area-averaged


@dataclass(frozen=True)
class ImageView:
    """How one episode's frames become export images: ``kind`` (``raw``, ``front``, ``front_lens``); for
    ``front`` the view's direction in the camera frame (``yaw``, ``pitch``, radians) and ``hfov_deg``; for
    ``front_lens`` the ``lens`` index."""

    kind: str
    yaw: float = 0.0
    pitch: float = 0.0
    hfov_deg: float = DEFAULT_HFOV_DEG
    lens: int = 0

    def to_json(self) -> dict[str, Any]:
        if self.kind == "front":
            return {
                "kind": self.kind,
                "yaw_deg": round(math.degrees(self.yaw), 6),
                "pitch_deg": round(math.degrees(self.pitch), 6),
                "hfov_deg": self.hfov_deg,
            }
        if self.kind == "front_lens":
            return {"kind": self.kind, "lens": self.lens}
        return {"kind": self.kind}


def resolve_view(ds: Dataset, camera: str, view: str) -> View:
    """``view`` for the camera of this dataset: ``auto`` is ``front`` when any episode's camera is dual fisheye
    (so one export holds one kind of image), else ``raw``; ``front`` / ``front_lens`` on a camera whose model
    cannot give them is one :class:`UsageError`."""
    models = {ds.episode_meta(e).cameras[camera].model for e in ds.episode_ids if camera in ds.episode_meta(e).cameras}
    if view == View.AUTO:
        return View.FRONT if "dual_fisheye" in models else View.RAW
    if view in VIEW_MODELS:
        wrong = sorted(models - set(VIEW_MODELS[view]))
        if wrong:
            raise UsageError(
                f"view {view!r} needs a {' or '.join(VIEW_MODELS[view])} camera; camera {camera!r} is "
                f"{', '.join(wrong)} in some episodes; export it with view raw"
            )
    return View.parse(view)


def forward_in_camera(ds: Dataset, episode: str, frame_id: str) -> tuple[np.ndarray, bool]:
    """base_link's +x in the camera frame (unit), and whether the extrinsics gave it (else the camera's +x)."""
    meta = ds.episode_meta(episode)
    try:
        T = ds.transform(episode, meta.extrinsics.base_frame, frame_id)  # T_base_cam
    except DatasetError:  # an unconnected frame: the camera's own +x
        return np.array([1.0, 0.0, 0.0]), False
    fwd = np.asarray(T, dtype=np.float64)[:3, :3].T @ np.array([1.0, 0.0, 0.0])
    return fwd / np.linalg.norm(fwd), True


def episode_view(ds: Dataset, episode: str, camera: str, kind: str, hfov_deg: float) -> tuple[ImageView, str | None]:
    """The :class:`ImageView` of ``camera`` in ``episode`` and a warning (or None)."""
    if kind == "raw":
        return ImageView("raw"), None
    cam = ds.episode_meta(episode).cameras[camera]
    try:
        model = cam.geometry()
    except ValueError as err:
        raise UsageError(
            f"episode {episode!r} camera {camera!r}: its model cannot be built ({err}); run `huron-data validate` "
            "and re-convert with a fixed profile, or export with view raw"
        ) from err
    fwd, known = forward_in_camera(ds, episode, cam.frame_id)
    warning = (
        None
        if known
        else f"episode {episode!r}: no extrinsics from base_link to {cam.frame_id!r}; the {kind} view looks "
        f"along {cam.frame_id}'s +x"
    )
    if kind == "front":
        yaw = math.atan2(fwd[1], fwd[0])
        pitch = math.asin(max(-1.0, min(1.0, fwd[2])))
        return ImageView("front", yaw=yaw, pitch=pitch, hfov_deg=float(hfov_deg)), warning
    lenses = getattr(model, "lenses", ())
    axes = [lens.R[:, 0] for lens in lenses]
    lens = int(np.argmax([float(a @ fwd) for a in axes]))
    return ImageView("front_lens", lens=lens), warning


def target_model(view: ImageView, size: tuple[int, int]) -> Any:
    """The :class:`~huron_data.cameras.reproject.PerspectiveView` a ``front`` view renders into."""
    from huron_data.cameras.reproject import PerspectiveView

    w, h = size
    return PerspectiveView.looking_at(view.yaw, view.pitch, view.hfov_deg, w, h)


def render(image: np.ndarray, model: Any, view: ImageView, size: tuple[int, int]) -> np.ndarray:
    """One export image (``size`` W x H) of ``image`` (decoded, any channel order; ``model`` at any size: it is
    resized to the image)."""
    import cv2

    from huron_data.cameras.reproject import reproject

    h, w = image.shape[:2]
    if (model.width, model.height) != (w, h):
        model = model.resized(w, h)
    if view.kind == "front":
        # rendered at up to 4x and area-averaged down: the lens has several source pixels per view pixel
        k = max(1, min(SUPERSAMPLE, int(round(h / size[1] / 1.2))))
        big = reproject(image, model, target_model(view, (size[0] * k, size[1] * k)), interpolation=cv2.INTER_LINEAR)
        return big if k == 1 else cv2.resize(big, size, interpolation=cv2.INTER_AREA)
    if view.kind == "front_lens":
        lens = model.lenses[view.lens]
        x0, x1 = (lens.cx - lens.rx) * w, (lens.cx + lens.rx) * w
        y0, y1 = (lens.cy - lens.ry) * h, (lens.cy + lens.ry) * h
        crop = _crop(image, x0, y0, x1, y1)
        return cv2.resize(crop, size, interpolation=cv2.INTER_AREA)
    raise ProcessingError(f"unknown image view {view.kind!r}")


def _crop(image: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """``image[y0:y1, x0:x1]``, padded with black where the rectangle leaves the image (a lens circle that runs
    over the edge keeps its shape)."""
    h, w = image.shape[:2]
    a, b, c, d = (int(round(v)) for v in (x0, x1, y0, y1))
    out = np.zeros((max(d - c, 1), max(b - a, 1), *image.shape[2:]), dtype=image.dtype)
    sa, sb, sc, sd = max(a, 0), min(b, w), max(c, 0), min(d, h)
    if sb > sa and sd > sc:
        out[sc - c : sd - c, sa - a : sb - a] = image[sc:sd, sa:sb]
    return out


__all__ = [
    "DEFAULT_HFOV_DEG",
    "DEFAULT_VIEW_SIZES",
    "VIEWS",
    "View",
    "ImageView",
    "episode_view",
    "forward_in_camera",
    "render",
    "resolve_view",
    "target_model",
]
