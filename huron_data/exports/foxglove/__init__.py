"""``export --format foxglove``: one MCAP per episode with Foxglove's well-known schemas, and a layout.

The Foxglove app (and any MCAP reader) opens the files as they are::

    OUT/
      huron_export.json        marker + provenance: format, options, source, per-episode file, key and counts, status
      layout.json              a Foxglove layout: cameras with boxes on top, the 3D scene and the plots below
      README.md                how it was made and how to open it
      <episode>.mcap           the episode, chunked, with message and chunk indexes, a summary and CRCs

Topics (message time = log time ``t_ns``; protobuf with the schemas of ``foxglove-sdk``):

==========================  ===========================  ==============================================
topic                       schema                       what
==========================  ===========================  ==============================================
/camera/<camera>/image      foxglove.CompressedImage     the stored JPEG bytes, copied, not re-encoded (as recorded:
                                                         a dual-fisheye camera's raw two-lens image)
/camera/<camera>/boxes      foxglove.ImageAnnotations    per frame: the camera boxes of ``detections``, track ids
/camera/<camera>/panorama/  foxglove.CompressedImage,    with ``panorama``, per dual-fisheye camera: the frame as a
  image, boxes              foxglove.ImageAnnotations    2:1 equirectangular panorama, the boxes mapped into it
/scan                       foxglove.LaserScan           the ranges as recorded, in the laser frame
/tf                         foxglove.FrameTransforms     per odometry message: odom -> base_link
/tf_static                  foxglove.FrameTransforms     once: the extrinsics (base_link -> sensors)
/robot/path                 foxglove.PosesInFrame        once a second: the path so far (odom)
/pedestrians                foxglove.SceneUpdate         per tracked instant: a cylinder, id and trail per track
/ar/detections              foxglove.SceneUpdate         per AlvarMarkers message: the tags as cubes (base_link)
/ar/anchors, /graph, /chain foxglove.SceneUpdate         once: the chain anchors, the topological graph, a pair
/robot/velocity             huron.RobotVelocity (JSON)   v, omega from the odometry poses
/pedestrians/nearest        huron.NearestPedestrian      distance of the nearest pedestrian (m)
/bumper                     huron.Bumper (JSON)          left, right pressed
==========================  ===========================  ==============================================

The export stage every format shares (:mod:`huron_data.exports.target`) runs it: one task per episode on the one
runner writes the episode under ``OUT/.staging`` with the foxglove-sdk MCAP writer (Rust), fsyncs it and renames
it into place (:mod:`.episode`); the marker lists it with the key of the options and of its source, so a second
run skips it (``unchanged``), and says ``complete`` only when every episode is there; a failed episode leaves no
file and the others are exported.

The messages are not built one by one as SDK objects (that cost ten times the copy of the images): a minute of
each stream at a time is encoded in bulk, NumPy column by column (:mod:`.streams`, :mod:`.writer`, over
:mod:`huron_data.exports.foxglove_messages` and :mod:`huron_data.exports.foxglove_wire`), into the very bytes the
SDK's encoder writes, and logged on raw SDK channels that carry the SDK's own ``foxglove.*`` schemas; an image is
a small head around its stored bytes, made as it is logged. The one-off messages are the SDK's (:mod:`.static`);
the layout is :mod:`.layout`'s.
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "COMPRESSIONS": "huron_data.exports.foxglove.options",
    "EXPORT_FORMAT": "huron_data.exports.foxglove.options",
    "JSON_SCHEMAS": "huron_data.exports.foxglove.options",
    "LAYOUT": "huron_data.exports.foxglove.options",
    "FoxgloveExportOptions": "huron_data.exports.foxglove.options",
    "import_foxglove": "huron_data.exports.foxglove.options",
    "FOXGLOVE": "huron_data.exports.foxglove.export",
    "FoxgloveExportReport": "huron_data.exports.foxglove.export",
    "equivalent_command": "huron_data.exports.foxglove.export",
    "run_export_foxglove": "huron_data.exports.foxglove.export",
    "EpisodeWriter": "huron_data.exports.foxglove.writer",
    "write_episode": "huron_data.exports.foxglove.writer",
    "foxglove_layout": "huron_data.exports.foxglove.layout",
    "MARKER": "huron_data.exports.target",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
