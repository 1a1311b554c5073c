"""The learned target model and the SLIC refinement on synthetic images."""

import math

import numpy as np
import pytest
from perception_synthetic import add_disc, scene

from perception.round_target import cut_disc_centre, outline_points
from perception.superpixels import refine_region
from perception.target_model import DEFAULT_MODEL_PATH, TargetModel, learn_target_model


@pytest.fixture(scope="module")
def model():
    return learn_target_model(scene(s, center=(60.0 + 30 * s, 120.0), radius=8) for s in range(5))


def test_model_finds_the_target_and_nothing_else(model):
    img, mask = scene(11, center=(250.4, 60.6), radius=6)
    _, regions = model.regions(model.pixel_llr(img))
    accepted = [r for r in regions if model.accepts(r)]
    assert len(accepted) == 1
    r = accepted[0]
    assert math.hypot(r.centroid[0] - 250.4, r.centroid[1] - 60.6) < 0.5
    assert abs(r.area_px - mask.sum()) < 0.2 * mask.sum()
    assert 0.5 < model.confidence(r) < 1.0


def test_no_target_means_no_region(model):
    for seed in range(20, 30):
        img, _ = scene(seed, center=None, distractors=6)
        _, regions = model.regions(model.pixel_llr(img))
        assert not [r for r in regions if model.accepts(r)]


def test_save_and_load_round_trip(model, tmp_path):
    p = tmp_path / "m.json"
    model.save(p)
    back = TargetModel.load(p)
    np.testing.assert_allclose(back.llr, model.llr, atol=1e-5)
    assert back.min_area_px == model.min_area_px
    assert back.region_llr_min == model.region_llr_min


def test_target_size_round_trip_and_refusals(model, tmp_path):
    import dataclasses
    import json

    sized = dataclasses.replace(model, diameter_m=0.3, width_bias_px=1.25)
    p = tmp_path / "sized.json"
    sized.save(p)
    back = TargetModel.load(p)
    assert back.diameter_m == 0.3 and back.width_bias_px == 1.25
    plain = tmp_path / "plain.json"
    model.save(plain)
    assert TargetModel.load(plain).diameter_m is None  # no size: the ground plane ranges
    for bad in (0.0, -0.3, "big", True):
        d = json.loads(p.read_text())
        d["diameter_m"] = bad
        p.write_text(json.dumps(d))
        with pytest.raises(ValueError, match=f"{p}.*diameter_m"):
            TargetModel.load(p)


def test_load_names_what_is_wrong(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"schema": "something/9"}')
    with pytest.raises(ValueError, match="schema"):
        TargetModel.load(p)
    with pytest.raises(ValueError, match="cannot read"):
        TargetModel.load(tmp_path / "missing.json")


def test_learning_needs_target_pixels():
    img, _ = scene(0)
    with pytest.raises(ValueError, match="no target pixels"):
        learn_target_model([(img, np.zeros(img.shape[:2], bool))])
    with pytest.raises(ValueError, match="at least one"):
        learn_target_model([])


def test_packaged_model_loads():
    m = TargetModel.load(DEFAULT_MODEL_PATH)
    assert m.n_target_px > 1000 and m.n_background_px > 1000
    px = np.array([[[200, 25, 20], [194, 160, 110], [110, 110, 108], [40, 60, 150]]], np.uint8)
    red, sand, grey, blue = m.pixel_llr(px)[0]
    assert red > 3 and max(sand, grey, blue) <= 0


def test_slic_refinement_fills_the_highlight_and_finds_the_centre(model):
    cx, cy, r = 160.3, 120.6, 12.0
    base, mask = scene(5, center=(cx, cy), radius=r)
    img = add_disc(base.astype(np.float32), cx - 4, cy - 4, 3.0, (250, 245, 240))  # specular
    img = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    like = model.pixel_llr(img) > model.pixel_llr_min
    assert like[mask].mean() < 0.97  # the highlight is not target-coloured
    bbox = (int(cx - r), int(cy - r), int(cx + r), int(cy + r))
    ref = refine_region(img, like, bbox)
    assert ref is not None
    assert math.hypot(ref.center_px[0] - cx, ref.center_px[1] - cy) < 0.3
    assert abs(ref.area_px - mask.sum()) < 0.1 * mask.sum()


def test_slic_refinement_without_target_pixels_is_none():
    img, _ = scene(5, center=None)
    assert refine_region(img, np.zeros(img.shape[:2], bool), (100, 100, 120, 120)) is None


def _disc_mask(cx: float, cy: float, r: float, shape=(100, 120)) -> np.ndarray:
    yy, xx = np.mgrid[0 : shape[0], 0 : shape[1]]
    return np.hypot(xx - cx, yy - cy) <= r


@pytest.mark.parametrize("side", ["bottom", "top", "left", "right"])
@pytest.mark.parametrize("r", [5.0, 9.0])
def test_centre_of_a_disc_cut_on_one_side(side, r):
    cx, cy = 60.3, 50.6
    m = _disc_mask(cx, cy, r)
    cut = 0.6 * r  # hide the outer 40 % of the diameter on that side
    yy, xx = np.mgrid[0 : m.shape[0], 0 : m.shape[1]]
    hide = {
        "bottom": yy > cy + cut,
        "top": yy < cy - cut,
        "left": xx < cx - cut,
        "right": xx > cx + cut,
    }[side]
    m &= ~hide
    ys, xs = np.nonzero(m)
    bbox = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
    c = cut_disc_centre(bbox, outline_points(m))
    assert c is not None
    err = math.hypot(c[0] - cx, c[1] - cy)
    assert err < 0.6
    assert err < 0.5 * math.hypot(xs.mean() - cx, ys.mean() - cy)  # the centroid is off


def test_a_whole_disc_is_not_cut():
    m = _disc_mask(60.3, 50.6, 7.0)
    ys, xs = np.nonzero(m)
    bbox = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
    assert cut_disc_centre(bbox, outline_points(m)) is None


def test_learning_notes_round_silhouettes(model):
    assert model.round_target  # the examples are discs
    squares = []
    for s in range(4):
        img, _ = scene(s, center=None)
        m = np.zeros(img.shape[:2], bool)
        m[50 + 10 * s : 70 + 10 * s, 100:120] = True
        img[m] = (200, 25, 20)
        squares.append((img, m))
    assert not learn_target_model(squares).round_target
