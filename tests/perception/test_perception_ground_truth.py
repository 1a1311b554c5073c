"""Perception against the simulator's ground truth, on rendered frames (pyrender, 320x240).

Every figure of issue 4 is measured here with its tolerance: detection and false-detection
rates, bearing error, stereo range error, tracking error over a 300-frame sequence,
saliency hit rates against two baselines, and truth stripping. Figures are printed (run
with -s to see them).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
from perception_renders import big_enough, capture_with_truth, render_views

from hw.interface import JointState
from hw.kinematics import bearing_to_point
from hw.transforms import apply_T, invert_T
from perception.pipeline import Perception
from perception.scan_decision import decide_scan
from perception.target_model import TargetModel
from synth.ground_truth import TruthRequest
from synth.scene import SCENES_DIR, target_rest_position
from synth.sim_rig import SimRig

pytestmark = pytest.mark.slow  # renders frames; still run by default

SCENES = ("sand", "flat")


@pytest.fixture(scope="module")
def perception() -> Perception:
    return Perception(model=TargetModel.load())


def angle_error_deg(b, t) -> float:
    return math.degrees(
        math.hypot(b.azimuth_rad - t.azimuth_rad, b.elevation_rad - t.elevation_rad)
    )


# --- detection, false detection, bearing -------------------------------------------------


@pytest.mark.parametrize("scene", SCENES)
def test_detection_rate_and_bearing_error(scene, perception):
    views = render_views(scene, seed=31, n=60)
    frames = [f for v in views for f in v.frames.values() if big_enough(f)]
    assert len(frames) >= 100, "the suite must hold enough frames with the target in view"
    found, errs, mono = 0, [], []
    for f in frames:
        d = perception.detect(f)
        if d.detected:
            found += 1
            errs.append(angle_error_deg(d.bearing, f.truth.target))
            if d.range_mono_m is not None:
                mono.append(abs(d.range_mono_m - f.truth.target.range_m) / f.truth.target.range_m)
    rate = found / len(frames)
    errs = np.array(errs)
    med, p95 = float(np.median(errs)), float(np.percentile(errs, 95))
    mono_med, mono_p95 = float(np.median(mono)), float(np.percentile(mono, 95))
    print(
        f"\n{scene}: monocular ground-plane range error median {100 * mono_med:.1f} %, "
        f"p95 {100 * mono_p95:.1f} % ({len(mono)} frames)"
    )
    if scene == "flat":  # on sand the ground under the target is not the wheels' plane
        assert mono_med <= 0.05 and mono_p95 <= 0.12
    print(
        f"\n{scene}: detected {found}/{len(frames)}; bearing error median {med:.3f} deg, "
        f"p95 {p95:.3f} deg, max {errs.max():.3f} deg"
    )
    assert rate >= 0.99
    assert med <= 0.1
    # the issue asks for 0.3; measured 0.069 (sand) and 0.063 deg (flat), margin 0.05
    assert p95 <= 0.12


@pytest.mark.parametrize("scene", SCENES)
def test_no_target_no_detection(scene, perception):
    views = render_views(scene, seed=41, n=50, with_target=False)
    frames = [f for v in views for f in v.frames.values()]
    assert not any(f.truth.target.visible for f in frames)
    false = sum(perception.detect(f).detected for f in frames)
    print(f"\n{scene}: false detections {false}/{len(frames)}")
    assert false <= 0.01 * len(frames)


def test_model_learned_from_renders_recognises_the_target():
    """The learning path itself: masks from renders -> a model that finds the target."""
    from perception.target_model import learn_target_model

    train = render_views("sand", seed=51, n=6) + render_views("flat", seed=52, n=6)
    model = learn_target_model((f.image, f.truth.mask) for v in train for f in v.frames.values())
    p = Perception(model=model)
    test = [f for v in render_views("sand", seed=53, n=10) for f in v.frames.values()]
    test = [f for f in test if big_enough(f)]
    assert sum(p.detect(f).detected for f in test) == len(test)


# --- stereo ------------------------------------------------------------------------------


def aim_both_eyes(rig: SimRig, point_world: np.ndarray, focal_mm: float) -> None:
    p_robot = apply_T(invert_T(rig.pose()), point_world[None])[0]
    cmd = {}
    for side in ("left", "right"):
        o = rig.kinematics.T_robot_cam(JointState(), side)[:3, 3]
        az, el = bearing_to_point(p_robot, o)
        cmd |= {f"{side}_pan_rad": az, f"{side}_tilt_rad": el, f"{side}_focal_mm": focal_mm}
    rig.command(cmd)
    rig.wait_settled(timeout_s=30.0)


@pytest.mark.parametrize("scene", SCENES)
def test_stereo_range_at_long_focus(scene, perception):
    """2 to 8 m; the zoom makes the target about a third of the image wide (<= 36 mm)."""
    rig = SimRig(scene=scene, resolution="320x240", seed=61)
    hf, r = rig.scene.terrain, rig.scene.target.size_m / 2
    rng = np.random.default_rng(62)
    rel = []
    try:
        for d in np.linspace(2.0, 8.0, 7):
            az = rng.uniform(-0.4, 0.4)
            x, y = d * math.cos(az), d * math.sin(az)
            target = np.array([x, y, float(hf.height_at(x, y)) + r])
            rig.set_target(tuple(target))
            focal = float(np.clip((320 / 3) * d / (2 * r) * 12.8e-3, 6.0, 36.0))
            aim_both_eyes(rig, target, focal)
            fr = capture_with_truth(rig, request=TruthRequest())
            dl, dr = perception.detect(fr["left"]), perception.detect(fr["right"])
            st = perception.stereo(fr["left"], dl, fr["right"], dr)
            assert st is not None, f"both eyes must see the target at {d:.1f} m"
            p_true = apply_T(invert_T(fr["left"].truth.T_world_robot), target[None])[0]
            mid = 0.5 * (fr["left"].T_robot_cam[:3, 3] + fr["right"].T_robot_cam[:3, 3])
            r_true = float(np.linalg.norm(p_true - mid))
            rel.append((st.range_m - r_true) / r_true)
            # the issue asks for 2 %; held to 1 % (measured <= 0.33 %) so that a small
            # scale or baseline error fails
            assert np.linalg.norm(np.array(st.position_robot_m) - p_true) <= 0.01 * r_true
    finally:
        rig.close()
    rel = np.abs(rel)
    print(
        f"\n{scene}: stereo range error max {100 * rel.max():.2f} %, mean {100 * rel.mean():.2f} %"
    )
    assert rel.max() <= 0.01


# --- tracking ----------------------------------------------------------------------------


def occluder_scene(tmp: Path) -> Path:
    """The sand scene plus a low grey box between the robot and the target's path."""
    src = (SCENES_DIR / "sand.toml").read_text()
    src += (
        '\n[[objects]]\nkind = "distractor"\nshape = "box"\nsize_m = 0.16\n'
        "position_m = [4.5, 0.0]\nalbedo = [0.35, 0.33, 0.30]\n"
    )
    p = tmp / "sand_occluder.toml"
    p.write_text(src)
    return p


