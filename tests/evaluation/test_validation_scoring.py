"""Scoring detections against a set's truth: which detections count as true."""

import math

import cv2
import numpy as np
import pytest

from evaluation.validation_scoring import mask_centroid, score_sample


def _cap(bbox, center):
    target = {
        "visible": True,
        "visible_fraction": 0.2,
        "range_m": 5.0,
        "bbox_px": bbox,
        "center_px": center,
        "bearing_deg": {"azimuth": 0.0, "elevation": 0.0},
    }
    return {"cameras": {"left": {"target": target, "focal_mm": 8.0}}}


def _det(u, v):
    bearing = {"azimuth": 0.1, "elevation": 0.0}
    return {"cameras": {"left": {"detected": True, "center_px": [u, v], "bearing_deg": bearing}}}


def test_a_mostly_hidden_targets_true_centre_counts_as_on_it():
    # a ball cut by the image's left border: 21 px of it show, its centre is 40 px out.
    # The box of the visible part alone, grown by a quarter and 3 px, ends at x = -8.25
    cap = _cap([0, 10, 20, 30], [-40.0, 20.0])
    for (u, v), true in [((-38.0, 21.0), True), ((10.0, 20.0), True), ((-60.0, 20.0), False)]:
        (rec,) = score_sample(cap, _det(u, v), {})
        assert rec["true_detection"] is true and rec["false_detection"] is not true
        assert rec["center_px"] == [u, v] and rec["true_center_px"] == [-40.0, 20.0]
        if true:
            assert abs(rec["pixel_error_px"] - ((u + 40.0) ** 2 + (v - 20.0) ** 2) ** 0.5) < 1e-9
    # the box around both is 61 x 21 px, grown by 18.25 px on x and 8.25 px on y
    (rec,) = score_sample(cap, _det(-57.0, 20.0), {})
    assert rec["true_detection"]  # 17 px left of the true centre
    (rec,) = score_sample(cap, _det(10.0, 50.0), {})
    assert not rec["true_detection"]  # 20 px below the visible part


def test_the_visible_centre_against_opencvs_moments():
    rng = np.random.default_rng(2)
    for _ in range(20):
        m = np.zeros((40, 60), np.uint8)
        for _ in range(3):
            x, y = rng.integers(0, 60), rng.integers(0, 40)
            cv2.circle(m, (int(x), int(y)), int(rng.integers(2, 12)), 1, -1)
        mo = cv2.moments(m, binaryImage=True)
        u, v = mask_centroid(m > 0)
        assert abs(u - mo["m10"] / mo["m00"]) < 1e-9 and abs(v - mo["m01"] / mo["m00"]) < 1e-9
    assert mask_centroid(np.zeros((4, 4), bool)) is None


def test_a_detection_is_scored_against_the_visible_part_too():
    cap = _cap([0, 10, 20, 30], [-40.0, 20.0])
    (rec,) = score_sample(cap, _det(10.0, 20.0), {}, {"left": (7.0, 16.0)})
    assert rec["visible_center_px"] == [7.0, 16.0]
    assert abs(rec["visible_pixel_error_px"] - 5.0) < 1e-12  # a 3-4-5 triangle
    assert abs(rec["pixel_error_px"] - 50.0) < 1e-12
    (rec,) = score_sample(cap, _det(10.0, 20.0), {})  # no mask: not scored
    assert rec["visible_pixel_error_px"] is None


def test_the_bearing_error_is_the_great_circle_angle():
    # at elevation 60 deg an azimuth step of 1 deg spans a small circle of radius cos 60:
    # the chord is 2 cos(60) sin(0.5 deg), the great-circle angle 2 asin of half of it
    # (about 0.5 deg), not the 1 deg of the components' hypot
    cap = _cap([0, 10, 20, 30], [10.0, 20.0])
    cap["cameras"]["left"]["target"]["bearing_deg"] = {"azimuth": 0.0, "elevation": 60.0}
    det = _det(10.0, 20.0)
    det["cameras"]["left"]["bearing_deg"] = {"azimuth": 1.0, "elevation": 60.0}
    (rec,) = score_sample(cap, det, {})
    want = math.degrees(2 * math.asin(math.cos(math.radians(60)) * math.sin(math.radians(0.5))))
    assert rec["true_detection"] and abs(want - 0.5) < 1e-3
    assert rec["bearing_error_deg"] == pytest.approx(want, rel=1e-9)
