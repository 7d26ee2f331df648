"""Decoded message values: what convert's role writers make of a message, handed over directly by the sources
that have values rather than serialized messages (the episode datasets: RLDS, LeRobot).

A ROS source yields serialized messages that a role writer decodes (``Recording.deserialize``) into these
quantities; an episode source yields them as they are, so nothing is encoded only to be decoded again:

==================  ===========================  =============================================
value               the message it stands for    role writer
==================  ===========================  =============================================
:class:`Pose`       nav_msgs/Odometry             ``odometry`` (one row)
:class:`Encoded`    sensor_msgs/CompressedImage   a camera (stored as recorded)
:class:`Rgb`        sensor_msgs/Image, rgb8       a camera (encoded as JPEG, ``jpeg_quality``)
:class:`Actions`    std_msgs/Float64MultiArray    ``actions`` (one row per action feature)
==================  ===========================  =============================================

Times are integer nanoseconds; a value's ``stamp_ns`` is what the message's header stamp would be.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NO_TWIST = (math.nan, math.nan, math.nan)  # a pose without a measured velocity


@dataclass(frozen=True, slots=True)
class Pose:
    """The robot's pose at ``stamp_ns``: position (m) and orientation (quaternion x, y, z, w) in the odometry
    frame, and the twist (vx, vy in m/s, wz in rad/s; NaN when not measured)."""

    stamp_ns: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    twist: tuple[float, float, float] = NO_TWIST

    @classmethod
    def planar(cls, stamp_ns: int, x: float, y: float, yaw: float) -> Pose:
        """A pose in the plane, its quaternion made as a ROS node makes one from a yaw."""
        return cls(stamp_ns, (float(x), float(y), 0.0), (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)))


@dataclass(frozen=True, slots=True)
class Encoded:
    """An encoded image (``format`` jpeg or png), as a CompressedImage carries it; ``frame_id`` its header's."""

    stamp_ns: int
    frame_id: str
    format: str
    data: bytes | memoryview


@dataclass(frozen=True, slots=True)
class Rgb:
    """A decoded image, ``pixels`` height x width x 3 uint8 in RGB order (a raw rgb8 Image)."""

    stamp_ns: int
    frame_id: str
    pixels: np.ndarray


@dataclass(frozen=True, slots=True)
class Actions:
    """One step's action features: (name, float64 values) each, in the order the profile lists them."""

    parts: tuple[tuple[str, np.ndarray], ...]


Value = Pose | Encoded | Rgb | Actions

__all__ = ["NO_TWIST", "Actions", "Encoded", "Pose", "Rgb", "Value"]
