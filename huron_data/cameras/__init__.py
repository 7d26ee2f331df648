"""Camera models and reprojection (numpy and OpenCV only: no torch, usable on a robot's computer).

- :mod:`.models`: :class:`DualFisheye` (RICOH THETA raw images), :class:`Equirectangular`,
  :class:`Equidistant`, :class:`Pinhole`; pixel <-> ray at any image size, validity masks;
  :func:`model_from_params` builds one from a profile's or an episode's declaration;
- :mod:`.spec`: :class:`CameraSpec`, a profile's camera typed (model, size, frame, :class:`Intrinsics` or
  lenses), what ``Profile.cameras`` holds;
- :mod:`.reproject`: dual fisheye <-> equirectangular, :class:`PerspectiveView` for detectors;
- :mod:`.calibrate`: the lens circles and field of view measured from a recording.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "CameraModel": "huron_data.cameras.models",
    "CameraModelError": "huron_data.cameras.models",
    "CameraSpec": "huron_data.cameras.spec",
    "Intrinsics": "huron_data.cameras.spec",
    "DualFisheye": "huron_data.cameras.models",
    "Equirectangular": "huron_data.cameras.models",
    "Equidistant": "huron_data.cameras.models",
    "Pinhole": "huron_data.cameras.models",
    "Lens": "huron_data.cameras.models",
    "Occlusion": "huron_data.cameras.models",
    "model_from_params": "huron_data.cameras.models",
    "PerspectiveView": "huron_data.cameras.reproject",
    "reproject": "huron_data.cameras.reproject",
    "to_equirectangular": "huron_data.cameras.reproject",
    "from_equirectangular": "huron_data.cameras.reproject",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
