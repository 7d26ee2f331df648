"""Sensors of the synthetic robot: equirectangular and fisheye cameras by ray casting, 2D LiDAR.

Pixel conventions (integer pixel index = pixel centre, as OpenCV):

* equirectangular W x H: column ``u`` looks at bearing ``phi = (W/2 - u) * 2*pi/W``
  (counter-clockwise from the camera's +x, so u = W/2 is forward and columns grow to
  the right); row ``v`` looks at elevation ``(H/2 - v) * pi/H`` (v = H/2 the horizon).
* fisheye (equidistant): pixel (x, y) with ``r = hypot(x - cx, y - cy) = f * theta``,
  theta the angle from the optical axis (optical frame: z forward, x right, y down).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from huron_data.sim.world import World, cast_rays

TWO_PI = 2.0 * np.pi


def _frac(a):
    return a - np.floor(a)


@dataclass(frozen=True)
class Figure:
    """A pedestrian to draw: world position, heading, gait phase (rad), height and clothing colours."""

    x: float
    y: float
    heading: float
    phase: float
    height: float
    shirt: tuple
    trousers: tuple
    skin: tuple
    hair: tuple
    speed: float = 0.0


def figure_parts(fig: Figure):
    """Body parts as (kind, cx, cy, radius, z0, z1, bgr): vertical cylinders ``cyl`` and spheres ``sph``."""
    k = fig.height / 1.75
    c, s = np.cos(fig.heading), np.sin(fig.heading)
    swing = np.sin(fig.phase) * min(1.0, fig.speed / 0.8)

    def at(fwd, lat):
        return fig.x + c * fwd - s * lat, fig.y + s * fwd + c * lat

    parts = []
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


class PanoramaRenderer:
    """Renders an equirectangular image (or a column window of one) of the world by ray casting.

    ``width``/``height`` define the full panorama grid; ``columns`` (default all) selects
    the column indices actually rendered, so the fisheye camera renders only its front window.
    """

    def __init__(self, world: World, width: int, height: int, columns=None):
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

    def render(self, x, y, z, yaw, figures=(), floor_marks=(), gain=(1.0, 1.0, 1.0)) -> np.ndarray:
        """BGR uint8 image [H, len(columns), 3] seen from (x, y, z) with heading ``yaw``.

        ``floor_marks``: (cx, cy, radius) low objects drawn as dark discs on the floor.
        ``gain``: per-channel (B, G, R) lighting multipliers.
        """
        world = self.world
        H = self.height
        ang = yaw + self.phi
        cu, su = np.cos(ang), np.sin(ang)
        dist, widx, along = cast_rays((x, y), np.stack([cu, su], axis=1), world.walls)
        dist = np.where(np.isfinite(dist), dist, 1e3)
        widx = np.maximum(widx, 0)
        d32 = dist.astype(np.float32)
        zh = z + self.tan_e[:, None] * d32[None, :]  # height where each pixel's ray meets the wall
        wall_mask = (zh >= 0.0) & (zh <= world.wall_height)

        f32 = np.float32
        gain = np.asarray(gain, dtype=f32) * f32(255.0)
        C = len(self.columns)
        # floor and ceiling as one intensity plane with a per-region tint
        plane = np.empty((H, C), dtype=f32)
        vf = self.v_floor0
        rf = (z / -self.tan_e[vf:]).astype(f32)
        fx = rf[:, None] * cu[None, :].astype(f32)
        fx += f32(x)
        fy = rf[:, None] * su[None, :].astype(f32)
        fy += f32(y)
        gx, gy = fx * f32(2.0), fy * f32(2.0)
        ix, iy = np.floor(gx), np.floor(gy)
        checker = ((ix + iy).astype(np.int32) & 1).astype(f32)
        grout = ((gx - ix) < 0.05) | ((gy - iy) < 0.05)
        shade_f = (1.0 / (1.0 + 0.06 * rf))[:, None].astype(f32)
        base = (f32(0.50) + f32(0.12) * checker) * shade_f
        plane[vf:] = np.where(grout, f32(0.32) * shade_f, base)
        vc = self.v_ceil1
        rc = ((world.wall_height - z) / self.tan_e[:vc]).astype(f32)
        cx_ = rc[:, None] * (cu[None, :] / 3.0).astype(f32)
        cx_ += f32(x / 3.0)
        cy_ = rc[:, None] * (su[None, :] / 1.5).astype(f32)
        cy_ += f32(y / 1.5)
        lamp = (_frac(cx_) < 0.25) & (_frac(cy_) < 0.4)
        shade_c = (0.75 / (1.0 + 0.05 * rc))[:, None].astype(f32)
        plane[:vc] = np.where(lamp, f32(1.0), shade_c)
        if vc < vf:
            plane[vc:vf] = 0.5
        # walls: colour per wall, incidence and depth shading, panel joints, skirting and a rail
        inc = np.abs(self.wall_normal[widx, 0] * cu + self.wall_normal[widx, 1] * su)
        tex_s = along + self.wall_offset[widx]
        joint = _frac(tex_s / 1.25) < 0.032
        col_shade = (0.45 + 0.55 * inc) / (1.0 + 0.04 * dist)
        col_shade = np.where(joint, col_shade * 0.6, col_shade)
        wcol = (self.wall_colors[widx] * col_shade[:, None]).astype(f32) * gain[None, :]  # [C, 3]
        hfac = np.where(zh < 0.10, f32(0.45), f32(1.0))
        hfac = np.where((zh > 0.92) & (zh < 0.98), f32(1.25), hfac)
        tints = (np.array([[0.80, 0.86, 0.92], [0.92, 0.93, 0.90]], dtype=f32) * gain[None, :])
        region = np.zeros((H, 1), dtype=bool)
        region[vf:] = True  # floor tint below the horizon, ceiling tint above
        chans = []
        for c in range(3):
            fc = plane * np.where(region, tints[0, c], tints[1, c]).astype(f32)
            chans.append(np.where(wall_mask, hfac * wcol[None, :, c], fc))
        img = cv2.merge([cv2.convertScaleAbs(ch) for ch in chans])
        for (mx, my, mr) in floor_marks:
            self._draw_floor_mark(img, x, y, z, yaw, mx, my, mr, dist, gain)
        self._draw_tags(img, widx, along, zh, gain)
        if figures:
            self._draw_figures(img, figures, x, y, z, yaw, dist, gain)
        return img

    def _column_range(self, bearing, half_width):
        """Indices of rendered columns within ``half_width`` of world-relative ``bearing`` (camera frame)."""
        ncols = len(self.columns)
        u_c = ((self.phi[0] - bearing) % TWO_PI) / self.dphi
        lo = int(np.ceil(u_c - half_width / self.dphi))
        hi = int(np.floor(u_c + half_width / self.dphi))
        idx = np.arange(lo, hi + 1)
        if ncols < self.width:
            return idx[(idx >= 0) & (idx < ncols)]
        return idx % self.width

    def _draw_floor_mark(self, img, x, y, z, yaw, mx, my, mr, wall_dist, gain):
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
        r = z / -self.tan_e[v0:v1 + 1]
        ang = yaw + self.phi[idx]
        px = x + r[:, None] * np.cos(ang)[None, :]
        py = y + r[:, None] * np.sin(ang)[None, :]
        m = ((px - mx) ** 2 + (py - my) ** 2 < mr * mr) & (r[:, None] < wall_dist[idx][None, :])
        block = img[v0:v1 + 1, idx]
        block[m] = np.clip(np.array([0.10, 0.14, 0.22]) * gain, 0, 255).astype(np.uint8)
        img[v0:v1 + 1, idx] = block

    def _draw_tags(self, img, widx, along, zh, gain):
        for tag in self.world.tags:
            cols = np.nonzero(widx == tag.wall)[0]
            if len(cols) == 0:
                continue
            half = tag.size / 2.0
            margin = 0.02
            t_world = tag.T_world_tag
            tx_axis = t_world[:2, 0]
            centre = t_world[:2, 3]
            wall = self.world.walls[tag.wall]
            hit_xy = wall[0][None, :] + along[cols, None] * self.wall_dir[tag.wall][None, :]
            lx = (hit_xy - centre[None, :]) @ tx_axis  # tag-frame x of each column's wall point
            sel = np.abs(lx) <= half + margin
            if not sel.any():
                continue
            cols, lx = cols[sel], lx[sel]
            ly = zh[:, cols] - t_world[2, 3]  # [H, c]
            inside = np.abs(ly) <= half + margin
            if not inside.any():
                continue
            pat = tag.pattern()
            cj = np.clip(((lx + half) / tag.size * 6).astype(int), 0, 5)
            ri = np.clip(((half - ly) / tag.size * 6).astype(int), 0, 5)
            cell = pat[ri, cj[None, :]].astype(np.float32)
            core = (np.abs(ly) <= half) & (np.abs(lx)[None, :] <= half)
            val = np.where(core, cell * 0.95 + 0.03, 0.97)
            block = img[:, cols]
            block[inside] = np.clip(val[inside][:, None] * gain[None, :], 0, 255).astype(np.uint8)
            img[:, cols] = block

    def _draw_figures(self, img, figures, x, y, z, yaw, wall_dist, gain):
        H = self.height
        parts = []
        for fig in figures:
            parts.extend(figure_parts(fig))
        if not parts:
            return
        centres = np.array([[p[1], p[2]] for p in parts])
        dc_all = np.hypot(centres[:, 0] - x, centres[:, 1] - y)
        order = np.argsort(-dc_all)
        for i in order:
            kind, px, py, r, z0, z1, color = parts[i]
            dc = dc_all[i]
            if dc <= r + 0.05 or dc > 25.0:
                continue
            b = np.arctan2(py - y, px - x) - yaw
            idx = self._column_range(b, np.arcsin(min(1.0, r / dc)))
            if len(idx) == 0:
                continue
            delta = (b - self.phi[idx] + np.pi) % TWO_PI - np.pi
            perp = dc * np.sin(delta)
            chord2 = np.maximum(r * r - perp * perp, 0.0)
            chord = np.sqrt(chord2)
            t = dc * np.cos(delta) - chord
            keep = (t > 0.05) & (t < wall_dist[idx])
            if not keep.any():
                continue
            idx, t, chord, perp = idx[keep], t[keep], chord[keep], perp[keep]
            if kind == "sph":  # exact silhouette: the ray plane cuts the sphere in a circle of radius chord
                h = dc * np.cos(delta[keep])
                e_mid = np.arctan2(z0 - z, h)
                half = np.arcsin(np.clip(chord / np.hypot(h, z0 - z), 0.0, 1.0))
                v_top = H / 2.0 - (e_mid + half) * H / np.pi
                v_bot = H / 2.0 - (e_mid - half) * H / np.pi
            else:
                v_top = H / 2.0 - np.arctan2(z1 - z, t) * H / np.pi
                v_bot = H / 2.0 - np.arctan2(z0 - z, t) * H / np.pi
            r0 = max(0, int(np.floor(v_top.min())))
            r1 = min(H - 1, int(np.ceil(v_bot.max())))
            if r1 < r0:
                continue
            rr = np.arange(r0, r1 + 1)[:, None]
            mask = (rr >= v_top[None, :] - 0.5) & (rr <= v_bot[None, :] + 0.5)
            lam = np.sqrt(np.clip(1.0 - (perp / r) ** 2, 0.0, 1.0))
            shade = (0.55 + 0.45 * lam) / (1.0 + 0.03 * t)
            colv = np.clip(np.asarray(color)[None, :] * shade[:, None] * gain[None, :], 0, 255).astype(np.uint8)
            block = img[r0:r1 + 1, idx]
            block = np.where(mask[..., None], colv[None, :, :], block)
            img[r0:r1 + 1, idx] = block


class FisheyeCamera:
    """Equidistant fisheye (r = f * theta) rendered by remapping a panorama window taken at its centre."""

    def __init__(self, world: World, width=640, height=480, f=155.0, cx=320.0, cy=240.0, fov_deg=170.0,
                 pano_width=960, pano_height=480):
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
        self.map_x, self.map_y = cv2.convertMaps(self.map_x, self.map_y, cv2.CV_16SC2)
        self.pano = PanoramaRenderer(world, pano_width, pano_height, columns=columns)

    def render(self, x, y, z, yaw, figures=(), floor_marks=(), gain=(1.0, 1.0, 1.0)) -> np.ndarray:
        window = self.pano.render(x, y, z, yaw, figures, floor_marks, gain)
        return cv2.remap(window, self.map_x, self.map_y, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))

    def project(self, p_optical) -> np.ndarray:
        """Pixel(s) [..., 2] of point(s) [..., 3] in the optical frame (equidistant model)."""
        p = np.asarray(p_optical, dtype=float)
        theta = np.arctan2(np.hypot(p[..., 0], p[..., 1]), p[..., 2])
        psi = np.arctan2(p[..., 1], p[..., 0])
        r = self.f * theta
        return np.stack([self.cx + r * np.cos(psi), self.cy + r * np.sin(psi)], axis=-1)


class LaserScanner:
    """2D LiDAR: beams from ``angle_min`` over a full turn against walls and leg circles."""

    def __init__(self, world: World, beams=720, angle_min=-np.pi, range_min=0.1, range_max=12.0,
                 noise_sigma=0.01, dropout=0.002):
        self.world = world
        self.beams = int(beams)
        self.angle_min = float(angle_min)
        self.angle_increment = TWO_PI / self.beams
        self.angles = self.angle_min + np.arange(self.beams) * self.angle_increment
        self.range_min, self.range_max = float(range_min), float(range_max)
        self.noise_sigma, self.dropout = float(noise_sigma), float(dropout)

    def true_ranges(self, x, y, yaw, circles=None) -> np.ndarray:
        """Noise-free ranges (float64, ``inf`` where nothing is hit) to walls and circles [K, 3] (cx, cy, r)."""
        a = yaw + self.angles
        d = np.stack([np.cos(a), np.sin(a)], axis=1)
        dist, _, _ = cast_rays((x, y), d, self.world.walls)
        if circles is not None and len(circles):
            c = np.asarray(circles, dtype=float)
            rel = c[:, :2] - np.array([x, y])
            proj = d @ rel.T  # [B, K]
            perp2 = (rel ** 2).sum(axis=1)[None, :] - proj ** 2
            r2 = (c[:, 2] ** 2)[None, :]
            hit = (perp2 < r2) & (proj > 0)
            t = np.where(hit, proj - np.sqrt(np.maximum(r2 - perp2, 0.0)), np.inf)
            t = np.where(t > 0, t, np.inf)
            dist = np.minimum(dist, t.min(axis=1))
        return dist

    def scan(self, x, y, yaw, circles=None, rng=None) -> np.ndarray:
        """Measured ranges (float32): noise, ``inf`` beyond ``range_max``, NaN dropouts (with ``rng``)."""
        r = self.true_ranges(x, y, yaw, circles)
        if rng is not None and self.noise_sigma > 0:
            r = r + rng.normal(0.0, self.noise_sigma, r.shape)
        r = np.where(r > self.range_max, np.inf, r)
        r = np.where(r < self.range_min, np.inf, r)
        if rng is not None and self.dropout > 0:
            r = np.where(rng.random(r.shape) < self.dropout, np.nan, r)
        return r.astype(np.float32)
