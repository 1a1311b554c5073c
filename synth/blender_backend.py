"""The photoreal backend: Blender Cycles (CPU) renders of a compiled scene, in process.

The Blender scene is built once from the `CompiledScene` meshes (the very vertices and
faces pyrender draws, so geometry agrees), then every `render` only moves the camera, sets
its sensor and lens from the view's intrinsics and moves the target. The render writes a
multilayer EXR (no compression) to a RAM disk, read back at once by `synth.exr`: bpy cannot
hand passes to Python in background mode (the Viewer node is disabled headless).

Truth comes from Blender's own passes: depth from the Z pass (Cycles writes the distance
along the camera's optical axis, i.e. OpenCV z, in metres) and the mask from the object
index pass (`MeshPart.object_index` -> ``pass_index``; the instance ids are that pass
itself). Cycles writes both from each
pixel's first camera sample; measured, its masks equal pyrender's pixel-centre masks pixel
for pixel (tests/synth/test_blender_backend.py), whatever the sample count. With depth of
field on, that first ray may leave from anywhere on the aperture, so truth for a blurred
(out of focus) target is that ray's view of it.

Surface normals, when a view asks for them, are Cycles' Normal pass (world-frame shading
normals, the materials' bump included, averaged over a pixel's samples like the radiance),
turned into the camera's optical frame.

Radiance is linear float RGB, 1.0 = a white Lambertian surface facing the full sun (no view
transform, no dithering); `synth.sensor` makes the 8-bit image.

bpy holds one global Blender session per process: a new `BlenderBackend` clears it (once,
at construction) and the previous backend is closed. `import synth` never imports bpy.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hw.optics import Intrinsics
from hw.spec import RigSpec
from hw.transforms import frame_with_z, make_T
from synth.backend import Backend, RenderOutput, RenderView
from synth.compiled import INDEX_TARGET, CompiledScene, MeshPart
from synth.exr import read_exr
from synth.gl_conventions import PIXEL_CENTRE_OFFSET_PX, T_world_glcam

#: Cycles' sun strength (W/m^2) that makes a white Lambertian surface facing it render 1.0:
#: its radiance is E / pi, measured in tests/synth/test_blender_backend.py.
SUN_STRENGTH_PER_UNIT_RADIANCE = math.pi
#: depth Cycles writes where a camera ray hits nothing (m); reported as inf
_BACKGROUND_DEPTH_M = 1e9

BPY_HINT = "install it with `pip install bpy==5.0.1` (or `pip install -e .[blender]`)"


class BlenderError(RuntimeError):
    """Blender is missing or cannot build or render a scene; the message names the fix."""


@dataclass(frozen=True)
class QualityPreset:
    """Cycles settings of one named quality level.

    `samples` per pixel; `adaptive_threshold` noise level at which adaptive sampling stops a
    pixel (0 = off); `denoise` with OpenImageDenoise on the CPU; light path bounces; `dof`
    depth of field from the lens's f-number and focus (on by default at validation).
    """

    name: str
    samples: int
    adaptive_threshold: float
    denoise: bool
    max_bounces: int
    diffuse_bounces: int
    glossy_bounces: int
    transmission_bounces: int
    dof: bool


#: the named presets, all in one place
PRESETS: dict[str, QualityPreset] = {
    "draft": QualityPreset(
        name="draft",
        samples=16,
        adaptive_threshold=0.0,
        denoise=False,
        max_bounces=2,
        diffuse_bounces=1,
        glossy_bounces=1,
        transmission_bounces=0,
        dof=False,
    ),
    "validation": QualityPreset(
        name="validation",
        samples=64,
        adaptive_threshold=0.02,
        denoise=True,
        max_bounces=4,
        diffuse_bounces=2,
        glossy_bounces=2,
        transmission_bounces=2,
        dof=True,
    ),
}


def import_bpy():
    """The bpy module, or a BlenderError that says how to install it."""
    try:
        import bpy
    except ImportError as exc:
        raise BlenderError(
            f"the Blender backend needs the bpy module, which is not importable ({exc}); "
            f"{BPY_HINT}. bpy 5.0.1 needs Python 3.11 and numpy < 2."
        ) from None
    return bpy


def resolve_preset(preset: str | QualityPreset, **overrides) -> QualityPreset:
    """A preset by name (or as given) with any of its fields overridden (None = keep)."""
    if isinstance(preset, str):
        if preset not in PRESETS:
            raise ValueError(
                f"unknown Blender quality preset {preset!r}; choose one of {sorted(PRESETS)}"
            )
        preset = PRESETS[preset]
    changes = {k: v for k, v in overrides.items() if v is not None}
    if "samples" in changes and int(changes["samples"]) < 1:
        raise ValueError(f"samples must be >= 1, got {changes['samples']}")
    return replace(preset, **changes)


def camera_shift(intr: Intrinsics) -> tuple[float, float]:
    """Blender camera shift (shift_x, shift_y) that puts the principal point at the OpenCV
    (cx, cy) of `intr`, with the sensor fitted horizontally (shift in units of the width).

    Blender's optical axis meets the image at (W/2 - shift_x W, H/2 - shift_y W) in pixel
    units from the bottom-left corner, pixel centres at half-integers; OpenCV's pixel u sits
    at u + 0.5 from the left, v at H - (v + 0.5) from the bottom.
    """
    w, h = intr.width, intr.height
    half = PIXEL_CENTRE_OFFSET_PX
    shift_x = (w / 2.0 - (intr.cx + half)) / w
    shift_y = ((intr.cy + half) - h / 2.0) / w
    return shift_x, shift_y


def focus_distance_m(view: RenderView, min_focus_m: float) -> float:
    """Focus on the target's plane (distance along the optical axis), no nearer than the
    lens's minimum focus distance: a nearer target blurs. In a scene without a target
    (`view.T_world_target` None) the lens focuses where its optical axis meets the ground
    plane z = 0 (m, world), or at `FAR_FOCUS_M` when the axis does not descend to it."""
    if view.T_world_target is None:
        axis, origin = view.T_world_cam[:3, 2], view.T_world_cam[:3, 3]
        z = FAR_FOCUS_M
        if axis[2] < 0 and origin[2] > 0:
            z = min(float(origin[2] / -axis[2]), FAR_FOCUS_M)
        return max(z, float(min_focus_m))
    T_cam_world = np.linalg.inv(view.T_world_cam)
    z = float((T_cam_world @ view.T_world_target[:, 3])[2])
    return max(z, float(min_focus_m))


#: the focus distance (m) of a view with no target whose optical axis misses the ground
FAR_FOCUS_M = 1000.0


class BlenderBackend(Backend):
    """Cycles on the CPU rendering `scene`; one instance holds the process's Blender session.

    `preset` is "draft" (tests, previews) or "validation" (datasets); keyword options
    override it: `samples`, `denoise`, `dof` (bool), `adaptive_threshold`. Other options:
    `seed` (Cycles seed; default the scene's), `spec` (RigSpec giving the lens's f-number
    and minimum focus), `f_number`, `min_focus_m`, `focus_m` (fixed focus distance instead
    of the target's), `sun_angle_deg` (angular diameter of the sun, soft shadows),
    `threads` (0 = all cores), `clip_start_m`, `clip_end_m`, `quiet` (drop Blender's
    "Saved: ..." line that every render prints on stdout).
    """

    name = "blender"

    def __init__(
        self,
        scene: CompiledScene,
        preset: str | QualityPreset = "draft",
        *,
        samples: int | None = None,
        denoise: bool | None = None,
        dof: bool | None = None,
        adaptive_threshold: float | None = None,
        seed: int | None = None,
        spec: RigSpec | None = None,
        f_number: float | None = None,
        min_focus_m: float | None = None,
        focus_m: float | None = None,
        sun_angle_deg: float = 0.53,
        threads: int = 0,
        clip_start_m: float = 0.05,
        clip_end_m: float = 2000.0,
        quiet: bool = True,
    ):
        super().__init__(scene)
        self.bpy = import_bpy()
        self.preset = resolve_preset(
            preset,
            samples=samples,
            denoise=denoise,
            dof=dof,
            adaptive_threshold=adaptive_threshold,
        )
        spec = spec or RigSpec()
        self.seed = int(scene.seed if seed is None else seed)
        self.f_number = float(f_number or spec.lens.f_number)
        self.min_focus_m = float(min_focus_m or spec.lens.min_focus_m)
        self.focus_m = focus_m
        self.sun_angle_deg = float(sun_angle_deg)
        self.threads = int(threads)
        self.clip = (float(clip_start_m), float(clip_end_m))
        self.quiet = bool(quiet)
        self._closed = False
        _claim_session(self)
        shm = Path("/dev/shm")
        self._tmpdir = tempfile.TemporaryDirectory(
            prefix="chameleon-blender-", dir=shm if shm.is_dir() else None
        )
        self._exr_path = os.path.join(self._tmpdir.name, "render.exr")
        try:
            self._build()
        except Exception as exc:
            self.close()
            if isinstance(exc, BlenderError | ValueError):
                raise
            raise BlenderError(
                f"Blender could not build scene {scene.name!r}: {exc}; check the compiled "
                "meshes (finite vertices, faces indexing them) and the bpy version (5.0.1)"
            ) from exc

    # --- building the Blender scene (once) ---

    def _build(self) -> None:
        bpy = self.bpy
        bpy.ops.wm.read_factory_settings(use_empty=True)
        self.bscene = bs = bpy.context.scene
        self._configure_render(bs)
        self._build_world(bs)
        self._build_sun(bs)
        materials = _Materials(bpy, self.scene)
        self.objects = []
        self.target_obj = None
        for part in self.scene.parts:
            obj = _mesh_object(bpy, part, materials.get(part))
            bs.collection.objects.link(obj)
            self.objects.append(obj)
            if part.object_index == INDEX_TARGET:
                self.target_obj = obj
        if self.target_obj is None and self.scene.has_target:
            raise BlenderError(
                f"scene {self.scene.name!r} has no target part (object_index {INDEX_TARGET})"
            )
        cam_data = bpy.data.cameras.new("camera")
        cam_data.sensor_fit = "HORIZONTAL"
        cam_data.clip_start, cam_data.clip_end = self.clip
        self.cam = bpy.data.objects.new("camera", cam_data)
        bs.collection.objects.link(self.cam)
        bs.camera = self.cam

    def _configure_render(self, bs) -> None:
        p = self.preset
        r = bs.render
        r.engine = "CYCLES"
        c = bs.cycles
        c.device = "CPU"
        c.samples = p.samples
        c.use_adaptive_sampling = p.adaptive_threshold > 0
        if p.adaptive_threshold > 0:
            c.adaptive_threshold = p.adaptive_threshold
            c.adaptive_min_samples = min(16, p.samples)
        c.seed = self.seed
        c.use_animated_seed = False
        c.use_denoising = p.denoise
        if p.denoise:
            c.denoiser = "OPENIMAGEDENOISE"
            c.denoising_use_gpu = False
            c.denoising_input_passes = "RGB_ALBEDO_NORMAL"
            c.denoising_prefilter = "FAST"
        c.max_bounces = p.max_bounces
        c.diffuse_bounces = p.diffuse_bounces
        c.glossy_bounces = p.glossy_bounces
        c.transmission_bounces = p.transmission_bounces
        c.volume_bounces = 0
        c.transparent_max_bounces = 4
        c.caustics_reflective = False
        c.caustics_refractive = False
        c.use_auto_tile = False
        r.threads_mode = "FIXED" if self.threads > 0 else "AUTO"
        if self.threads > 0:
            r.threads = self.threads
        r.use_persistent_data = True  # keep BVH and shaders between frames
        r.use_compositing = False
        r.use_sequencer = False
        r.resolution_percentage = 100
        r.pixel_aspect_x = r.pixel_aspect_y = 1.0
        r.film_transparent = False
        r.dither_intensity = 0.0
        r.use_file_extension = False
        r.filepath = self._exr_path
        vs = bs.view_settings
        vs.view_transform = "Standard"
        vs.look = "None"
        vs.exposure = 0.0
        vs.gamma = 1.0
        im = r.image_settings
        im.media_type = "MULTI_LAYER_IMAGE"
        im.file_format = "OPEN_EXR_MULTILAYER"
        im.color_depth = "32"
        im.exr_codec = "NONE"
        im.color_mode = "RGB"
        vl = bs.view_layers[0]
        vl.use_pass_combined = True
        vl.use_pass_z = True
        vl.use_pass_object_index = True
        self._layer = vl.name

    def _build_world(self, bs) -> None:
        """Uniform sky: camera rays see `sky.background`, every other ray `sky.ambient`
        (a uniform radiance L lights an open horizontal white surface to radiance L)."""
        bpy = self.bpy
        world = bpy.data.worlds.new("sky")
        nt = world.node_tree
        if nt is None:  # older Blender needs use_nodes
            world.use_nodes = True
            nt = world.node_tree
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputWorld")
        amb = nt.nodes.new("ShaderNodeBackground")
        amb.inputs["Color"].default_value = (*self.scene.sky.ambient, 1.0)
        bg = nt.nodes.new("ShaderNodeBackground")
        bg.inputs["Color"].default_value = (*self.scene.sky.background, 1.0)
        path = nt.nodes.new("ShaderNodeLightPath")
        mix = nt.nodes.new("ShaderNodeMixShader")
        nt.links.new(path.outputs["Is Camera Ray"], mix.inputs["Fac"])
        nt.links.new(amb.outputs[0], mix.inputs[1])
        nt.links.new(bg.outputs[0], mix.inputs[2])
        nt.links.new(mix.outputs[0], out.inputs["Surface"])
        bs.world = world

    def _build_sun(self, bs) -> None:
        bpy = self.bpy
        import mathutils

        sun = self.scene.sun
        light = bpy.data.lights.new("sun", "SUN")
        light.energy = sun.irradiance * SUN_STRENGTH_PER_UNIT_RADIANCE
        light.color = sun.color
        light.angle = math.radians(self.sun_angle_deg)
        obj = bpy.data.objects.new("sun", light)
        obj.matrix_world = mathutils.Matrix(_frame_with_z(np.asarray(sun.direction_world)))
        bs.collection.objects.link(obj)

    # --- per frame ---

    def _set_camera(self, view: RenderView) -> None:
        import mathutils

        intr = view.intrinsics
        if abs(intr.fx - intr.fy) > 1e-9 * intr.fx:
            raise ValueError(
                f"the Blender backend needs square pixels (fx == fy), got fx={intr.fx}, "
                f"fy={intr.fy}"
            )
        r = self.bscene.render
        if r.resolution_x != intr.width:
            r.resolution_x = intr.width
        if r.resolution_y != intr.height:
            r.resolution_y = intr.height
        cam = self.cam.data
        pixel_mm = intr.pixel_m * 1e3
        cam.sensor_width = intr.width * pixel_mm
        cam.sensor_height = intr.height * pixel_mm
        cam.lens = intr.fx * pixel_mm  # = focal_mm for intrinsics_for; exact for any fx
        cam.shift_x, cam.shift_y = camera_shift(intr)
        self.cam.matrix_world = mathutils.Matrix(T_world_glcam(view.T_world_cam))
        cam.dof.use_dof = self.preset.dof
        if self.preset.dof:
            cam.dof.aperture_fstop = self.f_number
            cam.dof.aperture_blades = 0
            cam.dof.focus_distance = (
                float(self.focus_m)
                if self.focus_m is not None
                else focus_distance_m(view, self.min_focus_m)
            )

    def render(self, view: RenderView) -> RenderOutput:
        """Render one view: linear radiance, and depth (m) and the target mask if asked."""
        import mathutils

        if self._closed:
            raise BlenderError(
                "this BlenderBackend is closed (a newer one took over the process's Blender "
                "session); make a new backend"
            )
        if view.want_normals:
            self._enable_normal_pass()
        self._set_camera(view)
        if self.target_obj is not None:  # a scene without a target draws none
            if view.T_world_target is None:
                raise ValueError("T_world_target is None but the scene has a target")
            self.target_obj.matrix_world = mathutils.Matrix(np.asarray(view.T_world_target))
        elif view.T_world_target is not None:
            raise ValueError(f"scene {self.scene.name!r} has no target to place")
        if os.path.exists(self._exr_path):
            os.remove(self._exr_path)
        with _quiet_stdout(self.quiet):
            result = self.bpy.ops.render.render(write_still=True, scene=self.bscene.name)
        if "FINISHED" not in result or not os.path.exists(self._exr_path):
            raise BlenderError(f"Cycles did not finish the render ({result})")
        ch = read_exr(self._exr_path)
        lay = self._layer
        rad = np.stack([ch[f"{lay}.Combined.{c}"] for c in "RGB"], axis=-1)
        out = RenderOutput(radiance=np.ascontiguousarray(rad, dtype=np.float32))
        if view.want_depth:
            z = ch[f"{lay}.Depth.Z"].astype(np.float32)
            z[z >= _BACKGROUND_DEPTH_M] = np.inf
            out.depth_m = z
        if view.want_mask or view.want_instances:
            index = np.rint(ch[f"{lay}.Object Index.X"])
            if view.want_mask:
                out.mask = index == INDEX_TARGET
            if view.want_instances:
                out.instance_ids = index.astype(np.uint16)
        if view.want_normals:
            out.normals_cam = self._normals_from(ch, view)
        return out

    # --- surface normals (Cycles' Normal pass, turned on when first asked for) ---

    def _enable_normal_pass(self) -> None:
        """Add the Normal pass to the EXR (once: it then stays, as toggling a pass makes
        Cycles sync the scene again)."""
        vl = self.bscene.view_layers[self._layer]
        if not vl.use_pass_normal:
            vl.use_pass_normal = True

    def _normals_from(self, ch: dict, view: RenderView) -> np.ndarray:
        """HxWx3 float32 unit normals in the camera's optical frame from the Normal pass
        (world frame: the shading normal, the materials' bump included), zeros where the
        ray met no surface."""
        from synth.surface_normals import world_to_camera_normals

        lay = self._layer
        n = np.stack([ch[f"{lay}.Normal.{c}"] for c in "XYZ"], axis=-1).astype(np.float32)
        length = np.linalg.norm(n, axis=-1, keepdims=True)
        n = np.where(length > 0.5, n / np.maximum(length, np.float32(1e-6)), np.float32(0.0))
        return world_to_camera_normals(n, view.T_world_cam)

    def datablock_counts(self) -> dict[str, int]:
        """Number of each kind of Blender datablock (to check that frames add none)."""
        d = self.bpy.data
        kinds = ("objects", "meshes", "materials", "images", "node_groups", "cameras", "lights")
        return {k: len(getattr(d, k)) for k in kinds}

    def close(self) -> None:
        """Free the Blender scene's data and the temporary files."""
        if self._closed:
            return
        self._closed = True
        tmp = getattr(self, "_tmpdir", None)
        if tmp is not None:
            tmp.cleanup()
        if _SESSION.get("owner") is self:
            _SESSION["owner"] = None
            try:
                self.bpy.ops.wm.read_factory_settings(use_empty=True)
            except Exception:  # noqa: BLE001 - freeing is best effort at shutdown
                pass


_SESSION: dict[str, BlenderBackend | None] = {"owner": None}


@contextlib.contextmanager
def _quiet_stdout(enabled: bool):
    """Send file descriptor 1 to /dev/null meanwhile (Blender logs from C, not Python)."""
    if not enabled:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library handle: nothing buffered we can reach
        pass


def _claim_session(backend: BlenderBackend) -> None:
    """bpy has one global session per process: the newest backend owns it."""
    old = _SESSION.get("owner")
    if old is not None and old is not backend:
        old.close()
    _SESSION["owner"] = backend


def _frame_with_z(z_axis: np.ndarray) -> np.ndarray:
    """4x4 rotation whose local +z is `z_axis` (unit): a sun's light travels along -z."""
    return make_T(frame_with_z(z_axis))


def _mesh_object(bpy, part: MeshPart, material):
    """A Blender object with exactly the part's triangles, normals and per-vertex albedo."""
    import mathutils

    v = np.ascontiguousarray(part.vertices, dtype=np.float32)
    f = np.ascontiguousarray(part.faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or not np.all(np.isfinite(v)):
        raise BlenderError(f"part {part.name!r}: vertices must be finite Nx3, got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and (f.min() < 0 or f.max() >= len(v))):
        raise BlenderError(f"part {part.name!r}: faces must be Mx3 indices into its vertices")
    me = bpy.data.meshes.new(part.name)
    me.vertices.add(len(v))
    me.vertices.foreach_set("co", v.ravel())
    me.loops.add(f.size)
    me.loops.foreach_set("vertex_index", f.ravel())
    me.polygons.add(len(f))
    me.polygons.foreach_set("loop_start", np.arange(0, f.size, 3, dtype=np.int32))
    me.update()
    me.polygons.foreach_set("use_smooth", np.ones(len(f), dtype=bool))
    n = np.asarray(part.normals, dtype=np.float64)
    me.normals_split_custom_set_from_vertices([tuple(x) for x in n])
    col = me.color_attributes.new("albedo", "FLOAT_COLOR", "POINT")
    albedo = np.ones((len(v), 4), dtype=np.float32)
    albedo[:, :3] = np.clip(part.albedo, 0.0, 1.0)
    col.data.foreach_set("color", albedo.ravel())
    me.materials.append(material)
    me.update()
    obj = bpy.data.objects.new(part.name, me)
    obj.pass_index = int(part.object_index)
    obj.visible_shadow = bool(part.casts_shadows)
    obj.matrix_world = mathutils.Matrix(np.asarray(part.T_world_part, dtype=float))
    return obj


class _Materials:
    """One physically based material per surface kind, built on demand.

    Every material reads the part's per-vertex albedo ("albedo" colour attribute) and adds
    what a real surface has at scales the mesh does not carry. Texture coordinates are the
    object's own (metres), so texture sizes are physical.
    """

    def __init__(self, bpy, scene: CompiledScene):
        self.bpy = bpy
        self.scene = scene
        self.rng = np.random.default_rng([scene.seed, 11])
        self.cache: dict[str, object] = {}

    def kind(self, part: MeshPart) -> str:
        m = part.material
        if m in ("ground", "sand", "floor"):
            if m == "ground":
                return "sand" if self.scene.ground == "sand" else "floor"
            return m
        if m in ("target", "rock", "distractor", "asset"):
            return m
        raise BlenderError(
            f"part {part.name!r} has material {m!r}; the Blender backend knows "
            "ground, sand, floor, target, rock, distractor, asset"
        )

    def get(self, part: MeshPart):
        k = self.kind(part)
        if k not in self.cache:
            self.cache[k] = getattr(self, f"_{k}")()
        return self.cache[k]

    # node helpers
    def _new(self, name: str):
        mat = self.bpy.data.materials.new(name)
        if mat.node_tree is None:
            mat.use_nodes = True
        nt = mat.node_tree
        nt.nodes.clear()
        out = nt.nodes.new("ShaderNodeOutputMaterial")
        bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
        nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
        attr = nt.nodes.new("ShaderNodeAttribute")
        attr.attribute_type = "GEOMETRY"
        attr.attribute_name = "albedo"
        coords = nt.nodes.new("ShaderNodeTexCoord")
        return mat, nt, bsdf, attr.outputs["Color"], coords.outputs["Object"]

    @staticmethod
    def _noise(nt, vec, scale: float, detail: float = 2.0, roughness: float = 0.5):
        n = nt.nodes.new("ShaderNodeTexNoise")
        n.inputs["Scale"].default_value = scale
        n.inputs["Detail"].default_value = detail
        n.inputs["Roughness"].default_value = roughness
        nt.links.new(vec, n.inputs["Vector"])
        return n.outputs["Fac"]

    @staticmethod
    def _math(nt, op: str, a, b):
        m = nt.nodes.new("ShaderNodeMath")
        m.operation = op
        for i, x in enumerate((a, b)):
            if isinstance(x, int | float):
                m.inputs[i].default_value = float(x)
            else:
                nt.links.new(x, m.inputs[i])
        return m.outputs[0]

    def _tint(self, nt, albedo, fac, lo: float, hi: float):
        """albedo * (lo + (hi - lo) * fac)."""
        k = self._math(nt, "MULTIPLY_ADD", fac, hi - lo)
        nt.links.new(self._const(nt, lo), k.node.inputs[2])
        mix = nt.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        mix.blend_type = "MULTIPLY"
        mix.inputs["Factor"].default_value = 1.0
        nt.links.new(albedo, mix.inputs["A"])
        nt.links.new(k, mix.inputs["B"])
        return mix.outputs["Result"]

    @staticmethod
    def _const(nt, value: float):
        v = nt.nodes.new("ShaderNodeValue")
        v.outputs[0].default_value = value
        return v.outputs[0]

    @staticmethod
    def _bump(nt, height, distance_m: float, normal=None, strength: float = 1.0):
        b = nt.nodes.new("ShaderNodeBump")
        b.inputs["Strength"].default_value = strength
        b.inputs["Distance"].default_value = distance_m
        nt.links.new(height, b.inputs["Height"])
        if normal is not None:
            nt.links.new(normal, b.inputs["Normal"])
        return b.outputs["Normal"]

    def _sand(self):
        """Sand: wind ripples (~8 cm), lumps (~4 cm) and grains (~2 mm) as bump over the
        mesh's dunes, grain-scale colour speckle, matte."""
        mat, nt, bsdf, albedo, vec = self._new("sand")
        mapping = nt.nodes.new("ShaderNodeMapping")
        mapping.inputs["Rotation"].default_value = (0.0, 0.0, float(self.rng.uniform(0, math.pi)))
        nt.links.new(vec, mapping.inputs["Vector"])
        wave = nt.nodes.new("ShaderNodeTexWave")
        wave.wave_type = "BANDS"
        wave.bands_direction = "X"
        wave.wave_profile = "SIN"
        wave.inputs["Scale"].default_value = 2 * math.pi / 20.0 / 0.08  # 8 cm wavelength
        wave.inputs["Distortion"].default_value = 3.0
        wave.inputs["Detail"].default_value = 1.0
        wave.inputs["Detail Scale"].default_value = 0.7
        nt.links.new(mapping.outputs["Vector"], wave.inputs["Vector"])
        lumps = self._noise(nt, vec, 25.0, detail=2.0)
        grain = self._noise(nt, vec, 500.0, detail=0.0)
        normal = self._bump(nt, wave.outputs["Fac"], 0.004)
        normal = self._bump(nt, lumps, 0.004, normal)
        normal = self._bump(nt, grain, 0.0006, normal)
        speckle = self._noise(nt, vec, 900.0, detail=0.0)
        nt.links.new(self._tint(nt, albedo, speckle, 0.8, 1.2), bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.95
        bsdf.inputs["Specular IOR Level"].default_value = 0.25
        nt.links.new(normal, bsdf.inputs["Normal"])
        return mat

    def _floor(self):
        """A rigid indoor floor (sealed concrete): cm-scale mottling, fine grit, semi-gloss."""
        mat, nt, bsdf, albedo, vec = self._new("floor")
        mottle = self._noise(nt, vec, 6.0, detail=4.0)
        nt.links.new(self._tint(nt, albedo, mottle, 0.85, 1.15), bsdf.inputs["Base Color"])
        grit = self._noise(nt, vec, 400.0, detail=1.0)
        nt.links.new(self._bump(nt, grit, 0.0002), bsdf.inputs["Normal"])
        rough = self._math(nt, "MULTIPLY_ADD", mottle, 0.2)
        nt.links.new(self._const(nt, 0.35), rough.node.inputs[2])
        nt.links.new(rough, bsdf.inputs["Roughness"])
        bsdf.inputs["Specular IOR Level"].default_value = 0.5
        return mat

    def _target(self):
        """The red target: matte-satin red paint, whose weak white specular keeps it red in
        sun and in the blue shade of the sky."""
        mat, nt, bsdf, albedo, _vec = self._new("target")
        nt.links.new(albedo, bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.5
        bsdf.inputs["Specular IOR Level"].default_value = 0.3
        return mat

    def _rock(self):
        """Rocks: rough stone with cm-scale relief and colour variation."""
        mat, nt, bsdf, albedo, vec = self._new("rock")
        var = self._noise(nt, vec, 12.0, detail=4.0)
        nt.links.new(self._tint(nt, albedo, var, 0.7, 1.3), bsdf.inputs["Base Color"])
        relief = self._noise(nt, vec, 20.0, detail=6.0, roughness=0.6)
        nt.links.new(self._bump(nt, relief, 0.01), bsdf.inputs["Normal"])
        bsdf.inputs["Roughness"].default_value = 0.85
        bsdf.inputs["Specular IOR Level"].default_value = 0.3
        return mat

    def _asset(self):
        """A user's mesh asset: a dielectric of its per-vertex albedo (its file's colours
        or texture, sampled at the vertices by synth.assets)."""
        mat, nt, bsdf, albedo, _vec = self._new("asset")
        nt.links.new(albedo, bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.5
        bsdf.inputs["Specular IOR Level"].default_value = 0.4
        return mat

    def _distractor(self):
        """Distractors: painted objects of their albedo."""
        mat, nt, bsdf, albedo, _vec = self._new("distractor")
        nt.links.new(albedo, bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = 0.45
        bsdf.inputs["Specular IOR Level"].default_value = 0.4
        return mat
