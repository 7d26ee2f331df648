"""Output layouts: how a sample's arrays become tensors. One small object per layout, chosen once by name.

- :data:`DEFAULT` (``"default"``): REP-103 (x forward, y left), trajectories [N, 2] oldest first,
  channels-first RGB images in [0, 1], planar poses (x, y, yaw);
- :data:`SACSON` (``"sacson"``): the tensors of the authors' released code (docs/TORCH.md):

  - camera axes: x right, y down, z forward; a REP-103 point (x, y) is (x_cam, z_cam) = (-y, x);
  - a trajectory is flattened as its n x_cam values then its n z_cam values; past trajectories
    run newest first (index 0 = now), future ones t+1 first;
  - a pose is a 4x4 in camera axes: ``C @ T_rep @ C.T`` with C mapping REP-103 to camera axes;
  - a spherical image, its stored 256x128 training-size copy, becomes a *front* and a *back* half, each
    128x128 RGB, stacked front then back (6 channels: front R, G, B, back R, G, B), scaled to [-1, 1] as
    (p - 127.5) / 127.5. How it is cut depends on the camera's model (:class:`SacsonSplit`, made once per
    camera by :meth:`SacsonLayout.prepare_camera`):

    - ``dual_fisheye`` (the RICOH THETA S raw image HuRoN records, as the released code reads it): front =
      columns [0, W/2) (the front lens), back = [W/2, W) (the back lens); pixels outside the camera model's
      validity mask (outside the lens circles, or on the robot's body) are -1 (uint8 0);
    - ``equirectangular`` (a stitched panorama, the robot's forward direction at column W/2): front = columns
      [64, 192) (centred on forward), back = [192, 256) followed by [0, 64) (centred on backward, wrapped);
      every pixel sees the scene.

A new layout is one :class:`Layout` subclass and one entry in :data:`LAYOUTS`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar

import cv2
import numpy as np

from huron_data.cameras.models import CameraModel, CameraModelError, DualFisheye
from huron_data.errors import UsageError
from huron_data.format.meta import CameraMeta
from huron_data.geometry import se2_to_se3
from huron_data.torchdata.options import verify_str_arg

SACSON_SIZE = (256, 128)  # W, H of the spherical image before the split

# rows: camera axes (x right, y down, z forward) in terms of REP-103 (x forward, y left, z up)
C_CAM_REP = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def flatten_xz(points: np.ndarray) -> np.ndarray:
    """REP-103 points [..., N, 2] as [..., 2N]: N camera x (= -y) values, then N camera z (= x) values."""
    points = np.asarray(points)
    return np.concatenate([-points[..., 1], points[..., 0]], axis=-1).astype(np.float32)


def pose_to_camera_4x4(pose: np.ndarray) -> np.ndarray:
    """A planar REP-103 pose (x, y, yaw) as a 4x4 transform in camera axes."""
    return (C_CAM_REP @ se2_to_se3(pose) @ C_CAM_REP.T).astype(np.float32)


def _planes_rgb(img_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """R, G, B planes. cv2.split is a plain SIMD loop (no OpenCV thread pool), safe in forked workers."""
    b, g, r = cv2.split(img_bgr)
    return r, g, b


SACSON_MODELS = ("dual_fisheye", "equirectangular")  # the spherical camera models the sacson layout splits


@dataclass(frozen=True, eq=False)
class SacsonSplit:
    """How :func:`sacson_images` cuts the 256x128 images of one camera into its front and back halves.

    ``model``: ``"dual_fisheye"`` (front = columns [0, W/2), back = [W/2, W)) or ``"equirectangular"``
    (front centred on column W/2, back wrapped); ``keep``: uint8 [2, 1, H, W/2], 1 where the front (0) / back (1)
    half sees the scene and 0 where the layout writes pixel 0 (= -1.0), or None when every pixel sees it.
    Made once per camera (:func:`sacson_split`), shared by the episodes with the same camera.
    """

    model: str
    keep: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.model not in SACSON_MODELS:
            raise ValueError(f"a SacsonSplit splits {' or '.join(SACSON_MODELS)} images, not {self.model!r}")
        w, h = SACSON_SIZE
        if self.keep is not None and (self.keep.shape != (2, 1, h, w // 2) or self.keep.dtype != np.uint8):
            raise ValueError(
                f"SacsonSplit.keep must be uint8 [2, 1, {h}, {w // 2}], got {self.keep.dtype} {self.keep.shape}"
            )

    @property
    def mask(self) -> np.ndarray:
        """Bool [H, W] of the 256x128 image: the pixels the layout keeps (all for ``keep=None``)."""
        w, h = SACSON_SIZE
        if self.keep is None:
            return np.ones((h, w), dtype=bool)
        return np.concatenate([self.keep[0, 0], self.keep[1, 0]], axis=1).astype(bool)

    def __repr__(self) -> str:
        kept = "all pixels" if self.keep is None else f"{self.mask.mean():.1%} of the pixels"
        return f"SacsonSplit({self.model!r}, {kept})"


EQUIRECTANGULAR_SPLIT = SacsonSplit("equirectangular")


def dual_fisheye_split(mask: np.ndarray) -> SacsonSplit:
    """The dual-fisheye split that keeps the pixels of ``mask`` (bool or 0/1 [128, 256], e.g. the released
    ``utils/mask_360view.csv`` or ``DualFisheye.valid_mask()``) and writes 0 (= -1.0) elsewhere."""
    w, h = SACSON_SIZE
    m = np.asarray(mask)
    if m.shape != (h, w):
        raise ValueError(f"a sacson mask is {h} rows x {w} columns, got {m.shape}")
    keep = np.ascontiguousarray((m > 0.5).astype(np.uint8).reshape(h, 2, w // 2).transpose(1, 0, 2)[:, None])
    keep.setflags(write=False)
    return SacsonSplit("dual_fisheye", keep)


@lru_cache(maxsize=64)
def _dual_fisheye_split(model: DualFisheye) -> SacsonSplit:
    return dual_fisheye_split(model.valid_mask())


def sacson_split(model: CameraModel) -> SacsonSplit:
    """The :class:`SacsonSplit` of a camera model (any size: taken at 256x128); equal models share one split
    (the mask is computed once per distinct camera, not per episode or sample)."""
    if model.name == "equirectangular":
        return EQUIRECTANGULAR_SPLIT
    if isinstance(model, DualFisheye):
        return _dual_fisheye_split(model.resized(*SACSON_SIZE))
    raise ValueError(f"the sacson layout splits {' or '.join(SACSON_MODELS)} cameras, not {model.name!r}")


def sacson_images(
    images_bgr: list[np.ndarray], dtype: str = "float32", *, split: SacsonSplit | Sequence[SacsonSplit]
) -> np.ndarray:
    """Decoded BGR images [H, W, 3] (256 x 128) as float32 [6 * len, 128, 128] in [-1, 1], front then back half each.

    ``split``: how to cut them (:class:`SacsonSplit`, one for all or one per image). ``dtype="uint8"`` returns the
    same layout unscaled (0..255, masked pixels 0); ``scale_images`` / :func:`lut_scale` scale it later to the
    very same values (pixel 0 is -1.0 exactly).
    """
    w, h = SACSON_SIZE
    q, half = w // 4, w // 2
    n = len(images_bgr)
    splits = [split] * n if isinstance(split, SacsonSplit) else list(split)
    if len(splits) != n:
        raise ValueError(f"sacson_images got {n} images and {len(splits)} splits")
    u = np.empty((n, 2, 3, h, half), dtype=np.uint8)
    for i, (img, sp) in enumerate(zip(images_bgr, splits)):
        if img.shape[:2] != (h, w):
            raise UsageError(f"the sacson layout splits {w}x{h} spherical images, got {img.shape[1]}x{img.shape[0]}")
        if sp.model == "dual_fisheye":
            for c, plane in enumerate(_planes_rgb(img)):
                u[i, 0, c] = plane[:, :half]  # front lens: columns [0, W/2)
                u[i, 1, c] = plane[:, half:]  # back lens: [W/2, W)
        else:
            for c, plane in enumerate(_planes_rgb(img)):
                u[i, 0, c] = plane[:, q : 3 * q]  # front: columns [W/4, 3W/4), forward at W/2
                u[i, 1, c, :, :q] = plane[:, 3 * q :]  # back: [3W/4, W) then [0, W/4)
                u[i, 1, c, :, q:] = plane[:, :q]
    # the masks, one multiply (by 0/1, broadcast over colours) per run of images that share a split
    i = 0
    while i < n:
        j = i + 1
        while j < n and splits[j] is splits[i]:
            j += 1
        keep = splits[i].keep
        if keep is not None:
            np.multiply(u[i:j], keep, out=u[i:j])
        i = j
    flat = u.reshape(n * 6, h, half)
    if dtype == "uint8":
        return flat
    out = flat.astype(np.float32)
    out *= np.float32(1.0 / 127.5)
    out -= np.float32(1.0)
    return out


def default_images(images_bgr: list[np.ndarray], dtype: str = "float32") -> np.ndarray:
    """Decoded BGR images [H, W, 3] of one size as float32 RGB [n, 3, H, W] in [0, 1].

    ``dtype="uint8"`` returns them unscaled (0..255).
    """
    h, w = images_bgr[0].shape[:2]
    u = np.empty((len(images_bgr), 3, h, w), dtype=np.uint8)
    for i, img in enumerate(images_bgr):
        if img.shape[:2] != (h, w):
            raise UsageError(f"images of one sample differ in size: {img.shape[1]}x{img.shape[0]} and {w}x{h}")
        for c, plane in enumerate(_planes_rgb(img)):
            u[i, c] = plane
    if dtype == "uint8":
        return u
    out = u.astype(np.float32)
    out *= np.float32(1.0 / 255.0)
    return out


def pixel_lut(layout: Layout) -> np.ndarray:
    """The 256 float32 values ``p * pixel_scale + pixel_offset`` of ``layout``, computed by the operations of
    :func:`sacson_images` / :func:`default_images` (so a lookup gives the very same values)."""
    lut = np.arange(256, dtype=np.float32)
    lut *= np.float32(layout.pixel_scale)
    if layout.pixel_offset:
        lut += np.float32(layout.pixel_offset)
    return lut


# cv2.LUT runs in the calling thread below 2**18 pixels (a larger image goes to OpenCV's thread pool, which must not
# start in a process that forks DataLoader workers later, and would fight them for the cores)
_LUT_CHUNK = 1 << 17


def lut_scale(src: np.ndarray, lut: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out[...] = lut[src]`` for a C-contiguous uint8 ``src`` and float32 ``out`` of its shape, in the calling
    thread: one pass over the memory, about twice as fast as numpy's multiply and add."""
    if src.shape != out.shape or not (src.flags.c_contiguous and out.flags.c_contiguous):
        raise ValueError(f"lut_scale needs C-contiguous arrays of one shape, got {src.shape} and {out.shape}")
    s, o = src.reshape(-1), out.reshape(-1)
    for a in range(0, s.size, _LUT_CHUNK):
        cv2.LUT(s[a : a + _LUT_CHUNK], lut, dst=o[a : a + _LUT_CHUNK])
    return out


