"""The tags stage: fiducial tags found in a camera's stored images (``huron-data tags``).

- :mod:`.families`: the ArUco and AprilTag families (OpenCV's ``aruco`` dictionaries) by name;
- :mod:`.detect`: :class:`TagDetector`, tags and sub-pixel corners in one grey image;
- :mod:`.pose`: :func:`tag_pose`, a tag's pose from its corners through any camera model;
- :mod:`.pipeline`: :func:`run_tags`, the stage writing each episode's ``tag_detections``;
- :mod:`.table`: :func:`episode_tag_detections`, what chaining and the graph read (recorded, image or both).
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "FAMILIES": "huron_data.processors.tags.families",
    "TagDetection": "huron_data.processors.tags.detect",
    "TagDetector": "huron_data.processors.tags.detect",
    "TagPose": "huron_data.processors.tags.pose",
    "TagsOptions": "huron_data.processors.tags.options",
    "TagsReport": "huron_data.processors.tags.pipeline",
    "episode_tag_detections": "huron_data.processors.tags.table",
    "run_tags": "huron_data.processors.tags.pipeline",
    "tag_pose": "huron_data.processors.tags.pose",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
