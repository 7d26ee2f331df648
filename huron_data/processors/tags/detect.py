"""Finding fiducial tags in one image: OpenCV's ``aruco`` detector, a second decoding pass and edge-fitted corners.

:class:`TagDetector` runs in three steps:

1. **Candidates and ids**: ``cv2.aruco.ArucoDetector`` (its quads and its decoding) on the grey image and,
   with ``upsample`` > 1, on the image enlarged that many times, which finds tags of about two pixels per
   cell that the detector's thresholds miss at the recorded size.
2. **Second decoding pass**: the quads the detector rejected are sampled again through their homography,
   three by three points in the middle of each cell, against a threshold half-way between the tag's own
   black border and the white ring around it; ``Dictionary.identify`` reads the bits with the same error
   correction. Small, blurred or JPEG-damaged tags are found here.
3. **Corners**: a tag at least :data:`SUBPIX_MIN_SIDE_PX` wide gets ``cv2.cornerSubPix`` (its sides
   are long enough for lens distortion to bend them). On a smaller tag each side of the quad is
   re-measured from the image, where the intensity along the side's normal crosses half-way between the
   black border and the white paper (sub-pixel, bilinear), at one point per pixel of the side; a line
   fitted to those points (twice, the second time without the points more than half a pixel off) gives
   the side, and two sides meet in a corner. A side with too few points keeps the detector's corner.

Corners are in the camera models' convention (pixel ``i`` spans ``[i, i + 1)``, see
:mod:`huron_data.cameras.models`): OpenCV's plus one half. They go round the tag as printed: top-left,
top-right, bottom-right, bottom-left, whatever the tag's rotation in the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from huron_data.processors.tags.families import dictionary, family_name, marker_bits

EDGE_SEARCH_PX = 2.5  # how far across a side its edge is looked for
EDGE_STEP_PX = 0.25
MIN_CONTRAST = 12.0  # grey levels between the black border and the white paper for an edge point to count
MAX_CORNER_SHIFT_PX = 3.0  # refined corners further than this from the detector's are not trusted
# tags at least this wide get OpenCV's corner refinement instead: their sides are long enough for lens
# distortion to bend them, which a straight edge fit would turn into a corner error
SUBPIX_MIN_SIDE_PX = 40.0
SUBPIX_WINDOW_PX = 5


@dataclass(frozen=True)
class TagDetection:
    """One tag in one image: its id, its corners ``[4, 2]`` (models' pixel convention) and how it was found."""

    tag_id: int
    corners: np.ndarray
    second_pass: bool = False  # found by the second decoding pass, not by the aruco detector
    refined: int = 4  # sides whose edge was fitted (the rest keep the detector's lines)

    @property
    def side_px(self) -> float:
        """The shortest side of the tag in the image, in pixels."""
        c = self.corners
        return float(min(np.linalg.norm(c[i] - c[(i + 1) % 4]) for i in range(4)))


class TagDetector:
    """Tags of ``family`` in grey images (``uint8 [H, W]``); see the module docstring for the steps.

    ``upsample`` (1, 2, 3): also detect on the image enlarged that many times (about ``upsample**2`` times
    the work); ``second_pass``: decode the quads the aruco detector rejected; ``refine_edges``: fit the
    corners to the tag's edges (else OpenCV's sub-pixel corner refinement).
    """

    def __init__(self, family: str, *, upsample: int = 1, second_pass: bool = True, refine_edges: bool = True):
        import cv2

        self.family = family_name(family)
        self.upsample = int(upsample)
        self.second_pass = bool(second_pass)
        self.refine_edges = bool(refine_edges)
        self.dictionary = dictionary(self.family)
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_NONE if refine_edges else cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(self.dictionary, params)
        self._cells = marker_bits(self.family) + 2
        k = np.array([0.3, 0.5, 0.7])
        grid = (np.arange(-1, self._cells + 1)[:, None] + k[None, :]).ravel()
        gx, gy = np.meshgrid(grid, grid)
        self._grid = np.stack([gx.ravel(), gy.ravel(), np.ones(gx.size)], axis=1)  # cell samples, homogeneous

    def detect(self, gray: np.ndarray) -> list[TagDetection]:
        """The tags in ``gray`` (one per id and place; an id seen twice in one image is kept twice)."""
        import cv2

        if gray.ndim != 2 or gray.dtype != np.uint8:
            raise ValueError(f"TagDetector.detect takes a grey uint8 image [H, W], got {gray.dtype} {gray.shape}")
        found: list[tuple[int, np.ndarray, bool]] = []
        grayf: np.ndarray | None = None
        for scale in (1, self.upsample) if self.upsample > 1 else (1,):
            img = gray if scale == 1 else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
            corners, ids, rejected = self._detector.detectMarkers(img)
            quads = [(int(i), c.reshape(4, 2).astype(np.float64), False) for i, c in zip(_ids(ids), corners)]
            if self.second_pass and rejected:
                imgf = img.astype(np.float32)
                for c in rejected:
                    q = c.reshape(4, 2).astype(np.float64)
                    hit = self._decode(imgf, q)
                    if hit is not None:
                        quads.append(hit)
            for tag_id, q, second in quads:
                found.append((tag_id, (q + 0.5) / scale - 0.5, second))  # back to the image's pixels
        found = _distinct(found)
        if not found:
            return []
        out = []
        for tag_id, q, second in found:
            refined = 0
            if self.refine_edges:
                side = min(float(np.linalg.norm(q[i] - q[(i + 1) % 4])) for i in range(4))
                if side >= SUBPIX_MIN_SIDE_PX:
                    q = _corner_subpix(gray, q)
                    refined = 4
                else:
                    if grayf is None:
                        grayf = gray.astype(np.float32)
                    q2, refined = refine_corners(grayf, q)
                    if refined and np.abs(q2 - q).max() <= MAX_CORNER_SHIFT_PX:
                        q = q2
                    else:
                        refined = 0
            out.append(TagDetection(tag_id, q + 0.5, second, refined))
        return out

    def _decode(self, imgf: np.ndarray, quad: np.ndarray) -> tuple[int, np.ndarray, bool] | None:
        """(id, corners in the tag's order, True) of a rejected quad whose cells read as a tag, else None."""
        import cv2

        n = self._cells
        src = np.array([[0, 0], [n, 0], [n, n], [0, n]], np.float32)
        try:
            H = cv2.getPerspectiveTransform(src, quad.astype(np.float32))
        except cv2.error:
            return None
        p = self._grid @ H.T
        if np.any(np.abs(p[:, 2]) < 1e-9):
            return None
        xy = (p[:, :2] / p[:, 2:]).astype(np.float32)
        side = 3 * (n + 2)
        vals = cv2.remap(
            imgf,
            xy[:, 0].reshape(side, side),
            xy[:, 1].reshape(side, side),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        )
        cells = vals.reshape(n + 2, 3, n + 2, 3).mean(axis=(1, 3))
        white = np.concatenate([cells[0, :], cells[-1, :], cells[1:-1, 0], cells[1:-1, -1]])
        black = np.concatenate([cells[1, 1:-1], cells[-2, 1:-1], cells[2:-2, 1], cells[2:-2, -2]])
        w, b = float(np.median(white)), float(np.median(black))
        if w - b < MIN_CONTRAST:
            return None
        bits = (cells[2:-2, 2:-2] > 0.5 * (w + b)).astype(np.uint8)
        ok, idx, rotation = self.dictionary.identify(bits, 0.6)
        if not ok:
            return None
        # the cells read in the quad's order were the tag turned ``rotation`` quarter turns: start at its top-left
        return int(idx), np.roll(quad, int(rotation), axis=0), True


def _ids(ids: np.ndarray | None) -> list[int]:
    return [] if ids is None else [int(i) for i in np.asarray(ids).reshape(-1)]


def _distinct(found: list[tuple[int, np.ndarray, bool]]) -> list[tuple[int, np.ndarray, bool]]:
    """One detection per tag and place: of two with the same id whose centres are closer than a third of the
    side, the first (the aruco detector's, the recorded size's) is kept."""
    kept: list[tuple[int, np.ndarray, bool]] = []
    for tag_id, q, second in found:
        c = q.mean(axis=0)
        side = float(np.linalg.norm(q[0] - q[1]))
        if any(t == tag_id and np.linalg.norm(k.mean(axis=0) - c) < side / 3 for t, k, _ in kept):
            continue
        kept.append((tag_id, q, second))
    return kept


def _corner_subpix(gray: np.ndarray, quad: np.ndarray) -> np.ndarray:
    """``quad`` with each corner moved by ``cv2.cornerSubPix`` (as the aruco detector's own refinement)."""
    import cv2

    pts = quad.astype(np.float32).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    cv2.cornerSubPix(gray, pts, (SUBPIX_WINDOW_PX, SUBPIX_WINDOW_PX), (-1, -1), criteria)
    return pts.reshape(4, 2).astype(np.float64)


def refine_corners(grayf: np.ndarray, quad: np.ndarray) -> tuple[np.ndarray, int]:
    """``quad`` ``[4, 2]`` (OpenCV's pixel convention) with its corners moved to where the fitted edges meet;
    also how many of the four sides could be fitted (a corner moves only when both its sides were)."""
    import cv2

    centre = quad.mean(axis=0)
    offs = np.arange(-EDGE_SEARCH_PX, EDGE_SEARCH_PX + 1e-9, EDGE_STEP_PX)
    lines: list[tuple[np.ndarray, np.ndarray] | None] = []
    for i in range(4):
        a, b = quad[i], quad[(i + 1) % 4]
        e = b - a
        length = float(np.linalg.norm(e))
        if length < 4.0:
            lines.append(None)
            continue
        t = e / length
        n = np.array([t[1], -t[0]])
        if np.dot(n, 0.5 * (a + b) - centre) < 0:
            n = -n  # outward: from the black border to the white paper
        s = np.linspace(0.12, 0.88, max(6, int(length)))
        pts = a[None, :] + s[:, None] * e[None, :]
        samples = pts[:, None, :] + offs[None, :, None] * n[None, None, :]
        prof = cv2.remap(
            grayf,
            samples[..., 0].astype(np.float32),
            samples[..., 1].astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REPLICATE,
        ).astype(np.float64)
        mid = len(offs) // 2
        dark, bright = prof[:, : mid + 1].min(axis=1), prof[:, mid:].max(axis=1)
        rel = prof - 0.5 * (dark + bright)[:, None]
        up = (rel[:, :-1] < 0) & (rel[:, 1:] >= 0)  # dark -> bright crossings
        dist = np.where(up, np.abs(offs[None, :-1] + 0.5 * EDGE_STEP_PX), np.inf)
        j = np.argmin(dist, axis=1)
        rows = np.arange(len(j))
        good = np.isfinite(dist[rows, j]) & (bright - dark >= MIN_CONTRAST)
        if good.sum() < 4:
            lines.append(None)
            continue
        j, rows = j[good], rows[good]
        r0, r1 = rel[rows, j], rel[rows, j + 1]
        off = offs[j] + EDGE_STEP_PX * (-r0 / (r1 - r0))
        edge = pts[rows] + off[:, None] * n[None, :]
        weight = (bright - dark)[rows]
        lines.append(_fit_line(edge, weight))
    out = quad.copy()
    for i in range(4):
        l1, l2 = lines[(i - 1) % 4], lines[i]
        if l1 is None or l2 is None:
            continue
        (m1, d1), (m2, d2) = l1, l2
        a = np.array([d1, -d2]).T
        if abs(np.linalg.det(a)) < 1e-6:
            continue
        ts = np.linalg.solve(a, m2 - m1)
        out[i] = m1 + ts[0] * d1
    return out, sum(x is not None for x in lines)


def _fit_line(points: np.ndarray, weight: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(a point, the unit direction) of the weighted total-least-squares line through ``points``, fitted again
    without the points more than half a pixel from the first fit."""
    keep = np.ones(len(points), dtype=bool)
    for _ in range(2):
        p, w = points[keep], weight[keep]
        if len(p) < 4:
            return None
        m = (p * w[:, None]).sum(axis=0) / w.sum()
        c = ((p - m).T * w) @ (p - m)
        d = np.linalg.eigh(c)[1][:, 1]
        resid = np.abs((points - m) @ np.array([-d[1], d[0]]))
        keep = resid <= 0.5
    return m, d


__all__ = ["TagDetection", "TagDetector", "refine_corners"]
