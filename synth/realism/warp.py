"""Lens distortion, rolling shutter and motion blur, drawn by warping a pinhole render.

The renderers draw pinhole images. A frame of a real camera differs in three ways, all
of which move pixels along directions seen from the optical centre:
- radial distortion (OpenCV plumb_bob k1, k2, k3): output pixel (u, v) sees the ray
  through the *undistorted* normalised point of (u, v);
- rolling shutter: row v is exposed `v / H * readout_s` after row 0, when the camera has
  turned (joints and body move);
- motion blur: each row integrates light over `exposure_s`.

`plan_warp` builds, per sub-exposure sample, a map from every output pixel to a pixel of
one pinhole render made at a reference time (the frame's middle): the pixel's
undistorted ray, turned by the camera's rotation from its own time to the reference
time, projected with the pinhole. `render_warped` renders that pinhole view (with a
margin wide enough for every map, so nothing is clamped at the border) and remaps
radiance (bilinear, averaged over the samples: the blur), mask (bilinear, then a half
threshold), depth and instance ids (nearest neighbour), the last three at the middle
sample, consistently: an output pixel's instance id is the target's exactly where the
warped mask is set.

What the warp leaves out: the camera's translation during the exposure and the target's
own motion (parallax of a few millimetres of travel, negligible at metres of range), and
occlusion changes within an exposure. Measured against a reference that renders every
sub-exposure for real (tests/synth/realism/test_realism_warp.py): see docs/realism.md,
"How the errors are drawn".
Tangential distortion (p1, p2) is not rendered; a non-zero value is refused.
"""

from __future__ import annotations

import dataclasses
import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from hw.optics import Intrinsics
from hw.transforms import apply_T, invert_T
from synth.backend import Backend, RenderOutput, RenderView
from synth.compiled import INDEX_TARGET

#: margins of the pinhole render are rounded up to this many pixels (few distinct sizes,
#: so the renderer rarely rebuilds its framebuffers). 1 px steps would save ~1 % of a
#: 640x480 frame's pixels (~0.1 ms) but change every realistic frame (another render
#: size rasterises a hair differently), and on flat the default mission's refined-centre
#: maximum went from 0.47 to 1.91 px with them: not worth it
MARGIN_STEP_PX = 4
#: the widest margin rendered on any side (px); beyond it the border is replicated
MAX_MARGIN_PX = 96
#: rotation knots sampled across a frame's span (interpolated in between)
ROTATION_KNOTS = 5
#: below this many pixels of motion over a frame the camera counts as still
STILL_PX = 1e-3


#: entries of the table of undistortion scales by squared distorted radius
_SCALE_TABLE = 1 << 16


def _undistort_radius(rd: np.ndarray, k1: float, k2: float, k3: float, dist) -> np.ndarray:
    """Undistorted radii r of distorted radii `rd` (r (1 + k1 r^2 + k2 r^4 + k3 r^6) =
    rd), by Newton's method from r = rd to a step below 1e-15."""
    r = rd.copy()
    for _ in range(50):
        r2 = r * r
        f = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) - rd
        df = 1 + r2 * (3 * k1 + r2 * (5 * k2 + 7 * k3 * r2))
        if np.any(df <= 0):
            raise ValueError(f"distortion {dist} folds the image over within its field of view")
        step = f / df
        r -= step
        if np.max(np.abs(step)) < 1e-15:
            break
    return r


