"""COCO detection annotations: boxes and run-length-encoded masks, and the set's coco.json.

Masks are COCO's uncompressed RLE: ``{"size": [h, w], "counts": [n0, n1, ...]}``, runs of
0s and 1s alternately over the mask in column-major (Fortran) order, starting with a run of
0s (possibly empty). Boxes are ``[x, y, w, h]`` in pixels from the top-left corner of the
image (pixel edges, so a one-pixel object at column u has x = u, w = 1). Each image's
`file_name` is relative to the set's directory. `iscrowd` is 0: each annotation is one
object instance.

Written here rather than with pycocotools: its encoder writes compressed RLE strings,
and a product dependency only for that would pull its C build into the runtime; pycocotools
stays the independent reader the tests load every set with, and they check this encoder's
masks against its decoding (tests/synth/dataset/test_coco_and_camera_info.py).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from synth.dataset.labels import CATEGORIES


def rle_encode(mask: np.ndarray) -> dict[str, Any]:
    """Uncompressed COCO RLE of an HxW boolean mask."""
    flat = np.asarray(mask, bool).ravel(order="F")
    change = np.flatnonzero(np.diff(flat.astype(np.int8))) + 1
    edges = np.concatenate([[0], change, [flat.size]])
    counts = np.diff(edges).tolist()
    if flat.size and flat[0]:
        counts = [0, *counts]
    return {"size": [int(mask.shape[0]), int(mask.shape[1])], "counts": counts}


def instance_annotations(instances: np.ndarray, legend: list[dict]) -> list[dict]:
    """One annotation per instance seen in an HxW id image (the sky, 0, has none):
    {"instance_id", "name", "category_id", "bbox", "area", "segmentation"}.

    One pass over the image: its column-major runs of equal ids give every instance's
    RLE, area and box at once (a run may wrap from one column's bottom to the next's top).
    """
    h, w = instances.shape
    flat = np.asarray(instances).ravel(order="F")
    starts = np.concatenate([[0], np.flatnonzero(flat[1:] != flat[:-1]) + 1])
    ends = np.concatenate([starts[1:], [flat.size]])
    run_ids = flat[starts]
    order = np.argsort(run_ids, kind="stable")
    bounds = np.searchsorted(run_ids[order], [e["id"] for e in legend], side="left")
    bounds_hi = np.searchsorted(run_ids[order], [e["id"] for e in legend], side="right")
    out = []
    for e, lo, hi in zip(legend, bounds, bounds_hi, strict=True):
        if e["id"] == 0 or lo == hi:
            continue
        k = order[lo:hi]  # this instance's runs, in image order
        s, t = starts[k], ends[k]  # [s, t) in column-major pixel indices
        gaps = s - np.concatenate([[0], t[:-1]])
        counts = np.empty(2 * len(k), np.int64)
        counts[0::2], counts[1::2] = gaps, t - s
        counts = counts.tolist() + [int(flat.size - t[-1])]
        if counts[-1] == 0:
            counts.pop()
        col0, col1 = s // h, (t - 1) // h
        one_col = col0 == col1
        y0 = int(np.where(one_col, s % h, 0).min())
        y1 = int(np.where(one_col, (t - 1) % h, h - 1).max())
        x0, x1 = int(col0.min()), int(col1.max())
        out.append(
            {
                "instance_id": e["id"],
                "name": e["name"],
                "category_id": e["category_id"],
                "bbox": [x0, y0, x1 - x0 + 1, y1 - y0 + 1],
                "area": int((t - s).sum()),
                "segmentation": {"size": [int(h), int(w)], "counts": counts},
            }
        )
    return out


def coco_document(images: list[dict], info: dict[str, Any]) -> dict[str, Any]:
    """coco.json from [{"file_name", "width", "height", "sample", "camera",
    "annotations": [instance annotation, ...]}]; ids are assigned in order."""
    imgs, anns = [], []
    for k, im in enumerate(images, start=1):
        imgs.append(
            {
                "id": k,
                "file_name": im["file_name"],
                "width": im["width"],
                "height": im["height"],
                "sample": im["sample"],
                "camera": im["camera"],
            }
        )
        for a in im["annotations"]:
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": k,
                    "category_id": a["category_id"],
                    "bbox": a["bbox"],
                    "area": a["area"],
                    "segmentation": a["segmentation"],
                    "iscrowd": 0,
                    "instance_id": a["instance_id"],
                    "instance_name": a["name"],
                }
            )
    cats = [{"id": k, "name": v, "supercategory": "object"} for k, v in CATEGORIES.items()]
    return {"info": info, "images": imgs, "annotations": anns, "categories": cats}
