"""Viewers of a converted dataset: an episode in Rerun (``huron-data view``).

The scene (:mod:`huron_data.viewers.scene`) reads what a viewer shows of one episode; the Rerun viewer
(:mod:`huron_data.viewers.rerun`) logs it. The Foxglove export (:mod:`huron_data.exports.foxglove`) draws on the
same scene; :mod:`huron_data.viewers.panorama` gives a dual-fisheye camera as a 2:1 panorama with its boxes mapped
through the camera model (``view --panorama``). Rerun is an optional dependency (``pip install 'huron-data[view]'``),
imported only when a view runs::

    from huron_data.viewers import ViewOptions, run_view
    report = run_view("DATASET", ViewOptions(episodes=("episode_000",), sink="save", out="episode_000.rrd"))
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

_LAZY = {
    "EpisodeScene": "huron_data.viewers.scene",
    "boxes_to_panorama": "huron_data.viewers.panorama",
    "render_panorama": "huron_data.viewers.panorama",
    "ViewOptions": "huron_data.viewers.rerun",
    "ViewReport": "huron_data.viewers.rerun",
    "default_sink": "huron_data.viewers.rerun",
    "log_episode": "huron_data.viewers.rerun",
    "run_view": "huron_data.viewers.rerun",
    "track_color": "huron_data.viewers.scene",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'huron_data.viewers' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_LAZY))
