"""Every object's pose and 3-D box in one sample: the records of sample.json's ``objects``.

One record per instance of the legend that is an object (the target, the scene's own and
the variant's distractors, the rocks; not the terrain nor the sky), named as in the
legend, the masks and the variant (the compiled part's name: ``target``, ``object<k>``,
``rock<k>``)::

    {"id": instance id (the *_instances.png value), "name", "category_id", "category",
     "T_world_obj": 4x4 row-major (metres; maps the object frame into the world frame),
     "box": {"centre_obj_m": [3] (the box's centre in the object frame),
             "size_m": [3] (its extents along the object frame's x, y, z),
             "corners_world_m": 8x3 (corner k at centre + (+-x, +-y, +-z) half sizes,
                                     x's sign from bit 0 of k, y's bit 1, z's bit 2:
                                     minus where the bit is 0)}}

The object frame is the part frame the renderer draws (``MeshPart.T_world_part``, world
axes, REP-103: x forward, y left, z up) for the target and the distractors, whose meshes
are built axis-aligned; a rock's mesh is yawed inside its part frame, so a rock's object
frame is its part frame turned about z by the yaw of the smallest rectangle around its
vertices seen from above (OpenCV's minAreaRect), which makes its box tight. Each box
bounds the object's mesh vertices exactly (the tightest box with the object frame's axes).
The object's model points in its object frame are `model_points`.
"""

from __future__ import annotations

import math

import numpy as np

from synth.compiled import CompiledScene, MeshPart

#: legend categories that are objects with a pose (the terrain and the sky are not)
OBJECT_CATEGORIES = ("target", "distractor", "rock")
#: corner k of a box: the signs of its half sizes along x, y, z (bits 0, 1, 2 of k)
CORNER_SIGNS = np.array([[(k >> b & 1) * 2 - 1 for b in range(3)] for k in range(8)], float)


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rock_yaw(vertices: np.ndarray) -> float:
    """Yaw (rad) of an edge of the smallest rectangle around the vertices' (x, y)."""
    import cv2

    rect = cv2.minAreaRect(np.ascontiguousarray(vertices[:, :2], np.float32))
    p = cv2.boxPoints(rect).astype(float)
    d = p[1] - p[0]
    return math.atan2(d[1], d[0])


def object_frame(part: MeshPart) -> np.ndarray:
    """T_part_obj (4x4): identity, or a rock's yaw about its part frame's z."""
    T = np.eye(4)
    if part.material == "rock":
        T[:3, :3] = _rot_z(_rock_yaw(part.vertices))
    return T


def model_points(part: MeshPart) -> np.ndarray:
    """The part's mesh vertices in its object frame (Nx3, m)."""
    R = object_frame(part)[:3, :3]
    return np.asarray(part.vertices, float) @ R  # R^T v for each row v


def box_corners(T_world_obj: np.ndarray, centre_obj: np.ndarray, size: np.ndarray) -> np.ndarray:
    """8x3 world corners of a box (centre and size in the object frame), in CORNER_SIGNS order."""
    c_obj = np.asarray(centre_obj, float) + CORNER_SIGNS * (np.asarray(size, float) / 2)
    return c_obj @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]


def object_records(compiled: CompiledScene, legend: list[dict]) -> list[dict]:
    """The pose and box of every object of `compiled` (labelled by
    synth.dataset.labels.label_parts, the target where this sample has it), in legend order."""
    by_index = {p.object_index: p for p in compiled.parts}
    out = []
    for e in legend:
        if e["category"] not in OBJECT_CATEGORIES:
            continue
        part = by_index[e["id"]]
        T_world_obj = np.asarray(part.T_world_part, float) @ object_frame(part)
        pts = model_points(part)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre, size = (lo + hi) / 2, hi - lo
        out.append(
            {
                "id": e["id"],
                "name": e["name"],
                "category_id": e["category_id"],
                "category": e["category"],
                "T_world_obj": T_world_obj.tolist(),
                "box": {
                    "centre_obj_m": centre.tolist(),
                    "size_m": size.tolist(),
                    "corners_world_m": box_corners(T_world_obj, centre, size).tolist(),
                },
            }
        )
    return out
