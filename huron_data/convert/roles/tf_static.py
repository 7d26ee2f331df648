"""``tf_static``: the recording's static transforms, which become the episode's extrinsics (before the profile's)."""

from __future__ import annotations

from huron_data.convert.roles.base import RoleWriter
from huron_data.readers.recording import Message


class TfStaticWriter(RoleWriter):
    def add(self, msg: Message) -> int | None:
        for tr in self.decode(msg).transforms:
            t, r = tr.transform.translation, tr.transform.rotation
            self.ctx.static_edges.append(
                {
                    "parent": tr.header.frame_id,
                    "child": tr.child_frame_id,
                    "xyz": [t.x, t.y, t.z],
                    "quat": [r.x, r.y, r.z, r.w],
                }
            )
        return None
