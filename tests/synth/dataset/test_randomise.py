"""Randomisation: from (seed, i) alone, within the configured ranges, and aimed as said."""

import copy
import math

import numpy as np
import pytest

from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import SIDES, RigSpec
from hw.transforms import apply_T, invert_T
from synth.body import Body
from synth.dataset.config import load_config
from synth.dataset.labels import label_parts
from synth.dataset.randomise import draw_variant, draw_view, variant_scene
from synth.scene import compile_scene, load_scene

SPEC = RigSpec()


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module")
def compiled(cfg):
    v = draw_variant(cfg, ["sand"], 7, 0)
    return label_parts(compile_scene(variant_scene(load_scene("sand"), v), v["scene_seed"]))[0]


def test_a_variant_depends_on_seed_and_index_only(cfg):
    a = [draw_variant(cfg, ["flat", "sand"], 3, v) for v in range(6)]
    b = [draw_variant(cfg, ["flat", "sand"], 3, v) for v in reversed(range(6))][::-1]
    assert a == b
    assert [x["scene"] for x in a] == ["flat", "sand"] * 3
    assert draw_variant(cfg, ["flat"], 4, 0) != draw_variant(cfg, ["flat"], 3, 0)


def test_variants_stay_in_their_ranges_and_some_distractors_are_reddish(cfg):
    t, d = cfg["target"], cfg["distractors"]
    reddish = total = 0
    shapes = set()
    for v in range(200):
        x = draw_variant(cfg, ["sand"], 1, v)
        shapes.add(x["target"]["shape"])
        r, g, b = x["target"]["albedo"]
        assert t["red"][0] <= r <= t["red"][1] and g <= t["green"][1] and b <= t["blue"][1]
        assert d["count"][0] <= len(x["distractors"]) <= d["count"][1]
        for o in x["distractors"]:
            total += 1
            if o["reddish"]:
                reddish += 1
                r, g, b = o["albedo"]
                assert r > g and r > b  # reddish: red dominates
    assert shapes == set(t["shapes"])
    # binomial: 0.35 of ~800 draws, +-4.5 sigma (sigma ~ 0.017)
    assert abs(reddish / total - d["reddish"]) < 0.08


def test_no_distractor_has_the_targets_colour(cfg, monkeypatch):
    """A distractor whose green/red and blue/red both lie within 1.5x the target's largest
    (0.06 / 0.35 for both) would be a second target: none is, though the ranges alone
    make about one in 13 (a reddish one in 5.5): each is drawn again. Measured: 71
    target-coloured draws for 807 distractors here."""
    import synth.dataset.randomise as rnd

    limit = 1.5 * 0.06 / 0.35  # by hand from default_config.toml
    calls = []
    real = rnd.target_coloured
    monkeypatch.setattr(rnd, "target_coloured", lambda a, c: calls.append(real(a, c)) or calls[-1])
    total = 0
    for v in range(200):
        for o in rnd.draw_variant(cfg, ["sand"], 1, v)["distractors"]:
            r, g, b = o["albedo"]
            total += 1
            assert g > limit * r or b > limit * r, (v, o)
            if o["reddish"]:
                lo, hi = cfg["distractors"]["reddish_green_of_red"]
                assert lo * r <= g <= hi * r  # still drawn from the reddish ranges
    first = len(calls) - sum(calls)  # every draw that passed ends one distractor's draws
    assert first == total
    assert 0.04 * total <= sum(calls) <= 0.15 * total  # the rule had work to do


def test_tracking_views_put_the_target_on_both_optical_axes(cfg, compiled):
    c = copy.deepcopy(cfg)
    c["rig"]["tracking_fraction"] = 1.0
    c["rig"]["tracking"]["offset"] = [0.0, 0.0]
    c["rig"]["tracking"]["neck_deg"] = [0.0, 0.0]
    kin = RigKinematics(SPEC)
    for i in range(8):
        view = draw_view(c, SPEC, "320x240", compiled, 5, i)
        assert view.mode == "tracking"
        T_world_robot = Body(SPEC, compiled.terrain, 0, view.start_pose).pose_estimate()
        for side in SIDES:
            intr = intrinsics_for(SPEC, view.joints.focal_mm(side), "320x240")
            T_cam_world = invert_T(kin.T_world_cam(T_world_robot, view.joints, side))
            uv = intr.project(apply_T(T_cam_world, np.array([view.target_position_m])))[0]
            assert np.allclose(uv, [intr.cx, intr.cy], atol=1e-6), (i, side, uv)
        # the target rests on the terrain
        x, y, z = view.target_position_m
        ground = float(compiled.terrain.height_at(x, y))
        assert abs(z - ground - compiled.target.size_m / 2) < 1e-9


def test_occluded_views_hide_the_target_behind_a_distractor(cfg, compiled):
    c = copy.deepcopy(cfg)
    c["target"]["occluded"] = 1.0
    parts = {p.name: p for p in compiled.parts}
    r_t = compiled.target.bounding_radius_m
    placed = 0
    for i in range(20):
        view = draw_view(c, SPEC, "320x240", compiled, 2, i)
        if view.occluder is None:
            continue
        placed += 1
        o = parts[view.occluder]
        oc = o.T_world_part[:3, 3][:2]
        r_o = float(np.max(np.linalg.norm(o.vertices[:, :2], axis=1)))
        robot = np.array(view.start_pose[:2])
        tgt = np.array(view.target_position_m[:2])
        ray = (tgt - robot) / np.linalg.norm(tgt - robot)
        along = (oc - robot) @ ray
        across = abs((oc - robot) @ np.array([-ray[1], ray[0]]))
        assert 0 < along < np.linalg.norm(tgt - robot)  # the occluder is in front
        assert across < r_o + r_t  # and overlaps the target's line of sight
    assert placed >= 15


def test_search_views_move_each_eye_on_its_own(cfg, compiled):
    c = copy.deepcopy(cfg)
    c["rig"]["tracking_fraction"] = 0.0
    views = [draw_view(c, SPEC, "320x240", compiled, 9, i) for i in range(10)]
    assert all(v.mode == "search" for v in views)
    lo, hi = c["rig"]["search"]["focal_mm"]
    for v in views:
        j = v.joints
        assert lo <= j.left_focal_mm <= hi and lo <= j.right_focal_mm <= hi
        assert abs(math.degrees(j.neck_pan_rad)) <= c["rig"]["search"]["neck_deg"][1] + 1e-9
    assert len({round(v.joints.left_focal_mm - v.joints.right_focal_mm, 6) for v in views}) > 5
    # and the same (seed, i) gives the same view
    assert draw_view(c, SPEC, "320x240", compiled, 9, 3) == views[3]
