"""COCO RLE against pycocotools' decoder; camera_info YAML against OpenCV's projection."""

import cv2
import numpy as np
import pytest
import yaml
from pycocotools import mask as mask_utils

from hw.optics import Intrinsics
from synth.dataset.camera_info import camera_info_yaml
from synth.dataset.coco import instance_annotations, rle_encode


@pytest.mark.parametrize("case", ["random", "first_set", "empty", "full", "blob"])
def test_rle_decodes_with_pycocotools(case):
    rng = np.random.default_rng(3)
    h, w = 17, 23
    m = {
        "random": rng.random((h, w)) < 0.4,
        "first_set": np.eye(h, w, dtype=bool),
        "empty": np.zeros((h, w), bool),
        "full": np.ones((h, w), bool),
        "blob": np.pad(np.ones((5, 7), bool), ((3, h - 8), (9, w - 16))),
    }[case]
    rle = rle_encode(m)
    assert sum(rle["counts"]) == h * w
    decoded = mask_utils.decode(mask_utils.frPyObjects(rle, h, w))
    assert np.array_equal(decoded.astype(bool), m)
    assert mask_utils.area(mask_utils.frPyObjects(rle, h, w)) == m.sum()


def test_instance_annotations_boxes_cover_pixel_edges():
    ids = np.zeros((10, 12), np.uint16)
    ids[2:5, 3:9] = 1
    ids[7, 11] = 4
    legend = [
        {"id": 1, "name": "target", "category_id": 1},
        {"id": 4, "name": "rock0", "category_id": 3},
        {"id": 5, "name": "rock1", "category_id": 3},
    ]
    anns = {a["instance_id"]: a for a in instance_annotations(ids, legend)}
    assert set(anns) == {1, 4}  # an instance out of view has no annotation
    assert anns[1]["bbox"] == [3, 2, 6, 3] and anns[1]["area"] == 18
    assert anns[4]["bbox"] == [11, 7, 1, 1]
    r = mask_utils.frPyObjects(anns[1]["segmentation"], 10, 12)
    assert mask_utils.toBbox(r).tolist() == [3, 2, 6, 3]


def test_camera_info_yaml_projects_like_opencv():
    intr = Intrinsics(320, 240, 470.0, 471.0, 159.2, 120.7, 6.0, 12.8e-6)
    doc = yaml.safe_load(camera_info_yaml(intr, "left_camera"))
    assert (doc["image_width"], doc["image_height"]) == (320, 240)
    assert (
        doc["distortion_model"] == "plumb_bob" and len(doc["distortion_coefficients"]["data"]) == 5
    )
    K = np.array(doc["camera_matrix"]["data"]).reshape(3, 3)
    P = np.array(doc["projection_matrix"]["data"]).reshape(3, 4)
    assert np.array_equal(np.array(doc["rectification_matrix"]["data"]).reshape(3, 3), np.eye(3))
    pts = np.array([[0.3, -0.2, 4.0], [-1.0, 0.5, 9.0]])
    cv_uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.zeros(5))
    h = (P @ np.c_[pts, np.ones(2)].T).T
    assert np.allclose(h[:, :2] / h[:, 2:], cv_uv[:, 0], atol=1e-9)
    assert doc["binning_x"] == 1 and doc["binning_y"] == 1


def test_instance_annotations_equal_per_instance_masks_on_random_blobs():
    """The one-pass encoder against pycocotools on each instance's own mask."""
    rng = np.random.default_rng(8)
    h, w = 37, 29
    ids = np.zeros((h, w), np.uint16)
    for k in range(1, 9):
        y, x = rng.integers(0, h), rng.integers(0, w)
        ids[max(0, y - 4) : y + rng.integers(1, 9), max(0, x - 3) : x + rng.integers(1, 7)] = k
    ids[rng.random((h, w)) < 0.05] = 3  # speckle: runs that wrap across columns
    legend = [{"id": k, "name": f"o{k}", "category_id": 2} for k in range(1, 10)]
    anns = instance_annotations(ids, legend)
    assert {a["instance_id"] for a in anns} == set(np.unique(ids).tolist()) - {0}
    for a in anns:
        m = ids == a["instance_id"]
        rle = mask_utils.frPyObjects(a["segmentation"], h, w)
        assert np.array_equal(mask_utils.decode(rle).astype(bool), m)
        assert a["area"] == m.sum()
        assert mask_utils.toBbox(rle).tolist() == a["bbox"]
