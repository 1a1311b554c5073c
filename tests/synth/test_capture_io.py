"""Capture directories: strict JSON, and a crash mid-write never pairs files of two captures."""

import json
import os

import cv2
import numpy as np
import pytest

from hw.transforms import invert_T
from synth.capture_io import CaptureError, read_capture, write_capture
from synth.ground_truth import TruthRequest
from synth.sim_rig import SimRig


@pytest.fixture(scope="module")
def two_captures():
    """Three captures, each (frames, truth by camera)."""
    rig = SimRig("flat", "320x240", seed=0)
    a = rig.capture_truth(request=TruthRequest(mask=True, depth=True))
    rig.command({"left_pan_rad": 0.3})
    rig.wait(1.0)
    b = rig.capture_truth(request=TruthRequest(mask=True, depth=True))
    rig.set_target((-3.0, 0.0, 0.2))  # behind both cameras
    c = rig.capture_truth(request=TruthRequest(mask=True))
    rig.close()
    return a, b, c


def test_crash_between_renames_leaves_no_mixed_capture(tmp_path, two_captures, monkeypatch):
    a, b, _ = two_captures
    write_capture(tmp_path, *a[:1], {"scene": "flat"}, a[1])
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real_replace, calls = os.replace, []

    def failing_replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError("power cut")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="power cut"):
        write_capture(tmp_path, b[0], {"scene": "flat"}, b[1])
    monkeypatch.setattr(os, "replace", real_replace)
    names = {p.name for p in tmp_path.iterdir()}
    assert not any(n.startswith(".") for n in names), names  # no temporaries left
    # the old capture.json is gone rather than describing images it no longer matches
    assert "capture.json" not in names
    with pytest.raises(CaptureError, match="no capture.json"):
        read_capture(tmp_path)
    assert before["capture.json"]
    # a completed rewrite gives the new capture, whole
    write_capture(tmp_path, b[0], {"scene": "flat"}, b[1])
    cap = read_capture(tmp_path)
    assert cap.frames["left"].image.tobytes() == b[0]["left"].image.tobytes()


def test_target_behind_the_camera_writes_null_not_nan(tmp_path, two_captures):
    _, _, (c, ct) = two_captures
    assert ct["left"].target.center_px is None and not ct["left"].target.visible
    write_capture(tmp_path, c, {"scene": "flat"}, ct)
    doc = json.loads(
        (tmp_path / "capture.json").read_text(),
        parse_constant=lambda x: pytest.fail(f"non-JSON constant {x}"),
    )
    assert doc["cameras"]["left"]["target"]["center_px"] is None
    assert read_capture(tmp_path).truths["left"].target.center_px is None


def test_truth_and_reported_agree_under_ideal_and_project_with_cv2(tmp_path, two_captures):
    """capture.json's K, dist, T_world_cam land the target's centre where cv2.projectPoints
    puts it; `reported` is what the frame said, and under ideal it equals the truth."""
    _, (b, bt), _ = two_captures
    write_capture(tmp_path, b, {"scene": "flat"}, bt)
    doc = json.loads((tmp_path / "capture.json").read_text())
    p = np.array([doc["target"]["position_world_m"]])
    for side, c in doc["cameras"].items():
        T_cam_world = invert_T(np.array(c["T_world_cam"]))
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        uv, _ = cv2.projectPoints(
            p, rvec, T_cam_world[:3, 3], np.array(c["K"]), np.array(c["dist"])
        )
        np.testing.assert_allclose(uv[0, 0], c["target"]["center_px"], atol=1e-9)
        rep = c["reported"]
        f = b[side]
        assert rep["stamp_s"] == f.stamp_s and rep["exposure_s"] == f.exposure_s
        np.testing.assert_allclose(rep["T_robot_cam"], f.T_robot_cam, atol=1e-15)
        for key in ("K", "dist", "T_robot_cam"):
            np.testing.assert_allclose(rep[key], c[key], atol=1e-12)
        for k, v in rep["joints"]["pan_deg"].items():
            assert v == pytest.approx(c["joints"]["pan_deg"][k], abs=1e-12)
    # read back: frames are what the rig reported, truth what the renderer drew
    cap = read_capture(tmp_path)
    assert cap.frames["left"].seq == b["left"].seq
    assert cap.truths["left"].intrinsics == bt["left"].intrinsics
    assert read_capture(tmp_path, with_truth=False).truths == {}


def _stdlib_compact(doc):
    """The layout by the standard library's own indenter, each list of scalars then put
    on one line (the reference for dumps_compact)."""
    import re

    text = json.dumps(doc, indent=1, allow_nan=False)
    return re.sub(r"\[[^\[\]{}]*\]", lambda m: " ".join(m.group(0).split()), text)


def test_dumps_compact_matches_the_standard_indenter(two_captures):
    from synth.capture_io import capture_json, dumps_compact

    frames, truth = two_captures[0][:2]
    docs = [
        capture_json(frames, {"scene": "flat", "seed": 0}, truth),
        {"a": [], "b": {}, "c": [[], [1, 2.5e-300, -0.0], {"x": [True, None, "s"]}]},
        {"n": None, 1: "int key", 2.5: [1], False: [], "list of dicts": [{"k": 1}, {}]},
        [1, [2, [3, [4]]], "top-level list"],
        "a string",
        3.25,
    ]
    for doc in docs:
        assert dumps_compact(doc) == _stdlib_compact(doc)
        assert json.loads(dumps_compact(doc)) == json.loads(json.dumps(doc))
    with pytest.raises(ValueError):
        dumps_compact({"x": [float("nan")]})
