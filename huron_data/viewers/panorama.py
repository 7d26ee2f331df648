"""The spherical camera as a 2:1 panorama for the viewers (``view --panorama``, ``export --format foxglove
--panorama``), and camera boxes carried into it through the camera model.

A dual-fisheye camera (the RICOH THETA S of HuRoN, :class:`~huron_data.cameras.models.DualFisheye`) is shown as
recorded: two lens circles side by side, boxes in those pixels. With ``--panorama`` the viewers also show each
dual-fisheye camera as an equirectangular panorama made with :func:`~huron_data.cameras.reproject.to_equirectangular`
(bearing 0, the camera's +x, at column W/2; the back of the camera at the seam u = 0 = W, which is where the back
lens of a THETA looks), and every box mapped through the model::

    box corners, edges and interior (pixels of the stored image) -> rays (camera frame) -> panorama pixels

A box is the bounding box of its mapped points, taken around the circle: the smallest arc of columns that holds
them. A box whose arc crosses the seam is drawn as two pieces, ``[u0, W]`` and ``[0, u1]``, with the same track id
and colour (:func:`split_at_seam`), so nothing is drawn off the image. Boxes of an equirectangular camera, whose
pixels may run past the seam (``box_u0 < 0`` or ``box_u1 > W``, schemas/tables/detections.yaml), are split the
same way in the camera's own image.
"""

from __future__ import annotations

import numpy as np

from huron_data.cameras.models import CameraModel, DualFisheye, Equirectangular

PANORAMA_MODELS = ("dual_fisheye",)  # models the viewers add a panorama for (equirectangular already is one)
JPEG_QUALITY = 90  # of the panorama frames (the camera's own frames are the stored bytes)
EDGE_SAMPLES = 33  # points per box edge mapped into the panorama
INTERIOR_SAMPLES = 9  # a 9 x 9 grid of interior points too (a box around a pole of the sphere)
LENS_EDGE_SAMPLES = 2048  # points on each lens circle (where a box runs over the edge of what a lens sees)


def panorama_size(model: CameraModel) -> tuple[int, int]:
    """(W, H) of the panorama of ``model``'s image: H = the image height, W = 2 H (the source's angular
    resolution for a dual-fisheye image, whose lens circles are about as high as the image)."""
    return 2 * int(model.height), int(model.height)


def panorama_model(model: CameraModel) -> Equirectangular:
    """The :class:`Equirectangular` model of the panorama of ``model`` (same frame, REP-103 axes)."""
    w, h = panorama_size(model)
    return Equirectangular(w, h)


