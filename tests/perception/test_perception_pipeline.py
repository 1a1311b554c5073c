"""The per-frame pipeline on synthetic frames (no renderer): search, bearing, tracking,
determinism and input errors."""

import math

import numpy as np
import pytest
from perception_synthetic import scene

from hw.interface import Frame, JointState
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from perception.bearing import pixel_bearing
from perception.pipeline import Perception
from perception.scan_decision import decide_scan
from perception.target_model import learn_target_model

SPEC = RigSpec()
JOINTS = JointState(neck_pan_rad=0.1, left_pan_rad=-0.2, left_tilt_rad=-0.15)


def make_frame(img: np.ndarray, camera: str = "left") -> Frame:
    return Frame(
        image=img,
        camera=camera,
        seq=0,
        stamp_s=0.0,
        exposure_s=1 / 60,
        dropped=0,
        joints=JOINTS,
        joints_age_s=0.0,
        intrinsics=intrinsics_for(SPEC, 6.0, "320x240"),
        T_robot_cam=RigKinematics(SPEC).T_robot_cam(JOINTS, camera),
        T_world_robot=np.eye(4),
    )


@pytest.fixture(scope="module")
def perception() -> Perception:
    model = learn_target_model(scene(s, center=(60.0 + 40 * s, 100.0), radius=7) for s in range(5))
    return Perception(model=model)


def test_search_finds_the_disc_and_its_bearing(perception):
    c = (231.3, 71.8)
    f = make_frame(scene(9, center=c, radius=7)[0])
    d = perception.detect(f)
    assert d.detected and not d.truncated
    assert math.hypot(d.center_px[0] - c[0], d.center_px[1] - c[1]) < 0.5  # binary mask
    b = pixel_bearing(c, f.T_robot_cam, f.intrinsics)
    assert math.degrees(abs(d.bearing.azimuth_rad - b.azimuth_rad)) < 0.07
    assert math.degrees(abs(d.bearing.elevation_rad - b.elevation_rad)) < 0.07
    assert d.foci and d.focus_rank is not None
    again = perception.detect(make_frame(f.image.copy()))
    assert again.to_json() == d.to_json()  # deterministic


def test_no_target_no_detection_and_the_scan_says_so(perception):
    frames = [make_frame(scene(s, center=None, distractors=6)[0]) for s in range(30, 34)]
    assert not any(perception.detect(f).detected for f in frames)
    dec = decide_scan(frames, perception)
    assert not dec.found and dec.frame_index is None


def test_scan_picks_the_frame_with_the_target(perception):
    frames = [make_frame(scene(s, center=None)[0]) for s in range(40, 43)]
    frames.insert(2, make_frame(scene(43, center=(100.0, 150.0), radius=6)[0], "right"))
    dec = decide_scan(frames, perception)
    assert dec.found and dec.frame_index == 2 and dec.camera == "right"
    assert math.hypot(dec.center_px[0] - 100, dec.center_px[1] - 150) < 0.5


def test_tracking_follows_the_disc(perception):
    path = [(100 + 2.0 * k, 120 + 10 * math.sin(k / 8)) for k in range(40)]
    first = make_frame(scene(50, center=path[0], radius=8)[0])
    d = perception.detect(first)
    perception.start_tracking(first, d.center_px, d.bbox_px)
    errs = []
    for k, c in enumerate(path[1:], start=1):
        r = perception.track(make_frame(scene(50 + k, center=c, radius=8)[0]))
        assert not r.lost
        errs.append(math.hypot(r.center_px[0] - c[0], r.center_px[1] - c[1]))
    assert np.mean(errs) < 0.5


def test_bad_input_is_named(perception):
    with pytest.raises(ValueError, match="uint8"):
        perception.detect(make_frame(np.zeros((240, 320, 3), np.float32)))
    with pytest.raises(ValueError, match="HxWx3"):
        perception.detect(make_frame(np.zeros((240, 320), np.uint8)))
    with pytest.raises(RuntimeError, match="start_tracking"):
        Perception(model=perception.model).track(make_frame(scene(1)[0], "right"))
    with pytest.raises(ValueError, match="at least one frame"):
        decide_scan([], perception)


def test_a_model_not_known_round_completes_only_a_balls_arc(perception):
    """With a model learned from targets of several shapes (not known to be round), a
    half-hidden disc is still centred on its circle, and a red box on its own centroid."""
    import dataclasses

    from perception_synthetic import RED_RGB, textured_ground

    p = Perception(model=dataclasses.replace(perception.model, round_target=False))
    c, r = (160.4, 120.3), 14.0
    img, _ = scene(21, center=c, radius=r, distractors=0)
    img[:, int(c[0]) + 3 :] = (90, 88, 85)  # a grey box hides the disc's right half
    d = p.detect(make_frame(img))
    ys, xs = np.nonzero(perception.model.pixel_llr(img) > 0)
    assert d.detected and math.hypot(d.center_px[0] - c[0], d.center_px[1] - c[1]) < 0.5
    assert abs(xs.mean() - c[0]) > 4  # the visible part's centroid is far from it
    box = textured_ground(22).astype(np.float32)
    box[100:130, 150:190] = RED_RGB  # a 40 x 30 px red box face
    box = np.clip(np.rint(box), 0, 255).astype(np.uint8)
    d = p.detect(make_frame(box))
    assert d.detected and math.hypot(d.center_px[0] - 169.5, d.center_px[1] - 114.5) < 0.5
