"""Export to the training layout of visualnav-transformer (GNM, ViNT, NoMaD).

Their ``ViNT_Dataset`` reads, unmodified, the tree this package writes::

    OUT/
      huron_export.json             marker + provenance: format, options, source, counts, status
      README.md                     how it was made, how to point the training code at it
      data_config.yaml              the entry for vint_train/data/data_config.yaml (metric_waypoint_spacing)
      datasets.yaml                 the entry for config/{gnm,vint,nomad}.yaml -> datasets:
      samples.parquet               one row per exported image: segment, index, episode, frame, t_ns, pose
      <episode>_<k>/                one forward-moving trajectory segment (their "trajectory")
        0.jpg ... (T-1).jpg         the chosen camera at the export size, JPEG
        traj_data.pkl               {"position": float64 [T, 2], "yaw": float64 [T]} in the odometry frame
      splits/<name>/train/traj_names.txt   segment folder names, one a line (split by episode)
      splits/<name>/test/traj_names.txt

``plan`` samples and cuts (pure), ``view`` says what an image of a 360 degree camera is, ``write`` writes
segment folders and the files around them, ``options`` is :class:`GnmExportOptions`, and ``export`` is the
format's :class:`~huron_data.exports.target.ExportTarget` (:data:`GNM`) and its stage :func:`run_export_gnm`
(the export stage every format shares: resumable per episode, a failed episode recorded and the others
exported)::

    from huron_data.exports.gnm import GnmExportOptions, run_export_gnm
    report = run_export_gnm("DATASET", GnmExportOptions(out="OUT", rate=4.0, workers=4))
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "GNM": "huron_data.exports.gnm.export",
    "GnmExportOptions": "huron_data.exports.gnm.export",
    "GnmExportReport": "huron_data.exports.gnm.export",
    "SegmentInfo": "huron_data.exports.gnm.export",
    "DEFAULT_IMAGE_SIZES": "huron_data.exports.gnm.export",
    "DEFAULT_MIN_LENGTH": "huron_data.exports.gnm.export",
    "equivalent_command": "huron_data.exports.gnm.export",
    "run_export_gnm": "huron_data.exports.gnm.export",
    "EpisodeCounts": "huron_data.exports.gnm.plan",
    "SegmentPlan": "huron_data.exports.gnm.plan",
    "motion_steps": "huron_data.exports.gnm.plan",
    "plan_episode": "huron_data.exports.gnm.plan",
    "sample_by_time": "huron_data.exports.gnm.plan",
    "split_episodes": "huron_data.exports.gnm.plan",
    "waypoint_spacing": "huron_data.exports.gnm.plan",
    "JPEG_QUALITY": "huron_data.exports.gnm.write",
    "MARKER": "huron_data.exports.target",
    "export_image": "huron_data.exports.gnm.write",
    "read_traj_data": "huron_data.exports.gnm.write",
    "traj_data_bytes": "huron_data.exports.gnm.write",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
