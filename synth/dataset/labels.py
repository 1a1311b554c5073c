"""Instance ids and semantic categories for every object of a compiled scene.

Each part gets its own `object_index` (what both renderers write per pixel: pyrender in
its alpha, Blender in its object-index pass): the target 1 (`INDEX_TARGET`, so the target
mask stays where it was), the terrain 2 (its grid and the far skirt are one instance),
then the distractors and rocks in scene order. 0 is the sky. Categories are the object
kinds, the same ids in the semantic masks and in coco.json.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from synth.compiled import INDEX_TARGET, CompiledScene

#: COCO category id -> name (the semantic mask's pixel values; 0 is the sky)
CATEGORIES = {1: "target", 2: "distractor", 3: "rock", 4: "terrain"}
_CATEGORY_OF_MATERIAL = {
    "target": 1,
    "distractor": 2,
    "rock": 3,
    "ground": 4,
    "sand": 4,
    "floor": 4,
}
INDEX_TERRAIN = 2
#: the most instances the id passes carry (pyrender's alpha encoding)
MAX_INSTANCES = 255


def label_parts(scene: CompiledScene) -> tuple[CompiledScene, list[dict]]:
    """The scene with one object_index per object, and its legend:
    [{"id", "name", "category_id", "category"}] sorted by id."""
    parts, legend, next_id = [], {}, INDEX_TERRAIN + 1
    for p in scene.parts:
        cat = _CATEGORY_OF_MATERIAL.get(p.material)
        if cat is None:
            raise ValueError(f"part {p.name!r} has material {p.material!r}: no category")
        if cat == 1:
            idx, name = INDEX_TARGET, "target"
        elif cat == 4:
            idx, name = INDEX_TERRAIN, "terrain"
        else:
            idx, name = next_id, p.name
            next_id += 1
        if idx > MAX_INSTANCES:
            raise ValueError(
                f"scene {scene.name!r} has more than {MAX_INSTANCES} objects; "
                "use fewer rocks or distractors"
            )
        legend[idx] = {"id": idx, "name": name, "category_id": cat, "category": CATEGORIES[cat]}
        parts.append(replace(p, object_index=idx))
    return replace(scene, parts=parts), [legend[k] for k in sorted(legend)]


def semantic_from_instances(instances: np.ndarray, legend: list[dict]) -> np.ndarray:
    """HxW uint8 category ids from HxW instance ids (0 stays 0, the sky)."""
    lut = np.zeros(MAX_INSTANCES + 1, np.uint8)
    for e in legend:
        lut[e["id"]] = e["category_id"]
    ids = np.asarray(instances)
    if ids.dtype == np.uint8 and ids.ndim == 2:
        import cv2

        return cv2.LUT(ids, lut)  # the same lookup, ~20x faster than indexing
    return lut[ids]
