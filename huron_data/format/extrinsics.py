"""Sensor extrinsics: a small transform tree from /tf_static or the profile (episode.json `extrinsics.edges`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from huron_data.geometry import se3_from_pose, se3_inverse


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> list[float]:
    """Quaternion (x, y, z, w) of roll, pitch, yaw (radians, fixed axes x-y-z)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return [
        float(sr * cp * cy - cr * sp * sy),
        float(cr * sp * cy + sr * cp * sy),
        float(cr * cp * sy - sr * sp * cy),
        float(cr * cp * cy + sr * sp * sy),
    ]


def normalize_edge(edge: dict[str, Any]) -> dict[str, Any]:
    """An extrinsic as {parent, child, xyz, quat} from a profile entry with ``quat`` or ``rpy``."""
    xyz = [float(v) for v in edge.get("xyz", [0.0, 0.0, 0.0])]
    if "quat" in edge:
        quat = [float(v) for v in edge["quat"]]
    else:
        quat = rpy_to_quat(*[float(v) for v in edge.get("rpy", [0.0, 0.0, 0.0])])
    return {
        "parent": str(edge["parent"]).lstrip("/"),
        "child": str(edge["child"]).lstrip("/"),
        "xyz": xyz,
        "quat": quat,
    }


class TransformTree:
    """Static transforms; ``lookup(a, b)`` gives T_a_b through the tree (None when unconnected)."""

    def __init__(self, edges: list[dict[str, Any]]) -> None:
        self.edges = [normalize_edge(e) for e in edges]
        self._adj: dict[str, list[tuple[str, np.ndarray]]] = {}
        for e in self.edges:
            t = se3_from_pose(e["xyz"], e["quat"])
            self._adj.setdefault(e["parent"], []).append((e["child"], t))
            self._adj.setdefault(e["child"], []).append((e["parent"], se3_inverse(t)))
        self._cache: dict[tuple[str, str], np.ndarray | None] = {}

    def lookup(self, a: str, b: str) -> np.ndarray | None:
        """T_a_b (4x4), composed through the tree; None when ``a`` and ``b`` are not connected."""
        a, b = a.lstrip("/"), b.lstrip("/")
        key = (a, b)
        if key in self._cache:
            return self._cache[key]
        result = np.eye(4) if a == b else None
        if result is None:
            stack = [(a, np.eye(4))]
            seen = {a}
            while stack:
                node, t = stack.pop()
                for nxt, t_edge in self._adj.get(node, []):
                    if nxt in seen:
                        continue
                    t_next = t @ t_edge
                    if nxt == b:
                        result = t_next
                        stack = []
                        break
                    seen.add(nxt)
                    stack.append((nxt, t_next))
        self._cache[key] = result
        return result
