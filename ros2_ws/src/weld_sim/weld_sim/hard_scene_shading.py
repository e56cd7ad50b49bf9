"""The hard set's shading: lamp, highlights, occlusion in the gap, marks and clutter (clamps, a
torch) drawn into a rendered scene."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from weld_perception.camera_model import CameraModel
from weld_sim import scene_renderer as sr
from weld_sim.hard_scene_geometry import (FAR_M, TABLE_RADIUS_M, _Pipe, _Scene, _albedo,
                                          _coverage_px, _edge_px, _table_albedo, _texture_map,
                                          _window_coords)


# --------------------------------------------------------------------------------------------
# rendering

def _shade(rng, scene: _Scene, table: dict, cam: CameraModel, rays: np.ndarray,
           light: dict) -> tuple[np.ndarray, np.ndarray]:
    """Linear BGR radiance (H, W, 3) float32 of the scene seen through cam."""
    h, w = rays.shape[:2]
    c = cam.translation
    with np.errstate(divide='ignore', invalid='ignore'):
        depth = np.where(rays[..., 2] < 0, np.float32(-c[2]) / rays[..., 2],
                         np.float32(np.inf)).astype(np.float32)       # the table
    owner = np.full((h, w), len(scene.surfaces), np.int16)
    # the table ends TABLE_RADIUS_M from the scene; beyond it a dim far wall (owner -1)
    far_x = c[0] + depth * rays[..., 0] - scene.target[0]
    far_y = c[1] + depth * rays[..., 1] - scene.target[1]
    far = ~(np.hypot(far_x, far_y) < TABLE_RADIUS_M)
    depth[far] = FAR_M
    owner[far] = -1
    for i, surf in enumerate(scene.surfaces):
        t = surf.hit(c, rays)
        nearer = t < depth
        owner[nearer] = i
        depth[nearer] = t[nearer]
    p = c.astype(np.float32) + depth[..., None] * rays
    normal = np.zeros((h, w, 3), np.float32)
    albedo = np.zeros((h, w, 3), np.float32)
    spec = np.zeros((h, w), np.float32)
    shin = np.full((h, w), 20.0, np.float32)
    occl = np.ones((h, w), np.float32)
    streak = np.zeros((h, w), np.float32)
    seam_sd = np.full((h, w), np.inf, np.float32)     # [m] distance from the seam line
    textures: dict = {}

    wall = owner == -1
    albedo[wall] = 0.03
    normal[wall] = -rays[wall]
    # the table, then each surface, in the bounding window of the pixels it owns
    for i in range(len(scene.surfaces) + 1):
        m = owner == i
        if not m.any():
            continue
        rows, cols = np.nonzero(m.any(axis=1))[0], np.nonzero(m.any(axis=0))[0]
        win = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        mw = m[win]
        if i == len(scene.surfaces):
            alb, holes = _table_albedo(rng, table, p[win][..., 0], p[win][..., 1], mw)
            albedo[win][mw] = alb[mw]
            occl[win][mw] = (1 - 0.9 * holes)[mw]
            normal[win][mw] = (0, 0, 1)
            spec[win][mw] = 0.15
            continue
        surf = scene.surfaces[i]
        mat = surf.material
        key = surf.name.replace('_side', '')
        if key not in textures:            # faces of one plate share one texture stream
            textures[key] = int(rng.integers(1 << 62))
        sub = np.random.default_rng([textures[key], i])
        pw, s_, r_ = surf.coords(c, rays[win], depth[win])
        if isinstance(surf, _Pipe):
            radial = pw - (surf.o.astype(np.float32) + s_[..., None] * surf.a.astype(np.float32))
            nw = radial / np.maximum(np.linalg.norm(radial, axis=-1, keepdims=True), 1e-9)
            normal[win][mw] = nw[mw]
        else:
            normal[win][mw] = surf.normal
        alb = _albedo(sub, mat, s_, r_, mw)
        if mat.get('side'):
            alb *= np.float32(0.7)
        albedo[win][mw] = alb[mw]
        spec[win][mw] = mat['specular']
        shin[win][mw] = mat['shininess']
        ang = mat['brush_angle']
        if mat['brush'] > 0 and mat['specular'] > 0.2:
            sc, rc, b = _window_coords(s_, r_, mw)
            st = sr._noise_layer(sub, _texture_map(sc, rc), 0.002, b,
                                 (math.cos(ang), math.sin(ang)), 30.0)
            streak[win][mw] = np.clip(st, -1, 2)[mw]
    # the seam: signed distance of each hit from the seam line on its own surface
    if scene.seam3d is not None:
        seam_sd = _seam_distance(scene, p, owner)
        if scene.joint_type == sr.JOINT_T or isinstance(scene.surfaces[0], _Pipe):
            # the seam is on the plates (corner) or the pipe; the table is not near it
            seam_sd[owner == len(scene.surfaces)] = np.inf
    # lighting: a point lamp with an inverse-square fall-off inside a soft cone, ambient
    lamp = light['pos'].astype(np.float32)
    to_l = lamp - p
    dist_l = np.linalg.norm(to_l, axis=-1)
    to_l /= dist_l[..., None]
    ndotl = np.clip(np.sum(normal * to_l, axis=-1), 0, 1)
    axis = light['axis'].astype(np.float32)
    cone = np.clip((-(to_l @ axis) - light['cos_outer']) / (1 - light['cos_outer']), 0, 1)
    cone = cone ** light['cone_power']
    irr = light['power'] * ndotl * cone / (dist_l ** 2) + light['ambient']
    view = -rays
    half_v = to_l + view
    half_v /= np.linalg.norm(half_v, axis=-1, keepdims=True)
    ndoth = np.clip(np.sum(normal * half_v, axis=-1), 0, 1)
    highlight = spec * ndoth ** shin * (1 + 1.5 * streak) * light['power'] * cone \
        / dist_l ** 2 * 0.3
    # occlusion: the gap floor and the fillet corner get less light
    if scene.seam3d is not None and np.isfinite(seam_sd).any():
        occl *= _seam_occlusion(scene, seam_sd, rng)
    radiance = albedo * (irr * occl)[..., None] + np.clip(highlight, 0, 50)[..., None]
    return radiance.astype(np.float32)


def _seam_distance(scene: _Scene, p: np.ndarray, owner: np.ndarray) -> np.ndarray:
    """[m] distance of each hit point from the seam centreline (3-D, to the nearest sample)."""
    seam = scene.seam3d
    if scene.joint_type == sr.JOINT_BUTT and seam[0, 2] == seam[-1, 2] and \
            abs(seam[0, 2] - seam[len(seam) // 2, 2]) < 1e-12:
        a, b = seam[0, :2], seam[-1, :2]
        d = (b - a) / np.linalg.norm(b - a)
        rel = p[..., :2] - a.astype(np.float32)
        along = rel @ d.astype(np.float32)
        across = rel @ np.array([-d[1], d[0]], np.float32)
        length = float(np.linalg.norm(b - a))
        out = np.abs(across).astype(np.float32)
        return np.where((along >= 0) & (along <= length), out, np.inf).astype(np.float32)
    if len(seam) > 300:                                          # the pipe circle
        centre = seam.mean(axis=0)
        n_ax = np.cross(seam[10] - centre, seam[200] - centre)
        n_ax /= np.linalg.norm(n_ax)
        return np.abs((p - centre.astype(np.float32)) @ n_ax.astype(np.float32))
    a, b = seam[0], seam[-1]
    d = (b - a) / np.linalg.norm(b - a)
    rel = p - a.astype(np.float32)
    along = rel @ d.astype(np.float32)
    perp = rel - along[..., None] * d.astype(np.float32)
    out = np.linalg.norm(perp, axis=-1)
    length = float(np.linalg.norm(b - a))
    return np.where((along >= 0) & (along <= length), out, np.inf).astype(np.float32)


def _seam_occlusion(scene: _Scene, sd: np.ndarray, rng) -> np.ndarray:
    """Light reaching points near the seam [0..1]: dark in a gap, shaded in a corner."""
    out = np.ones(sd.shape, np.float32)
    finite = np.isfinite(sd)
    if scene.gap_m > 0:
        sd_px = _edge_px(np.where(finite, sd - scene.gap_m / 2, 1.0))
        cov = _coverage_px(sd_px)                 # 1 inside the gap opening
        floor = rng.uniform(0.03, 0.3)
        out *= 1 - (1 - floor) * cov
    if scene.seam_line_width > 0:
        sd_px = _edge_px(np.where(finite, sd - scene.seam_line_width / 2, 1.0))
        out *= 1 - scene.seam_line_depth * _coverage_px(sd_px)
    if scene.joint_type == sr.JOINT_T:
        reach = rng.uniform(0.002, 0.012)
        out *= 1 - rng.uniform(0.1, 0.5) * np.exp(-np.where(finite, sd, 1.0) / reach)
    return out


def _draw_marks(scene: _Scene, cam: CameraModel, img: np.ndarray) -> None:
    """Chalk and marker lines on the plates (drawn through the camera at the plate top)."""
    for _surface, xy, width, bgr, z in scene.lines:
        layer = np.zeros(img.shape[:2], np.float32)
        cam_z = dataclasses.replace(cam, plate_surface_z=float(z))
        sr._draw_lines(layer, cam_z, [xy], width, cam_z.metres_per_pixel(), 1.0)
        layer = np.clip(layer, 0, 1)[..., None]
        # the mark is lit like the plate under it: scale the plate's radiance by the albedo
        # ratio (chalk ~0.9, ink ~0.03 against steel ~0.35)
        img += (img * (np.asarray(bgr, np.float32) / 0.35) - img) * layer * 0.85


def _clutter(rng, img: np.ndarray, notes: dict) -> None:
    """Clamps and a torch nozzle in view, drawn over the scene (linear radiance)."""
    h, w = img.shape[:2]
    level = float(np.percentile(img[::4, ::4], 90)) + 1e-3
    if rng.random() < 0.3:                                    # a C-clamp body from a border
        side = int(rng.integers(4))
        L = rng.uniform(0.15, 0.35) * min(w, h)
        wid = rng.uniform(0.05, 0.12) * min(w, h)
        along = rng.uniform(0.1, 0.9)
        cx, cy = [(along * w, 0), (w, along * h), (along * w, h), (0, along * h)][side]
        a = [math.pi / 2, math.pi, -math.pi / 2, 0][side] + rng.uniform(-0.5, 0.5)
        d = np.array([math.cos(a), math.sin(a)])
        nrm = np.array([-d[1], d[0]])
        c0 = np.array([cx, cy]) - d * L * 0.2
        poly = np.array([c0 - nrm * wid / 2, c0 + d * L - nrm * wid / 2, c0 + d * L + nrm * wid
                         / 2, c0 + nrm * wid / 2])
        mask = np.zeros((h, w), np.float32)
        cv2.fillPoly(mask, [np.round(poly * 16).astype(np.int32)], 1.0, cv2.LINE_AA, shift=4)
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        across = ((uu - c0[0]) * nrm[0] + (vv - c0[1]) * nrm[1]) / (wid / 2)
        shade = (0.4 + 0.6 * np.clip(1 - across ** 2, 0, 1)) * level * rng.uniform(0.2, 0.7)
        colour = np.array(rng.choice([[0.2, 0.2, 0.8], [0.6, 0.3, 0.1], [0.3, 0.3, 0.3]]),
                          np.float32)
        img += (colour * shade[..., None] - img) * mask[..., None]
        notes['clamp'] = True
    if rng.random() < 0.25:                                   # a torch nozzle from the bottom
        x = rng.uniform(0.15, 0.85) * w
        rad = rng.uniform(0.03, 0.07) * min(w, h)
        tip = np.array([x + rng.normal(0, 0.05 * w), h * rng.uniform(0.5, 0.85)])
        base = np.array([x, h + rad])
        d = (tip - base) / np.linalg.norm(tip - base)
        nrm = np.array([-d[1], d[0]])
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
        along = (uu - base[0]) * d[0] + (vv - base[1]) * d[1]
        across = ((uu - base[0]) * nrm[0] + (vv - base[1]) * nrm[1]) / rad
        length = float(np.linalg.norm(tip - base))
        mask = np.clip(1 - np.abs(across), 0, 1) * (along <= length) * (along >= 0)
        mask = np.clip(mask * rad, 0, 1).astype(np.float32)
        shade = level * (0.5 + 1.2 * np.clip(1 - (across - 0.3) ** 2, 0, 1)) \
            * rng.uniform(0.5, 1.3)
        copper = np.array([0.25, 0.45, 0.75], np.float32)
        img += (copper * shade[..., None] - img) * mask[..., None]
        notes['torch'] = True
