"""Blender Cycles backend speed: seconds per frame of a scene per preset and resolution,
against a bare bpy loop rendering the same scene with the same settings, and a long batch
in one session (slowdown and memory growth).

The bare loop is the floor no wrapper can beat: it renders the very Blender scene the
backend built (same meshes, materials, light and Cycles settings), setting the camera and
the target with plain bpy calls and writing the same EXR, but without reading it back.
Its frames alternate with the backend's, so both see the same load on a shared machine.
Wall seconds and process CPU seconds (all threads) are both given: on a shared machine
the CPU figures compare more fairly.

`bench_blender(...)` returns ``{"blender": {...}}``: the script benchmarks/bench_blender.py
prints it, and it is meant as the "blender" section of `chameleon bench`.
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

from hw.interface import JointState
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import make_T
from synth.backend import RenderView
from synth.compiled import CompiledScene
from synth.scene import compile_scene, load_scene


def rss_bytes() -> int:
    """Resident set size of this process now (bytes; Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def capture_views(
    scene: CompiledScene, spec: RigSpec, resolution: str, n: int, want_truth: bool = True
) -> list[RenderView]:
    """`n` views of a scan-and-zoom sequence: the left camera pans -12..12 deg and zooms
    6..12 mm while the target walks 1 m sideways; the robot stands at the origin."""
    kin = RigKinematics(spec)
    T_world_robot = make_T(t=(0.0, 0.0, float(scene.terrain.height_at(0.0, 0.0))))
    base = np.asarray(scene.target.position_world_m, float)
    views = []
    for i in range(n):
        s = i / max(n - 1, 1)
        j = JointState(
            left_pan_rad=math.radians(-12 + 24 * s),
            left_tilt_rad=math.radians(-8.0),
            left_focal_mm=6.0 + 6.0 * s,
        )
        intr = intrinsics_for(spec, j.left_focal_mm, resolution)
        T_world_cam = T_world_robot @ kin.T_robot_cam(j, "left")
        target = base + [0.0, -0.5 + s, 0.0]
        views.append(RenderView(T_world_cam, intr, make_T(t=target), want_truth, want_truth))
    return views


def _bare_render(backend, view: RenderView) -> None:
    """What a hand-written bpy script does per frame: place camera and target, render."""
    import mathutils

    from synth.blender_backend import camera_shift, focus_distance_m
    from synth.gl_conventions import T_world_glcam

    bpy = backend.bpy
    scene = backend.bscene
    intr = view.intrinsics
    cam = backend.cam
    scene.render.resolution_x, scene.render.resolution_y = intr.width, intr.height
    cam.data.sensor_width = intr.width * intr.pixel_m * 1e3
    cam.data.sensor_height = intr.height * intr.pixel_m * 1e3
    cam.data.lens = intr.focal_mm
    cam.data.shift_x, cam.data.shift_y = camera_shift(intr)
    cam.matrix_world = mathutils.Matrix(T_world_glcam(view.T_world_cam))
    if cam.data.dof.use_dof:
        cam.data.dof.focus_distance = focus_distance_m(view, backend.min_focus_m)
    backend.target_obj.matrix_world = mathutils.Matrix(view.T_world_target)
    bpy.ops.render.render(write_still=True)


def _timed(fn, cpu: list[float] | None = None) -> float:
    """Wall seconds of `fn()`; appends its process CPU seconds (all threads) to `cpu`."""
    c0 = os.times()
    t0 = time.perf_counter()
    fn()
    wall = time.perf_counter() - t0
    if cpu is not None:
        c1 = os.times()
        cpu.append((c1.user - c0.user) + (c1.system - c0.system))
    return wall


def bench_resolution(
    scene: CompiledScene, spec: RigSpec, resolution: str, frames: int, val_frames: int
) -> dict:
    """Draft, bare (draft settings) and validation seconds per frame at one resolution."""
    from synth.blender_backend import BlenderBackend, _quiet_stdout
    from synth.exr import read_exr

    views = capture_views(scene, spec, resolution, frames + 1)
    backend = BlenderBackend(scene, "draft")
    try:
        backend.render(views[0])  # warm-up: first sync builds the BVH and compiles shaders
        t_backend, t_bare, c_backend, c_bare = [], [], [], []
        for v in views[1:]:
            t_backend.append(_timed(lambda v=v: backend.render(v), c_backend))
            with _quiet_stdout(True):
                t_bare.append(_timed(lambda v=v: _bare_render(backend, v), c_bare))
        t_read = _timed(lambda: read_exr(backend._exr_path))
    finally:
        backend.close()
    out = {
        "draft_s_per_frame": float(np.mean(t_backend)),
        "bare_s_per_frame": float(np.mean(t_bare)),
        "draft_over_bare": float(np.mean(t_backend) / np.mean(t_bare)),
        "draft_cpu_s_per_frame": float(np.mean(c_backend)),
        "bare_cpu_s_per_frame": float(np.mean(c_bare)),
        "draft_over_bare_cpu": float(np.mean(c_backend) / np.mean(c_bare)),
        "exr_readback_s": t_read,
    }
    if val_frames > 0:
        vviews = capture_views(scene, spec, resolution, val_frames + 1)
        backend = BlenderBackend(scene, "validation")
        try:
            backend.render(vviews[0])
            c_val: list[float] = []
            t_val = [_timed(lambda v=v: backend.render(v), c_val) for v in vviews[1:]]
        finally:
            backend.close()
        out["validation_s_per_frame"] = float(np.mean(t_val))
        out["validation_cpu_s_per_frame"] = float(np.mean(c_val))
    return out


def bench_batch(scene: CompiledScene, spec: RigSpec, n: int, resolution: str = "320x240") -> dict:
    """`n` draft frames in one session: frame times of the first and last ten, RSS growth.
    The frames cycle through ten views, so the first and the last ten render the same."""
    from synth.blender_backend import BlenderBackend

    cycle = capture_views(scene, spec, resolution, 10)
    views = [cycle[i % len(cycle)] for i in range(n)]
    backend = BlenderBackend(scene, "draft")
    try:
        rss0 = rss_bytes()
        times, cpu, rss, counts = [], [], [], None
        for v in views:
            times.append(_timed(lambda v=v: backend.render(v), cpu))
            rss.append(rss_bytes())
            counts = counts or backend.datablock_counts()  # after the first frame
        counts_end = backend.datablock_counts()
    finally:
        backend.close()
    k = min(10, n // 2)
    first, last = float(np.mean(times[:k])), float(np.mean(times[-k:]))
    cfirst, clast = float(np.mean(cpu[:k])), float(np.mean(cpu[-k:]))
    return {
        "resolution": resolution,
        "preset": "draft",
        "frames": n,
        f"first{k}_mean_s": first,
        f"last{k}_mean_s": last,
        "last_over_first": last / first,
        f"first{k}_cpu_mean_s": cfirst,
        f"last{k}_cpu_mean_s": clast,
        "last_over_first_cpu": clast / cfirst,
        "rss_before_mb": rss0 / 2**20,
        "rss_after_frame1_mb": rss[0] / 2**20,
        f"rss_after_frame{k}_mb": rss[k - 1] / 2**20,
        "rss_after_last_mb": rss[-1] / 2**20,
        f"rss_growth_frame{k}_to_last_pct": 100.0 * (rss[-1] - rss[k - 1]) / rss[k - 1],
        "datablocks_unchanged_after_frame1": counts == counts_end,
    }


def bench_blender(
    resolutions: tuple[str, ...] = ("320x240", "640x480"),
    frames: int = 3,
    val_frames: int = 1,
    batch: int = 50,
    scene_name: str = "sand",
    seed: int = 0,
) -> dict:
    """The Blender section of the benchmark: {"blender": {res: {...}, "batch": {...}}}.

    Per resolution: draft_s_per_frame, validation_s_per_frame, bare_s_per_frame (the bare
    loop at the draft settings), draft_over_bare, their *_cpu_s_per_frame twins and
    exr_readback_s. "batch": `batch` draft frames at 320x240 in one session."""
    spec = RigSpec()
    scene = compile_scene(load_scene(scene_name), seed=seed)
    section: dict = {}
    for res in resolutions:
        section[res] = bench_resolution(scene, spec, res, frames, val_frames)
    if batch > 0:
        section["batch"] = bench_batch(scene, spec, batch)
    section["scene"] = scene_name
    section["in_memory_passes"] = (
        "unavailable: bpy in background mode does not run the compositor's Viewer node and "
        "gives Render Result no pixels; passes go through an uncompressed EXR on /dev/shm"
    )
    section["machine"] = {
        "cpus": os.cpu_count(),
        "load_avg_1min": os.getloadavg()[0],
        "python": platform.python_version(),
    }
    return {"blender": section}
