"""The one-off messages of an episode's MCAP (the extrinsics, the chain anchors, the topological graph, a chained
pair): built with the Foxglove SDK's message classes and encoded by the SDK, one message each."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from huron_data.geometry import matrix_to_quat
from huron_data.viewers.scene import ODOM_FRAME, EpisodeScene


class Messages:
    """Builders of the one-off Foxglove messages of an episode (the SDK's message classes, imported once; the SDK
    encodes them): the extrinsics, the anchors, the graph and the chain, one message each, at the scene's start."""

    def __init__(self, fg: Any):
        self.fm = fg.messages

    def ts(self, t_ns: int) -> Any:
        t = int(t_ns)
        return self.fm.Timestamp(sec=t // 1_000_000_000, nsec=t % 1_000_000_000)

    def color(self, rgb: tuple[int, int, int], a: float = 1.0) -> Any:
        return self.fm.Color(r=rgb[0] / 255.0, g=rgb[1] / 255.0, b=rgb[2] / 255.0, a=a)

    def pose(self, xyz: Any, quat: Any = (0.0, 0.0, 0.0, 1.0)) -> Any:
        fm = self.fm
        return fm.Pose(
            position=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            orientation=fm.Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
        )

    def planar_pose(self, x: float, y: float, yaw: float, z: float = 0.0) -> Any:
        return self.pose((x, y, z), (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)))

    def transform(self, t_ns: int, parent: str, child: str, xyz: Any, quat: Any) -> Any:
        fm = self.fm
        return fm.FrameTransform(
            timestamp=self.ts(t_ns),
            parent_frame_id=parent,
            child_frame_id=child,
            translation=fm.Vector3(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=fm.Quaternion(x=float(quat[0]), y=float(quat[1]), z=float(quat[2]), w=float(quat[3])),
        )

    def line(
        self,
        pts: np.ndarray,
        rgb: tuple[int, int, int],
        thickness: float = 0.04,
        z: float = 0.02,
        kind: str = "LineStrip",
    ) -> Any:
        fm = self.fm
        return fm.LinePrimitive(
            type=getattr(fm.LinePrimitiveLineType, kind),
            thickness=thickness,
            pose=self.pose((0, 0, 0)),
            color=self.color(rgb),
            points=[fm.Point3(x=float(p[0]), y=float(p[1]), z=z) for p in pts],
        )

    def text(self, xyz: Any, text: str, rgb: tuple[int, int, int] = (255, 255, 255), size: float = 14.0) -> Any:
        return self.fm.TextPrimitive(
            pose=self.pose(xyz), billboard=True, font_size=size, scale_invariant=True, color=self.color(rgb), text=text
        )

    # ---------------------------------------------------------------- the one-off messages

    def tf_static(self, s: EpisodeScene) -> Any:
        """/tf_static: the extrinsics (base_link -> sensors)."""
        t0 = s.lo_ns
        return self.fm.FrameTransforms(
            transforms=[self.transform(t0, f.parent, f.child, f.xyz, f.quat) for f in s.sensor_frames]
        )

    def anchors(self, s: EpisodeScene) -> Any:
        """/ar/anchors: the chain anchors as cubes with their tag and pass (odom)."""
        m, fm, t0 = self, self.fm, s.lo_ns
        entities = []
        for a in s.anchors:
            T = a["T_odom_tag"]
            q = matrix_to_quat(T[:3, :3])
            entities.append(
                fm.SceneEntity(
                    timestamp=m.ts(t0),
                    frame_id=ODOM_FRAME,
                    id=f"anchor/{a['tag_id']}/{a['pass_index']}",
                    cubes=[
                        fm.CubePrimitive(
                            pose=m.pose(T[:3, 3], q),
                            size=fm.Vector3(x=0.25, y=0.25, z=0.02),
                            color=m.color((250, 200, 0)),
                        )
                    ],
                    texts=[
                        m.text(
                            T[:3, 3] + [0, 0, 0.3],
                            f"anchor tag {a['tag_id']} pass {a['pass_index']}",
                            (250, 200, 0),
                        )
                    ],
                )
            )
        return fm.SceneUpdate(entities=entities)

    def graph(self, s: EpisodeScene, g: dict[str, Any]) -> Any:
        """/graph: the topological graph ``g`` of the scene, its nodes as spheres and its edges as lines (odom)."""
        m, fm, t0 = self, self.fm, s.lo_ns
        pos = {int(n): g["xy"][i] for i, n in enumerate(g["node"])}
        pts = np.array([p for a, b in g["edges"] for p in (pos[int(a)], pos[int(b)])]).reshape(-1, 2)
        return fm.SceneUpdate(
            entities=[
                fm.SceneEntity(
                    timestamp=m.ts(t0),
                    frame_id=ODOM_FRAME,
                    id="graph",
                    spheres=[
                        fm.SpherePrimitive(
                            pose=m.pose((x, y, 0.05)),
                            size=fm.Vector3(x=0.15, y=0.15, z=0.15),
                            color=m.color((120, 120, 220)),
                        )
                        for x, y in g["xy"]
                    ],
                    lines=[m.line(pts, (120, 120, 220), kind="LineList")] if len(pts) else [],
                )
            ]
        )

    def chain(self, s: EpisodeScene, c: Any) -> Any:
        """/chain: the chained pair ``c`` of the scene, its two poses as arrows, both paths, the tag, the subgoal."""
        m, fm, t0 = self, self.fm, s.lo_ns
        subgoal = f"subgoal: T_gt {c.T_gt[0]:.2f}, {c.T_gt[1]:.2f} m, {np.degrees(c.T_gt[2]):.0f} deg"
        arrows = [
            fm.ArrowPrimitive(
                pose=m.planar_pose(p[0], p[1], p[2], 0.1),
                shaft_length=0.5,
                shaft_diameter=0.06,
                head_length=0.2,
                head_diameter=0.15,
                color=m.color(rgb),
            )
            for p, rgb in ((c.current_pose, (44, 160, 44)), (c.subgoal_pose, (214, 39, 40)))
        ]
        return fm.SceneUpdate(
            entities=[
                fm.SceneEntity(
                    timestamp=m.ts(t0),
                    frame_id=ODOM_FRAME,
                    id=f"chain/{c.pair_id}",
                    arrows=arrows,
                    lines=[
                        m.line(c.current_path[:, :2], (31, 119, 180)),
                        m.line(c.goal_path[:, :2], (255, 127, 14)),
                    ],
                    spheres=[
                        fm.SpherePrimitive(
                            pose=m.pose((c.tag_xy[0], c.tag_xy[1], 0.3)),
                            size=fm.Vector3(x=0.25, y=0.25, z=0.25),
                            color=m.color((250, 200, 0)),
                        )
                    ],
                    texts=[
                        m.text((c.subgoal_pose[0], c.subgoal_pose[1], 0.5), subgoal),
                        m.text((c.current_pose[0], c.current_pose[1], 0.5), f"current (chain {c.pair_id})"),
                    ],
                )
            ]
        )


__all__ = ["Messages"]