def undistort_normalised(intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) HxW float64 undistorted normalised coordinates of every output pixel:
    the inverse of OpenCV's radial model r_d = r (1 + k1 r^2 + k2 r^4 + k3 r^6).

    The scale r / r_d depends on r_d^2 alone and is smooth in it: Newton's method solves
    it on a table of `_SCALE_TABLE` squared radii from 0 to the farthest pixel's, and each
    pixel interpolates the table linearly (off by < 1e-11 in normalised units, ~1e-8 px;
    the warp's maps are float32, 6e-5 px at 640 px). A 640x480 map: ~5 ms, where Newton
    on every pixel took ~17 ms."""
    k1, k2, p1, p2, k3 = (float(v) for v in intr.dist)
    if p1 or p2:
        raise ValueError(
            f"tangential distortion p1={p1}, p2={p2} is not rendered; give p1 = p2 = 0"
        )
    u = (np.arange(intr.width, dtype=np.float64) - intr.cx) / intr.fx
    v = (np.arange(intr.height, dtype=np.float64) - intr.cy) / intr.fy
    if not (k1 or k2 or k3):
        xd, yd = np.meshgrid(u, v)
        return xd, yd
    q = (u * u)[None, :] + (v * v)[:, None]  # squared distorted radius, H x W
    q_max = max(float(q.max()), 1e-300)
    table_q = np.linspace(0.0, q_max, _SCALE_TABLE)
    table_rd = np.sqrt(table_q)
    r = _undistort_radius(table_rd, k1, k2, k3, intr.dist)
    scale = np.ones(_SCALE_TABLE)
    scale[1:] = r[1:] / table_rd[1:]
    # linear interpolation on the uniform table, in place
    q *= (_SCALE_TABLE - 1) / q_max
    i = q.astype(np.intp)
    np.minimum(i, _SCALE_TABLE - 2, out=i)
    q -= i  # the fraction
    slope = np.diff(scale)
    s = scale[i]
    q *= slope[i]
    s += q
    return u[None, :] * s, v[:, None] * s


@dataclass
class WarpPlan:
    """How to turn one pinhole render into the output frame (see `plan_warp`)."""

    out: Intrinsics
    source: Intrinsics  # the pinhole view to render (margins included)
    maps: list[tuple[np.ndarray, np.ndarray]]  # per sample: float32 map_x, map_y
    mid: int  # the sample whose map takes mask and depth
    margins: tuple[int, int, int, int]  # left, top, right, bottom (px)
    _fixed: list | None = None
    _super: WarpPlan | None = None

    def fixed_maps(self) -> list:
        """The maps in OpenCV's fixed-point form (1/32 px, as INTER_LINEAR uses anyway):
        a remap from them costs about half."""
        if self._fixed is None:
            self._fixed = [cv2.convertMaps(mx, my, cv2.CV_16SC2) for mx, my in self.maps]
        return self._fixed

    def supersampled(self) -> WarpPlan:
        """The same warp from a source rendered at twice the resolution, box-filtered
        2x2 before the remap: the mask's edges then sit within a quarter pixel of where
        a pinhole would put them, not half a pixel twice over (source and output grids).
        OpenCV pixel centres: output pixel u is source coordinate 2u + 0.5, and the 2x2
        box (cv2.blur) centres sample i at i - 0.5, hence 2u + 1."""
        if self._super is not None:
            return self._super
        s = self.source
        src2 = dataclasses.replace(
            s,
            width=2 * s.width,
            height=2 * s.height,
            fx=2 * s.fx,
            fy=2 * s.fy,
            cx=2 * s.cx + 0.5,
            cy=2 * s.cy + 0.5,
            pixel_m=s.pixel_m / 2,
        )
        maps = [(2 * mx + np.float32(1.0), 2 * my + np.float32(1.0)) for mx, my in self.maps]
        self._super = WarpPlan(self.out, src2, maps, self.mid, self.margins)
        return self._super


class _RayCache:
    """Undistorted normalised coordinates by intrinsics (a few recent ones)."""

    def __init__(self, size: int = 8):
        self.size = size
        self._d: OrderedDict = OrderedDict()

    def get(self, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
        key = (intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, tuple(intr.dist))
        hit = self._d.get(key)
        if hit is None:
            hit = undistort_normalised(intr)
            self._d[key] = hit
            if len(self._d) > self.size:
                self._d.popitem(last=False)
        else:
            self._d.move_to_end(key)
        return hit


_RAYS = _RayCache()


class _StillPlans(_RayCache):
    """Distortion-only plans (a still camera) by intrinsics, with fixed-point maps."""

    def get(self, intr: Intrinsics, margins: dict | None) -> WarpPlan:
        base = (intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy, tuple(intr.dist))
        floor = (margins or {}).get((intr.width, intr.height), (0, 0))
        key = (*base, *floor)
        hit = self._d.get(key)
        if hit is None:
            xu, yu = _RAYS.get(intr)
            hit = _build_plan(intr, None, xu, yu, margins)
            key = (*base, *(margins or {}).get((intr.width, intr.height), (0, 0)))
            self._d[key] = hit
            if len(self._d) > self.size:
                self._d.popitem(last=False)
        else:
            self._d.move_to_end(key)
            if margins is not None:  # a plan made before: its margins join the record
                old = margins.get((intr.width, intr.height), (0, 0))
                margins[(intr.width, intr.height)] = (
                    max(old[0], hit.margins[0]),
                    max(old[1], hit.margins[1]),
                )
        return hit


_STILL = _StillPlans()


def rotations_to_reference(
    R_world_cam_at: Callable[[float], np.ndarray],
    t_ref_s: float,
    times_s: np.ndarray,
) -> np.ndarray:
    """(..., 3, 3) rotations taking directions in the camera frame at each of `times_s`
    into the camera frame at `t_ref_s`: R_world_cam(t_ref)^T R_world_cam(t). The camera's
    rotation is sampled at ROTATION_KNOTS times across the span and its rotation vector
    interpolated linearly (exact for a constant angular velocity)."""
    t = np.asarray(times_s, float)
    lo, hi = float(t.min()), float(t.max())
    R_ref_T = np.asarray(R_world_cam_at(t_ref_s))[:3, :3].T
    if hi - lo <= 0:
        rel = R_ref_T @ np.asarray(R_world_cam_at(lo))[:3, :3]
        return np.broadcast_to(rel, (*t.shape, 3, 3)).copy()
    knots = np.linspace(lo, hi, ROTATION_KNOTS)
    rel = [R_ref_T @ np.asarray(R_world_cam_at(k))[:3, :3] for k in knots]
    rv = Rotation.from_matrix(np.stack(rel)).as_rotvec()
    flat = t.ravel()
    vec = np.stack([np.interp(flat, knots, rv[:, i]) for i in range(3)], axis=1)
    return Rotation.from_rotvec(vec).as_matrix().reshape(*t.shape, 3, 3)


def plan_warp(
    out: Intrinsics,
    rotations: np.ndarray | None = None,
    margins: dict | None = None,
) -> WarpPlan | None:
    """A plan for one frame with true intrinsics `out` (distortion included).

    `rotations`: None for a still camera, else (S, H, 3, 3), per exposure sample and row,
    from `rotations_to_reference`. `margins`: a dict the caller keeps, {(width, height):
    (x, y) px}, of the margins rendered so far: they only grow, so that two eyes whose
    needs straddle a step do not alternate between render sizes (updated in place).
    Returns None when the output is the pinhole render itself (no distortion, no
    motion)."""
    no_dist = not any(out.dist)
    if rotations is not None:
        dev = np.abs(rotations - np.eye(3)).max()
        if dev * max(out.fx, out.fy) < STILL_PX:
            rotations = None
    if rotations is None:
        if no_dist:
            return None
        return _STILL.get(out, margins)
    xu, yu = _RAYS.get(out)
    return _build_plan(out, rotations, xu, yu, margins)


def _build_plan(
    out: Intrinsics, rotations: np.ndarray | None, xu, yu, margins: dict | None
) -> WarpPlan:
    if rotations is None:
        samples = [(xu, yu)]
    else:
        d = np.stack([xu, yu, np.ones_like(xu)], axis=-1)  # H x W x 3
        samples = []
        for R_rows in rotations:
            q = np.einsum("hij,hwj->hwi", R_rows, d)
            with np.errstate(divide="ignore", invalid="ignore"):
                samples.append((q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]))
    pix = [(out.fx * x + out.cx, out.fy * y + out.cy) for x, y in samples]
    lo_x = min(float(np.nanmin(px)) for px, _ in pix)
    lo_y = min(float(np.nanmin(py)) for _, py in pix)
    hi_x = max(float(np.nanmax(px)) for px, _ in pix)
    hi_y = max(float(np.nanmax(py)) for _, py in pix)

    def margin(extra: float) -> int:
        # one pixel more: the backend's pixel filter reflects at the render's border, so
        # its outermost row and column are not the scene's; the map stays inside them
        need = max(0.0, extra) + 1.0
        return min(int(math.ceil(need / MARGIN_STEP_PX)) * MARGIN_STEP_PX, MAX_MARGIN_PX)

    # symmetric margins, the larger of the rig's record and this frame's need: both eyes
    # (whose needs differ by a fraction of a pixel) then render the same size, and the
    # renderer keeps its buffers
    mx = margin(max(-lo_x, hi_x - (out.width - 1)))
    my = margin(max(-lo_y, hi_y - (out.height - 1)))
    if margins is not None:  # ... that only grow (see plan_warp)
        old = margins.get((out.width, out.height), (0, 0))
        mx, my = max(mx, old[0]), max(my, old[1])
        margins[(out.width, out.height)] = (mx, my)
    ml, mr, mt, mb = mx, mx, my, my
    source = dataclasses.replace(
        out,
        width=out.width + ml + mr,
        height=out.height + mt + mb,
        cx=out.cx + ml,
        cy=out.cy + mt,
        dist=(0.0, 0.0, 0.0, 0.0, 0.0),
    )
    maps = [((px + ml).astype(np.float32), (py + mt).astype(np.float32)) for px, py in pix]
    return WarpPlan(out, source, maps, len(maps) // 2, (ml, mt, mr, mb))


def apply_warp(plan: WarpPlan, src: RenderOutput, mask: np.ndarray | None = None) -> RenderOutput:
    """Remap a pinhole render of `plan.source` into the output frame. `mask`: the output's
    target mask made elsewhere (`render_warped`'s supersampled one) instead of `src`'s."""
    acc = None
    for m1, m2 in plan.fixed_maps():
        img = cv2.remap(src.radiance, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        acc = img if acc is None else acc + img
    radiance = acc if len(plan.maps) == 1 else acc * np.float32(1.0 / len(plan.maps))
    mx, my = plan.maps[plan.mid]
    depth = None
    if mask is None and src.mask is not None:
        mask = _warp_mask(src.mask, mx, my)
    if src.depth_m is not None:
        depth = cv2.remap(
            src.depth_m.astype(np.float32),
            mx,
            my,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=float("inf"),
        )
    normals = None
    if src.normals_cam is not None:  # nearest neighbour, as depth: one surface's normal
        normals = cv2.remap(
            np.ascontiguousarray(src.normals_cam, dtype=np.float32),
            mx,
            my,
            cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=0,
        )
    ids = None
    if src.instance_ids is not None:
        src_ids = np.ascontiguousarray(src.instance_ids, dtype=np.uint16)
        ids = cv2.remap(
            src_ids, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )
        if mask is not None:
            _target_ids_on_mask(ids, depth, mask, src, mx, my, normals)
    return RenderOutput(
        radiance=np.ascontiguousarray(radiance),
        depth_m=depth,
        mask=mask,
        instance_ids=ids,
        normals_cam=normals,
    )


def _warp_mask(mask: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    """A source mask (bool, or a box-filtered float one) remapped bilinearly, then a half
    threshold: the edge lands between source pixels where it belongs (nearest neighbour
    would jitter it by up to half a source pixel). Outside the source: clear."""
    warped = cv2.remap(
        np.asarray(mask, dtype=np.float32),
        mx,
        my,
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    return warped >= 0.5


#: source pixels (dx, dy) around a pixel's nearest one, nearest first (5x5 but the centre)
_NEIGHBOURS = sorted(
    ((dx, dy) for dx in range(-2, 3) for dy in range(-2, 3) if dx or dy),
    key=lambda d: (d[0] ** 2 + d[1] ** 2, d),
)


def _target_ids_on_mask(ids, depth, mask, src: RenderOutput, mx, my, normals=None) -> None:
    """Make `ids` (warped by nearest neighbour) say the target exactly where the warped
    `mask` (bilinear, half threshold: the finer edge) does, in place. At an edge pixel
    whose nearest source pixel disagrees with the mask, the nearest source pixel within
    two that agrees gives the pixel its id and, with `depth` and `normals`, its depth and
    normal (so an id, its depth and its normal always come from one surface); where none
    does (not seen), the target's id or the sky's."""
    ys, xs = np.nonzero((ids == INDEX_TARGET) != mask)
    if not len(ys):
        return
    want = mask[ys, xs]
    src_ids = src.instance_ids
    h, w = src_ids.shape
    sx, sy = np.rint(mx[ys, xs]).astype(np.intp), np.rint(my[ys, xs]).astype(np.intp)
    new_ids = np.where(want, INDEX_TARGET, 0).astype(np.uint16)
    new_depth = depth[ys, xs] if depth is not None else None
    new_normals = normals[ys, xs] if normals is not None else None
    open_ = np.ones(len(ys), bool)
    for dx, dy in _NEIGHBOURS:
        px, py = np.clip(sx + dx, 0, w - 1), np.clip(sy + dy, 0, h - 1)
        cand = src_ids[py, px]
        take = open_ & ((cand == INDEX_TARGET) == want)
        new_ids[take] = cand[take]
        if new_depth is not None:
            new_depth[take] = src.depth_m[py[take], px[take]]
        if new_normals is not None:
            new_normals[take] = src.normals_cam[py[take], px[take]]
        open_ &= ~take
        if not open_.any():
            break
    ids[ys, xs] = new_ids
    if depth is not None:
        depth[ys, xs] = new_depth
    if normals is not None:
        normals[ys, xs] = new_normals


def render_warped(
    backend: Backend, view: RenderView, plan: WarpPlan | None, supersample_mask: bool = True
) -> RenderOutput:
    """Render `view` (true intrinsics, the camera pose at the reference time) through
    `plan`: the pinhole source view, then the warp. `plan` None renders `view` as is.

    When the view asks for a mask, the mask comes from a source at twice the resolution
    (`WarpPlan.supersampled`, box-filtered 2x2 before the remap), so that it is accurate
    to a fraction of a pixel; only the window of that source the target's bounding sphere
    can cover is drawn (`_target_window`), the radiance, depth and ids coming from the
    source at the output's resolution as without a mask (the image is the same either
    way). `supersample_mask=False` skips that (Blender, whose frames cost seconds)."""
    if plan is None:
        return backend.render(view)
    if not (view.want_mask and supersample_mask):
        return apply_warp(plan, backend.render(dataclasses.replace(view, intrinsics=plan.source)))
    src = backend.render(dataclasses.replace(view, intrinsics=plan.source, want_mask=False))
    return apply_warp(plan, src, mask=_supersampled_mask(backend, view, plan))


#: the supersampled mask's window is padded by this many of its pixels on every side and
#: its size rounded up to a multiple of `_WINDOW_STEP_PX` (fewer framebuffer sizes)
_WINDOW_PAD_PX = 4
_WINDOW_STEP_PX = 32


def _target_window(backend: Backend, view: RenderView, src2: Intrinsics):
    """(x0, y0, width, height) of the part of the pinhole view `src2` (OpenCV pixels) the
    target's bounding sphere can cover, padded; (0, 0, 0, 0) where it lies outside the
    view; None where the sphere reaches the camera's plane (no finite bound: draw it
    all). Conservative: the bounding box of the projected corners of the cube about the
    sphere contains the sphere's projection."""
    target = getattr(backend.scene, "target", None)
    if target is None:
        return 0, 0, 0, 0
    centre_world = np.asarray(view.T_world_target, float)[:3, 3]
    c = apply_T(invert_T(np.asarray(view.T_world_cam, float)), centre_world[None])[0]
    r = 1.02 * target.bounding_radius_m
    if c[2] - r <= 1e-3:
        return None
    corners = c + r * np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    u, v = src2.project(corners).T  # every corner lies in front of the camera
    x0 = max(int(math.floor(u.min())) - _WINDOW_PAD_PX, 0)
    y0 = max(int(math.floor(v.min())) - _WINDOW_PAD_PX, 0)
    x1 = min(int(math.ceil(u.max())) + _WINDOW_PAD_PX + 1, src2.width)
    y1 = min(int(math.ceil(v.max())) + _WINDOW_PAD_PX + 1, src2.height)
    if x1 <= x0 or y1 <= y0:
        return 0, 0, 0, 0

    def grow(lo: int, hi: int, full: int) -> tuple[int, int]:
        n = min(-(-(hi - lo) // _WINDOW_STEP_PX) * _WINDOW_STEP_PX, full)
        lo = min(lo, full - n)  # grown to the right, or left where the view ends
        return lo, n

    x0, w = grow(x0, x1, src2.width)
    y0, h = grow(y0, y1, src2.height)
    return x0, y0, w, h


def _supersampled_mask(backend: Backend, view: RenderView, plan: WarpPlan) -> np.ndarray:
    """The output's target mask from the supersampled source: the window of it the
    target can cover drawn (`_target_window`), box-filtered 2x2 and remapped with the
    middle sample's map (bilinear, then a half threshold); elsewhere the mask is clear."""
    sup = plan.supersampled()
    src2 = sup.source
    win = _target_window(backend, view, src2)
    x0, y0, w, h = win if win is not None else (0, 0, src2.width, src2.height)
    if w == 0:
        return np.zeros((plan.out.height, plan.out.width), bool)
    crop = dataclasses.replace(src2, width=w, height=h, cx=src2.cx - x0, cy=src2.cy - y0)
    out = backend.render(RenderView(view.T_world_cam, crop, view.T_world_target, want_mask=True))
    mx, my = sup.maps[sup.mid]
    if x0 or y0:
        mx, my = mx - np.float32(x0), my - np.float32(y0)
    return _warp_mask(cv2.blur(out.mask.astype(np.float32), (2, 2)), mx, my)


def blur_samples(
    out: Intrinsics,
    R_world_cam_at: Callable[[float], np.ndarray],
    start_s: float,
    exposure_s: float,
    px_per_sample: float,
    max_samples: int,
) -> int:
    """How many sub-exposure samples the blur needs: one per `px_per_sample` of image
    motion (the camera's rotation over the exposure times the focal length in pixels,
    plus the image half-diagonal's share of a roll), between 1 and `max_samples`."""
    if exposure_s <= 0:
        return 1
    R0 = np.asarray(R_world_cam_at(start_s))[:3, :3]
    R1 = np.asarray(R_world_cam_at(start_s + exposure_s))[:3, :3]
    rv = Rotation.from_matrix(R0.T @ R1).as_rotvec()
    f = max(out.fx, out.fy)
    half_diag = 0.5 * math.hypot(out.width, out.height)
    motion_px = f * math.hypot(rv[0], rv[1]) + half_diag * abs(rv[2])
    return int(min(max(math.ceil(motion_px / px_per_sample), 1), max_samples))


def plan_frame(
    out: Intrinsics,
    R_world_cam_at: Callable[[float], np.ndarray] | None,
    start_s: float,
    exposure_s: float = 0.0,
    readout_s: float = 0.0,
    samples: int = 1,
    margins: dict | None = None,
) -> tuple[WarpPlan | None, float]:
    """(plan, reference time) for one frame whose row 0 starts exposing at `start_s`.
    The pinhole render is to be made at the reference time, the middle of the frame's
    span (`start_s + (exposure_s + readout_s) / 2`). `R_world_cam_at(t)`: the camera's
    true orientation (3x3 or 4x4) at t; None for a camera that does not move."""
    span = exposure_s + readout_s
    t_ref = start_s + 0.5 * span
    if R_world_cam_at is None or span <= 0:
        return plan_warp(out, None, margins), t_ref
    rows = np.arange(out.height, dtype=np.float64) / out.height * readout_s
    s = (np.arange(samples, dtype=np.float64) + 0.5) / samples * exposure_s
    times = start_s + s[:, None] + rows[None, :]
    rotations = rotations_to_reference(R_world_cam_at, t_ref, times)
    return plan_warp(out, rotations, margins), t_ref
