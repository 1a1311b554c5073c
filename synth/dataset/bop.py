"""The BOP layout of a set (`chameleon dataset --bop`): 6-D object pose truth as the BOP
benchmark's toolkit and its readers (BlenderProc's BOP writer writes the same) expect.

The format, as the BOP toolkit describes it (thodan/bop_toolkit, docs/bop_datasets_format.md:
"Camera parameters", "Ground-truth annotations", "Coordinate systems", "Units"):
``scene_camera.json`` holds per image ``cam_K`` (3x3 intrinsics saved row-wise),
``depth_scale`` ("multiply the depth image with this factor to get depth in mm") and the
optional ``cam_R_w2c`` (row-wise) and ``cam_t_w2c``; ``scene_gt.json`` per image a list of
{``obj_id``, ``cam_R_m2c`` (row-wise), ``cam_t_m2c``}, where K [R_m2c | t_m2c] takes a
model point to the image; the camera frame is OpenCV's; models are PLY files in mm whose
origin is the centre of their 3-D bounding box; translations are in mm. Images sit in
``rgb/`` and ``depth/`` (16-bit) under the same id.

Here, in DIR/bop/:

- ``train_pbr/<scene>/``: one BOP scene per sequence (the samples of one scene variant),
  ``<scene>`` the variant's index (6 digits); image ``im_id = 2 * sample + camera`` (left 0,
  right 1); ``rgb/<im_id>.png`` and ``depth/<im_id>.png`` are the sample's own files (hard
  links where the file system allows, else copies; depth in mm, so depth_scale 1.0),
  ``scene_camera.json`` the *true* K the image was rendered with and the camera's true
  pose in the world, ``scene_gt.json`` every object of the sample (the target, the
  distractors, the rocks: sample.json's ``objects``, visible or not);
- ``models/obj_<obj_id>.ply``: each object's mesh (ascii PLY, mm, vertex normals) in its
  model frame: the object frame of synth.dataset.objects moved to its box's centre, so
  that T_world_model = T_world_obj @ translation(box centre); ``obj_id = (variant + 1) *
  1000 + instance id`` (every variant has its own target, distractors and rocks; the
  instance id is the *_instances.png value), ``models_info.json`` their boxes and diameters.

BOP has no lens distortion: under a profile with one (``--realism realistic``) K [R | t]
misses the image by the distortion's displacement; capture.json's ``dist`` gives it.
Written at the end of a run from the samples on disk, each scene whole or not at all (staged
and renamed, as the MCAP files are); a scene whose images no longer match its sequence (a
set extended since) is written again.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from pathlib import Path

import numpy as np

from hw.atomic_io import write_text_atomic

BOP_DIR = "bop"
SPLIT = "train_pbr"
#: images per sample: left, right
CAMERAS = ("left", "right")


def obj_id(variant: int, instance_id: int) -> int:
    return (int(variant) + 1) * 1000 + int(instance_id)


def im_id(sample: int, camera: str) -> int:
    return 2 * int(sample) + CAMERAS.index(camera)


def T_world_model(obj: dict) -> np.ndarray:
    """The BOP model frame of a sample.json object record in the world (m)."""
    T = np.array(obj["T_world_obj"], float)
    T[:3, 3] = T[:3, :3] @ np.array(obj["box"]["centre_obj_m"], float) + T[:3, 3]
    return T


def _dumps(doc: dict) -> str:
    """JSON with one entry (an image, a model) per line, as the BOP toolkit writes it."""
    rows = [
        f"{json.dumps(k, allow_nan=False)}: {json.dumps(v, allow_nan=False)}"
        for k, v in doc.items()
    ]
    return "{\n  " + ",\n  ".join(rows) + "\n}\n"


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _scene_docs(out: Path, indices: list[int]) -> tuple[dict, dict]:
    """(scene_camera, scene_gt) of the samples `indices`, from their files on disk."""
    from synth.dataset.worker import sample_id

    cams, gts = {}, {}
    for i in indices:
        sdir = out / "samples" / sample_id(i)
        doc = json.loads((sdir / "sample.json").read_text())
        cap = json.loads((sdir / "capture.json").read_text())
        v = doc["variant"]["index"]
        for side in CAMERAS:
            c = cap["cameras"][side]
            T_world_cam = np.array(c["T_world_cam"], float)
            T_cam_world = np.linalg.inv(T_world_cam)
            k = str(im_id(i, side))
            cams[k] = {
                "cam_K": np.array(c["K"], float).ravel().tolist(),
                "depth_scale": 1.0,
                "cam_R_w2c": T_cam_world[:3, :3].ravel().tolist(),
                "cam_t_w2c": (T_cam_world[:3, 3] * 1000.0).tolist(),
            }
            gts[k] = []
            for o in doc["objects"]:
                T = T_cam_world @ T_world_model(o)
                gts[k].append(
                    {
                        "obj_id": obj_id(v, o["id"]),
                        "cam_R_m2c": T[:3, :3].ravel().tolist(),
                        "cam_t_m2c": (T[:3, 3] * 1000.0).tolist(),
                    }
                )
    return cams, gts


def _link_or_copy(src: Path, dst: Path) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copyfile(src, dst)
        _fsync(dst)


def write_scene(out: Path, scene: str, indices: list[int]) -> Path:
    """Write BOP scene `scene` (the sequence of samples `indices`) from the samples on
    disk, replacing an old one; returns its folder."""
    from synth.dataset.worker import sample_id

    root = out / BOP_DIR / SPLIT
    stage = root / f".tmp-{uuid.uuid4().hex[:8]}"
    try:
        d = stage / scene
        (d / "rgb").mkdir(parents=True)
        (d / "depth").mkdir()
        cams, gts = _scene_docs(out, indices)
        for i in indices:
            sdir = out / "samples" / sample_id(i)
            for side in CAMERAS:
                name = f"{im_id(i, side):06d}.png"
                _link_or_copy(sdir / f"{side}.png", d / "rgb" / name)
                _link_or_copy(sdir / f"{side}_depth.png", d / "depth" / name)
        for name, doc in (("scene_camera.json", cams), ("scene_gt.json", gts)):
            (d / name).write_text(_dumps(doc))
            _fsync(d / name)
        for sub in (d / "rgb", d / "depth", d):
            _fsync(sub)
        final = root / scene
        if final.exists():
            shutil.rmtree(final)
        os.rename(d, final)
        _fsync(root)
        return final
    finally:
        shutil.rmtree(stage, ignore_errors=True)


# --- models ---------------------------------------------------------------------------


def model_ply(vertices_mm: np.ndarray, normals: np.ndarray, faces: np.ndarray) -> str:
    """An ascii PLY of a mesh (vertices in mm, unit vertex normals), with its box and
    diameter (mm) in comments that models_info.json is made from."""
    lo, hi = vertices_mm.min(axis=0), vertices_mm.max(axis=0)
    diameter = _diameter(vertices_mm)
    head = [
        "ply",
        "format ascii 1.0",
        f"comment bbox_mm {' '.join(repr(float(x)) for x in (*lo, *(hi - lo)))}",
        f"comment diameter_mm {diameter!r}",
        f"element vertex {len(vertices_mm)}",
        "property float x",
        "property float y",
        "property float z",
        "property float nx",
        "property float ny",
        "property float nz",
        f"element face {len(faces)}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    rows = [
        " ".join(f"{x:.6f}" for x in (*p, *n)) for p, n in zip(vertices_mm, normals, strict=True)
    ]
    rows += [f"3 {a} {b} {c}" for a, b, c in faces]
    return "\n".join(head + rows) + "\n"


def _diameter(points: np.ndarray) -> float:
    """The largest distance between two of `points` (over their convex hull's vertices)."""
    from scipy.spatial import ConvexHull, distance

    p = np.asarray(points, float)
    try:
        p = p[ConvexHull(p).vertices]
    except Exception:  # noqa: BLE001 - flat or tiny point sets: use them all
        pass
    return float(distance.pdist(p).max()) if len(p) > 1 else 0.0


def read_ply_vertices(text: str) -> np.ndarray:
    """The (x, y, z) of an ascii PLY's vertices (as model_ply writes them)."""
    lines = text.splitlines()
    n = next(int(s.split()[2]) for s in lines if s.startswith("element vertex"))
    start = lines.index("end_header") + 1
    return np.array([[float(x) for x in s.split()[:3]] for s in lines[start : start + n]])


def write_models(out: Path, sample: int) -> list[Path]:
    """The model files of the objects of sample `sample`'s variant (compiled again from
    its sample.json: the same geometry, by construction); returns their paths."""
    from synth.dataset.labels import label_parts
    from synth.dataset.objects import model_points, object_frame
    from synth.dataset.randomise import variant_scene
    from synth.dataset.worker import read_sample
    from synth.scene import compile_scene, load_scene

    doc = read_sample(out, sample)
    variant = doc["variant"]
    compiled, _ = label_parts(
        compile_scene(variant_scene(load_scene(variant["scene"]), variant), variant["scene_seed"])
    )
    by_index = {p.object_index: p for p in compiled.parts}
    mdir = out / BOP_DIR / "models"
    mdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for o in doc["objects"]:
        part = by_index[o["id"]]
        R = object_frame(part)[:3, :3]
        pts = (model_points(part) - np.array(o["box"]["centre_obj_m"])) * 1000.0
        normals = np.asarray(part.normals, float) @ R
        p = mdir / f"obj_{obj_id(variant['index'], o['id']):06d}.ply"
        write_text_atomic(p, model_ply(pts, normals, np.asarray(part.faces)))
        paths.append(p)
    return paths


def _models_info(mdir: Path) -> dict:
    info = {}
    for p in sorted(mdir.glob("obj_*.ply")):
        box = diameter = None
        with open(p) as fh:
            for line in fh:
                if line.startswith("comment bbox_mm"):
                    box = [float(x) for x in line.split()[2:8]]
                elif line.startswith("comment diameter_mm"):
                    diameter = float(line.split()[2])
                elif line.startswith("end_header"):
                    break
        key = str(int(p.stem.split("_")[1]))
        names = ("min_x", "min_y", "min_z", "size_x", "size_y", "size_z")
        info[key] = {"diameter": diameter, **dict(zip(names, box, strict=True))}
    return info


# --- the set's BOP folder ---------------------------------------------------------------


def _scene_name(config: dict, indices: list[int]) -> str:
    from synth.dataset.randomise import variant_of

    return f"{variant_of(config, indices[0]):06d}"


def _whole(d: Path, indices: list[int]) -> bool:
    want = {f"{im_id(i, s):06d}.png" for i in indices for s in CAMERAS}
    return (
        (d / "scene_gt.json").is_file()
        and (d / "scene_camera.json").is_file()
        and {p.name for p in (d / "rgb").iterdir()} == want
    )


def finish_bop(out: Path, config: dict, count: int, write: bool) -> dict[str, str]:
    """Remove what under bop/ is no scene of the set (or a scene whose images no longer
    match its sequence), write the missing scenes and their models if `write`, and return
    {"relative/path": sha256 hex} of every file there."""
    from synth.dataset.sequence_mcap import sequences
    from synth.dataset.worker import sha256_file

    root = out / BOP_DIR
    split = root / SPLIT
    want = {_scene_name(config, ix): ix for ix in sequences(config, count).values()}
    if split.is_dir():
        for p in split.iterdir():
            stale = p.name not in want or not (p.is_dir() and _whole(p, want[p.name]))
            if p.name.startswith(".tmp-") or stale:
                shutil.rmtree(p) if p.is_dir() else p.unlink()
    if root.is_dir() and (root / "models").is_dir():
        keep = {f"{int(s) + 1}" for s in want}
        for p in (root / "models").glob("obj_*.ply"):
            if str(int(p.stem.split("_")[1]) // 1000) not in keep:
                p.unlink()
    for scene, indices in want.items():
        if write and not (split / scene).is_dir():
            write_models(out, indices[0])
            write_scene(out, scene, indices)
    if not root.is_dir():
        return {}
    mdir = root / "models"
    if mdir.is_dir():
        write_text_atomic(mdir / "models_info.json", _dumps(_models_info(mdir)))
    return {
        str(p.relative_to(out)): sha256_file(p)
        for p in sorted(root.rglob("*"))
        if p.is_file() and ".tmp-" not in str(p.relative_to(root))
    }
