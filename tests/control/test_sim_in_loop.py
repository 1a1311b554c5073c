"""The sim-in-the-loop suite: the closed-loop mission against the simulator, scenario by
scenario, checked against the simulator's truth. Point it at a perception or control
change: `pytest tests/control/test_sim_in_loop.py`.

Sizes are chosen to run in a few minutes on 2 cores. The heavy parts are marked `slow`
and sized by environment variables for a full study:

- SIL_PLACEMENTS (default 4, one of them hidden behind an object): seeded placements per
  scene (the issue's study uses 20);
- SIL_TRACK_S (default 10): seconds of tracking a manoeuvring target (the study: 30).

Every mission here sees the rig through the Rig API only; the truth is looked up after
the run through the frames it logged.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from control.mission import Mission, MissionConfig
from evaluation.experiment import placements
from evaluation.faults import BlackEye
from evaluation.mission_scoring import FrameTruths, evaluate_mission
from hw.errors import FrameTimeout
from hw.interface import rig_view
from synth.scene import compile_scene, load_scene, target_rest_position
from synth.sim_rig import SimRig
from tests.figure_bands import check

N_PLACEMENTS = int(os.environ.get("SIL_PLACEMENTS", "4"))
TRACK_S = float(os.environ.get("SIL_TRACK_S", "10"))

#: stated tolerances, within the issue's 0.3 deg and 1 deg (measured values in the comments,
#: ideal rig, seed 0, 40 placements of `SIL_PLACEMENTS=20`, 10 of them partly hidden: a
#: hidden ball's centre is the circle its visible outline lies on, so the hidden ones need
#: no looser bound): bearing error at detection at most 0.11 deg in the open and 0.16 deg
#: hidden (was 0.53 when the centre came from the visible part's extent), margin 0.09
BEARING_TOL_DEG = 0.25
#: body heading error after alignment: at most 0.46 deg in the open, 0.28 deg hidden (was
#: 0.40), margin 0.24
BODY_TOL_DEG = 0.7
REFINED_RMS_TOL_PX = 5.0  # the bound; measured 0.4-1.6
PAPER_ENVELOPE_PX = 15.0  # the paper's +/-15 px; measured max 7.6 (head-on at 0.5 m/s)


class _DeadEye(BlackEye):
    """Camera `side` delivers no frames from rig time `from_s` on: FrameTimeout, as a camera
    whose cable is cut (the rig's clock moves on by the timeout)."""

    def frame(self, camera, timeout_s=1.0):
        if camera == self.side and self.inner.now_s() >= self.from_s:
            self.inner.wait(timeout_s)
            raise FrameTimeout(f"{camera}_camera", f"no frame within {timeout_s:g} s")
        return self.inner.frame(camera, timeout_s)


def _run(scene, trajectory=None, xy=None, fail=None, seed=0, bury=False, **cfg):
    """(log, evaluation, scores, rig) of one mission; `trajectory(rig)` -> fn(t) -> xyz."""
    rig = SimRig(scene=scene, resolution="320x240", seed=seed)
    if trajectory is not None:
        rig.set_target_trajectory(trajectory(rig))
    elif xy is not None:
        rig.set_target(target_rest_position(rig.scene, *xy))
    if bury:
        rig.set_target((0.0, 0.0, -50.0))
    if fail is None:
        view = rig.rig_view()
    else:
        kind = _DeadEye if len(fail) == 3 and fail[2] == "timeout" else BlackEye
        view = rig_view(kind(rig, fail[0], fail[1]))
    log = Mission(view, MissionConfig(**cfg)).run()
    truths = FrameTruths.from_sim(rig, log)
    ev = evaluate_mission(log, truths, True)
    sc = {**ev, "refined_px": _refined(log, truths)}
    rig.close()
    return log, ev, sc, rig


def _refined(log, truths) -> dict:
    """RMS and max (px) of the centres the mission tracked against the true centres."""
    e = []
    for r in log.telemetry:
        if r.phase != "TRACK" or r.center_px is None:
            continue
        t = truths.get(r.camera, r.stamp_s, r.seq)
        if t is not None and t.target.visible and t.target.center_px is not None:
            e.append(math.hypot(*np.subtract(r.center_px, t.target.center_px)))
    if not e:
        return {"rms": None, "max": None, "n": 0}
    a = np.asarray(e)
    return {"rms": float(np.sqrt(np.mean(a**2))), "max": float(a.max()), "n": len(e)}


def _xy(distance_m, azimuth_deg):
    a = math.radians(azimuth_deg)
    return distance_m * math.cos(a), -distance_m * math.sin(a)


# -- search: every placement found, bearing and body within the budget -----------------


#: the 20-a-scene study's hardest hidden placements, run whatever SIL_PLACEMENTS says: flat
#: 7 shows a cap above a box, flat 19 a ball behind a box's corner whose thin strip the
#: superpixels drop (0.53 and 0.39 deg of bearing error with a centre from the visible
#: part's extent or from the refined region's outline; 0.16 and 0.04 deg now)
HARD_OF_20 = {"flat": (7, 19)}


def _placements():
    out = []
    for scene in ("flat", "sand"):
        compiled = compile_scene(load_scene(scene), 0)
        for p in placements(compiled, N_PLACEMENTS, 0):
            out.append(pytest.param(scene, p, id=f"{scene}-{p['index']}-{p['kind']}"))
        if N_PLACEMENTS != 20:
            for p in placements(compiled, 20, 0):
                if p["index"] in HARD_OF_20.get(scene, ()):
                    out.append(pytest.param(scene, p, id=f"{scene}-{p['index']}of20-{p['kind']}"))
    return out


@pytest.mark.slow
@pytest.mark.parametrize(("scene", "placement"), _placements())
def test_seeded_placement_is_found_and_faced(scene, placement):
    log, ev, sc, _ = _run(scene, xy=placement["xy_m"], track_frames=3)
    assert log.detections, f"not found: {log.reason}; {sc['why']}"
    e = ev["detection"]["bearing_error_deg"]
    assert math.hypot(e["azimuth"], e["elevation"]) <= BEARING_TOL_DEG
    assert abs(ev["alignment"]["body_error_deg"]) <= BODY_TOL_DEG
    assert sc["false_detections"] == 0


@pytest.mark.parametrize("azimuth_deg", [82.0, 90.0, -90.0, 98.0])
def test_no_blind_band_between_the_two_scans(azimuth_deg):
    # the ROI ahead spans -80..80 deg; the second scan, after the 180 deg turn, covers the
    # rest of the circle with an overlap at each side
    log, ev, _, _ = _run("flat", xy=_xy(6.0, azimuth_deg), search_only=True)
    assert log.outcome == "detected", log.reason
    assert len(log.searches) <= 2 and not log.vantages
    e = ev["detection"]["bearing_error_deg"]
    assert math.hypot(e["azimuth"], e["elevation"]) <= BEARING_TOL_DEG


@pytest.mark.parametrize("mode", ["synchronous", "fixed"])
def test_other_search_modes_find_a_side_target(mode):
    log, ev, _, _ = _run("flat", xy=_xy(6.0, 90.0), search_only=True, search_mode=mode)
    assert log.outcome == "detected" and log.searches[0].mode == mode
    t = log.search_totals()
    if mode == "fixed":
        assert t["neck_travel_deg"] == 0.0 and t["body_rotations"] > 2
    assert ev["detection"]["bearing_error_deg"]["angle"] <= BEARING_TOL_DEG


def test_a_target_hidden_from_the_start_is_found_after_a_vantage_shift():
    # flat: a 0.45 m box at (6, -2); the 0.3 m ball 2.4 m behind it on the line of sight
    d = np.array([6.0, -2.0])
    xy = d + 2.4 * d / np.linalg.norm(d)
    log, ev, sc, _ = _run("flat", xy=tuple(xy), search_only=True)
    assert log.outcome == "detected", f"{log.reason}; {sc['why']}"
    assert log.vantages, "found without moving: the box did not hide it"
    assert sum(v.distance_m for v in log.vantages) <= 8.0 + 1e-6
    assert ev["detection"]["bearing_error_deg"]["angle"] <= BEARING_TOL_DEG


def test_no_target_searches_60_s_without_a_false_lock():
    # a target buried deep under the ground stands for a scene without one (the CLI test
    # runs a scene file without a [target] table)
    log, _, sc, rig = _run("sand", xy=None, track_frames=5, bury=True)
    assert log.outcome == "no target found" and not log.success
    assert not log.scan_detections and not log.detections
    assert 60.0 <= rig.now_s() <= 75.0
    assert log.vantages and log.transitions[-1].reason.startswith("no target found")


# -- tracking -------------------------------------------------------------------------


def _manoeuvre(rig):
    """Straight at 0.3 m/s, a stop, a left turn speeding up to 0.5 m/s, a right turn."""
    segs = [(2.0, 0.3, 0.0), (1.5, 0.0, 0.0), (3.0, 0.5, 25.0), (3.5, 0.4, -30.0)]
    t_ends, s = [], 0.0
    for d, _, _ in segs:
        s += d
        t_ends.append(s)
    t0 = 6.0  # the target waits while the robot searches, aligns and zooms

    def xy(t):
        x, y, h = 5.0, 1.0, math.radians(100.0)
        left = max(0.0, t - t0)
        for d, v, w in segs * int(1 + TRACK_S // s):
            dt = min(d, left)
            n = max(1, int(dt / 0.02))
            for _ in range(n):
                x += v * dt / n * math.cos(h)
                y += v * dt / n * math.sin(h)
                h += math.radians(w) * dt / n
            left -= dt
            if left <= 0:
                break
        return target_rest_position(rig.scene, x, y)

    return xy


@pytest.mark.slow
def test_a_manoeuvring_target_is_tracked_within_the_envelope():
    frames = int(TRACK_S * 30)
    log, ev, sc, _ = _run("sand", trajectory=_manoeuvre, track_frames=frames)
    assert log.success, log.reason
    r = sc["refined_px"]
    assert r["rms"] <= REFINED_RMS_TOL_PX and r["max"] <= PAPER_ENVELOPE_PX, r
    # the filter's world position against truth, within its registered band
    check("sim_in_loop.manoeuvre.world_m_rms", sc["tracking"]["world_m"]["rms"])
    assert sc["predicted_frames"] <= 0.1 * frames


@pytest.mark.slow
def test_head_on_target_at_half_a_metre_per_second_keeps_its_distance():
    p0, v = np.array([6.0, 0.3]), np.array([-0.5, 0.0])

    def traj(rig):
        return lambda t: target_rest_position(rig.scene, *(p0 + v * max(0.0, t - 6.0)))

    log, ev, sc, _ = _run("flat", trajectory=traj, track_frames=240)
    assert log.success, log.reason
    assert min(t.range_m for t in log.track) >= 2.0  # backs off faster than 0.3 m/s
    assert min(t.drive[0] for t in log.track) < -0.35
    assert sc["refined_px"]["max"] <= PAPER_ENVELOPE_PX
    check("sim_in_loop.head_on.world_m_max", sc["tracking"]["world_m"]["max"])


@pytest.mark.slow
def test_target_behind_a_box_is_lost_predicted_and_reacquired():
    p0, v = np.array([9.0, -0.8]), np.array([0.0, -0.3])

    def traj(rig):
        return lambda t: target_rest_position(rig.scene, *(p0 + v * max(0.0, t - 6.0)))

    log, ev, sc, _ = _run("flat", trajectory=traj, track_frames=400)
    assert log.success and log.outcome == "degraded", log.reason
    assert log.reacquisitions >= 1
    phases = [p.phase for p in log.phases]
    assert phases.count("TRACK") >= 2 and "SEARCH" in phases[1:]
    lost = [t for t in log.transitions if t.source == "TRACK" and t.target == "SEARCH"]
    assert lost and "not measured" in lost[0].reason
    assert any(t.predicted for t in log.track)
    # the range never jumps between consecutive frames as raw stereo did behind the box
    # (31 -> 22 -> 15 m...): at 0.3 m/s it changes by centimetres a frame
    r = np.array([t.range_m for t in log.track])
    ts = np.array([t.stamp_s for t in log.track])
    consecutive = np.diff(ts) < 0.07  # not across the re-search
    jumps = np.abs(np.diff(r))[consecutive]
    # steps (measured up to 0.85 m) only where the filter takes a measurement again after
    # predicting through the occlusion; frame to frame the range moves by millimetres
    assert np.max(jumps) < 1.5 and np.median(jumps) < 0.02
    # after the re-search the range comes from a measurement, not the default
    assert all(d.range_source != "default" for d in log.detections)
    check("sim_in_loop.behind_box.world_m_rms", sc["tracking"]["world_m"]["rms"])


# -- an eye failing -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("side", "t0_s", "how"),
    [("left", 1.0, "black"), ("right", 5.5, "black"), ("right", 5.5, "timeout")],
)
def test_mission_completes_with_one_eye(side, t0_s, how):
    # left@1.0 s fails during the first scan, right@5.5 s during tracking
    log, ev, sc, _ = _run("flat", xy=(4.0, 0.5), fail=(side, t0_s, how), track_frames=90)
    assert log.success and log.outcome == "degraded", log.reason
    assert any(e.kind == "eye_failed" and side in e.message for e in log.events)
    other = "right" if side == "left" else "left"
    late = [t for t in log.track if t.stamp_s > t0_s + 0.2]
    assert late and all(side not in t.center_px for t in late)
    assert sum(other in t.center_px for t in late) >= 0.9 * len(late)
    assert sc["refined_px"]["max"] <= PAPER_ENVELOPE_PX
    # the body's heading is scored from the eye that is alive at the check look
    al = ev["alignment"]
    assert al["camera"] == (other if t0_s < 2.0 else "left")
    assert abs(al["body_error_deg"]) <= BODY_TOL_DEG


#: a one-eyed start on sand ranges the target from its known size: measured detection
#: range error 0.007 m at 3.9 m and world position rms 0.014 m (seed 0; with the ground
#: plane it was 2.68 m and 2.62 m). The bounds are the monocular range's p90 over random
#: views (6 % of 3.9 m: 0.23 m), since one view is one draw of it
ONE_EYED_RANGE_TOL_M = 0.25
ONE_EYED_WORLD_RMS_TOL_M = 0.25


def test_one_eyed_start_on_sand_ranges_by_the_targets_size():
    # the left eye dies during the first scan: the right eye alone finds, ranges and
    # tracks the target, with no stereo fix ever
    log, ev, sc, _ = _run("sand", xy=(4.0, 0.5), fail=("left", 1.0, "black"), track_frames=90)
    assert log.success, log.reason
    assert log.detection.range_source == "monocular known size"
    assert abs(ev["detection"]["range_error_m"]) <= ONE_EYED_RANGE_TOL_M
    assert sc["tracking"]["world_m"]["rms"] <= ONE_EYED_WORLD_RMS_TOL_M


# -- determinism ----------------------------------------------------------------------


@pytest.mark.slow
def test_same_seed_same_mission_json(tmp_path):
    import cli.main as cli_main

    docs = []
    for k in range(2):
        out = tmp_path / str(k)
        argv = ["mission", "--scene", "flat", "--frames", "20", "--no-progress", "--out"]
        assert cli_main.main([*argv, str(out)]) == 0
        d = json.loads((out / "mission.json").read_text())
        d.pop("benchmark")
        docs.append(d)
    assert docs[0] == docs[1]
