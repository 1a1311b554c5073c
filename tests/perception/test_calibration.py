"""Checkerboard calibration on the simulator, against the intrinsics the renderer drew.

Independent references: cv2.projectPoints of the board's mesh corners (the geometry the
renderer drew), the hand computation fx = f / pixel pitch (6 mm / 12.8 um = 468.75 px at
320x240), and under the realistic profile the renderer's own truth per frame
(FrameTruth.intrinsics), which differs from what the rig believes (Frame.intrinsics).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from perception.calibration import (
    Board,
    ViewCollector,
    apply_zoom_chain,
    calibrate_camera,
    calibrate_step,
    detect_corners,
    distortion_shift_px,
    fit_zoom_link,
)
from synth.calibration_board import BoardMover, BoardRig, CheckerboardSpec, board_poses, board_scene
from synth.ground_truth import TruthRequest
from synth.realism.profile import load_realism
from synth.scene import compile_scene, load_scene
from synth.sim_rig import SimRig

RES = "320x240"
PIXEL_M = 12.8e-6  # 3.2 um native pixels, 4x4 binned at 320x240
SPEC_B = CheckerboardSpec(9, 6, 0.03)
BOARD = Board(9, 6, 0.03)
BACKEND = {"msaa_samples": 4, "pixel_filter_px": 0.7}
#: per-unit errors large enough that the nominal rig is plainly wrong
BIG_ERRORS = {
    "calibration.focal_spread": 0.03,
    "calibration.principal_point_spread_px": 40.0,
    "calibration.k1_spread": 0.08,
}


def _sim(realism: str = "ideal", overrides=None, seed: int = 0) -> SimRig:
    scene = board_scene(compile_scene(load_scene("flat"), seed), SPEC_B)
    sim = SimRig(
        resolution=RES,
        seed=seed,
        compiled=scene,
        backend_options=BACKEND,
        realism=load_realism(realism, overrides),
    )
    sim.truth_request = TruthRequest()
    return sim


def _calibrate(sim: SimRig, steps, n_views: int = 12):
    mover = BoardMover(BoardRig(sim, SPEC_B), n_views, seed=sim.seed)
    return calibrate_camera(
        sim.rig_view(),
        "left",
        BOARD,
        steps,
        n_views,
        before_grab=mover,
        still_frames=1,
        max_frames_per_step=3 * n_views,
    )


def test_board_mesh_corners_are_the_object_points():
    """The printed squares meet exactly at the object points (shared square corners)."""
    part = board_scene(compile_scene(load_scene("flat"), 0), SPEC_B).target_part
    v = part.vertices[:, :2]
    for p in SPEC_B.object_points()[:, :2]:
        # four squares meet at every inner corner: four vertices there, two black quads
        at = np.linalg.norm(v - p, axis=1) < 1e-6  # object points are float32
        assert at.sum() == 4
        assert sorted(np.round(part.albedo[at, 0], 3)) == [0.03, 0.03, 0.8, 0.8]
    np.testing.assert_allclose(
        SPEC_B.object_points(), BOARD.object_points(), atol=0, err_msg="same corner order"
    )


def test_detected_corners_land_on_projected_mesh_corners():
    """Ideal rig: the detector finds the corners where cv2.projectPoints puts the mesh's
    corners with the frame's K and pose. Measured (6 views, seeds 0-3, 320x240): mean
    0.075-0.123 px per view, max 0.40 px; tolerance mean 0.2 px, max 0.7 px (1.6-1.7x)."""
    sim = _sim()
    holder = BoardRig(sim, SPEC_B)
    frame = sim.frame("left")
    T_world_cam = frame.T_world_robot @ frame.T_robot_cam
    K = frame.intrinsics.K
    obj = SPEC_B.object_points().astype(np.float64)
    found = 0
    for T in board_poses(SPEC_B, K[0, 0], (320, 240), 6, seed=0):
        holder.place(T_world_cam @ T)
        corners = detect_corners(sim.frame("left").image, BOARD)
        if corners is None:
            continue
        found += 1
        rvec, _ = cv2.Rodrigues(T[:3, :3])
        proj, _ = cv2.projectPoints(obj, rvec, T[:3, 3], K, np.zeros(5))
        proj = proj.reshape(-1, 2)
        # the detector may number the grid from either end (a 180 deg turn of the grid,
        # harmless to calibration): compare with the numbering that fits
        err = min(
            (np.linalg.norm(c - proj, axis=1) for c in (corners, corners[::-1])),
            key=lambda e: e.mean(),
        )
        assert err.mean() < 0.2 and err.max() < 0.7, (err.mean(), err.max())
    assert found >= 5
    sim.close()


@pytest.fixture(scope="module")
def ideal_run():
    sim = _sim("ideal")
    run = _calibrate(sim, (6.0, 12.0), n_views=12)
    sim.close()
    return run


@pytest.mark.slow
def test_ideal_rig_matches_hand_computation(ideal_run):
    """fx = fy = f / pixel pitch, principal point at the image centre ((W-1)/2, (H-1)/2),
    no distortion. Measured over seeds 0-3 (12 views): |fx|, |fy| error <= 0.23 %,
    principal point <= 1.56 px, distortion <= 0.22 px anywhere in the image, RMS
    0.12-0.18 px; tolerances 0.6 %, 2.5 px, 0.6 px, 0.3 px (1.6-2.7x)."""
    by_f = {round(s.focal_mm): s for s in ideal_run.steps}
    assert set(by_f) == {6, 12}
    for f_mm, s in by_f.items():
        hand = f_mm * 1e-3 / PIXEL_M  # 468.75 px, 937.5 px
        assert abs(s.fx / hand - 1) < 0.006, (f_mm, s.fx, hand)
        assert abs(s.fy / hand - 1) < 0.006, (f_mm, s.fy, hand)
        assert math.hypot(s.cx - 159.5, s.cy - 119.5) < 2.5
        assert distortion_shift_px(s.K, s.dist, (0,) * 5, (320, 240)) < 0.6
        assert s.rms_px < 0.3  # measured 0.11-0.19 px
    assert by_f[12].chained and not by_f[6].chained  # 12 mm's focal came by the zoom chain


def test_ideal_rig_agrees_with_the_frames_intrinsics(ideal_run):
    """Under ideal the rig's own K is the renderer's: the calibration's K reprojects the
    views as well as it (within 0.05 px rms), so nothing else was fitted into it."""
    for s in ideal_run.steps:
        K = ideal_run.believed[s.focal_mm].K
        views = [v.corners_px for v in ideal_run.views[s.focal_mm]]
        from perception.calibration import view_rms_px

        assert view_rms_px(views, BOARD, K, np.zeros(5)) < s.rms_px + 0.05


@pytest.fixture(scope="module")
def realistic_run():
    sim = _sim("realistic", BIG_ERRORS, seed=0)
    run = _calibrate(sim, (6.0, 12.0), n_views=12)
    truth = {
        s.focal_mm: sim.truth(("left", run.views[s.focal_mm][-1].seq)).intrinsics for s in run.steps
    }
    sim.close()
    return run, truth


@pytest.mark.slow
def test_realistic_rig_recovers_the_true_intrinsics(realistic_run):
    """The realistic profile with large per-unit errors (focal 3 %, principal point 40
    native px, k1 0.08): the calibration lands on what the renderer drew (capture truth),
    not on the nominal rig. Measured over seeds 0-5 (12 views, 320x240): |fx|, |fy| error
    <= 0.41 %, principal point <= 2.52 px, distortion <= 0.44 px anywhere in the image;
    tolerances 0.8 %, 3.5 px, 1.0 px (2x, 1.4x, 2.3x). The nominal rig misses by more than
    each here (checked, so the test tells truth from nominal)."""
    run, truth = realistic_run
    for s in run.steps:
        t, nominal = truth[s.focal_mm], run.believed[s.focal_mm]
        size = (s.width, s.height)
        assert abs(s.fx / t.fx - 1) < 0.008 and abs(s.fy / t.fy - 1) < 0.008
        assert math.hypot(s.cx - t.cx, s.cy - t.cy) < 3.5
        assert distortion_shift_px(t.K, s.dist, t.dist, size) < 1.0
        # the test tells truth from nominal: the nominal rig is outside these tolerances
        assert abs(nominal.fx / t.fx - 1) > 0.008
        assert math.hypot(nominal.cx - t.cx, nominal.cy - t.cy) > 3.5
    s6 = run.steps[0]
    t6 = truth[s6.focal_mm]
    assert distortion_shift_px(t6.K, run.believed[s6.focal_mm].dist, t6.dist, (320, 240)) > 1.0


def test_calibrate_step_recovers_synthetic_camera():
    """Exact projections of a known camera (cv2.projectPoints) with 0.05 px noise: the fit
    returns that camera (hand-set K and k1; the noise allows 0.2 % and 0.5 px)."""
    rng = np.random.default_rng(0)
    K = np.array([[800.0, 0, 330.0], [0, 805.0, 235.0], [0, 0, 1]])
    dist = np.array([-0.1, 0.0, 0.0, 0.0, 0.0])
    obj = BOARD.object_points().astype(np.float64)
    views = []
    for T in board_poses(SPEC_B, 800.0, (640, 480), 12, seed=3):
        rvec, _ = cv2.Rodrigues(T[:3, :3])
        p, _ = cv2.projectPoints(obj, rvec, T[:3, 3], K, dist)
        views.append(p.reshape(-1, 2) + rng.normal(0, 0.05, (len(obj), 2)))
    s = calibrate_step(
        views,
        BOARD,
        (640, 480),
        6.0,
        np.diag([780.0, 780.0, 1.0]) + [[0, 0, 320], [0, 0, 240], [0, 0, 0]],
    )
    assert abs(s.fx / 800 - 1) < 0.002 and abs(s.fy / 805 - 1) < 0.002
    assert math.hypot(s.cx - 330, s.cy - 235) < 0.5
    assert abs(s.dist[0] + 0.1) < 0.01
    assert s.rms_px < 0.1


def test_zoom_link_recovers_scale_and_shift():
    """Corners scaled by 2.5 about a principal point that moved: u_b = s u_a + t with
    t = c_b - s c_a (hand derivation), recovered exactly from noise-free points."""
    rng = np.random.default_rng(1)
    a = rng.uniform(50, 300, (54, 2))
    ca, cb, s = np.array([160.0, 120.0]), np.array([161.5, 118.0]), 2.5
    b = cb + s * (a - ca)
    K = np.array([[500.0, 0, 160], [0, 500, 120], [0, 0, 1]])
    lk = fit_zoom_link(a, b, K, (0,) * 5, K, (0,) * 5, 6.0, 15.0)
    assert lk.scale == pytest.approx(2.5, abs=1e-9)
    np.testing.assert_allclose(lk.t_px, cb - s * ca, atol=1e-7)
    assert lk.rms_px < 1e-7


def test_zoom_chain_carries_focal_and_keeps_principal(ideal_run):
    """apply_zoom_chain: the longer step's fx is the shorter's times the link's scale."""
    a, b = ideal_run.direct
    from perception.calibration import ZoomLink

    lk = ZoomLink(a.focal_mm, b.focal_mm, 2.0, (0.0, 0.0), 0.0, 54)
    views = {s.focal_mm: [v.corners_px for v in ideal_run.views[s.focal_mm]] for s in (a, b)}
    out = apply_zoom_chain([a, b], [lk], views, BOARD)
    assert out[1].fx == pytest.approx(2.0 * a.fx) and out[1].fy == pytest.approx(2.0 * a.fy)
    assert (out[1].cx, out[1].cy) == (b.cx, b.cy)


def test_view_collector_keeps_new_still_poses_only():
    """A frame is a view when the board is found, still for still_frames frames, and not
    the pose of a kept view; on the simulator the same pose twice is one view."""
    sim = _sim()
    holder = BoardRig(sim, SPEC_B)
    frame = sim.frame("left")
    T_world_cam = frame.T_world_robot @ frame.T_robot_cam
    poses = board_poses(SPEC_B, frame.intrinsics.fx, (320, 240), 2, seed=0)
    col = ViewCollector(BOARD, still_frames=2)
    holder.place(T_world_cam @ poses[0])
    assert not col.offer(sim.frame("left"))  # first sight: not yet still
    assert col.offer(sim.frame("left"))  # still: a view
    assert not col.offer(sim.frame("left"))  # the same pose again
    holder.place(T_world_cam @ poses[1])
    assert not col.offer(sim.frame("left"))  # moved: not still yet
    assert col.offer(sim.frame("left"))
    assert len(col.kept) == 2
    sim.close()
