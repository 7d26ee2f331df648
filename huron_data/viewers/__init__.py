"""Viewers of a converted dataset: an episode in Rerun (``huron-data view``).

The scene (:mod:`huron_data.viewers.scene`) reads what a viewer shows of one episode; the Rerun viewer
(:mod:`huron_data.viewers.rerun`) logs it. The Foxglove export (:mod:`huron_data.exports.foxglove`) draws on the
same scene; :mod:`huron_data.viewers.panorama` gives a dual-fisheye camera as a 2:1 panorama with its boxes mapped
through the camera model (``view --panorama``). Rerun is an optional dependency (``pip install 'huron-data[view]'``),
imported only when a view runs. :mod:`huron_data.viewers.window` declares the scene window every viewer's options
share (``--chain``, ``--start``, ``--end``, ``--small-images``, ``--trail``, ``--panorama``)::

    from huron_data.viewers import ViewOptions, run_view
    report = run_view("DATASET", ViewOptions(episodes=("episode_000",), sink="save", out="episode_000.rrd"))
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "EpisodeScene": "huron_data.viewers.scene",
    "ImageSize": "huron_data.viewers.window",
    "SceneWindow": "huron_data.viewers.window",
    "Sink": "huron_data.viewers.options",
    "ViewOptions": "huron_data.viewers.options",
    "ViewReport": "huron_data.viewers.rerun",
    "boxes_to_panorama": "huron_data.viewers.panorama",
    "default_sink": "huron_data.viewers.rerun",
    "log_episode": "huron_data.viewers.rerun",
    "render_panorama": "huron_data.viewers.panorama",
    "run_view": "huron_data.viewers.rerun",
    "track_color": "huron_data.viewers.scene",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