class Layout(ABC):
    """How the arrays of a sample (REP-103, robot frame at t) are laid out as tensors.

    The class attributes say what a layout needs and gives: uint8 pixels ``p`` become
    ``p * pixel_scale + pixel_offset``; ``context`` is the default number of past images
    (N_p); ``image_keys`` name the image tensors of a policy sample; ``image_size`` is the
    training-size copy (W, H) the layout requires (None: any one size).
    """

    name: ClassVar[str]
    pixel_scale: ClassVar[float]
    pixel_offset: ClassVar[float]
    context: ClassVar[int]
    image_keys: ClassVar[tuple[str, ...]]
    image_size: ClassVar[tuple[int, int] | None] = None

    def check_camera(self, camera: CameraMeta, episode: str, role: str) -> None:  # noqa: B027 (optional hook)
        """Raise :class:`UsageError` when this layout cannot use camera ``role`` of ``episode`` (default: any)."""

    def prepare_camera(self, camera: CameraMeta, episode: str, role: str) -> Any:
        """What :meth:`images` needs to know of camera ``role`` of ``episode``: made once per episode when the
        dataset is built (never per sample), passed back with every image of that camera. Default:
        :meth:`check_camera`, then None."""
        self.check_camera(camera, episode, role)
        return None

    @abstractmethod
    def past(self, points: np.ndarray) -> np.ndarray:
        """A past trajectory [n_past + 1, 2] (oldest first, float32) as this layout's array."""

    @abstractmethod
    def future(self, points: np.ndarray) -> np.ndarray:
        """A future trajectory [n_future, 2] (t+1 first, float32) as this layout's array."""

    @abstractmethod
    def images(self, images_bgr: list[np.ndarray], dtype: str, cameras: Sequence[Any]) -> dict[str, np.ndarray]:
        """The decoded context images (t, t-1, ..., t-N_p) followed by the goal image, by output key;
        ``cameras[i]``: what :meth:`prepare_camera` gave for the camera (episode) of image ``i``."""

    @abstractmethod
    def motion(self, goal_pose: np.ndarray, future_poses: np.ndarray, velocities: np.ndarray) -> dict[str, np.ndarray]:
        """The policy's goal pose [3], future poses [N, 3] and (v, omega) [N, 2] (float32), by output key."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class DefaultLayout(Layout):
    """REP-103 trajectories [N, 2] oldest first, planar poses, channels-first RGB images in [0, 1]."""

    name = "default"
    pixel_scale = 1.0 / 255.0
    pixel_offset = 0.0
    context = 5
    image_keys = ("context", "goal_image")

    def past(self, points: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(points)

    def future(self, points: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(points)

    def images(self, images_bgr: list[np.ndarray], dtype: str, cameras: Sequence[Any] = ()) -> dict[str, np.ndarray]:
        imgs = default_images(images_bgr, dtype)
        return {"context": imgs[:-1], "goal_image": imgs[-1]}

    def motion(self, goal_pose: np.ndarray, future_poses: np.ndarray, velocities: np.ndarray) -> dict[str, np.ndarray]:
        return {"goal_pose": goal_pose, "future_poses": future_poses, "velocities": velocities}


class SacsonLayout(Layout):
    """The released code's tensors: camera axes, flattened x/z trajectories, 48 x 128 x 128 images in [-1, 1]."""

    name = "sacson"
    pixel_scale = 1.0 / 127.5
    pixel_offset = -1.0
    context = 6  # the released network takes the current + 6 past frames + the goal = 48 channels
    image_keys = ("image",)
    image_size = SACSON_SIZE

    def check_camera(self, camera: CameraMeta, episode: str, role: str) -> None:
        if camera.model not in SACSON_MODELS:
            raise UsageError(
                f"layout='sacson' splits a 360-degree camera (dual_fisheye, as HuRoN's RICOH THETA S records, or "
                f"equirectangular); camera {role!r} of episode {episode!r} is {camera.model!r}: pass camera= the "
                "spherical camera's role (camera='spherical'), or layout='default' for this camera, or re-convert "
                f"with `huron-data convert --camera-model {role}=dual_fisheye` (or equirectangular) if the profile "
                "declared the wrong model"
            )

    def prepare_camera(self, camera: CameraMeta, episode: str, role: str) -> SacsonSplit:
        """The :class:`SacsonSplit` of the camera (its mask at 256x128 for a dual fisheye, cached per camera)."""
        self.check_camera(camera, episode, role)
        try:
            return sacson_split(camera.geometry(*SACSON_SIZE))
        except CameraModelError as err:
            raise UsageError(
                f"layout='sacson': camera {role!r} of episode {episode!r} has no usable {camera.model} model ({err}); "
                "fix its declaration in the profile and re-convert (docs/CAMERAS.md)"
            ) from err

    def past(self, points: np.ndarray) -> np.ndarray:
        return flatten_xz(points[::-1])

    def future(self, points: np.ndarray) -> np.ndarray:
        return flatten_xz(points)

    def images(self, images_bgr: list[np.ndarray], dtype: str, cameras: Sequence[Any]) -> dict[str, np.ndarray]:
        return {"image": sacson_images(images_bgr, dtype, split=cameras)}

    def motion(self, goal_pose: np.ndarray, future_poses: np.ndarray, velocities: np.ndarray) -> dict[str, np.ndarray]:
        return {
            "goal_pose": pose_to_camera_4x4(goal_pose),
            "future_traj": flatten_xz(future_poses[:, :2]),
            "vw": np.ascontiguousarray(velocities.reshape(-1)),  # v0, w0, v1, w1, ...: the released output order
        }


DEFAULT = DefaultLayout()
SACSON = SacsonLayout()
LAYOUTS: dict[str, Layout] = {layout.name: layout for layout in (DEFAULT, SACSON)}


def get_layout(layout: str | Layout) -> Layout:
    """The :class:`Layout` named ``layout`` (or ``layout`` itself); an unknown name lists the valid ones."""
    if isinstance(layout, Layout):
        return layout
    return LAYOUTS[verify_str_arg(layout, "layout", tuple(LAYOUTS))]
