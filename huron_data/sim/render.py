"""Sensors of the synthetic robot: equirectangular, dual-fisheye and fisheye cameras by ray casting, 2D LiDAR.

Pixel conventions (integer pixel index = pixel centre, as OpenCV):

* equirectangular W x H: column ``u`` looks at bearing ``phi = (W/2 - u) * 2*pi/W``
  (counter-clockwise from the camera's +x, so u = W/2 is forward and columns grow to
  the right); row ``v`` looks at elevation ``(H/2 - v) * pi/H`` (v = H/2 the horizon).
* fisheye (equidistant): pixel (x, y) with ``r = hypot(x - cx, y - cy) = f * theta``,
  theta the angle from the optical axis (optical frame: z forward, x right, y down).
* dual fisheye (RICOH THETA S raw image): :class:`huron_data.cameras.models.DualFisheye`, whose
  pixels are continuous (pixel i spans [i, i + 1)); :class:`DualFisheyeCamera` remaps a panorama.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cache, lru_cache
from typing import TYPE_CHECKING, Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike

from huron_data.sim.world import Tag, World, cast_fan, cast_rays

if TYPE_CHECKING:
    from huron_data.cameras.models import CameraModel, DualFisheye

TWO_PI = 2.0 * np.pi

Colour = tuple[float, ...]
"""A colour as B, G, R fractions (pedestrians' clothes) or lighting gains per channel."""
Part = tuple[str, float, float, float, float, float, Colour]
"""A body part: (kind ``cyl`` or ``sph``, cx, cy, radius, z0, z1, colour)."""
FloorMark = tuple[float, float, float]
"""A low object drawn as a dark disc on the floor: (cx, cy, radius) in metres."""
# a band of rows of a remapped image: rows b0..b1, columns x0..x1, its two fixed-point maps (and for a dual
# fisheye the mask of its pixels that keep the background, or None)
FisheyeBand = tuple[int, int, int, int, np.ndarray, np.ndarray]
DualFisheyeBand = tuple[int, int, int, int, np.ndarray, np.ndarray, "np.ndarray | None"]


def _frac(a: np.ndarray) -> np.ndarray:
    return a - np.floor(a)


@dataclass(frozen=True)
class Figure:
    """A pedestrian to draw: world position, heading, gait phase (rad), height and clothing colours."""

    x: float
    y: float
    heading: float
    phase: float
    height: float
    shirt: Colour
    trousers: Colour
    skin: Colour
    hair: Colour
    speed: float = 0.0


def figure_parts(fig: Figure) -> list[Part]:
    """Body parts as (kind, cx, cy, radius, z0, z1, bgr): vertical cylinders ``cyl`` and spheres ``sph``."""
    k = fig.height / 1.75
    c, s = np.cos(fig.heading), np.sin(fig.heading)
    swing = np.sin(fig.phase) * min(1.0, fig.speed / 0.8)

    def at(fwd: float, lat: float) -> tuple[float, float]:
        return fig.x + c * fwd - s * lat, fig.y + s * fwd + c * lat

    parts: list[Part] = []
    for side in (1.0, -1.0):
        lx, ly = at(0.22 * k * swing * side, 0.09 * k * side)
        parts.append(("cyl", lx, ly, 0.065 * k, 0.0, 0.88 * k, fig.trousers))
        sx, sy = at(0.22 * k * swing * side + 0.03, 0.09 * k * side)
        parts.append(("cyl", sx, sy, 0.07 * k, 0.0, 0.07 * k, (0.12, 0.12, 0.14)))
        ax, ay = at(-0.16 * k * swing * side, 0.235 * k * side)
        parts.append(("cyl", ax, ay, 0.047 * k, 0.80 * k, 1.44 * k, fig.shirt))
        hx, hy = at(-0.18 * k * swing * side, 0.235 * k * side)
        parts.append(("cyl", hx, hy, 0.045 * k, 0.70 * k, 0.80 * k, fig.skin))
        tx, ty = at(0.0, 0.075 * k * side)
        parts.append(("cyl", tx, ty, 0.13 * k, 0.84 * k, 1.47 * k, fig.shirt))
    nx, ny = at(0.0, 0.0)
    parts.append(("cyl", nx, ny, 0.05 * k, 1.45 * k, 1.58 * k, fig.skin))
    r_head = 0.105 * k
    zc = fig.height - r_head
    bx, by = at(-0.025 * k, 0.0)
    parts.append(("sph", bx, by, r_head * 1.06, zc + 0.02 * k, zc + 0.02 * k, fig.hair))
    fx, fy = at(0.01 * k, 0.0)
    parts.append(("sph", fx, fy, r_head, zc, zc, fig.skin))
    return parts


# Floor and ceiling patterns are textures in world coordinates, point-sampled (nearest texel, as
# the former per-pixel evaluation of the pattern was) through integer texel coordinates that wrap
# by a bit mask (power-of-two periods). The texel edges fall on the pattern's edges (exact) or
# within 0.6 mm of them: floor 1 m (2 x 2 tiles of 0.5 m) = 512 texels, grout 0.025 m = 12.8 -> 13;
# ceiling light panels 0.75 m x 0.6 m on a 3 m (x) x 1.5 m (y) grid: 6 m = 256 texels in x (panel
# 32, exact), 1.5 m = 512 texels in y (panel 204.8 -> 205).
_FLOOR_TEX = (512.0, 512.0)  # texels per metre in world x, y
_FLOOR_WRAP = (511, 511)  # texture size - 1 (x, y)
_CEIL_TEX = (256.0 / 6.0, 512.0 / 1.5)
_CEIL_WRAP = (255, 511)
_FLOOR_LEVELS = (0.50, 0.62, 0.32)  # even tile, odd tile, grout (intensity before shading)
_FLOOR_TINT = (0.80, 0.86, 0.92)  # B, G, R
_CEIL_TINT = (0.92, 0.93, 0.90)
# texel coordinates are int16: floor and ceiling points farther than this (never visible in a
# building this size: the farthest wall is < 60 m away) are looked up at this distance instead
_MAX_FLOOR_R = 60.0
_MAX_CEIL_R = 90.0


@cache
def _floor_texture() -> np.ndarray:
    """1 x 1 m of floor (uint8; texel (j, i) spans world [i, i + 1) x [j, j + 1) / 512 m): level / 0.62 * 255."""
    n = int(_FLOOR_TEX[0])
    i = np.arange(n)
    per_tile = n // 2  # 0.5 m tiles
    grout_1d = (i % per_tile) < round(0.05 * per_tile)
    tile = i // per_tile
    grout = grout_1d[None, :] | grout_1d[:, None]
    checker = (tile[None, :] + tile[:, None]) & 1
    even, odd, grout_level = _FLOOR_LEVELS
    level = np.where(grout, grout_level, np.where(checker == 1, odd, even))
    out = np.rint(level / max(_FLOOR_LEVELS) * 255.0).astype(np.uint8)  # one channel: the cache holds it
    out.setflags(write=False)
    return out


@cache
def _lamp_mask() -> np.ndarray:
    """6 m (x, 256 texels) x 1.5 m (y, 512 texels) of ceiling (uint8): 255 on the light panels, else 0."""
    i = np.arange(_CEIL_WRAP[0] + 1)
    j = np.arange(_CEIL_WRAP[1] + 1)
    lamp_x = (i % round(3.0 * _CEIL_TEX[0])) < round(0.75 * _CEIL_TEX[0])  # 3 m period, 0.75 m panel
    lamp_y = j < round(0.6 * _CEIL_TEX[1])  # 1.5 m period, 0.6 m panel
    out = np.where(lamp_y[:, None] & lamp_x[None, :], np.uint8(255), np.uint8(0))
    out.setflags(write=False)
    return out


def _texel_map(
    px: np.ndarray,
    py: np.ndarray,
    c: float,
    s: float,
    scale: tuple[float, float],
    ox: float,
    oy: float,
    wrap: tuple[int, int],
) -> np.ndarray:
    """Texel coordinates (int16 x, y pairs for remap) of camera-frame plane points [m] turned by the heading
    (c, s = cos, sin), scaled to texels, shifted by (ox, oy) texels and wrapped by the bit masks ``wrap``."""
    sx, sy = scale
    mx = cv2.addWeighted(px, c * sx, py, -s * sx, ox, dtype=cv2.CV_16S)  # rounded: the nearest texel
    my = cv2.addWeighted(px, s * sy, py, c * sy, oy, dtype=cv2.CV_16S)
    m = cv2.merge([mx, my])
    packed = m.view(np.uint32)  # each (x, y) int16 pair as one word: wrap both in one pass
    lo, hi = (wrap[0], wrap[1]) if sys.byteorder == "little" else (wrap[1], wrap[0])
    np.bitwise_and(packed, np.uint32(lo | (hi << 16)), out=packed)
    return m


class _PlaneTables:
    """Per (camera height, gain) tables of a renderer: ground-plane coordinates and shading per pixel."""

    def __init__(self, r: PanoramaRenderer, z: float, gain255: np.ndarray) -> None:
        f32 = np.float32
        tan = r.tan_e.astype(np.float64)
        cu, su = np.cos(r.phi), np.sin(r.phi)
        C = len(r.columns)
        vf, vc = r.v_floor0, r.v_ceil1
        # floor rows: the pixel's ground point in the camera frame (forward, left) [m]
        rf = z / -tan[vf:]
        rfc = np.clip(rf, -_MAX_FLOOR_R, _MAX_FLOOR_R)
        self.fx = (rfc[:, None] * cu[None, :]).astype(f32)
        self.fy = (rfc[:, None] * su[None, :]).astype(f32)
        shade_f = (1.0 / (1.0 + 0.06 * rf.astype(f32))).astype(np.float64)
        s_raw = shade_f[:, None] * (np.asarray(_FLOOR_TINT) * gain255 * max(_FLOOR_LEVELS))[None, :]
        sigma = max(1.0, float(s_raw.max()) / 255.0) if s_raw.size else 1.0
        self.floor_scale = sigma / 255.0  # floor = texture * shade_f * floor_scale
        s_u8 = np.clip(np.rint(s_raw / sigma), 0, 255).astype(np.uint8)
        self.shade_f = np.ascontiguousarray(np.broadcast_to(s_u8[:, None, :], (len(rf), C, 3)))
        # ceiling rows: the pixel's ceiling point in the camera frame [m]
        rc = (r.world.wall_height - z) / tan[:vc]
        rcc = np.clip(rc, -_MAX_CEIL_R, _MAX_CEIL_R)
        self.cx = (rcc[:, None] * cu[None, :]).astype(f32)
        self.cy = (rcc[:, None] * su[None, :]).astype(f32)
        tint_c = np.asarray(_CEIL_TINT) * gain255
        shade_c = (0.75 / (1.0 + 0.05 * rc.astype(f32))).astype(np.float64)
        c_u8 = np.clip(np.rint(shade_c[:, None] * tint_c[None, :]), 0, 255).astype(np.uint8)
        self.shade_c = np.ascontiguousarray(np.broadcast_to(c_u8[:, None, :], (len(rc), C, 3)))
        self.lamp = tuple(float(v) for v in np.clip(np.rint(tint_c), 0, 255)) + (0.0,)  # B, G, R (cv2 scalar)
        self.horizon = np.clip(np.rint(0.5 * tint_c), 0, 255).astype(np.uint8)
        self.mark = np.clip(np.array([0.10, 0.14, 0.22]) * gain255, 0, 255).astype(np.uint8)


# a printed tag: value 0.03 (black) .. 0.98 (white) per cell, 0.97 for the quiet zone (times the lighting gain)
_TAG_BLACK, _TAG_WHITE, _TAG_PAPER = 0.03, 0.98, 0.97


class _TagGeometry:
    """What drawing one tag needs, computed once per renderer: its plane, and its printed square as
    ``m x m`` bins of constant value (the quiet zone ring, then the family's cells; rows top to bottom)
    with the bin edges (ascending, the same in x and y, tag frame) and the cumulative integrals of
    every bin row along x (``cum_x[:, k]``: from the square's left edge to ``edge[k]``)."""

    __slots__ = ("wall", "cx", "cy", "nx", "ny", "ax", "ay", "tz", "reach", "vals", "edge", "width", "cum_x")

    def __init__(self, tag: Tag) -> None:
        T = tag.T_world_tag
        self.wall = int(tag.wall)
        self.cx, self.cy, self.tz = (float(v) for v in T[:3, 3])
        self.nx, self.ny = float(T[0, 2]), float(T[1, 2])  # z: out of the wall (horizontal)
        self.ax, self.ay = float(T[0, 0]), float(T[1, 0])  # x: to the right seen from the front
        cells = np.asarray(tag.pattern(), dtype=np.float64)
        n = cells.shape[0]
        half, quiet = tag.size / 2.0, tag.quiet_zone
        self.reach = half + quiet  # half the printed square
        vals = np.full((n + 2, n + 2), _TAG_PAPER)
        vals[1:-1, 1:-1] = _TAG_BLACK + (_TAG_WHITE - _TAG_BLACK) * cells
        edge = np.concatenate([[-self.reach], -half + tag.size * np.arange(n + 1) / n, [self.reach]])
        edge[1], edge[-2] = -half, half
        self.vals, self.edge, self.width = vals, edge, np.diff(edge)
        self.cum_x = np.concatenate([np.zeros((n + 2, 1)), np.cumsum(vals * self.width[None, :], axis=1)], axis=1)


class PanoramaRenderer:
    """Renders an equirectangular image (or a column window of one) of the world by ray casting.

    ``width``/``height`` define the full panorama grid; ``columns`` (default all) selects
    the column indices actually rendered, so the fisheye camera renders only its front window.

    Per column one 2D ray cast gives the wall (distance, which wall, where along it); the
    wall occupies the rows whose ray meets it between the floor and ``wall_height``, found
    per column from the row elevations. The floor and ceiling are textures in world
    coordinates looked up (nearest texel) at each pixel's ground-plane point, which is a
    per-pixel table in the camera frame (computed once per camera height) rotated and
    shifted by the pose; shading by distance is a per-row factor. Pedestrians are painted
    far to near inside their own rows and columns.
    """

    def __init__(self, world: World, width: int, height: int, columns: ArrayLike | None = None) -> None:
        self.world = world
        self.width, self.height = int(width), int(height)
        self.columns = np.arange(self.width) if columns is None else np.asarray(columns, dtype=np.int64)
        self.phi = (self.width / 2.0 - self.columns) * TWO_PI / self.width  # bearing per rendered column
        self.dphi = TWO_PI / self.width
        v = np.arange(self.height)
        self.elev = (self.height / 2.0 - v) * np.pi / self.height
        self.tan_e = np.tan(np.clip(self.elev, -1.5707, 1.5707)).astype(np.float32)
        self.rows = v
        self.below = v > self.height / 2.0  # rows looking down (floor)
        self.above = v < self.height / 2.0
        self.v_floor0 = int(np.argmax(self.below))
        self.v_ceil1 = int(np.argmin(self.above))
        walls = world.walls
        e = walls[:, 1] - walls[:, 0]
        self.wall_len = np.linalg.norm(e, axis=1)
        self.wall_dir = e / self.wall_len[:, None]
        self.wall_normal = np.stack([-self.wall_dir[:, 1], self.wall_dir[:, 0]], axis=1)
        self.wall_colors = world.wall_colors.astype(np.float32)
        self.wall_offset = np.cumsum(np.concatenate([[0.0], self.wall_len[:-1]]))  # texture phase per wall
        self._neg_tan = -self.tan_e.astype(np.float64)  # increasing with the row: searchsorted per column
        # elevation tangents of the row edges: edge k is the top of row k (v = k - 0.5), float64
        self._tag_geometry = [_TagGeometry(tag) for tag in world.tags]
        self._edge_offsets = np.array([[0.5], [0.0], [-0.5]]) * self.dphi  # column edges u - 0.5, u, u + 0.5
        self._tan_edge = np.tan(
            np.clip((self.height / 2.0 - np.arange(self.height + 1) + 0.5) * np.pi / self.height, -1.5707, 1.5707)
        )
        self._row16 = v.astype(np.int16)[:, None]
        self._fan = len(self.columns) > 1 and bool(np.all(np.diff(self.columns) == 1))
        self._tables_key: tuple[float, tuple[float, ...]] | None = None
        self._tables: _PlaneTables | None = None

    def _plane(self, z: float, gain255: np.ndarray) -> _PlaneTables:
        key = (float(z), tuple(float(g) for g in gain255))
        tables = self._tables
        if tables is None or key != self._tables_key:  # one camera height and lighting per renderer in practice
            tables = _PlaneTables(self, float(z), np.asarray(gain255, dtype=np.float64))
            self._tables, self._tables_key = tables, key
        return tables

    def _rows_where(self, threshold: float | np.ndarray, side: Literal["left", "right"]) -> Any:
        """First row (an int, or an array for an array ``threshold``) whose elevation tangent is <= ``threshold``
        (side "left") or < ``threshold`` ("right")."""
        return np.searchsorted(self._neg_tan, -threshold, side=side)

    def render(
        self,
        x: float,
        y: float,
        z: float,
        yaw: float,
        figures: Sequence[Figure] = (),
        floor_marks: Iterable[FloorMark] = (),
        gain: Colour = (1.0, 1.0, 1.0),
    ) -> np.ndarray:
        """BGR uint8 image [H, len(columns), 3] seen from (x, y, z) with heading ``yaw``.

        ``floor_marks``: (cx, cy, radius) low objects drawn as dark discs on the floor.
        ``gain``: per-channel (B, G, R) lighting multipliers.
        """
        world = self.world
        H, C = self.height, len(self.columns)
        wh = world.wall_height
        gain255 = np.asarray(gain, dtype=np.float32) * np.float32(255.0)
        tab = self._plane(z, gain255)
        ang = yaw + self.phi
        cu, su = np.cos(ang), np.sin(ang)
        if self._fan:
            dist, widx, along = cast_fan((x, y), ang, world.walls)
        else:
            dist, widx, along = cast_rays((x, y), np.stack([cu, su], axis=1), world.walls)
        dist = np.where(np.isfinite(dist), dist, 1e3)
        widx = np.maximum(widx, 0)
        # wall rows per column: row v shows the wall when 0 <= z + tan_e[v] * dist <= wall height
        vt = self._rows_where((wh - z) / dist, "left")
        vb = self._rows_where(-z / dist, "right") - 1
        img = np.empty((H, C, 3), dtype=np.uint8)
        vf, vc = self.v_floor0, self.v_ceil1
        inside = 0.0 < z < wh  # then rows between the highest wall top and the horizon are all wall
        top = min(vc, int(vt.max())) if inside else vc
        bot = max(vf, int(vb.min()) + 1) if inside else vf
        c, s = float(np.cos(yaw)), float(np.sin(yaw))
        if top > 0:  # ceiling: light panels (3 m x 1.5 m grid) on a shaded ceiling
            tx, ty = _CEIL_TEX
            ox = tx * (x % 6.0) - 0.5  # texel i spans [i, i + 1): rounding x - 0.5 picks floor(x)
            oy = ty * (y % 1.5) - 0.5
            m = _texel_map(tab.cx[:top], tab.cy[:top], c, s, _CEIL_TEX, ox, oy, _CEIL_WRAP)
            dst = img[:top]
            lamps = cv2.remap(
                _lamp_mask(),
                m,
                None,
                cv2.INTER_NEAREST,  # type: ignore[call-overload]
                borderMode=cv2.BORDER_REPLICATE,
            )
            cv2.cvtColor(lamps, cv2.COLOR_GRAY2BGR, dst=dst)
            cv2.bitwise_and(dst, tab.lamp, dst=dst)  # type: ignore[call-overload]  # lamp colour on the panels
            cv2.max(dst, tab.shade_c[:top], dst=dst)
        if vc < vf:
            img[vc:vf] = tab.horizon
        if bot < H:  # floor: 0.5 m checker tiles with grout, shaded by distance
            t = _FLOOR_TEX[0]
            i0 = bot - vf
            m = _texel_map(
                tab.fx[i0:], tab.fy[i0:], c, s, _FLOOR_TEX, t * (x % 1.0) - 0.5, t * (y % 1.0) - 0.5, _FLOOR_WRAP
            )
            dst = img[bot:]
            tiles = cv2.remap(
                _floor_texture(),
                m,
                None,
                cv2.INTER_NEAREST,  # type: ignore[call-overload]
                borderMode=cv2.BORDER_REPLICATE,
            )
            cv2.cvtColor(tiles, cv2.COLOR_GRAY2BGR, dst=dst)
            cv2.multiply(dst, tab.shade_f[i0:], dst=dst, scale=tab.floor_scale)
        # walls: colour per wall, incidence and depth shading, panel joints, skirting and a rail
        inc = np.abs(self.wall_normal[widx, 0] * cu + self.wall_normal[widx, 1] * su)
        tex_s = along + self.wall_offset[widx]
        joint = _frac(tex_s / 1.25) < 0.032
        col_shade = (0.45 + 0.55 * inc) / (1.0 + 0.04 * dist)
        col_shade = np.where(joint, col_shade * 0.6, col_shade)
        wcol = (self.wall_colors[widx] * col_shade[:, None]).astype(np.float32) * gain255[None, :]  # [C, 3]
        self._paint_band(img, vt, vb, wcol)
        skirt0 = self._rows_where((0.10 - z) / dist, "right")  # zh < 0.10
        self._paint_band(img, np.maximum(skirt0, vt), vb, wcol * np.float32(0.45))
        rail0 = self._rows_where((0.98 - z) / dist, "right")  # 0.92 < zh < 0.98
        rail1 = self._rows_where((0.92 - z) / dist, "left") - 1
        self._paint_band(img, np.maximum(rail0, vt), np.minimum(rail1, vb), wcol * np.float32(1.25))
        for mx_, my_, mr in floor_marks:
            self._draw_floor_mark(img, x, y, z, yaw, mx_, my_, mr, dist, tab.mark)
        self._draw_tags(img, widx, x, y, z, yaw, gain255)
        if figures:
            self._draw_figures(img, figures, x, y, z, yaw, dist, gain255)
        return img

    def _run_mask(self, r0: int, r1: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """Mask [r1 - r0 + 1, n] of rows ``lo[k]..hi[k]`` (inclusive, image rows) in each of n columns."""
        ok = lo <= hi
        lo16 = np.where(ok, lo, 32000).astype(np.int16)
        span = np.where(ok, hi - lo, 0).astype(np.uint16)
        d = self._row16[r0 : r1 + 1] - lo16[None, :]  # int16; negative (huge as uint16) above the run
        return d.view(np.uint16) <= span[None, :]

    def _paint_band(self, img: np.ndarray, lo: np.ndarray, hi: np.ndarray, colour: np.ndarray) -> None:
        """Paint rows lo[u]..hi[u] (inclusive) of every column u with colour[u] (float, rounded and saturated)."""
        ok = lo <= hi
        if not ok.any():
            return
        r0, r1 = int(lo[ok].min()), int(hi[ok].max())
        mask = self._run_mask(r0, r1, lo, hi)
        col = np.clip(np.rint(colour), 0, 255).astype(np.uint8)
        cv2.copyTo(np.repeat(col[None], r1 - r0 + 1, axis=0), mask.view(np.uint8), img[r0 : r1 + 1])

    def _column_range(self, bearing: float, half_width: float) -> np.ndarray:
        """Indices of rendered columns within ``half_width`` of world-relative ``bearing`` (camera frame)."""
        ncols = len(self.columns)
        u_c = ((self.phi[0] - bearing) % TWO_PI) / self.dphi
        lo = int(np.ceil(u_c - half_width / self.dphi))
        hi = int(np.floor(u_c + half_width / self.dphi))
        idx = np.arange(lo, hi + 1)
        if ncols < self.width:
            return idx[(idx >= 0) & (idx < ncols)]
        return idx % self.width

    def _draw_floor_mark(
        self,
        img: np.ndarray,
        x: float,
        y: float,
        z: float,
        yaw: float,
        mx: float,
        my: float,
        mr: float,
        wall_dist: np.ndarray,
        colour: np.ndarray,
    ) -> None:
        dm = float(np.hypot(mx - x, my - y))
        if dm <= mr or dm > 10.0:
            return
        idx = self._column_range(np.arctan2(my - y, mx - x) - yaw, np.arcsin(mr / dm))
        if len(idx) == 0:
            return
        H = self.height
        v0 = int(np.floor(H / 2.0 + np.arctan2(z, dm + mr) * H / np.pi))
        v1 = int(np.ceil(H / 2.0 + np.arctan2(z, dm - mr) * H / np.pi))
        v0, v1 = max(v0, self.v_floor0), min(v1, H - 1)
        if v1 < v0:
            return
        r = z / -self.tan_e[v0 : v1 + 1]
        ang = yaw + self.phi[idx]
        px = x + r[:, None] * np.cos(ang)[None, :]
        py = y + r[:, None] * np.sin(ang)[None, :]
        m = ((px - mx) ** 2 + (py - my) ** 2 < mr * mr) & (r[:, None] < wall_dist[idx][None, :])
        block = img[v0 : v1 + 1, idx]
        block[m] = colour
        img[v0 : v1 + 1, idx] = block

    def _draw_tags(
        self, img: np.ndarray, widx: np.ndarray, x: float, y: float, z: float, yaw: float, gain: np.ndarray
    ) -> None:
        """Paint the tags (black square, cells and white quiet zone) on their walls, anti-aliased.

        Each pixel the printed tag touches gets the exact area fraction of every cell and of the
        quiet zone inside its footprint (the rectangle its edges cut from the tag's plane: column edges
        at ``u -+ 0.5``, row edges at ``v -+ 0.5`` at the column's distance), blended over the wall by
        the fraction the paper covers; tag values are 0.03 (black), 0.98 (white cells) and 0.97 (quiet
        zone) times the gain. Pixels the tag does not touch are not visited.
        """
        ncols = len(self.columns)
        H = self.height
        phi0, dphi = float(self.phi[0]), self.dphi
        for g in self._tag_geometry:
            relx, rely = g.cx - x, g.cy - y
            front = -(relx * g.nx + rely * g.ny)  # the camera's distance in front of the tag's plane
            if front <= 1e-6:
                continue
            reach = g.reach
            # only columns within the tag's angular half-width (+ one column) of its centre can show it
            d_t = math.hypot(relx, rely)
            if d_t <= reach:
                cols = np.flatnonzero(widx == g.wall)
            else:
                u_c = ((phi0 - (math.atan2(rely, relx) - yaw)) % TWO_PI) / dphi
                k = math.asin(reach / d_t) / dphi + 1.0
                c0, c1 = math.floor(u_c - k), math.ceil(u_c + k) + 1
                if ncols < self.width:
                    c0, c1 = max(c0, 0), min(c1, ncols)
                    if c1 <= c0:
                        continue
                    near = np.arange(c0, c1)
                else:
                    near = np.arange(c0, c1) % self.width
                cols = near[widx[near] == g.wall]
            if len(cols) == 0:
                continue
            # each column's rays (left edge, centre, right edge) in the tag's plane: distance t, tag-frame x
            ang = (yaw + self.phi[cols])[None, :] + self._edge_offsets
            dx, dy = np.cos(ang), np.sin(ang)
            den = dx * g.nx + dy * g.ny
            if den.max() >= -1e-9:  # a ray parallel to the plane or away from it
                ok = den.max(axis=0) < -1e-9
                if not ok.any():
                    continue
                cols, dx, dy, den = cols[ok], dx[:, ok], dy[:, ok], den[:, ok]
            t = -front / den
            lx = t * (dx * g.ax + dy * g.ay) - (relx * g.ax + rely * g.ay)
            lo, hi = np.minimum(lx[0], lx[2]), np.maximum(lx[0], lx[2])
            ok = (hi > -reach) & (lo < reach)
            if not ok.all():
                if not ok.any():
                    continue
                cols, lo, hi, t = cols[ok], lo[ok], hi[ok], t[:, ok]
            n = len(cols)
            t_c = t[1]
            # horizontal: per column the integral of every bin row over the pixel's width / its width
            xs = np.concatenate([lo, hi])
            xc = np.minimum(np.maximum(xs, -reach), reach)
            kx = np.minimum(np.searchsorted(g.edge, xc, side="right") - 1, len(g.width) - 1)
            ix = g.cum_x[:, kx] + g.vals[:, kx] * (xc - g.edge[kx])[None, :]  # [m, 2n]
            wx = hi - lo
            a_y = ((ix[:, n:] - ix[:, :n]) / wx[None, :])[::-1]  # [m, n], bins of ascending y
            s_x = (xc[n:] - xc[:n]) / wx  # the fraction of the pixel's width on the paper
            cum_y = np.empty((len(g.width) + 1, n))
            cum_y[0] = 0.0
            np.cumsum(a_y * g.width[:, None], axis=0, out=cum_y[1:])
            # vertical: the rows whose footprint can reach the paper (slack rows are skipped below)
            tz = g.tz
            t_lo, t_hi = float(t_c.min()), float(t_c.max())
            top_tan = max((tz + reach - z) / t_lo, (tz + reach - z) / t_hi)
            bot_tan = min((tz - reach - z) / t_lo, (tz - reach - z) / t_hi)
            r0 = max(int(self._rows_where(top_tan, "left")) - 2, 0)
            r1 = min(int(self._rows_where(bot_tan, "right")) + 1, H - 1)
            if r1 < r0:
                continue
            ys = (z - tz) + self._tan_edge[r0 : r1 + 2, None] * t_c[None, :]  # tag-frame y of the row edges
            yc = np.minimum(np.maximum(ys, -reach), reach)
            ky = np.minimum(np.searchsorted(g.edge, yc.ravel(), side="right") - 1, len(g.width) - 1)
            ky = ky.reshape(yc.shape)
            ci = np.arange(n)[None, :]
            iy = cum_y[ky, ci] + a_y[ky, ci] * (yc - g.edge[ky])  # [rows + 1, n]
            wy = ys[:-1] - ys[1:]
            cover = s_x[None, :] * ((yc[:-1] - yc[1:]) / wy)  # the fraction of each pixel on the paper
            val = (iy[:-1] - iy[1:]) / wy  # its mean tag value (0 where the paper is not)
            # the block of the tag's rows and columns: pixels off the paper (cover 0) keep their value exactly
            if cols[-1] - cols[0] == n - 1:  # contiguous columns: a view
                block = img[r0 : r1 + 1, int(cols[0]) : int(cols[0]) + n]
            else:
                block = img[r0 : r1 + 1, cols]
            out = val.astype(np.float32)[..., None] * gain + (1.0 - cover).astype(np.float32)[..., None] * block
            np.rint(out, out=out)
            np.clip(out, 0, 255, out=out)
            if cols[-1] - cols[0] == n - 1:
                block[...] = out
            else:
                img[r0 : r1 + 1, cols] = out

    def _draw_figures(
        self,
        img: np.ndarray,
        figures: Iterable[Figure],
        x: float,
        y: float,
        z: float,
        yaw: float,
        wall_dist: np.ndarray,
        gain: np.ndarray,
    ) -> None:
        """Paint the figures' parts far to near; every (part, column) pair is evaluated at once."""
        H = self.height
        parts: list[Part] = []
        for fig in figures:
            parts.extend(figure_parts(fig))
        if not parts:
            return
        is_sph = np.array([p[0] == "sph" for p in parts])
        geo = np.array([p[1:6] for p in parts], dtype=np.float64)
        colour = np.array([p[6] for p in parts], dtype=np.float64)
        px, py, r, z0, z1 = geo.T
        dc_all = np.hypot(px - x, py - y)
        order = np.argsort(-dc_all)
        order = order[(dc_all[order] > r[order] + 0.05) & (dc_all[order] <= 25.0)]
        if len(order) == 0:
            return
        b = np.arctan2(py - y, px - x) - yaw
        half = np.arcsin(np.minimum(1.0, r / dc_all))
        u_c = ((self.phi[0] - b) % TWO_PI) / self.dphi
        lo = np.ceil(u_c - half / self.dphi).astype(np.int64)
        hi = np.floor(u_c + half / self.dphi).astype(np.int64)
        n_col = np.maximum(hi - lo + 1, 0)[order]
        pid = np.repeat(order, n_col)  # pairs in painting order, grouped by part
        col = lo[pid] + (np.arange(len(pid)) - np.repeat(np.cumsum(n_col) - n_col, n_col))
        if len(self.columns) < self.width:
            ok = (col >= 0) & (col < len(self.columns))
            pid, col = pid[ok], col[ok]
        else:
            col = col % self.width
        if len(pid) == 0:
            return
        dc, rp = dc_all[pid], r[pid]
        delta = (b[pid] - self.phi[col] + np.pi) % TWO_PI - np.pi
        perp = dc * np.sin(delta)
        chord = np.sqrt(np.maximum(rp * rp - perp * perp, 0.0))
        along_ray = dc * np.cos(delta)
        t = along_ray - chord
        keep = (t > 0.05) & (t < wall_dist[col])
        if not keep.any():
            return
        pid, col, t, chord, perp, along_ray, rp = (a[keep] for a in (pid, col, t, chord, perp, along_ray, rp))
        dz0, dz1 = z0[pid] - z, z1[pid] - z
        sph = is_sph[pid]
        k = H / np.pi
        v_top = H / 2.0 - np.arctan2(dz1, t) * k
        v_bot = H / 2.0 - np.arctan2(dz0, t) * k
        if sph.any():  # exact silhouette: the ray plane cuts the sphere in a circle of radius chord
            h, dz, ch = along_ray[sph], dz0[sph], chord[sph]
            e_mid = np.arctan2(dz, h)
            half_s = np.arcsin(np.clip(ch / np.hypot(h, dz), 0.0, 1.0))
            v_top[sph] = H / 2.0 - (e_mid + half_s) * k
            v_bot[sph] = H / 2.0 - (e_mid - half_s) * k
        row0 = np.maximum(np.ceil(v_top - 0.5), 0).astype(np.int64)  # rows v_top - 0.5 <= v <= v_bot + 0.5
        row1 = np.minimum(np.floor(v_bot + 0.5), H - 1).astype(np.int64)
        lam = np.sqrt(np.clip(1.0 - (perp / rp) ** 2, 0.0, 1.0))
        shade = (0.55 + 0.45 * lam) / (1.0 + 0.03 * t)
        colv = np.clip(colour[pid] * shade[:, None] * gain[None, :], 0, 255).astype(np.uint8)
        # paint part by part, far to near: per part one mask of its rows per column and one copy
        ok = row0 <= row1
        lo16 = np.where(ok, row0, 32000).astype(np.int16)
        span = np.where(ok, row1 - row0, 0).astype(np.uint16)
        starts = np.concatenate([[0], np.flatnonzero(np.diff(pid)) + 1])
        ends = np.append(starts[1:], len(pid))
        g_r0 = np.minimum.reduceat(np.where(ok, row0, H), starts).tolist()
        g_r1 = np.maximum.reduceat(np.where(ok, row1, -1), starts).tolist()
        g_c0 = col[starts].tolist()
        # contiguous columns (no seam, no wall cut): paint a view of the image
        g_contig = (col[ends - 1] - col[starts] == ends - starts - 1).tolist()
        for i, j, r0, r1, c0, contig in zip(starts.tolist(), ends.tolist(), g_r0, g_r1, g_c0, g_contig):
            if r1 < r0:
                continue
            mask = (self._row16[r0 : r1 + 1] - lo16[None, i:j]).view(np.uint16) <= span[None, i:j]
            if contig:
                block = np.repeat(colv[None, i:j], r1 - r0 + 1, axis=0)
                cv2.copyTo(block, mask.view(np.uint8), img[r0 : r1 + 1, c0 : c0 + j - i])
            else:
                cols = col[i:j]
                sub = img[r0 : r1 + 1, cols]
                np.copyto(sub, colv[None, i:j], where=mask[..., None])
                img[r0 : r1 + 1, cols] = sub


class FisheyeCamera:
    """Equidistant fisheye (r = f * theta) rendered by remapping a panorama window taken at its centre."""

    def __init__(
        self,
        world: World,
        width: int = 640,
        height: int = 480,
        f: float = 155.0,
        cx: float = 319.5,
        cy: float = 239.5,
        fov_deg: float = 170.0,
        pano_width: int = 960,
        pano_height: int = 480,
    ) -> None:
        self.width, self.height, self.f, self.cx, self.cy = int(width), int(height), float(f), float(cx), float(cy)
        self.fov_deg = float(fov_deg)
        xs, ys = np.meshgrid(np.arange(self.width, dtype=np.float64), np.arange(self.height, dtype=np.float64))
        dx, dy = xs - self.cx, ys - self.cy
        r = np.hypot(dx, dy)
        theta = r / self.f
        psi = np.arctan2(dy, dx)
        st = np.sin(theta)
        ox, oy, oz = st * np.cos(psi), st * np.sin(psi), np.cos(theta)  # optical frame
        lx, ly, lz = oz, -ox, -oy  # fisheye_link (axes as base_link)
        phi = np.arctan2(ly, lx)
        elev = np.arcsin(np.clip(lz, -1, 1))
        self.valid = theta <= np.radians(self.fov_deg / 2.0)
        u = pano_width / 2.0 - phi * pano_width / TWO_PI
        v = pano_height / 2.0 - elev * pano_height / np.pi
        half = int(np.ceil(np.degrees(np.abs(phi[self.valid]).max()) / 360.0 * pano_width)) + 2
        c0 = pano_width // 2 - half
        columns = np.arange(c0, pano_width // 2 + half + 1)
        self.map_x = np.where(self.valid, u - c0, -10.0).astype(np.float32)
        self.map_y = np.where(self.valid, v, -10.0).astype(np.float32)
        map_xy, map_frac = cv2.convertMaps(self.map_x, self.map_y, cv2.CV_16SC2)
        self.map_x, self.map_y = np.asarray(map_xy), np.asarray(map_frac)
        self.pano = PanoramaRenderer(world, pano_width, pano_height, columns=columns)
        # the image circle in bands of rows: remap only each band's columns inside the circle
        # (pixels outside stay black, as the remap's border would make them)
        self._bands: list[FisheyeBand] = []
        rows = np.flatnonzero(self.valid.any(axis=1))
        if len(rows):
            for b0 in range(int(rows[0]), int(rows[-1]) + 1, 16):
                b1 = min(b0 + 16, int(rows[-1]) + 1)
                cols = np.flatnonzero(self.valid[b0:b1].any(axis=0))
                if len(cols):
                    x0, x1 = int(cols[0]), int(cols[-1]) + 1
                    self._bands.append(
                        (
                            b0,
                            b1,
                            x0,
                            x1,
                            np.ascontiguousarray(self.map_x[b0:b1, x0:x1]),
                            np.ascontiguousarray(self.map_y[b0:b1, x0:x1]),
                        )
                    )

    def render(
        self,
        x: float,
        y: float,
        z: float,
        yaw: float,
        figures: Sequence[Figure] = (),
        floor_marks: Iterable[FloorMark] = (),
        gain: Colour = (1.0, 1.0, 1.0),
    ) -> np.ndarray:
        """BGR uint8 image [H, W, 3] seen from (x, y, z) with heading ``yaw`` (as :meth:`PanoramaRenderer.render`)."""
        window = self.pano.render(x, y, z, yaw, figures, floor_marks, gain)
        img = np.zeros((self.height, self.width, 3), dtype=np.uint8)
        for b0, b1, x0, x1, m1, m2 in self._bands:
            cv2.remap(
                window,
                m1,
                m2,
                interpolation=cv2.INTER_LINEAR,
                dst=img[b0:b1, x0:x1],
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=(0, 0, 0),
            )
        return img

    def project(self, p_optical: ArrayLike) -> np.ndarray:
        """Pixel(s) [..., 2] of point(s) [..., 3] in the optical frame (equidistant model)."""
        p = np.asarray(p_optical, dtype=float)
        theta = np.arctan2(np.hypot(p[..., 0], p[..., 1]), p[..., 2])
        psi = np.arctan2(p[..., 1], p[..., 0])
        r = self.f * theta
        return np.stack([self.cx + r * np.cos(psi), self.cy + r * np.sin(psi)], axis=-1)


# the robot's body as the back lens sees it (dark grey plastic, B, G, R at lighting gain 1): top edge and bottom
BODY_BGR = ((46.0, 44.0, 42.0), (26.0, 25.0, 24.0))


class DualFisheyeCamera:
    """A two-lens 360 degree camera (RICOH THETA S raw image, :class:`huron_data.cameras.models.DualFisheye`)
    rendered by remapping an equirectangular panorama taken at its centre.

    Each pixel of the dual-fisheye image looks along its model ray (pixel centres at ``i + 0.5``, the
    convention of :mod:`huron_data.cameras.models`); the panorama (``pano_width`` x ``pano_height``,
    :class:`PanoramaRenderer`, integer column centres) is sampled there bilinearly, wrapping across
    its left/right edge (straight behind the robot, the centre of the back lens). Pixels outside the
    lens circles are black; pixels inside a circle but under an occlusion polygon (the robot's body)
    show the body: dark grey plastic (:data:`BODY_BGR`, from the polygon's top row to its bottom row,
    times the lighting gain), not the scene. The maps are built once per (model, panorama size) in a
    process.
    """

    def __init__(
        self, world: World, model: CameraModel, pano_width: int | None = None, pano_height: int | None = None
    ) -> None:
        from huron_data.cameras.models import DualFisheye

        if not isinstance(model, DualFisheye):
            raise TypeError(f"DualFisheyeCamera needs a DualFisheye model, got {type(model).__name__}")
        self.model: DualFisheye = model
        self.width, self.height = int(model.width), int(model.height)
        ph = int(pano_height or self.height)
        pw = int(pano_width or 2 * ph)
        self.pano_width, self.pano_height = pw, ph
        self.valid, self.inside, self._bands, self._occ_rows = _dual_fisheye_maps(model, pw, ph)
        self.occluded = self.inside & ~self.valid  # the robot's body
        self.pano = PanoramaRenderer(world, pw, ph)
        self._bg_key: tuple[float, ...] | None = None
        self._bg: np.ndarray | None = None

    def background(self, gain: Colour = (1.0, 1.0, 1.0)) -> np.ndarray:
        """The image where nothing of the scene is seen: black outside the lens circles, the body under the
        occlusion polygons (uint8 BGR [H, W, 3], read-only; cached for one lighting gain)."""
        key = tuple(float(g) for g in gain)
        if self._bg is None or key != self._bg_key:
            top, bottom = (np.asarray(c, dtype=np.float64) for c in BODY_BGR)
            r0, r1 = self._occ_rows
            bg = np.zeros((self.height, self.width, 3), dtype=np.uint8)
            if r1 > r0:
                t = ((np.arange(r0, r1) - r0) / max(1, r1 - r0 - 1))[:, None]
                rows = np.clip(np.rint((top * (1.0 - t) + bottom * t) * np.asarray(key)), 0, 255).astype(np.uint8)
                band = np.broadcast_to(rows[:, None, :], (r1 - r0, self.width, 3))
                occ = self.occluded[r0:r1]
                bg[r0:r1][occ] = band[occ]
            bg.setflags(write=False)
            self._bg, self._bg_key = bg, key
        return self._bg

    def render(
        self,
        x: float,
        y: float,
        z: float,
        yaw: float,
        figures: Sequence[Figure] = (),
        floor_marks: Iterable[FloorMark] = (),
        gain: Colour = (1.0, 1.0, 1.0),
    ) -> np.ndarray:
        """BGR uint8 image [H, W, 3] seen from (x, y, z) with heading ``yaw`` (as :meth:`PanoramaRenderer.render`)."""
        pano = self.pano.render(x, y, z, yaw, figures, floor_marks, gain)
        bg = self.background(gain)
        img = bg.copy()
        for b0, b1, x0, x1, m1, m2, fill in self._bands:
            dst = img[b0:b1, x0:x1]
            cv2.remap(pano, m1, m2, interpolation=cv2.INTER_LINEAR, dst=dst, borderMode=cv2.BORDER_WRAP)
            if fill is not None:  # the band's pixels that do not see the scene get the background back
                cv2.copyTo(bg[b0:b1, x0:x1], fill, dst)
        return img

    def project(self, rays: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (u, v) of directions ``[..., 3]`` in the camera frame, and whether each is seen (the model's)."""
        return self.model.project(rays)


@lru_cache(maxsize=8)
def _dual_fisheye_maps(
    model: DualFisheye, pw: int, ph: int
) -> tuple[np.ndarray, np.ndarray, tuple[DualFisheyeBand, ...], tuple[int, int]]:
    """(valid, inside, bands, occluded rows) of a dual-fisheye image remapped from a ``pw`` x ``ph`` panorama:
    bands of 16 rows, each with the columns that hold scene pixels, its fixed-point maps and the mask of its
    pixels that do not see the scene (None when all do)."""
    W, H = int(model.width), int(model.height)
    u, v = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    d, valid = model.rays(u, v)
    lens, _rho = model.lens_of(u, v)
    inside = lens >= 0
    phi = np.arctan2(d[..., 1], d[..., 0])
    el = np.arcsin(np.clip(d[..., 2], -1.0, 1.0))
    # the panorama pixel of each ray (PanoramaRenderer: integer column u at bearing (W/2 - u) 2 pi / W)
    mu = np.mod(pw / 2.0 - phi * pw / TWO_PI, pw)
    mv = np.clip(ph / 2.0 - el * ph / np.pi, 0.0, ph - 1.0)  # no wrap over the poles
    mu = np.where(valid, mu, 0.0).astype(np.float32)
    mv = np.where(valid, mv, 0.0).astype(np.float32)
    m1, m2 = cv2.convertMaps(mu, mv, cv2.CV_16SC2)
    bands: list[DualFisheyeBand] = []
    rows = np.flatnonzero(valid.any(axis=1))
    for b0 in range(int(rows[0]), int(rows[-1]) + 1, 16) if len(rows) else ():
        b1 = min(b0 + 16, int(rows[-1]) + 1)
        cols = np.flatnonzero(valid[b0:b1].any(axis=0))
        if not len(cols):
            continue
        x0, x1 = int(cols[0]), int(cols[-1]) + 1
        fill = ~valid[b0:b1, x0:x1]
        bands.append(
            (
                b0,
                b1,
                x0,
                x1,
                np.ascontiguousarray(m1[b0:b1, x0:x1]),
                np.ascontiguousarray(m2[b0:b1, x0:x1]),
                fill.astype(np.uint8) * np.uint8(255) if fill.any() else None,
            )
        )
    occ_rows = np.flatnonzero((inside & ~valid).any(axis=1))
    occ = (int(occ_rows[0]), int(occ_rows[-1]) + 1) if len(occ_rows) else (0, 0)
    for a in (valid, inside):
        a.setflags(write=False)
    return valid, inside, tuple(bands), occ


class LaserScanner:
    """2D LiDAR: beams from ``angle_min`` over a full turn against walls and leg circles."""

    def __init__(
        self,
        world: World,
        beams: int = 720,
        angle_min: float = -np.pi,
        range_min: float = 0.1,
        range_max: float = 12.0,
        noise_sigma: float = 0.01,
        dropout: float = 0.002,
    ) -> None:
        self.world = world
        self.beams = int(beams)
        self.angle_min = float(angle_min)
        self.angle_increment = TWO_PI / self.beams
        self.angles = self.angle_min + np.arange(self.beams) * self.angle_increment
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.noise_sigma, self.dropout = float(noise_sigma), float(dropout)

    def true_ranges(self, x: float, y: float, yaw: float, circles: ArrayLike | None = None) -> np.ndarray:
        """Noise-free ranges (float64, ``inf`` where nothing is hit) to walls and circles [K, 3] (cx, cy, r)."""
        a = yaw + self.angles
        dist, _, _ = cast_fan((x, y), a, self.world.walls)  # = cast_rays on these directions, faster
        d = np.stack([np.cos(a), np.sin(a)], axis=1)
        c = np.asarray(circles if circles is not None else (), dtype=float)
        if len(c):
            rel = c[:, :2] - np.array([x, y])
            proj = d @ rel.T  # [B, K]
            perp2 = (rel**2).sum(axis=1)[None, :] - proj**2
            r2 = (c[:, 2] ** 2)[None, :]
            hit = (perp2 < r2) & (proj > 0)
            t = np.where(hit, proj - np.sqrt(np.maximum(r2 - perp2, 0.0)), np.inf)
            t = np.where(t > 0, t, np.inf)
            dist = np.minimum(dist, t.min(axis=1))
        return dist

    def scan(
        self,
        x: float,
        y: float,
        yaw: float,
        circles: ArrayLike | None = None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Measured ranges (float32): noise, ``inf`` beyond ``range_max``, NaN dropouts (with ``rng``)."""
        r = self.true_ranges(x, y, yaw, circles)
        if rng is not None and self.noise_sigma > 0:
            r = r + rng.normal(0.0, self.noise_sigma, r.shape)
        r = np.where(r > self.range_max, np.inf, r)
        r = np.where(r < self.range_min, np.inf, r)
        if rng is not None and self.dropout > 0:
            r = np.where(rng.random(r.shape) < self.dropout, np.nan, r)
        return r.astype(np.float32)
