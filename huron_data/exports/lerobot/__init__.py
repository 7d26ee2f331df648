"""Export to a LeRobot v3.0 dataset (what LeRobot's ``LeRobotDataset`` reads)::

    OUT/
      meta/info.json                          codebase_version v3.0, fps, features (dtype, shape, names), chunking
      meta/stats.json                         per feature: min, max, mean, std, count, q01 q10 q50 q90 q99
      meta/tasks.parquet                      task text -> task_index
      meta/episodes/chunk-000/file-000.parquet  per episode: length, tasks, data rows, video file and time span
      data/chunk-000/file-000.parquet         one row per step (files roll over at 100 MB)
      videos/<key>/chunk-000/file-000.mp4     per camera, the episodes one after another (files roll over at 200 MB)
      README.md                               the dataset card
      huron_export.json                       what huron-data exported, from where, with which options, per episode
      .cache/<episode>/                       the episode's piece (videos, rows, image moments) a rerun reuses

Each episode is resampled onto a regular grid at ``fps`` (LeRobot frames are ``frame_index / fps`` apart):
a step takes, per camera, the frame nearest in time (the training-size copy when the dataset has one) and
the pose, ``v`` and ``omega`` interpolated at the step's time. Features:

``observation.images.<camera>``  video (H.264 or AV1, a keyframe every ``gop`` frames) of the frames as recorded:
                                 a dual-fisheye camera (the HuRoN RICOH THETA S) gives its raw two-lens image, an
                                 equirectangular one its panorama; the camera model is in the feature's ``info``
                                 (``camera.model``, ``camera.lenses``, ...: :func:`camera_info`)
``observation.state``            [x, y, yaw, v, omega]: odometry pose in the odom frame and derived velocities
``action``                       [v, omega]: the velocities the SACSoN policy predicts, derived from odometry
                                 (central differences of the poses, as the frames table holds them)
``observation.scan``             the nearest LiDAR scan (beams outside [range_min, range_max] as 0), when every
                                 exported episode has one with the same number of beams

The export stage every format shares (:mod:`huron_data.exports.target`) runs it: one task per episode encodes
its videos and writes its rows into its piece (``OUT/.cache/<episode>``, written under ``OUT/.staging`` and
renamed into place; an unchanged episode's piece is reused), the marker lists each episode as its piece is in
place, and the finish assembles the chunked files from the pieces (:mod:`.assemble`: each of ``meta/``,
``data/``, ``videos/`` exchanged with its older version in one step, the card last), then the marker says
``complete``. A kill leaves the earlier export or a marker that says ``incomplete`` over parts each of which is
whole; the rerun removes what the killed run left and completes, encoding only the episodes it did not finish.
The pieces stay beside the export (its videos twice on disk) so that a later run with other episodes or a
changed episode rewrites only what changed. A full disk is one :class:`~huron_data.errors.DiskFullError` line.

::

    from huron_data.exports.lerobot import LeRobotExportOptions, run_export_lerobot
    report = run_export_lerobot("DATASET", LeRobotExportOptions(out="OUT", fps=10, workers=2))
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "CODEBASE_VERSION": "huron_data.exports.lerobot.options",
    "CODECS": "huron_data.exports.lerobot.options",
    "LeRobotExportOptions": "huron_data.exports.lerobot.options",
    "LEROBOT": "huron_data.exports.lerobot.export",
    "LeRobotExportReport": "huron_data.exports.lerobot.export",
    "run_export_lerobot": "huron_data.exports.lerobot.export",
    "CameraPlan": "huron_data.exports.lerobot.plan",
    "EpisodePlan": "huron_data.exports.lerobot.plan",
    "camera_info": "huron_data.exports.lerobot.plan",
    "plan_episode": "huron_data.exports.lerobot.plan",
    "write_episode": "huron_data.exports.lerobot.episode",
    "MARKER": "huron_data.exports.target",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
