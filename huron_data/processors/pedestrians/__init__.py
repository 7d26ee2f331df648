"""Pedestrian trajectories from the cameras and the 2D LiDAR (``huron-data pedestrians``).

::

    from huron_data.processors.pedestrians import PedestrianOptions, run_pedestrians, extract_episode
    run_pedestrians("out", PedestrianOptions(detector="fused"), workers=2)
    ds.table("pedestrians", "episode_000")   # tracks, odom frame, smoothed
    ds.table("detections", "episode_000")    # every box / leg candidate and the track it fed

Detectors (:mod:`.detectors`, :mod:`.lidar`), placement (:mod:`.placement`),
tracking (:mod:`.tracker`), the per-episode and dataset runs (:mod:`.pipeline`),
scoring against synthetic ground truth (:mod:`.evaluate`) and the map plot
(:mod:`.plot`). See docs/PEDESTRIANS.md.
"""

from __future__ import annotations

from importlib import import_module

_LAZY = {
    "PedestrianOptions": "huron_data.processors.pedestrians.pipeline",
    "extract_episode": "huron_data.processors.pedestrians.pipeline",
    "run_pedestrians": "huron_data.processors.pedestrians.pipeline",
    "Box": "huron_data.processors.pedestrians.detectors",
    "Detector": "huron_data.processors.pedestrians.detectors",
    "make_detector": "huron_data.processors.pedestrians.detectors",
    "detect_people": "huron_data.processors.pedestrians.lidar",
    "MultiTracker": "huron_data.processors.pedestrians.tracker",
    "evaluate_episode": "huron_data.processors.pedestrians.evaluate",
    "plot_episode": "huron_data.processors.pedestrians.plot",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'huron_data.processors.pedestrians' has no attribute {name!r}")
