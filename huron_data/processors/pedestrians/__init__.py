"""Pedestrian trajectories from the cameras and the 2D LiDAR (``huron-data pedestrians``).

::

    from huron_data.processors.pedestrians import PedestriansOptions, run_pedestrians, extract_episode
    report = run_pedestrians("out", PedestriansOptions(detector="fused", workers=2))
    report.summary                           # pooled Table IV metrics, interactions
    ds.table("pedestrians", "episode_000")   # tracks, odom frame, smoothed
    ds.table("detections", "episode_000")    # every box / leg candidate and the track it fed

Detectors (:mod:`.detectors`, :mod:`.lidar`), placement (:mod:`.placement`),
tracking (:mod:`.tracker`), the options (:mod:`.options`), one episode
(:mod:`.extract`), the stage over a dataset (:mod:`.pipeline`), scoring against
synthetic ground truth (:mod:`.evaluate`) and the map plot (:mod:`.plot`).
See docs/PEDESTRIANS.md.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "Box": "huron_data.processors.pedestrians.detectors",
    "Detector": "huron_data.processors.pedestrians.detectors",
    "LidarOptions": "huron_data.processors.pedestrians.lidar",
    "MultiTracker": "huron_data.processors.pedestrians.tracker",
    "PedestriansOptions": "huron_data.processors.pedestrians.options",
    "PedestriansReport": "huron_data.processors.pedestrians.pipeline",
    "TrackerOptions": "huron_data.processors.pedestrians.tracker",
    "detect_people": "huron_data.processors.pedestrians.lidar",
    "evaluate_episode": "huron_data.processors.pedestrians.evaluate",
    "extract_episode": "huron_data.processors.pedestrians.extract",
    "make_detector": "huron_data.processors.pedestrians.detectors",
    "plot_episode": "huron_data.processors.pedestrians.plot",
    "run_pedestrians": "huron_data.processors.pedestrians.pipeline",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
