"""What of an episode a viewer shows, declared once for every viewer: the chained pair to draw, the time window,
the image copies, the pedestrian trail and the panorama switch.

:class:`SceneWindow` is the options base that ``huron-data view`` (:class:`~huron_data.viewers.options.ViewOptions`)
and ``huron-data export --format foxglove`` inherit, so both take the same fields under the same flags (``--chain``,
``--start``, ``--end``, ``--small-images``, ``--trail``, ``--panorama``) with the same defaults and checks. Its
fields are keyword-only, so a subclass may add fields without defaults (an export's ``out``).

Nothing here imports a viewer library or reads a dataset.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from huron_data.options import Choice, option
from huron_data.stage import StageOptions


class ImageSize(Choice):
    """The stored image copies a viewer shows: the full-size images or the training-size copies."""

    FULL = "full"
    SMALL = "small"


def is_whole(value: Any) -> bool:
    """An ``int`` that is not a ``bool``."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """An ``int`` or ``float`` that is not a ``bool``."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True, kw_only=True)
class SceneWindow(StageOptions):
    """The chained pair ``chain`` (drawn in its episodes), the window ``[start_s, end_s)`` in seconds from each
    episode's start, ``images`` ``full`` or ``small`` (the training-size copies), pedestrian trails of ``trail_s``
    seconds and, with ``panorama``, each dual-fisheye camera also as a 2:1 equirectangular panorama."""

    chain: int | None = option(
        None, minimum=0, metavar="ID", help="Also draw this chained pair (pair_id of derived/chain_pairs)."
    )
    start_s: float | None = option(
        None, flag="--start", minimum=0.0, metavar="S", help="Start this many seconds after the episode start."
    )
    end_s: float | None = option(
        None, flag="--end", minimum=0.0, metavar="S", help="End this many seconds after the episode start."
    )
    images: ImageSize = option(
        ImageSize.FULL,
        flag="--small-images",
        takes_no_value=True,
        flag_value=ImageSize.SMALL,
        help="The training-size image copies instead of the full-size ones.",
    )
    trail_s: float = option(2.0, flag="--trail", minimum=0.0, help="Seconds of pedestrian trail to draw.")
    panorama: bool = option(
        False,
        help="Also show each dual-fisheye camera as a 2:1 equirectangular panorama, its boxes mapped through the "
        "lens model.",
    )

    def validate(self) -> None:
        if self.chain is not None and (not is_whole(self.chain) or self.chain < 0):
            self.fail("chain", f"must be a pair id >= 0 of derived/chain_pairs, not {self.chain!r}")
        if self.start_s is not None and (not is_number(self.start_s) or not self.start_s >= 0):
            self.fail("start_s", f"must be >= 0 s from the episode start, not {self.start_s!r}")
        if self.end_s is not None and (not is_number(self.end_s) or not self.end_s > (self.start_s or 0.0)):
            self.fail("end_s", f"must be after the start ({self.start_s or 0:g} s), not {self.end_s!r}")
        if not is_number(self.trail_s) or not self.trail_s >= 0:
            self.fail("trail_s", f"must be >= 0 s, not {self.trail_s!r}")
        if not isinstance(self.panorama, bool):
            self.fail("panorama", f"must be True or False, not {self.panorama!r}")


__all__ = ["ImageSize", "SceneWindow", "is_number", "is_whole"]