def test_tracking_300_frames_with_motion_vibration_lighting_and_occlusion(tmp_path, perception):
    """Sand (the body vibrates), the robot drives forward, the target crosses the view
    behind a low box (a brief partial occlusion), the pan follows it with a 2 deg wobble,
    and the light dims to 55 % and recovers to 80 % (exposure)."""
    rig = SimRig(scene=str(occluder_scene(tmp_path)), resolution="320x240", seed=4)
    hf, r = rig.scene.terrain, rig.scene.target.size_m / 2

    def target(t: float):
        x, y = 7.0, 1.5 - 0.3 * t
        return (x, y, float(hf.height_at(x, y)) + r)

    def aim(t: float) -> tuple[float, float]:
        p_robot = apply_T(invert_T(rig.pose()), np.array([target(t)]))[0]
        o = rig.kinematics.T_robot_cam(rig.state().positions, "left")[:3, 3]
        az, el = bearing_to_point(p_robot, o)
        wobble = math.radians(2.0) * math.sin(2 * math.pi * t / 3.0)
        return az + wobble, el + math.radians(1.0) * math.sin(2 * math.pi * t / 4.1)

    rig.set_target_trajectory(target)
    az, el = aim(0.0)
    rig.command({"left_pan_rad": az, "left_tilt_rad": el, "left_focal_mm": 12.0})
    rig.wait_settled(timeout_s=30.0)
    t0 = rig.now_s()
    rig.drive(0.15, 0.0)
    errs, vis, lost, centres = [], [], [], []
    try:
        for k in range(300):
            gain = 1.0 - 0.45 * np.clip((k - 100) / 60, 0, 1) + 0.25 * np.clip((k - 220) / 40, 0, 1)
            rig.set_illumination(gain)
            pan, tilt = aim(rig.now_s() - t0 + 1 / 30)
            rig.command({"left_pan_rad": pan, "left_tilt_rad": tilt})
            f = capture_with_truth(rig, ("left",), TruthRequest(mask=True))["left"]
            t = f.truth.target
            if k == 0:
                d = perception.detect(f)
                assert d.detected
                perception.start_tracking(f, d.center_px, d.bbox_px)
                continue
            res = perception.track(f)
            errs.append(
                math.hypot(res.center_px[0] - t.center_px[0], res.center_px[1] - t.center_px[1])
            )
            vis.append(t.visible_fraction)
            lost.append(res.lost)
            centres.append(t.center_px)
    finally:
        rig.close()
    errs, vis, centres = np.array(errs), np.array(vis), np.array(centres)
    # the sequence has what it claims: motion in the image, a brief partial occlusion
    assert np.ptp(centres[:, 0]) > 40
    # (visible_fraction is the mask's share of the disc: measured min 0.70, the box hiding
    # up to 30 % of it, and 33 frames under 0.85; 0.81 and 17 before the new rig interface)
    assert 0.2 < vis.min() < 0.85 and 0 < (vis < 0.85).sum() < 60
    print(
        f"\ntracking: mean error {errs.mean():.2f} px, max {errs.max():.2f} px, "
        f"occluded frames {(vis < 0.85).sum()} (min visible {vis.min():.2f}), lost {any(lost)}"
    )
    assert errs.mean() <= 3.0
    assert not any(lost)


