"""Fiducial tag families: the names huron-data accepts and the OpenCV ``aruco`` dictionaries behind them.

A family name is lower case: the ArUco dictionaries as ``aruco_<bits>x<bits>_<count>`` (e.g.
``aruco_5x5_1000``, the default of ``aruco_detect``), ``aruco_original`` and ``aruco_mip_36h12``, and the
AprilTag families as ``apriltag_16h5``, ``apriltag_25h9``, ``apriltag_36h10`` and ``apriltag_36h11``.

:func:`marker_cells` gives a tag's pattern as cells (the black border included, the white quiet zone
around it not): what a printer, or the synthetic world's renderer, draws.
"""

from __future__ import annotations

from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from huron_data.errors import UsageError

if TYPE_CHECKING:
    import cv2

_ARUCO_SIZES = (4, 5, 6, 7)
_ARUCO_COUNTS = (50, 100, 250, 1000)

FAMILIES: dict[str, str] = {
    **{f"aruco_{b}x{b}_{n}": f"DICT_{b}X{b}_{n}" for b in _ARUCO_SIZES for n in _ARUCO_COUNTS},
    "aruco_original": "DICT_ARUCO_ORIGINAL",
    "aruco_mip_36h12": "DICT_ARUCO_MIP_36h12",
    "apriltag_16h5": "DICT_APRILTAG_16h5",
    "apriltag_25h9": "DICT_APRILTAG_25h9",
    "apriltag_36h10": "DICT_APRILTAG_36h10",
    "apriltag_36h11": "DICT_APRILTAG_36h11",
}
"""Family name -> the ``cv2.aruco`` dictionary constant."""

_ALIASES = {"tag36h11": "apriltag_36h11", "tag36h10": "apriltag_36h10", "tag25h9": "apriltag_25h9"}
_ALIASES.update({"tag16h5": "apriltag_16h5", "36h11": "apriltag_36h11", "16h5": "apriltag_16h5"})


class TagFamilyError(UsageError):
    """A tag family huron-data does not know; the message lists the known ones."""


def family_name(name: str) -> str:
    """The canonical name of family ``name`` (case-insensitive; ``tag36h11``, as apriltag spells it, is
    ``apriltag_36h11``); an unknown name is a :class:`TagFamilyError` listing the known ones."""
    key = str(name).strip().lower().replace("-", "_")
    key = _ALIASES.get(key, key)
    if key not in FAMILIES:
        known = ", ".join(sorted(FAMILIES))
        raise TagFamilyError(f"unknown tag family {name!r}; known families: {known}")
    return key


@cache
def dictionary(name: str) -> cv2.aruco.Dictionary:
    """The ``cv2.aruco.Dictionary`` of family ``name``."""
    import cv2

    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[family_name(name)]))


def family_size(name: str) -> int:
    """How many tags family ``name`` has (valid ids are ``0 .. size - 1``)."""
    return int(dictionary(name).bytesList.shape[0])


def marker_bits(name: str) -> int:
    """Data bits across one side of a tag of family ``name`` (5 for ``aruco_5x5_*``, 6 for ``apriltag_36h11``)."""
    return int(dictionary(name).markerSize)


def check_tag_id(name: str, tag_id: int) -> int:
    """``tag_id`` after checking family ``name`` has it (a :class:`TagFamilyError` says the valid range)."""
    n = family_size(name)
    if not 0 <= int(tag_id) < n:
        raise TagFamilyError(f"tag family {family_name(name)} has ids 0..{n - 1}, not {tag_id}")
    return int(tag_id)


@cache
def marker_cells(name: str, tag_id: int) -> np.ndarray:
    """The pattern of tag ``tag_id``: ``[n + 2, n + 2]`` uint8 cells, 1 white and 0 black, row 0 at the top.

    The outer ring of cells is the black border; the white quiet zone a printed tag needs around it
    is not included. Read-only (cached).
    """
    import cv2

    check_tag_id(name, tag_id)
    side = marker_bits(name) + 2
    img = cv2.aruco.generateImageMarker(dictionary(name), int(tag_id), side, borderBits=1)
    cells = (img > 127).astype(np.uint8)
    cells.setflags(write=False)
    return cells


__all__ = [
    "FAMILIES",
    "TagFamilyError",
    "check_tag_id",
    "dictionary",
    "family_name",
    "family_size",
    "marker_bits",
    "marker_cells",
]
