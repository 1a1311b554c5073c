"""The fast backend: pyrender on headless EGL, lighting baked into vertex colours.

Construction bakes the static lighting (``synth.baked_lighting``: Lambert sun term with cast
sun shadows, plus sky ambient) into the vertex colours of one merged static mesh, so each
frame is a single unlit (``RenderFlags.FLAT``) pass: on Mesa llvmpipe the default lit shader
is the slow part. The pyrender scene is built once; frames move only the camera node and
the target node, and one OffscreenRenderer serves every frame (its framebuffers are rebuilt
only when the image size changes).

The target only translates, so its Lambert term is baked in its own frame too. Shadows on
it are approximated: per frame (when it moves) a few points on its sun-facing side are
tested against the terrain and the static casters, and the target is drawn from one of
``TARGET_SHADOW_LEVELS`` baked copies whose sun term is scaled by the fraction of those
points that see the sun (each copy made and uploaded when first shown). The moving target
casts no shadow on the static parts.

Outputs (see synth.backend.RenderOutput):
- radiance: the colour buffer is floating point (not pyrender's 8-bit one), so the linear
  radiance keeps its precision for the sensor model, which applies the sRGB curve;
- mask and instance ids: free, no second pass. Without MSAA every part writes its
  `object_index` / 255 as alpha (the sky 0), so the alpha of the same depth-tested pass,
  times 255 and rounded, is the instance id each pixel's centre sees, occlusion included,
  and the target's mask is where it equals INDEX_TARGET (ids up to 255). With MSAA
  resolved alphas would mix ids at edges, so there the target writes alpha 0 and all
  else 1, the mask is where at least half a pixel's samples are the target's, and
  instance ids are refused. Read back only when asked for;
- depth: read back and linearised only when asked for;
- surface normals (`RenderView.want_normals`): a second flat pass of a scene of their own,
  built when first asked for, whose vertex colours are the world-frame shading normals
  (synth.surface_normals.crease_split: smooth, but sharp across creases) as (n + 1) / 2
  (the flat shader clamps to [0, 1]); read back, renormalised and turned into the
  camera's optical frame. Costs a pass only when asked for. With MSAA (the lit path) the
  pass is multisampled too, so edge pixels blend their surfaces' normals.

Anti-aliasing: llvmpipe's MSAA roughly doubles the frame time, so the fast path renders
one sample per pixel and applies a small normalised reconstruction filter to the radiance
(`pixel_filter_px`, 0.5 px standard deviation, ~0.2 ms at 320x240), which smooths
staircase edges without moving anything (mask and depth stay unfiltered).

``lit=True`` renders the same geometry through pyrender's default lit shader instead
(MetallicRoughness materials with the albedo, a DirectionalLight for the sun, ambient
light for the sky, no shadows): the peer of the benchmark.

Camera: OpenCV K and optical pose go through ``synth.gl_conventions`` (half-pixel principal
point shift, OpenCV -> OpenGL camera axes). Lens distortion is not rendered; a non-zero
``dist`` is refused.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pyrender  # noqa: E402
from OpenGL import GL  # noqa: E402

from hw.transforms import frame_with_z, make_T  # noqa: E402
from synth.backend import Backend, RenderOutput, RenderView  # noqa: E402
from synth.baked_lighting import (  # noqa: E402
    CasterShadows,
    SunOcclusion,
    lambert_radiance,
    perpendicular_basis,
    sun_cosine,
    unit_sun,
)
from synth.compiled import INDEX_TARGET, CompiledScene, MeshPart  # noqa: E402
from synth.gl_conventions import T_world_glcam, gl_principal_point  # noqa: E402
from synth.surface_normals import crease_split  # noqa: E402

#: materials of ground parts: shaded by the heightfield, never used as mesh casters
GROUND_MATERIALS = ("ground", "sand", "floor")
#: number of pre-baked sun fractions for the target (0, 1/(n-1), ..., 1)
TARGET_SHADOW_LEVELS = 5
#: standard deviation (px) of the fast path's pixel filter, which stands in for anti-aliasing
DEFAULT_PIXEL_FILTER_PX = 0.5
#: the widest a 3-tap filter can be (px)
MAX_PIXEL_FILTER_PX = math.sqrt(0.5)
#: the largest instance id alpha carries (alpha = id / _MAX_ID, exact in 8-bit and float)
_MAX_ID = 255
#: colour buffer formats by precision (bits per channel)
_COLOR_FORMATS = {8: GL.GL_RGBA8, 16: GL.GL_RGBA16F, 32: GL.GL_RGBA32F}


class _FloatRenderer(pyrender.Renderer):
    """pyrender's renderer with a floating-point colour buffer, a chosen MSAA sample count
    (0 = none), and depth and alpha read back only when `read_depth` / `read_alpha` are set."""

    def __init__(self, width: int, height: int, samples: int, color_format: int):
        super().__init__(width, height)
        self.samples = samples
        self.color_format = color_format
        self.read_depth = False
        self.read_alpha = False
        self._max_lights: dict[int, list[int]] = {}

    # per-frame overheads of pyrender's own versions: a LAPACK 4x4 inverse (about 1 ms when
    # BLAS threads compete with llvmpipe's) and a GL state query per primitive

    def _get_camera_matrices(self, scene):
        node = scene.main_camera_node
        if node is None:
            raise ValueError("cannot render a scene without a camera")
        P = node.camera.get_projection_matrix(
            width=self.viewport_width, height=self.viewport_height
        )
        pose = scene.get_pose(node)
        V = np.eye(4)
        V[:3, :3] = pose[:3, :3].T
        V[:3, 3] = -pose[:3, :3].T @ pose[:3, 3]  # the camera pose is rigid
        return V, P

    def _compute_max_n_lights(self, flags):
        key = int(flags & pyrender.RenderFlags.SHADOWS_ALL)
        if key not in self._max_lights:
            self._max_lights[key] = super()._compute_max_n_lights(flags)
        return list(self._max_lights[key])

    def _configure_main_framebuffer(self):
        dims = (self.viewport_width, self.viewport_height)
        if self._main_fb is not None and self._main_fb_dims == dims:
            return
        self._delete_main_framebuffer()
        w, h = dims
        self._main_cb, self._main_db = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, self.color_format, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
        self._main_fb = GL.glGenFramebuffers(1)
        _attach(self._main_fb, self._main_cb, self._main_db)
        if self.samples > 0:
            self._main_cb_ms, self._main_db_ms = GL.glGenRenderbuffers(2)
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb_ms)
            GL.glRenderbufferStorageMultisample(
                GL.GL_RENDERBUFFER, self.samples, self.color_format, w, h
            )
            GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db_ms)
            GL.glRenderbufferStorageMultisample(
                GL.GL_RENDERBUFFER, self.samples, GL.GL_DEPTH_COMPONENT24, w, h
            )
            self._main_fb_ms = GL.glGenFramebuffers(1)
            _attach(self._main_fb_ms, self._main_cb_ms, self._main_db_ms)
        else:
            self._main_fb_ms = self._main_fb  # draw straight into the read framebuffer
        self._main_fb_dims = dims

    def _delete_main_framebuffer(self):
        fbs = {f for f in (self._main_fb, self._main_fb_ms) if f is not None}
        rbs = [r for r in (self._main_cb, self._main_db, self._main_cb_ms, self._main_db_ms)]
        if fbs:
            GL.glDeleteFramebuffers(len(fbs), list(fbs))
        rbs = [r for r in rbs if r is not None]
        if rbs:
            GL.glDeleteRenderbuffers(len(rbs), rbs)
        self._main_fb = self._main_cb = self._main_db = None
        self._main_fb_ms = self._main_cb_ms = self._main_db_ms = None
        self._main_fb_dims = (None, None)

    def _read_main_framebuffer(self, scene, flags):
        w, h = self._main_fb_dims
        if self._main_fb_ms != self._main_fb:
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
            mask = GL.GL_COLOR_BUFFER_BIT | (GL.GL_DEPTH_BUFFER_BIT if self.read_depth else 0)
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, mask, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
        # rows come out top first: the camera flips y (see _CvIntrinsicsCamera)
        fmt, nch = (GL.GL_RGBA, 4) if self.read_alpha else (GL.GL_RGB, 3)
        color = _as_array(GL.glReadPixels(0, 0, w, h, fmt, GL.GL_FLOAT), (h, w, nch))
        depth = None
        if self.read_depth:
            d = _as_array(GL.glReadPixels(0, 0, w, h, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT), (h, w))
            cam = scene.main_camera_node.camera
            depth = _linear_depth(d, cam.znear, cam.zfar)
        return color, depth


def _as_array(buf, shape: tuple[int, ...]) -> np.ndarray:
    """A writable float32 array of `shape` over what glReadPixels returned."""
    a = np.asarray(buf) if isinstance(buf, np.ndarray) else np.frombuffer(buf, np.float32)
    a = a.reshape(shape)
    return a if a.flags.writeable and a.dtype == np.float32 else np.array(a, np.float32)


class _CvIntrinsicsCamera(pyrender.IntrinsicsCamera):
    """pyrender's IntrinsicsCamera with image y flipped in clip space, so that the
    framebuffer's first row is the image's top row (no flip after read-back). The pixel
    geometry is unchanged: give it the principal point of gl_principal_point()."""

    def get_projection_matrix(self, width=None, height=None):
        P = super().get_projection_matrix(width, height)
        P[1, :] *= -1.0
        return P


def _attach(fb: int, color_rb: int, depth_rb: int) -> None:
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, fb)
    GL.glFramebufferRenderbuffer(
        GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, color_rb
    )
    GL.glFramebufferRenderbuffer(
        GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, depth_rb
    )
    status = GL.glCheckFramebufferStatus(GL.GL_DRAW_FRAMEBUFFER)
    if status != GL.GL_FRAMEBUFFER_COMPLETE:
        raise RuntimeError(f"OpenGL framebuffer incomplete (status {status:#x})")


def _linear_depth(d_window: np.ndarray, znear: float, zfar: float) -> np.ndarray:
    """Window depth in [0, 1] -> distance along the optical axis (m); inf where cleared."""
    # in place, operation for operation (2nf / ((f + n) - (2d - 1)(f - n))): the same
    # float64 values as the plain expression without its four temporaries (~2x faster)
    z = d_window.astype(np.float64)
    z *= 2.0
    z -= 1.0
    z *= zfar - znear
    np.subtract(zfar + znear, z, out=z)
    np.divide(2.0 * znear * zfar, z, out=z)
    out = z.astype(np.float32)
    out[d_window >= 1.0] = np.inf
    return out


class _Offscreen(pyrender.OffscreenRenderer):
    """An OffscreenRenderer whose renderer is the float-buffer `_FloatRenderer`."""

    def __init__(self, width: int, height: int, samples: int, color_format: int):
        self._samples = samples
        self._color_format = color_format
        super().__init__(width, height)

    def _create(self):
        super()._create()
        _keep_egl_display(self._platform)
        self._renderer = _FloatRenderer(
            self.viewport_width, self.viewport_height, self._samples, self._color_format
        )


def _keep_egl_display(platform) -> None:
    """Make deleting this renderer destroy only its own EGL context.

    pyrender's EGL platform calls eglTerminate on delete, and EGL hands every context in a
    process the same display, so closing one backend would break every other live one (a
    second rig in the same test run, say). The display stays initialised until exit.
    """

    def delete_context() -> None:
        from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

        if platform._egl_display is not None and platform._egl_context is not None:
            eglMakeCurrent(platform._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
            eglDestroyContext(platform._egl_display, platform._egl_context)
        platform._egl_context = None
        platform._egl_display = None

    if hasattr(platform, "_egl_display"):
        platform.delete_context = delete_context


def _world_geometry(part: MeshPart) -> tuple[np.ndarray, np.ndarray]:
    """The part's vertices (m) and normals in the world frame."""
    R, t = part.T_world_part[:3, :3], part.T_world_part[:3, 3]
    if np.array_equal(R, np.eye(3)):  # placed by a translation (every compiled part)
        return part.vertices + t, part.normals
    return part.vertices @ R.T + t, part.normals @ R.T


