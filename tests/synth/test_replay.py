"""A recorded run plays back through the rig interface, indistinguishable to its consumer."""

import math

import numpy as np
import pytest

from hw.interface import JointLimitError, TruthRequest
from synth.replay import Recorder, ReplayFinished, ReplayRig
from synth.sim_rig import SimRig


def _consume(rig, n):
    """What a consumer sees: frames and the rig state after each capture."""
    out = []
    for _ in range(n):
        frames = rig.capture(truth=TruthRequest(mask=True))
        out.append((frames, rig.state(), rig.now_s(), rig.pose()))
    return out


def test_record_then_replay_gives_identical_frames(tmp_path):
    sim = SimRig("sand", "320x240", seed=3)
    sim.drive(0.4, 0.2)
    sim.command({"left_pan_rad": math.radians(-25), "right_focal_mm": 20.0})
    live = _consume(Recorder(sim, tmp_path / "rec"), 4)
    sim.close()

    replay = ReplayRig(tmp_path / "rec")
    assert len(replay) == 4
    played = _consume(replay, 4)
    for (fa, sa, ta, pa), (fb, sb, tb, pb) in zip(live, played, strict=True):
        assert ta == tb
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_allclose(
            list(sa.positions.as_dict().values()), list(sb.positions.as_dict().values()), atol=1e-12
        )
        assert sa.settled == sb.settled
        np.testing.assert_allclose(list(sa.velocities.values()), list(sb.velocities.values()))
        for side in ("left", "right"):
            a, b = fa[side], fb[side]
            assert a.image.tobytes() == b.image.tobytes()
            # angles are stored in degrees (capture.json), so they round-trip to ~1e-15 rad
            assert a.stamp_s == b.stamp_s
            np.testing.assert_allclose(
                list(a.joints.as_dict().values()), list(b.joints.as_dict().values()), atol=1e-12
            )
            assert a.intrinsics == b.intrinsics
            np.testing.assert_allclose(a.T_robot_cam, b.T_robot_cam, atol=1e-15)
            np.testing.assert_allclose(a.T_world_robot, b.T_world_robot, atol=1e-15)
            ta_, tb_ = a.truth.target, b.truth.target
            assert (ta_.visible, ta_.center_px, ta_.bbox_px) == (
                tb_.visible,
                tb_.center_px,
                tb_.bbox_px,
            )
            assert ta_.azimuth_rad == pytest.approx(tb_.azimuth_rad, abs=1e-12)
            assert ta_.elevation_rad == pytest.approx(tb_.elevation_rad, abs=1e-12)
            assert ta_.range_m == tb_.range_m
            np.testing.assert_array_equal(a.truth.mask, b.truth.mask)
    with pytest.raises(ReplayFinished):
        replay.capture()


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
    sim.close()


def test_replay_attaches_the_truth_a_live_rig_would(tmp_path):
    sim = SimRig("flat", "320x240", seed=1)
    rec = Recorder(sim, tmp_path / "rec")
    for _ in range(4):
        rec.capture(truth=TruthRequest(mask=True, depth=True))
    sim.close()
    replay = ReplayRig(tmp_path / "rec")
    live = SimRig("flat", "320x240", seed=1)
    for req in (
        None,
        TruthRequest(target=False),
        TruthRequest(mask=True),
        TruthRequest(depth=True),
    ):
        a, b = live.capture(truth=req)["left"], replay.capture(truth=req)["left"]
        assert (a.truth is None) == (b.truth is None)
        if a.truth is not None:
            assert (a.truth.mask is None) == (b.truth.mask is None)
            assert (a.truth.depth_m is None) == (b.truth.depth_m is None)
    live.close()
    with pytest.raises(ValueError, match="wait duration"):
        replay.wait(-5.0)
