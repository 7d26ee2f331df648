"""SSD box decoding in numpy: anchors, box coder and non-maximum suppression.

Matches the TensorFlow Object Detection API defaults used by the SSDLite
MobileNetV2 graphs (``ssd_anchor_generator``: min_scale 0.2, max_scale 0.95,
aspect ratios 1, 2, 1/2, 3, 1/3, an extra interpolated square anchor and three
anchors in the lowest layer; ``faster_rcnn_box_coder`` with scales 10, 10, 5, 5;
sigmoid scores).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

ASPECTS = (1.0, 2.0, 0.5, 3.0, 1.0 / 3.0)


def ssd_anchors(
    feature_sizes: Sequence[int],
    min_scale: float = 0.2,
    max_scale: float = 0.95,
    aspects: Sequence[float] = ASPECTS,
) -> np.ndarray:
    """Anchors [N, 4] (ycenter, xcenter, h, w) in normalised image units, in the graph's (y, x, anchor) order."""
    k = len(feature_sizes)
    scales = [min_scale + (max_scale - min_scale) * i / (k - 1) for i in range(k)] + [1.0]
    out = []
    for layer, size in enumerate(feature_sizes):
        if layer == 0:
            spec = [(0.1, 1.0), (scales[0], 2.0), (scales[0], 0.5)]
        else:
            spec = [(scales[layer], a) for a in aspects] + [(np.sqrt(scales[layer] * scales[layer + 1]), 1.0)]
        hw = np.array([[s / np.sqrt(a), s * np.sqrt(a)] for s, a in spec])
        c = (np.arange(size) + 0.5) / size
        cy, cx = np.meshgrid(c, c, indexing="ij")
        centres = np.stack([cy, cx], axis=-1).reshape(-1, 1, 2)
        a = np.concatenate(
            [
                np.broadcast_to(centres, (size * size, len(spec), 2)),
                np.broadcast_to(hw[None], (size * size, len(spec), 2)),
            ],
            axis=-1,
        )
        out.append(a.reshape(-1, 4))
    return np.concatenate(out, axis=0)


def decode_boxes(
    encodings: np.ndarray, anchors: np.ndarray, scales: Sequence[float] = (10.0, 10.0, 5.0, 5.0)
) -> np.ndarray:
    """Box encodings [N, 4] (ty, tx, th, tw) to boxes [N, 4] (ymin, xmin, ymax, xmax)."""
    ty, tx, th, tw = (encodings[:, i] / scales[i] for i in range(4))
    ya, xa, ha, wa = anchors.T
    yc, xc = ty * ha + ya, tx * wa + xa
    h, w = np.exp(th) * ha, np.exp(tw) * wa
    return np.stack([yc - h / 2, xc - w / 2, yc + h / 2, xc + w / 2], axis=1)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float = 0.5, max_out: int = 100) -> np.ndarray:
    """Indices kept by greedy non-maximum suppression (boxes [N, 4] as x0, y0, x1, y1)."""
    order = np.argsort(-scores)
    keep: list[int] = []
    area = np.maximum(boxes[:, 2] - boxes[:, 0], 0) * np.maximum(boxes[:, 3] - boxes[:, 1], 0)
    while len(order) and len(keep) < max_out:
        i = int(order[0])
        keep.append(i)
        rest = order[1:]
        xx0 = np.maximum(boxes[i, 0], boxes[rest, 0])
        yy0 = np.maximum(boxes[i, 1], boxes[rest, 1])
        xx1 = np.minimum(boxes[i, 2], boxes[rest, 2])
        yy1 = np.minimum(boxes[i, 3], boxes[rest, 3])
        inter = np.maximum(xx1 - xx0, 0) * np.maximum(yy1 - yy0, 0)
        iou = inter / np.maximum(area[i] + area[rest] - inter, 1e-9)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)