def _primitive(positions, faces, colors, alpha, normals=None, lit: bool = False):
    """A mesh primitive; `alpha` one value or one per vertex."""
    a = np.broadcast_to(np.asarray(alpha, np.float32).reshape(-1, 1), (len(colors), 1))
    rgba = np.concatenate([np.asarray(colors, np.float32), a], axis=1)
    if lit:
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0],
            metallicFactor=0.0,
            roughnessFactor=1.0,
            doubleSided=True,
        )
    else:
        material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[1.0, 1.0, 1.0, 1.0], doubleSided=True
        )
    return pyrender.Primitive(
        positions=np.asarray(positions, np.float32),
        normals=None if normals is None else np.asarray(normals, np.float32),
        color_0=rgba,
        indices=np.asarray(faces, np.uint32),
        material=material,
    )


class PyrenderBackend(Backend):
    """Fast renderer of a compiled scene (see the module docstring).

    Options: `lit` (False: baked lighting, flat pass; True: pyrender's lit shader),
    `msaa_samples` (multisample anti-aliasing: 0 = none, the fast default, as llvmpipe's
    MSAA costs about twice the whole frame; 4 for `lit`, pyrender's own setting),
    `color_bits` (16 or 32 bit float colour buffer; 8 is fixed point, for comparison),
    `pixel_filter_px` (standard deviation in px of a 3x3 binomial reconstruction filter on
    the radiance, 0 = off; default 0.5 px on the fast path without MSAA, which smooths the
    staircase of point-sampled edges for ~0.2 ms where 4x MSAA would double the frame
    time; it sums to one, so flat areas keep their radiance, and mask and depth are not
    filtered),
    `znear_m` / `zfar_m` (clip planes, m).
    """

    name = "pyrender"

    def __init__(
        self,
        scene: CompiledScene,
        *,
        lit: bool = False,
        msaa_samples: int | None = None,
        color_bits: int = 16,
        znear_m: float = 0.05,
        zfar_m: float = 1000.0,
        pixel_filter_px: float | None = None,
    ):
        super().__init__(scene)
        if color_bits not in _COLOR_FORMATS:
            raise ValueError(f"color_bits={color_bits!r}; allowed: {sorted(_COLOR_FORMATS)}")
        if msaa_samples is None:
            msaa_samples = 4 if lit else 0
        if pixel_filter_px is None:
            pixel_filter_px = 0.0 if lit or msaa_samples else DEFAULT_PIXEL_FILTER_PX
        if not 0.0 <= pixel_filter_px <= MAX_PIXEL_FILTER_PX:
            raise ValueError(
                f"pixel_filter_px={pixel_filter_px!r}; allowed: 0 (off) to {MAX_PIXEL_FILTER_PX}"
            )
        a = 0.5 * pixel_filter_px**2  # 3-tap binomial [a, 1 - 2a, a] has variance 2a
        self._filter = np.array([a, 1 - 2 * a, a], np.float32) if a > 0 else None
        if msaa_samples not in (0, 2, 4, 8):
            raise ValueError(f"msaa_samples={msaa_samples!r}; allowed: 0, 2, 4, 8")
        if not 0 < znear_m < zfar_m:
            raise ValueError(f"clip planes znear_m={znear_m}, zfar_m={zfar_m}: need 0 < near < far")
        moving = [p.name for p in scene.parts if not p.static and p.object_index != INDEX_TARGET]
        if moving:
            raise ValueError(
                f"parts {moving} are not static: the pyrender backend moves only the target"
            )
        self.lit = bool(lit)
        self._samples = int(msaa_samples)
        #: alpha carries instance ids (no MSAA) or only the target flag (see the docstring)
        self._ids = self._samples == 0
        too_big = [p.name for p in scene.parts if not 0 <= p.object_index <= _MAX_ID]
        if self._ids and too_big:
            raise ValueError(f"parts {too_big} have object_index outside 0..{_MAX_ID}")
        self._color_format = _COLOR_FORMATS[color_bits]
        self._sun_dir = unit_sun(scene.sun)
        target = scene.target_part if scene.has_target else None
        static = [p for p in scene.parts if p.static and p is not target]
        world = [_world_geometry(p) for p in static]  # (vertices, normals) of each, world
        casters = CasterShadows.from_meshes(
            self._sun_dir,
            [
                (vn[0], p.faces)
                for p, vn in zip(static, world, strict=True)
                if p.material not in GROUND_MATERIALS and p.casts_shadows
            ],
        )
        self._occlusion = SunOcclusion(self._sun_dir, scene.terrain, casters)

        # static parts: one merged mesh, world-frame vertices
        V, N = (np.concatenate(x) for x in zip(*world, strict=True))
        A = np.concatenate([p.albedo for p in static])
        sizes = np.array([len(p.vertices) for p in static])
        offsets = np.cumsum(sizes) - sizes
        F = np.concatenate([p.faces + o for p, o in zip(static, offsets, strict=True)])
        ids = [p.object_index / _MAX_ID if self._ids else 1.0 for p in static]
        IDS = np.repeat(np.array(ids, float), sizes)
        if self.lit:
            static_colors = A  # the lights carry the radiance scale
        else:
            # only vertices facing the sun can be shaded: elsewhere the sun adds nothing
            cos = sun_cosine(N, scene.sun)
            facing = np.flatnonzero(cos > 0)
            vis = np.zeros(len(V))
            vis[facing] = self._occlusion.visible(V[facing])
            static_colors = lambert_radiance(A, N, scene.sun, scene.sky, vis, cos)
        # radiance scale: colours are stored divided by it so nothing clips at 1
        sky_bg = np.asarray(scene.sky.background, float)
        peak = np.asarray(scene.sky.ambient, float) + scene.sun.irradiance * np.asarray(
            scene.sun.color, float
        )
        self._scale = float(max(sky_bg.max(), peak.max(), 1e-6))

        bg = sky_bg / self._scale
        if self.lit:
            bg = bg ** (1 / 2.2)  # the lit path decodes its output with pow(c, 2.2)
        self._pscene = pyrender.Scene(
            bg_color=np.append(bg, 0.0 if self._ids else 1.0),
            ambient_light=np.asarray(scene.sky.ambient, float) / self._scale
            if self.lit
            else np.zeros(3),
        )
        stored = static_colors if self.lit else static_colors / self._scale
        normals = N if self.lit else None  # the flat shader needs no normals
        self._pscene.add(pyrender.Mesh([_primitive(V, F, stored, IDS, normals, self.lit)]))
        if self.lit:
            # pyrender's diffuse term is intensity * 0.96 * (1 - F) * albedo / pi * cos
            light = pyrender.DirectionalLight(
                color=np.asarray(scene.sun.color, float),
                intensity=scene.sun.irradiance * np.pi / 0.96 / self._scale,
            )
            self._pscene.add(light, pose=_pose_looking_along(-self._sun_dir))

        self._target = target
        self._target_nodes: list[pyrender.Node | None] = []
        self._target_R: np.ndarray | None = None
        self._target_pos: np.ndarray | None = None
        self._target_level = -1
        if target is not None:  # a scene without a target draws none
            self._build_target(target.T_world_part[:3, :3])

        self._camera = _CvIntrinsicsCamera(
            fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=znear_m, zfar=zfar_m
        )
        self._camera_node = self._pscene.add(self._camera, pose=np.eye(4))
        self._size: tuple[int, int] | None = None
        self._renderer: _Offscreen | None = None
        #: the normal pass's scene, camera node and target node (built when first asked)
        self._nscene: pyrender.Scene | None = None

    # -- target -----------------------------------------------------------------------

    def _build_target(self, R_world_target: np.ndarray) -> None:
        """(Re)bake the target for its orientation: its copies are made when first shown."""
        for node in self._target_nodes:
            if node is not None:
                self._pscene.remove_node(node)
        self._target_n_world = self._target.normals @ R_world_target.T
        self._target_cos = None if self.lit else sun_cosine(self._target_n_world, self.scene.sun)
        self._target_nodes = [None] * (1 if self.lit else TARGET_SHADOW_LEVELS)
        self._target_R = np.array(R_world_target, float)
        self._target_pos = None
        self._target_level = -1

    def _target_node(self, level: int) -> pyrender.Node:
        """The copy of the target whose sun term is scaled by level / (levels - 1), added
        to the scene (hidden) when first asked for: most variants show one or two of the
        copies, and each costs an upload to OpenGL."""
        node = self._target_nodes[level]
        if node is None:
            p = self._target
            if self.lit:
                colors = p.albedo  # the lights carry the radiance scale
            else:
                f = np.linspace(0.0, 1.0, TARGET_SHADOW_LEVELS)[level]
                sun, sky = self.scene.sun, self.scene.sky
                n, cos = self._target_n_world, self._target_cos
                colors = lambert_radiance(p.albedo, n, sun, sky, f, cos) / self._scale
            normals = p.normals if self.lit else None
            alpha = INDEX_TARGET / _MAX_ID if self._ids else 0.0
            prim = _primitive(p.vertices, p.faces, colors, alpha, normals, self.lit)
            mesh = pyrender.Mesh([prim])
            mesh.is_visible = False
            # placed when shown (_place_target poses the copy it shows, every frame)
            node = self._target_nodes[level] = self._pscene.add(mesh)
        return node

    def _target_sun_level(self, T_world_target: np.ndarray) -> int:
        """Index of the pre-baked copy: the fraction of sample points on the target's
        sun-facing side that see the sun, rounded to the nearest level."""
        if self.lit:
            return 0
        c = T_world_target[:3, 3]
        r = self.scene.target.bounding_radius_m
        s = self._sun_dir
        u, v = perpendicular_basis(s)
        pts = [c + 1.02 * r * s] + [c + 0.3 * r * s + 0.7 * r * d for d in (u, -u, v, -v)]
        frac = float(np.mean(self._occlusion.visible(np.array(pts))))
        return int(round(frac * (TARGET_SHADOW_LEVELS - 1)))

    def _place_target(self, T_world_target: np.ndarray | None) -> None:
        if self._target is None:
            if T_world_target is not None:
                raise ValueError(f"scene {self.scene.name!r} has no target to place")
            return
        if T_world_target is None:
            raise ValueError("T_world_target is None but the scene has a target")
        T = np.asarray(T_world_target, float)
        if T.shape != (4, 4):
            raise ValueError(f"T_world_target must be 4x4, got shape {T.shape}")
        if not np.allclose(T[:3, :3], self._target_R, atol=1e-9):
            self._build_target(T[:3, :3])
        if self._target_pos is None or not np.array_equal(T[:3, 3], self._target_pos):
            level = self._target_sun_level(T)
            if level != self._target_level:
                self._target_node(level)
                for i, node in enumerate(self._target_nodes):
                    if node is not None:
                        node.mesh.is_visible = i == level
                self._target_level = level
            self._target_pos = T[:3, 3].copy()
        self._pscene.set_pose(self._target_nodes[self._target_level], T)

    # -- frames -----------------------------------------------------------------------

    def render(self, view: RenderView) -> RenderOutput:
        """Render one view; see synth.backend.Backend.render."""
        K = view.intrinsics
        if any(abs(k) > 0 for k in K.dist):
            raise ValueError(
                f"lens distortion {K.dist} is not rendered by the pyrender backend; "
                "use zero distortion (k1, k2, p1, p2, k3 = 0) for simulated cameras"
            )
        size = (int(K.width), int(K.height))
        if size[0] <= 0 or size[1] <= 0:
            raise ValueError(f"image size {size[0]}x{size[1]} must be positive")
        if self._renderer is None:
            self._renderer = _Offscreen(size[0], size[1], self._samples, self._color_format)
        elif size != self._size:
            self._renderer.viewport_width, self._renderer.viewport_height = size
        self._size = size

        self._camera.fx, self._camera.fy = float(K.fx), float(K.fy)
        self._camera.cx, self._camera.cy = gl_principal_point(K.cx, K.cy)
        self._pscene.set_pose(self._camera_node, T_world_glcam(view.T_world_cam))
        self._place_target(view.T_world_target)

        if view.want_instances and not self._ids:
            raise ValueError(
                "instance ids need msaa_samples=0 (resolved MSAA alphas mix ids at edges)"
            )
        gl = self._renderer._renderer
        gl.read_depth = bool(view.want_depth)
        gl.read_alpha = bool(view.want_mask or view.want_instances)
        flags = pyrender.RenderFlags.RGBA
        if not self.lit:
            flags |= pyrender.RenderFlags.FLAT
        color, depth = self._renderer.render(self._pscene, flags)
        mask = ids = None
        if gl.read_alpha:
            if self._ids:
                ids = np.rint(color[..., 3] * _MAX_ID).astype(np.uint16)
                mask = ids == INDEX_TARGET if view.want_mask else None
                ids = ids if view.want_instances else None
            elif view.want_mask:
                mask = color[..., 3] < 0.5
            # a contiguous copy: scaling and filtering a strided RGB view of the RGBA
            # buffer cost ~4 ms more per 640x480 view (the filter copies it first)
            color = cv2.cvtColor(color, cv2.COLOR_RGBA2RGB)
        radiance = color
        if self.lit:
            # the lit shader writes pow(c, 1/2.2), clamped to [0, 1]
            radiance = np.power(np.clip(radiance, 0.0, 1.0), np.float32(2.2))
        radiance *= np.float32(self._scale)
        if self._filter is not None:
            radiance = cv2.sepFilter2D(
                radiance, -1, self._filter, self._filter, borderType=cv2.BORDER_REFLECT
            )
        normals = self._render_normals(view) if view.want_normals else None
        return RenderOutput(
            radiance=radiance, depth_m=depth, mask=mask, instance_ids=ids, normals_cam=normals
        )

    # -- surface normals ----------------------------------------------------------------

    def _build_normal_scene(self) -> None:
        """The normal pass's scene: every static part merged, world-frame corner normals
        as colours (n + 1) / 2, alpha 1 (the sky 0); the target's node and a camera."""
        target = self._target
        static = [p for p in self.scene.parts if p.static and p is not target]
        pos, nrm = [], []
        for p in static:
            V, N = _world_geometry(p)
            a, b = crease_split(V, p.faces, N)
            pos.append(a)
            nrm.append(b)
        P, N = np.concatenate(pos), np.concatenate(nrm)
        F = np.arange(len(P), dtype=np.int64).reshape(-1, 3)
        ns = pyrender.Scene(bg_color=np.zeros(4), ambient_light=np.zeros(3))
        ns.add(pyrender.Mesh([_primitive(P, F, (N + 1.0) * 0.5, 1.0)]))
        self._ncamera = _CvIntrinsicsCamera(
            fx=1.0, fy=1.0, cx=0.0, cy=0.0, znear=self._camera.znear, zfar=self._camera.zfar
        )
        self._ncamera_node = ns.add(self._ncamera, pose=np.eye(4))
        self._ntarget_node = None
        self._ntarget_R = None
        self._nscene = ns

    def _place_normal_target(self, T_world_target: np.ndarray) -> None:
        T = np.asarray(T_world_target, float)
        if self._ntarget_R is None or not np.allclose(T[:3, :3], self._ntarget_R, atol=1e-9):
            if self._ntarget_node is not None:
                self._nscene.remove_node(self._ntarget_node)
            p = self._target
            a, b = crease_split(p.vertices, p.faces, p.normals)
            colours = (b @ T[:3, :3].T + 1.0) * 0.5  # world-frame normals
            F = np.arange(len(a), dtype=np.int64).reshape(-1, 3)
            self._ntarget_node = self._nscene.add(pyrender.Mesh([_primitive(a, F, colours, 1.0)]))
            self._ntarget_R = T[:3, :3].copy()
        self._nscene.set_pose(self._ntarget_node, T)

    def _render_normals(self, view: RenderView) -> np.ndarray:
        """HxWx3 float32 unit normals in the camera's optical frame, zeros on the sky."""
        if self._nscene is None:
            self._build_normal_scene()
        K = view.intrinsics
        self._ncamera.fx, self._ncamera.fy = float(K.fx), float(K.fy)
        self._ncamera.cx, self._ncamera.cy = gl_principal_point(K.cx, K.cy)
        self._nscene.set_pose(self._ncamera_node, T_world_glcam(view.T_world_cam))
        if self._target is not None and view.T_world_target is not None:
            self._place_normal_target(view.T_world_target)  # (a scene may have none)
        gl = self._renderer._renderer
        gl.read_depth, gl.read_alpha = False, True
        flags = pyrender.RenderFlags.RGBA | pyrender.RenderFlags.FLAT
        color, _ = self._renderer.render(self._nscene, flags)
        # n_cam = R^T (2 c - 1) where alpha is 1; on the sky c and alpha are 0, so the
        # alpha column of one 3x4 transform gives -R^T 1 on surfaces and zero elsewhere
        R = np.asarray(view.T_world_cam, float)[:3, :3]
        M = np.concatenate([2.0 * R.T, -R.T.sum(axis=1, keepdims=True)], axis=1)
        n = cv2.transform(color, M.astype(np.float32))
        # renormalise (interpolated and half-float colours are a hair short of unit)
        length = cv2.sqrt(cv2.transform(cv2.multiply(n, n), np.ones((1, 3), np.float32)))
        np.maximum(length, np.float32(1e-6), out=length)
        n /= length[..., None]
        return n

    def adopt_renderer(self, other: PyrenderBackend) -> None:
        """Take over `other`'s OpenGL context, shaders and framebuffers, so that one
        renderer session serves many scenes (pyrender swaps the meshes' buffers on the next
        frame); `other` keeps none. A no-op unless both were built with the same MSAA and
        colour format and this one has no renderer yet."""
        same = (other._samples, other._color_format) == (self._samples, self._color_format)
        if self._renderer is None and other._renderer is not None and same:
            self._renderer, self._size = other._renderer, other._size
            other._renderer = None

    def close(self) -> None:
        """Free the OpenGL context and buffers."""
        if self._renderer is not None:
            self._renderer.delete()
            self._renderer = None


def _pose_looking_along(direction: np.ndarray) -> np.ndarray:
    """A pose whose -z axis points along `direction` (pyrender lights shine along -z)."""
    return make_T(frame_with_z(-np.asarray(direction, float)))
