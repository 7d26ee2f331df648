"""Camera intrinsics from a recorded ``sensor_msgs/CameraInfo`` (roles ``spherical_info``, ``fisheye_info``).

A ``<camera>_info`` role binds the CameraInfo topic of camera ``<camera>`` (by name beside the image topic
in the profile, or ``--topic fisheye_info=/my/camera_info``). The writer keeps the first message's image size,
distortion model, K and D, and notes when later messages disagree (a camera re-calibrated mid-recording);
:class:`~huron_data.convert.roles.cameras.CameraWriter` then folds them into the camera's model
(:func:`apply_camera_info`): for a pinhole or fisheye camera the recorded K replaces the profile's intrinsics.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from huron_data.convert.roles.base import EpisodeContext, EpisodeParts, RoleWriter
from huron_data.readers.profile import RoleBinding
from huron_data.readers.recording import Message

INFO_SUFFIX = "_info"
# ROS distortion models -> the camera model whose projection they start from
DISTORTION_MODELS = {"plumb_bob": "pinhole", "rational_polynomial": "pinhole", "equidistant": "equidistant"}


class CameraInfoWriter(RoleWriter):
    """Collects a camera's CameraInfo; writes no table."""

    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        super().__init__(ctx, binding)
        self.first: dict[str, Any] | None = None
        self.changed = 0
        self.count = 0

    def add(self, msg: Message) -> int | None:
        d = self.decode(msg)
        k = [float(x) for x in np.asarray(d.k if hasattr(d, "k") else d.K, dtype=float).reshape(-1)]
        dist = [float(x) for x in np.asarray(d.d if hasattr(d, "d") else d.D, dtype=float).reshape(-1)]
        info = {
            "topic": self.binding.topic,
            "width": int(d.width),
            "height": int(d.height),
            "distortion_model": str(d.distortion_model),
            "K": k,
            "D": dist,
        }
        self.count += 1
        if self.first is None:
            self.first = info
        elif (info["K"], info["D"], info["width"], info["height"]) != (
            self.first["K"],
            self.first["D"],
            self.first["width"],
            self.first["height"],
        ):
            self.changed += 1
        return None

    def finish(self, parts: EpisodeParts) -> None:
        if self.first is None:
            return
        camera = self.role[: -len(INFO_SUFFIX)]
        parts.camera_info[camera] = {**self.first, "messages": self.count}
        if self.changed:
            parts.warnings.append(
                f"{self.binding.topic}: {self.changed} of {self.count} CameraInfo messages differ from the first; "
                "the first is used (re-calibrated during the recording?)"
            )


def apply_camera_info(model: dict[str, Any], info: dict[str, Any], image_size: tuple[int, int] | None) -> list[str]:
    """Fold a recorded CameraInfo into camera declaration ``model`` (changed in place); returns warnings.

    Pinhole and fisheye cameras take K (fx, fy, cx, cy, shifted half a pixel to the models' convention), the
    image size, the distortion (``distortion`` and ``D``, when the model applies it) and, when the profile did
    not say, the model from the distortion model. Cameras of other models (a dual
    fisheye: a CameraInfo describes one lens) keep the info beside their own model, unused.
    """
    warnings: list[str] = []
    topic = info["topic"]
    model["camera_info"] = {k: info[k] for k in ("topic", "distortion_model", "K", "D", "width", "height")}
    kind = model.get("model")
    from_distortion = DISTORTION_MODELS.get(info["distortion_model"])
    if kind in (None, "unknown") and from_distortion:
        model["model"] = kind = from_distortion
    elif kind in ("pinhole", "equidistant") and from_distortion and from_distortion != kind:
        # the recorded calibration is the camera's own: it wins over the profile's model
        warnings.append(
            f"{topic}: the CameraInfo's {info['distortion_model']} calibration is a {from_distortion} camera; "
            f"used instead of the profile's {kind} model"
        )
        model["model"] = kind = from_distortion
        model.pop("fov_deg", None)
    if kind in ("pinhole", "equidistant"):
        k = info["K"]
        if len(k) != 9 or k[0] <= 0 or k[4] <= 0:
            warnings.append(f"{topic}: CameraInfo K {k} is not a camera matrix; the profile's intrinsics are kept")
        else:
            # K has pixel centres at integers; the camera models at i + 0.5 (huron_data.cameras.models)
            model.update(fx=k[0], fy=k[4], cx=k[2] + 0.5, cy=k[5] + 0.5, width=info["width"], height=info["height"])
            model["intrinsics_from"] = topic
            if any(abs(x) > 1e-12 for x in info["D"]):
                from huron_data.cameras.models import DISTORTIONS

                if info["distortion_model"] in DISTORTIONS[kind]:
                    model.update(distortion=info["distortion_model"], D=list(info["D"]))
                else:
                    warnings.append(
                        f"{topic}: distortion {info['distortion_model']} D={info['D']} does not apply to a {kind} "
                        f"camera ({', '.join(DISTORTIONS[kind])} do); the camera is used without distortion"
                    )
    elif kind is not None:
        warnings.append(f"{topic}: a CameraInfo cannot describe a {kind} camera; kept with it, not used")
    if image_size is not None and info["width"] and (info["width"], info["height"]) != tuple(image_size):
        warnings.append(
            f"{topic}: CameraInfo is {info['width']}x{info['height']} but the images are "
            f"{image_size[0]}x{image_size[1]}; check that it belongs to this camera (--topic ROLE_info=/name)"
        )
    return warnings


__all__ = ["CameraInfoWriter", "INFO_SUFFIX", "apply_camera_info"]