# --- saliency earns its place ------------------------------------------------------------


def distractor_scene(tmp: Path, scene: str) -> Path:
    """The scene plus red-orange, pink and brown distractors: all score on R - max(G, B), the
    red-orange box more than the target does."""
    extra = ""
    for shape, size, pos, albedo in (
        ("box", 0.40, "5.0, -1.0", "1.0, 0.07, 0.0"),
        ("sphere", 0.30, "8.0, 0.5", "0.75, 0.25, 0.35"),
        ("cylinder", 0.30, "3.5, 1.8", "0.55, 0.22, 0.10"),
    ):
        extra += (
            f'\n[[objects]]\nkind = "distractor"\nshape = "{shape}"\nsize_m = {size}\n'
            f"position_m = [{pos}]\nalbedo = [{albedo}]\n"
        )
    p = tmp / f"{scene}_distractors.toml"
    p.write_text((SCENES_DIR / f"{scene}.toml").read_text() + extra)
    return p


def _argmax_px(m: np.ndarray, shape: tuple[int, int], blur_px: float) -> tuple[int, int]:
    m = cv2.resize(m.astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    m = cv2.GaussianBlur(m, (0, 0), blur_px)
    i = int(np.argmax(m))
    return i % shape[1], i // shape[1]


def _on_target(u: float, v: float, bbox, pad: int = 2) -> bool:
    x0, y0, x1, y1 = bbox
    return x0 - pad <= u <= x1 + pad and y0 - pad <= v <= y1 + pad


def test_attention_hit_rate_beats_spectral_residual_and_redness(tmp_path, perception):
    """Where does attention land first? The pipeline (bottom-up foci + target model),
    its bottom-up map alone, OpenCV's spectral residual, and R - max(G, B)."""
    sr = cv2.saliency.StaticSaliencySpectralResidual_create()
    rates = {}
    suites = {s: (str(distractor_scene(tmp_path, s)), 40) for s in SCENES}
    # the built-in scenes (blue, green, white, brown distractors) for comparison
    suites |= {f"{s}_builtin": (s, 20) for s in SCENES}
    for scene, (scene_file, n_views) in suites.items():
        views = render_views(
            scene_file,
            seed=71,
            n=n_views,
            offset_deg=(10, 7),
            distance_m=(3, 12),
            near_distractors=True,
        )
        frames = [f for v in views for f in v.frames.values() if big_enough(f)]
        hits = dict.fromkeys(("pipeline", "bottom_up", "spectral_residual", "redness"), 0)
        for f in frames:
            img, bb = f.image, f.truth.target.bbox_px
            d = perception.detect(f)
            hits["pipeline"] += d.detected and _on_target(*d.center_px, bb)
            hits["bottom_up"] += _on_target(d.foci[0].u, d.foci[0].v, bb)
            _, s = sr.computeSaliency(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            hits["spectral_residual"] += _on_target(*_argmax_px(s, img.shape[:2], 2.0), bb)
            i = img.astype(np.int32)
            red = i[..., 0] - np.maximum(i[..., 1], i[..., 2])
            hits["redness"] += _on_target(*_argmax_px(red, img.shape[:2], 2.0), bb)
        rates[scene] = {k: round(v / len(frames), 3) for k, v in hits.items()} | {
            "frames": len(frames)
        }
    print("\nattention hit rates: " + json.dumps(rates))
    for scene, r in rates.items():
        assert r["pipeline"] >= 0.97, scene
        assert r["pipeline"] >= r["spectral_residual"], scene
        assert r["pipeline"] >= r["redness"], scene
        if scene in SCENES:  # the red-orange box fools a redness map and bottom-up saliency
            assert r["pipeline"] > max(r["spectral_residual"], r["redness"], r["bottom_up"])
    # the redness-positive distractors are not taken for the target when it is away
    for scene in SCENES:
        empty = render_views(
            str(distractor_scene(tmp_path, scene)),
            seed=72,
            n=15,
            with_target=False,
            offset_deg=(10, 7),
            distance_m=(3, 12),
            near_distractors=True,
        )
        assert sum(perception.detect(f).detected for v in empty for f in v.frames.values()) == 0
    # over the whole suite, strictly better than both baselines
    total = {k: sum(rates[s][k] * rates[s]["frames"] for s in SCENES) for k in rates["sand"]}
    assert total["pipeline"] > total["redness"] and total["pipeline"] > total["spectral_residual"]


# --- the scan decision -------------------------------------------------------------------


def _inside(f, margin: int = 1) -> bool:
    x0, y0, x1, y1 = f.truth.target.bbox_px
    w, h = f.intrinsics.width, f.intrinsics.height
    return x0 >= margin and y0 >= margin and x1 <= w - 1 - margin and y1 <= h - 1 - margin


def _papers_scan(rig) -> list:
    """The paper's four-image negative-correlation scan: neck -20/+20, pans -36/+36 deg."""
    frames = []
    for neck in (-20.0, 20.0):
        rig.command(
            {
                "neck_pan_rad": math.radians(neck),
                "left_pan_rad": math.radians(-36),
                "right_pan_rad": math.radians(36),
                "left_tilt_rad": math.radians(-12),
                "right_tilt_rad": math.radians(-12),
            }
        )
        rig.wait_settled(timeout_s=30.0)
        frames += list(capture_with_truth(rig).values())
    return frames


@pytest.mark.parametrize("distance_m", [3.0, 5.0])
def test_scan_decision_one_target_seen_by_both_eyes_is_no_rival(perception, distance_m):
    """Straight ahead the right eye (neck -20) and the left eye (neck +20) both see the
    target; their bearings differ by the parallax (about 4.6 deg at 3 m) but name one target."""
    rig = SimRig(scene="flat", resolution="320x240", seed=83)
    try:
        rig.set_target(target_rest_position(rig.scene, distance_m, 0.0))
        frames = _papers_scan(rig)
        seen = [i for i, f in enumerate(frames) if big_enough(f)]
        assert len(seen) == 2
        dec = decide_scan(frames, perception)
        assert dec.found and dec.frame_index in seen
        assert dec.confidence > 0.9
    finally:
        rig.close()


def test_scan_decision_on_the_papers_four_image_scan(perception):
    """Negative-correlation scan (neck -20/+20 deg, pans -36/+36 deg, wide): which of the
    four images holds the target, and its bearing; no target: not found."""
    rig = SimRig(scene="sand", resolution="320x240", seed=81)
    hf, r = rig.scene.terrain, rig.scene.target.size_m / 2
    rng = np.random.default_rng(82)
    decided = 0
    try:
        for trial in range(5):
            with_target = trial < 4
            az = rng.uniform(-70, 70)
            d = rng.uniform(3, 8)
            x, y = d * math.cos(math.radians(-az)), d * math.sin(math.radians(-az))
            if not with_target:
                x, y = -12.0, 0.0
            rig.set_target((x, y, float(hf.height_at(x, y)) + r))
            frames = _papers_scan(rig)
            dec = decide_scan(frames, perception)
            if not with_target:
                assert not dec.found and dec.confidence == 0.0
                continue
            seen = [i for i, f in enumerate(frames) if big_enough(f)]
            if not seen:
                continue  # outside the scanned band (tilt): nothing to decide
            decided += 1
            assert dec.found and dec.frame_index in seen
            assert dec.confidence > 0.5
            whole = [i for i in seen if _inside(frames[i])]
            err = angle_error_deg(dec.bearing, frames[dec.frame_index].truth.target)
            if whole:
                assert dec.frame_index in whole
                assert err < 0.3
            else:  # only a part of the target is in any image: its centre is biased
                assert err < 1.0
    finally:
        rig.close()
    assert decided >= 2, "too few trials put the target in the scanned band"


# --- perception never reads truth --------------------------------------------------------


def test_stripping_truth_changes_nothing(perception):
    views = render_views("sand", seed=91, n=6)
    for v in views:
        for f in v.frames.values():
            a, b = perception.detect(f), perception.detect(f.without_truth())
            assert json.dumps(a.to_json()) == json.dumps(b.to_json())
        fl, fr = v.frames["left"], v.frames["right"]
        sa = perception.stereo(fl, perception.detect(fl), fr, perception.detect(fr))
        nl, nr = fl.without_truth(), fr.without_truth()
        sb = perception.stereo(nl, perception.detect(nl), nr, perception.detect(nr))
        assert (sa is None and sb is None) or sa.to_json() == sb.to_json()
    # tracking: two pipelines, one fed stripped frames, agree frame by frame
    rig = SimRig(scene="sand", resolution="320x240", seed=92)
    try:
        first = capture_with_truth(rig, ("left",))["left"]
        p1, p2 = Perception(model=perception.model), Perception(model=perception.model)
        d = p1.detect(first)
        assert d.detected
        p1.start_tracking(first, d.center_px, d.bbox_px)
        p2.start_tracking(first.without_truth(), d.center_px, d.bbox_px)
        rig.drive(0.2, 0.1)
        for _ in range(15):
            f = capture_with_truth(rig, ("left",))["left"]
            t1, t2 = p1.track(f), p2.track(f.without_truth())
            assert t1.center_px == t2.center_px and t1.state == t2.state
    finally:
        rig.close()


# --- the perceive command ----------------------------------------------------------------


def test_perceive_command_on_a_rendered_capture(tmp_path, perception):
    from cli.perceive_cmd import perceive_capture
    from synth.capture_io import write_capture

    views = render_views("flat", seed=101, n=1, offset_deg=(3, 3), distance_m=(4, 5))
    frames = views[0].frames
    cap = tmp_path / "cap"
    write_capture(
        cap,
        frames,
        {"scene": "flat", "backend": "pyrender", "seed": 101},
        {s: f.truth for s, f in frames.items()},
    )
    doc = perceive_capture(cap)
    for side, f in frames.items():
        c = doc["cameras"][side]
        assert c["detected"]
        assert math.hypot(*np.subtract(c["center_px"], f.truth.target.center_px)) < 1.0
        t = f.truth.target
        assert abs(c["bearing_deg"]["azimuth"] - math.degrees(t.azimuth_rad)) < 0.2
        assert abs(c["bearing_deg"]["elevation"] - math.degrees(t.elevation_rad)) < 0.2
    assert "stereo" in doc and doc["stereo"]["range_m"] > 0
    # the same capture with every trace of truth removed gives the same document
    meta = json.loads((cap / "capture.json").read_text())
    meta.pop("target", None)
    for c in meta["cameras"].values():
        for k in ("target", "mask", "depth"):
            c.pop(k, None)
    bare = tmp_path / "bare"
    bare.mkdir()
    for side in frames:
        (bare / f"{side}.png").write_bytes((cap / f"{side}.png").read_bytes())
    (bare / "capture.json").write_text(json.dumps(meta))
    assert perceive_capture(bare)["cameras"] == doc["cameras"]
