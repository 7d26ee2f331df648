"""``ar_detections``: tag detections into the ``ar_detections`` table, one row per tag.

Three published inputs, each with its definition shipped in ``schemas/msg`` (no ROS install needed):

* ``ar_track_alvar_msgs/AlvarMarkers`` (HuRoN): a pose and a confidence per marker;
* ``fiducial_msgs/FiducialTransformArray`` (aruco_detect): a transform per fiducial; ``confidence`` is 0
  (aruco_detect publishes errors, not a confidence);
* ``apriltag_ros/AprilTagDetectionArray`` (ROS 1 apriltag_ros): a pose per standalone tag or bundle; a bundle
  is one row under the first id of the bundle (its pose is the bundle's), ``confidence`` 0;
* ``apriltag_msgs/AprilTagDetectionArray`` (ROS 2 apriltag_ros): ids and corners, no pose. The node publishes
  each tag's pose on ``/tf`` instead, as the transform from the image's frame to ``<family>:<id>`` (e.g.
  ``tag36h11:3``) at the image's stamp; the writer reads those transforms from the recording when it
  finishes and poses each detection with the one of its stamp. ``confidence`` is the decision margin.
  Detections without their transform are counted in a warning (find the tags in the images instead with
  ``huron-data tags``).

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
        self.unposed: list[tuple] = []  # apriltag_msgs detections: (t_ns, stamp, frame, family, id, margin)

    def add(self, msg: Message) -> int | None:
        decoded = self.decode(msg)
        stamp = stamp_ns(decoded.header)
        if msg.msgtype.startswith("apriltag_msgs/"):
            for d in decoded.detections:
                margin = max(0, int(round(float(d.decision_margin))))
                self.unposed.append((msg.t_ns, stamp, decoded.header.frame_id, str(d.family), int(d.id), margin))
            return stamp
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

    def _pose_from_tf(self, parts: EpisodeParts) -> None:
        """Pose the apriltag_msgs detections with the recording's ``<family>:<id>`` transforms of their stamp."""
        tf_topics = [t for t, info in self.ctx.recording.topics.items() if info.msgtype == "tf2_msgs/msg/TFMessage"]
        wanted = {(stamp, f"{family}:{tag_id}") for _t, stamp, _f, family, tag_id, _m in self.unposed}
        poses: dict[tuple[int, str], tuple] = {}
        if tf_topics:
            for msg in self.ctx.recording.iter_messages(tf_topics):
                for tr in self.ctx.recording.deserialize(msg).transforms:  # type: ignore[attr-defined]
                    key = (stamp_ns(tr.header), str(tr.child_frame_id).lstrip("/"))
                    if key in wanted:
                        p, q = tr.transform.translation, tr.transform.rotation
                        poses[key] = (tr.header.frame_id, p.x, p.y, p.z, q.x, q.y, q.z, q.w)
        missing = 0
        for t_ns, stamp, frame, family, tag_id, margin in self.unposed:
            pose = poses.get((stamp, f"{family}:{tag_id}"))
            if pose is None:
                missing += 1
                continue
            self.markers.append((t_ns, stamp, pose[0] or frame, tag_id, margin, *pose[1:]))
        if missing:
            where = ", ".join(tf_topics) or "no TF topic in the recording"
            parts.warnings.append(
                f"{self.binding.topic}: {missing} of {len(self.unposed)} apriltag_msgs detections have no pose "
                f"(apriltag_msgs carries none; looked for the transforms <family>:<id> at their stamps on {where}); "
                "find the tags in the images with `huron-data tags`"
            )
        self.markers.sort(key=lambda m: m[0])

    def finish(self, parts: EpisodeParts) -> None:
        if self.unposed:
            self._pose_from_tf(parts)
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
