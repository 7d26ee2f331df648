"""A profile's declaration of a camera, typed: :class:`CameraSpec` (model, size, frame, intrinsics or lenses).

A profile declares each camera role once (``cameras:`` of ``schemas/profiles/huron.yaml``); loading it gives one
:class:`CameraSpec` per camera. Its fields are what consumers read (``spec.model``, ``spec.intrinsics.fx``,
``spec.lenses``); :meth:`CameraSpec.geometry` is its pixel <-> ray model (:mod:`.models`);
:meth:`CameraSpec.params` the declaration as written, which an episode's camera metadata starts from.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from huron_data.cameras.models import CameraModel, Lens, Occlusion, model_from_params

INTRINSIC_MODELS = ("equidistant", "pinhole")  # the models with intrinsics in pixels


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole or equidistant camera's intrinsics in pixels at the declared size (pixel centres at
    ``i + 0.5``, as :mod:`huron_data.cameras.models` has them), and its distortion when declared."""

    fx: float
    fy: float
    cx: float
    cy: float
    distortion: str = ""  # a ROS distortion model (plumb_bob, rational_polynomial, equidistant); "" none
    D: tuple[float, ...] = ()


@dataclass(frozen=True)
class CameraSpec:
    """One camera of a profile: its model (one of :data:`huron_data.cameras.models.MODELS`), the nominal image
    size, its frame, and the model's parameters: ``intrinsics`` (and ``fov_deg``) for the equidistant and
    pinhole models, ``lenses`` and ``occlusions`` for the dual fisheye; ``equirectangular`` needs none.
    ``declaration`` is the profile's mapping as written (keys it does not type are passed through)."""

    name: str
    model: str
    width: int
    height: int
    frame_id: str
    intrinsics: Intrinsics | None = None
    fov_deg: float | None = None
    lenses: tuple[Lens, ...] = ()
    occlusions: tuple[Occlusion, ...] = ()
    mount_height_m: float | None = None
    declaration: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_declaration(cls, name: str, raw: Mapping[str, Any]) -> CameraSpec:
        """The spec of camera ``name`` from its profile mapping, checked by building its model first (a
        :class:`~huron_data.cameras.models.CameraModelError` names the key at fault)."""
        model_from_params(raw)
        kind = str(raw["model"])
        intrinsics = None
        if kind in INTRINSIC_MODELS:
            fx = float(raw.get("fx", raw.get("f")))
            intrinsics = Intrinsics(
                fx,
                float(raw.get("fy", fx)),
                float(raw["cx"]),
                float(raw["cy"]),
                str(raw.get("distortion") or ""),
                tuple(float(d) for d in raw.get("D") or ()),
            )
        return cls(
            name=name,
            model=kind,
            width=int(raw["width"]),
            height=int(raw["height"]),
            frame_id=str(raw.get("frame_id", name)),
            intrinsics=intrinsics,
            fov_deg=float(raw["fov_deg"]) if raw.get("fov_deg") is not None else None,
            lenses=tuple(Lens.from_json(x) for x in raw.get("lenses") or ()),
            occlusions=tuple(Occlusion.from_json(x) for x in raw.get("occlusions") or ()),
            mount_height_m=float(raw["mount_height_m"]) if raw.get("mount_height_m") is not None else None,
            declaration=copy.deepcopy(dict(raw)),
        )

    def params(self) -> dict[str, Any]:
        """The declaration as the profile wrote it (a copy): what an episode's camera metadata starts from."""
        return copy.deepcopy(dict(self.declaration))

    def geometry(self, width: int | None = None, height: int | None = None) -> CameraModel:
        """The camera's pixel <-> ray model at its declared size, or at ``width`` x ``height``."""
        return model_from_params(self.declaration, width, height)


__all__ = ["INTRINSIC_MODELS", "CameraSpec", "Intrinsics"]
