"""A recorded run plays back through the rig interface, indistinguishable to its consumer;
the recorded truth is reachable only through the replay's own truth API."""

import math

import numpy as np
import pytest

from hw.errors import FrameTimeout, JointLimitError
from synth.ground_truth import TruthRequest
from synth.replay import Recorder, ReplayFinished, ReplayRig
from synth.sim_rig import SimRig


def _consume(rig, n, truth):
    """What a consumer sees: frames, joint state, clock and pose after each capture, and
    the truth of each frame (from the simulator or the replay)."""
    out = []
    for _ in range(n):
        frames = rig.capture()
        truths = {c: truth(f) for c, f in frames.items()}
        out.append((frames, rig.state().positions, rig.now_s(), rig.pose(), truths))
    return out


def test_record_then_replay_gives_identical_frames(tmp_path):
    sim = SimRig("sand", "320x240", seed=3)
    sim.truth_request = TruthRequest(mask=True)
    sim.drive(0.4, 0.2)
    sim.command({"left_pan_rad": math.radians(-25), "right_focal_mm": 20.0})
    live = _consume(Recorder(sim, tmp_path / "rec", truth=sim.truth), 4, sim.truth)
    sim.close()

    replay = ReplayRig(tmp_path / "rec")
    assert len(replay) == 4
    played = _consume(replay, 4, replay.truth)
    for (fa, _ja, ta, pa, tra), (fb, jb, tb, pb, trb) in zip(live, played, strict=True):
        assert ta == tb
        # the replay knows the pose estimate of the frames it returned, the last one's now
        np.testing.assert_allclose(fa["right"].T_world_robot, pb, atol=1e-15)
        assert np.abs(pa - pb).max() < 0.01  # the live estimate 1/120 s later
        # the replay's readings are the frames' joints at mid-exposure: the newest of them
        # is the last frame's, the live rig's reading at the end of that exposure
        np.testing.assert_allclose(
            list(fa["right"].joints.as_dict().values()), list(jb.as_dict().values()), atol=1e-12
        )
        for side in ("left", "right"):
            a, b = fa[side], fb[side]
            assert a.image.tobytes() == b.image.tobytes()
            assert (a.seq, a.stamp_s, a.exposure_s, a.dropped) == (
                b.seq,
                b.stamp_s,
                b.exposure_s,
                b.dropped,
            )
            # angles are stored in degrees (capture.json), so they round-trip to ~1e-15 rad
            np.testing.assert_allclose(
                list(a.joints.as_dict().values()), list(b.joints.as_dict().values()), atol=1e-12
            )
            assert a.intrinsics == b.intrinsics
            np.testing.assert_allclose(a.T_robot_cam, b.T_robot_cam, atol=1e-15)
            np.testing.assert_allclose(a.T_world_robot, b.T_world_robot, atol=1e-15)
            ta_, tb_ = tra[side].target, trb[side].target
            assert (ta_.visible, ta_.center_px, ta_.bbox_px) == (
                tb_.visible,
                tb_.center_px,
                tb_.bbox_px,
            )
            assert ta_.azimuth_rad == pytest.approx(tb_.azimuth_rad, abs=1e-12)
            assert ta_.elevation_rad == pytest.approx(tb_.elevation_rad, abs=1e-12)
            assert ta_.range_m == tb_.range_m
            np.testing.assert_array_equal(tra[side].mask, trb[side].mask)
    with pytest.raises(ReplayFinished) as exc:
        replay.capture()
    assert isinstance(exc.value, FrameTimeout) and exc.value.device == "left_camera"


def test_replay_checks_limits_and_refuses_a_used_directory(tmp_path):
    sim = SimRig("flat", "320x240", seed=0)
    rec = Recorder(sim, tmp_path / "rec")
    rec.capture()
    with pytest.raises(FileExistsError):
        Recorder(sim, tmp_path / "rec")
    replay = ReplayRig(tmp_path / "rec")
    with pytest.raises(JointLimitError):
        replay.command({"neck_pan_rad": math.radians(500)})
    with pytest.raises(FileNotFoundError, match="not a recording"):
        ReplayRig(tmp_path)
    with pytest.raises(ValueError, match="wait duration"):
        replay.wait(-5.0)
    # recorded without truth: the replay has none to give
    f = replay.capture()["left"]
    with pytest.raises(KeyError, match="no truth"):
        replay.truth(f)
    sim.close()


def test_the_index_is_appended_per_capture_and_recording_json_written_once(tmp_path):
    import json

    from synth.replay import INDEX_FILE, drop_unindexed, read_recording_index

    sim = SimRig("flat", "320x240", seed=0)
    out = tmp_path / "rec"
    rec = Recorder(sim, out, header={"scene": "flat"})
    header_bytes = (out / "recording.json").read_bytes()
    prev = b""
    for k in range(3):
        rec.capture()
        # recording.json untouched; the index only grows, by one line a capture
        assert (out / "recording.json").read_bytes() == header_bytes
        now = (out / INDEX_FILE).read_bytes()
        assert now.startswith(prev) and now.count(b"\n") == k + 1
        assert json.loads(now.splitlines()[-1]) == {"capture": f"{k:06d}"}
        prev = now
    # a kill mid-capture: a directory the index does not list and a line cut short
    (out / "000003").mkdir()
    with open(out / INDEX_FILE, "ab") as f:
        f.write(b'{"capt')
    assert read_recording_index(out).captures == ["000000", "000001", "000002"]
    assert len(ReplayRig(out)) == 3
    assert drop_unindexed(out) == ["000003"]
    doc = json.loads((out / "recording.json").read_text())
    assert doc["captures"] == ["000000", "000001", "000002"] and doc["scene"] == "flat"
    sim.close()


def test_a_recording_that_lists_its_captures_in_recording_json_still_plays(tmp_path):
    """The older layout (and a dataset's): no index file, the list in recording.json."""
    import json

    from synth.replay import INDEX_FILE, RECORDING_SCHEMA

    sim = SimRig("flat", "320x240", seed=0)
    rec = Recorder(sim, tmp_path / "rec")
    live = [rec.capture()["left"].image for _ in range(2)]
    rec.close()  # closes the index, lists the captures in recording.json, closes the sim
    (tmp_path / "rec" / INDEX_FILE).unlink()
    (tmp_path / "rec" / "recording.json").write_text(
        json.dumps(
            {
                "schema": RECORDING_SCHEMA,
                "resolution": "320x240",
                "spec": sim.spec.name,
                "captures": ["000000", "000001"],
            }
        )
    )
    replay = ReplayRig(tmp_path / "rec")
    assert len(replay) == 2
    for img in live:
        assert replay.capture()["left"].image.tobytes() == img.tobytes()
