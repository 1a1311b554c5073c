"""Capture directories: strict JSON, and a crash mid-write never pairs files of two captures."""

import json
import os

import pytest

from hw.interface import TruthRequest
from synth.capture_io import CaptureError, read_capture, write_capture
from synth.sim_rig import SimRig


@pytest.fixture(scope="module")
def two_captures():
    rig = SimRig("flat", "320x240", seed=0)
    a = rig.capture(truth=TruthRequest(mask=True, depth=True))
    rig.command({"left_pan_rad": 0.3})
    rig.wait(1.0)
    b = rig.capture(truth=TruthRequest(mask=True, depth=True))
    rig.set_target((-3.0, 0.0, 0.2))  # behind both cameras
    c = rig.capture(truth=TruthRequest(mask=True))
    rig.close()
    return a, b, c


def test_crash_between_renames_leaves_no_mixed_capture(tmp_path, two_captures, monkeypatch):
    a, b, _ = two_captures
    write_capture(tmp_path, a, {"scene": "flat"})
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    real_replace, calls = os.replace, []

    def failing_replace(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError("power cut")
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="power cut"):
        write_capture(tmp_path, b, {"scene": "flat"})
    monkeypatch.setattr(os, "replace", real_replace)
    names = {p.name for p in tmp_path.iterdir()}
    assert not any(n.startswith(".") for n in names), names  # no temporaries left
    # the old capture.json is gone rather than describing images it no longer matches
    assert "capture.json" not in names
    with pytest.raises(CaptureError, match="no capture.json"):
        read_capture(tmp_path)
    assert before["capture.json"]
    # a completed rewrite gives the new capture, whole
    write_capture(tmp_path, b, {"scene": "flat"})
    cap = read_capture(tmp_path)
    assert cap.frames["left"].image.tobytes() == b["left"].image.tobytes()


def test_target_behind_the_camera_writes_null_not_nan(tmp_path, two_captures):
    _, _, c = two_captures
    assert c["left"].truth.target.center_px is None and not c["left"].truth.target.visible
    write_capture(tmp_path, c, {"scene": "flat"})
    doc = json.loads(
        (tmp_path / "capture.json").read_text(),
        parse_constant=lambda x: pytest.fail(f"non-JSON constant {x}"),
    )
    assert doc["cameras"]["left"]["target"]["center_px"] is None
    assert read_capture(tmp_path).frames["left"].truth.target.center_px is None