def render_panorama(jpeg: bytes, model: CameraModel, quality: int = JPEG_QUALITY) -> bytes:
    """The panorama of one stored frame (JPEG bytes in, JPEG bytes out); ``model`` is at the frame's size (a frame
    of another size is drawn through the model resized to it). Pixels the camera does not see are black."""
    import cv2

    from huron_data.cameras.reproject import reproject

    img = cv2.imdecode(np.frombuffer(jpeg, dtype=np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("the frame is not a decodable image")
    pano = reproject(img, model, panorama_model(model))
    ok, enc = cv2.imencode(".jpg", pano, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError("JPEG encoding of the panorama failed")
    return enc.tobytes()


def _box_samples(xyxy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample points (u, v) [N, S] of every box: its four edges and an interior grid."""
    t = np.linspace(0.0, 1.0, EDGE_SAMPLES)
    g = np.linspace(0.0, 1.0, INTERIOR_SAMPLES)
    gu, gv = np.meshgrid(g, g)
    fu = np.concatenate([t, t, np.zeros_like(t), np.ones_like(t), gu.ravel()])
    fv = np.concatenate([np.zeros_like(t), np.ones_like(t), t, t, gv.ravel()])
    u0, v0, u1, v1 = (xyxy[:, k : k + 1] for k in range(4))
    return u0 + (u1 - u0) * fu, v0 + (v1 - v0) * fv


def _lens_edges(model: CameraModel, pano: Equirectangular) -> tuple[np.ndarray, ...]:
    """Points just inside each lens circle of a dual-fisheye ``model``: (u, v) in its image and in the panorama."""
    if not isinstance(model, DualFisheye):
        return (np.zeros(0),) * 4
    t = np.linspace(0.0, 2 * np.pi, LENS_EDGE_SAMPLES, endpoint=False)
    r = 1.0 - 1e-6
    u = np.concatenate([(lens.cx + r * lens.rx * np.cos(t)) * model.width for lens in model.lenses])
    v = np.concatenate([(lens.cy + r * lens.ry * np.sin(t)) * model.height for lens in model.lenses])
    d, _ = model.rays(u, v)
    pu, pv, _ = pano.project(d)
    return u, v, pu, pv


def _arc(u: np.ndarray, width: float) -> tuple[float, float]:
    """The smallest arc ``[a, b]`` of columns (mod ``width``) that holds every ``u``; ``b`` may exceed ``width``
    when the arc crosses the seam."""
    s = np.sort(np.mod(u, width))
    if len(s) == 1:
        return float(s[0]), float(s[0])
    gaps = np.diff(np.r_[s, s[0] + width])
    k = int(np.argmax(gaps))
    if gaps[k] <= width / EDGE_SAMPLES:  # all around (a box over a pole): the whole width
        return 0.0, float(width)
    if k == len(s) - 1:  # the largest gap is the seam's: no crossing
        return float(s[0]), float(s[-1])
    return float(s[k + 1]), float(s[k] + width)


def split_at_seam(xyxy: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Boxes of a panorama ``width`` columns wide, whose ``u`` may run past the seam (u0 < 0 or u1 > width), as
    pieces within ``[0, width]``: (pieces [M, 4], the box each piece comes from [M])."""
    xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    out: list[list[float]] = []
    src: list[int] = []
    for i, (u0, v0, u1, v1) in enumerate(xyxy):
        if u1 - u0 >= width:
            pieces = [(0.0, float(width))]
        else:
            shift = np.floor(u0 / width) * width
            a, b = u0 - shift, u1 - shift  # 0 <= a < width, a <= b < a + width
            pieces = [(a, b)] if b <= width else [(a, float(width)), (0.0, b - width)]
        for a, b in pieces:
            out.append([a, v0, b, v1])
            src.append(i)
    return np.asarray(out, dtype=np.float64).reshape(-1, 4), np.asarray(src, dtype=np.int64)


def boxes_to_panorama(
    xyxy: np.ndarray, model: CameraModel, panorama: Equirectangular | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes in pixels of ``model``'s image as boxes of its panorama (``panorama``, default
    :func:`panorama_model`): (pieces [M, 4] within the panorama, the box each piece comes from [M]).

    Each box's edges and interior, and the lens circles' edges within it, are mapped pixel -> ray -> panorama
    pixel; points where the image sees nothing (outside the lens circles) are left out, and a box with none left
    is dropped. Points under an occlusion (the
    robot's body) still have their ray and count. A box whose arc of columns crosses the seam gives two pieces.
    """
    pano = panorama or panorama_model(model)
    xyxy = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    if not len(xyxy):
        return np.zeros((0, 4)), np.zeros(0, np.int64)
    u, v = _box_samples(xyxy)
    d, _ = model.rays(u, v)
    seen = np.linalg.norm(d, axis=-1) > 0.5  # rays of pixels outside every lens circle are zero
    pu, pv, _ = pano.project(np.where(seen[..., None], d, np.array([1.0, 0.0, 0.0])))
    # where a box runs over a lens circle's edge, the edge is part of what it sees: sample the circles too
    cu, cv, cpu, cpv = _lens_edges(model, pano)
    arcs: list[list[float]] = []
    keep: list[int] = []
    for i, (u0, v0, u1, v1) in enumerate(xyxy):
        on_edge = (cu >= u0) & (cu <= u1) & (cv >= v0) & (cv <= v1)
        us = np.r_[pu[i, seen[i]], cpu[on_edge]]
        if not len(us):
            continue
        a, b = _arc(us, pano.width)
        vs = np.clip(np.r_[pv[i, seen[i]], cpv[on_edge]], 0.0, pano.height)
        arcs.append([a, float(vs.min()), b, float(vs.max())])
        keep.append(i)
    pieces, src = split_at_seam(np.asarray(arcs).reshape(-1, 4), pano.width)
    return pieces, np.asarray(keep, dtype=np.int64)[src] if len(src) else np.zeros(0, np.int64)


__all__ = [
    "JPEG_QUALITY",
    "PANORAMA_MODELS",
    "boxes_to_panorama",
    "panorama_model",
    "panorama_size",
    "render_panorama",
    "split_at_seam",
]
