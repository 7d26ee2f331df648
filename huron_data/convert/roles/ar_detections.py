"""``ar_detections``: tag detections into the ``ar_detections`` table, one row per tag.

Three published inputs, each with its definition shipped in ``schemas/msg`` (no ROS install needed):

* ``ar_track_alvar_msgs/AlvarMarkers`` (HuRoN): a pose and a confidence per marker;
* ``fiducial_msgs/FiducialTransformArray`` (aruco_detect): a transform per fiducial; ``confidence`` is 0
  (aruco_detect publishes errors, not a confidence);
* ``apriltag_ros/AprilTagDetectionArray`` (ROS 1 apriltag_ros): a pose per standalone tag or bundle; a bundle
  is one row under the first id of the bundle (its pose is the bundle's), ``confidence`` 0.

Each marker keeps its pose in the frame it was published in (``s*``) and gets its
pose in ``base_link`` (``b*``) through the episode's extrinsics, which are only
settled once every message is read (``/tf_static`` may come late): markers are
collected while reading and written when the writer finishes.
"""

from __future__ import annotations

from huron_data.convert.roles.base import BASE_FRAME, EpisodeContext, EpisodeParts, RoleWriter, stamp_ns
from huron_data.geometry import matrix_to_quat, se3_from_pose
from huron_data.readers.profile import RoleBinding
from huron_data.readers.recording import Message


class ArDetectionsWriter(RoleWriter):
    table = "ar_detections"

    def __init__(self, ctx: EpisodeContext, binding: RoleBinding) -> None:
        super().__init__(ctx, binding)
        self.markers: list[tuple] = []

    def add(self, msg: Message) -> int | None:
        decoded = self.decode(msg)
        stamp = stamp_ns(decoded.header)
        if msg.msgtype.endswith("FiducialTransformArray"):
            for f in decoded.transforms:
                p, q = f.transform.translation, f.transform.rotation
                self.markers.append(
                    (msg.t_ns, stamp, decoded.header.frame_id, int(f.fiducial_id), 0, p.x, p.y, p.z, q.x, q.y, q.z, q.w)
                )
            return stamp
        if msg.msgtype.endswith("AprilTagDetectionArray"):
            for d in decoded.detections:
                ids = [int(i) for i in d.id]
                if not ids:
                    continue
                frame = d.pose.header.frame_id or decoded.header.frame_id
                p, q = d.pose.pose.pose.position, d.pose.pose.pose.orientation
                d_stamp = stamp_ns(d.pose.header) or stamp
                self.markers.append((msg.t_ns, d_stamp, frame, ids[0], 0, p.x, p.y, p.z, q.x, q.y, q.z, q.w))
            return stamp
        for m in decoded.markers:
            frame = m.pose.header.frame_id or m.header.frame_id or decoded.header.frame_id
            m_stamp = stamp_ns(m.pose.header) or stamp_ns(m.header) or stamp
            p, q = m.pose.pose.position, m.pose.pose.orientation
            self.markers.append(
                (msg.t_ns, m_stamp, frame, int(m.id), int(m.confidence), p.x, p.y, p.z, q.x, q.y, q.z, q.w)
            )
        return stamp

    def finish(self, parts: EpisodeParts) -> None:
        default_frame = self.ctx.profile.ar_detections.get("frame_id")
        for t_ns, stamp, frame, tag_id, conf, x, y, z, qx, qy, qz, qw in self.markers:
            frame = (frame or default_frame or "").lstrip("/")
            t_base_sensor = parts.transforms.lookup(BASE_FRAME, frame) if frame else None
            row = {
                "t_ns": t_ns,
                "stamp_ns": stamp,
                "frame_id": frame,
                "tag_id": tag_id,
                "confidence": conf,
                "sx": x,
                "sy": y,
                "sz": z,
                "sqx": qx,
                "sqy": qy,
                "sqz": qz,
                "sqw": qw,
            }
            if t_base_sensor is not None:
                t_base_tag = t_base_sensor @ se3_from_pose([x, y, z], [qx, qy, qz, qw])
                bq = matrix_to_quat(t_base_tag[:3, :3])
                row.update(
                    bx=t_base_tag[0, 3],
                    by=t_base_tag[1, 3],
                    bz=t_base_tag[2, 3],
                    bqx=bq[0],
                    bqy=bq[1],
                    bqz=bq[2],
                    bqw=bq[3],
                )
            self.rows.append(row)
        super().finish(parts)
