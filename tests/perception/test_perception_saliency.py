"""Itti-Koch and HC saliency and winner-take-all on synthetic images with a known target."""

import math

import cv2
import numpy as np
import pytest
from perception_synthetic import scene

from perception.attention import map_to_image, winner_take_all
from perception.hc_saliency import colour_saliency, hc_saliency, quantize
from perception.itti_saliency import itti_saliency, levels_for_width, normalize_map


def test_levels_follow_the_image_width():
    lv320, lv640 = levels_for_width(320), levels_for_width(640)
    assert lv320.centres == (1, 2) and lv320.map_level == 2
    assert lv640.centres == (2, 3) and lv640.map_level == 3
    assert itti_saliency(scene(0)[0]).shape == (60, 80)
    assert itti_saliency(scene(0, 640, 480, center=(400, 200), radius=12)[0]).shape == (60, 80)
    with pytest.raises(ValueError, match="too small"):
        levels_for_width(100)


def test_normalisation_promotes_a_single_peak_over_many():
    one = np.zeros((60, 80), np.float32)
    one[30, 40] = 1.0
    many = np.zeros((60, 80), np.float32)
    for y in range(5, 60, 12):
        for x in range(5, 80, 12):
            many[y, x] = 1.0
    many[30, 41] = 1.2
    assert normalize_map(one).max() == pytest.approx(1.0)
    assert normalize_map(many).max() < 0.1
    assert not normalize_map(np.ones((10, 10), np.float32)).any()


@pytest.mark.parametrize("seed", range(6))
def test_itti_attends_to_the_red_disc(seed):
    rng = np.random.default_rng(seed)
    c = (rng.uniform(30, 290), rng.uniform(30, 210))
    r = rng.uniform(4, 10)
    alone, _ = scene(seed, center=c, radius=r, distractors=0)
    f = winner_take_all(itti_saliency(alone), alone.shape[:2], n_foci=1)[0]
    assert math.hypot(f.u - c[0], f.v - c[1]) < 3
    # among grey, blue, green and white discs it is one of the first four foci: bottom-up
    # saliency does not know which object is the target (the target model does)
    busy, _ = scene(seed, center=c, radius=r, distractors=4)
    foci = winner_take_all(itti_saliency(busy), busy.shape[:2], n_foci=4)
    assert min(math.hypot(f.u - c[0], f.v - c[1]) for f in foci) < 3


def test_itti_at_640x480_finds_the_disc():
    img, _ = scene(3, 640, 480, center=(150.0, 400.0), radius=14, distractors=0)
    f = winner_take_all(itti_saliency(img), img.shape[:2], n_foci=1)[0]
    assert math.hypot(f.u - 150, f.v - 400) < 5


def test_itti_rejects_bad_images():
    with pytest.raises(ValueError, match="uint8 RGB"):
        itti_saliency(np.zeros((240, 320), np.uint8))


def test_quantisation_keeps_the_colours_of_95_percent_of_pixels():
    img, _ = scene(1)
    label, mean, freq = quantize(img)
    assert label.shape == img.shape[:2]
    assert 10 <= len(freq) <= 256
    assert freq.sum() == pytest.approx(1.0)
    assert np.all((mean >= 0) & (mean <= 1))
    # the kept colours themselves (before reassignment) cover at least 95 %
    q = (img.astype(np.uint16) * 12) >> 8
    idx = (q[..., 0] * 144 + q[..., 1] * 12 + q[..., 2]).ravel()
    counts = np.sort(np.bincount(idx))[::-1]
    assert counts[: len(freq)].sum() >= 0.95 * idx.size or len(freq) == 256


def test_rarer_colour_is_more_salient():
    rgb = np.array([[0.8, 0.1, 0.1], [0.2, 0.6, 0.2]])
    freq = np.array([0.1, 0.9])
    sal = colour_saliency(rgb, freq)
    lab = cv2.cvtColor(rgb.astype(np.float32)[None], cv2.COLOR_RGB2Lab)[0]
    d = float(np.linalg.norm(lab[0] - lab[1]))
    # two colours: smoothing over the nearest 2 keeps each value: S_i = f_j * d
    np.testing.assert_allclose(sal, [0.9 * d, 0.1 * d], rtol=1e-5)


@pytest.mark.parametrize("seed", range(4))
def test_hc_marks_the_target_above_the_background(seed):
    img, mask = scene(seed, radius=8)
    s = hc_saliency(img)
    assert s.shape == mask.shape and s.dtype == np.float32
    assert s.min() >= 0 and s.max() == pytest.approx(1.0)
    assert np.median(s[mask]) > np.percentile(s[~mask], 99)


def test_hc_of_a_uniform_image_is_zero():
    assert not hc_saliency(np.full((60, 80, 3), 120, np.uint8)).any()


def test_winner_take_all_ranks_and_inhibits_return():
    yy, xx = np.mgrid[0:60, 0:80]
    s = np.zeros((60, 80), np.float32)
    for (x, y), a in zip([(20, 15), (60, 40), (40, 50)], [1.0, 0.8, 0.5], strict=True):
        s += a * np.exp(-((xx - x) ** 2 + (yy - y) ** 2) / 8.0).astype(np.float32)
    foci = winner_take_all(s, (240, 320), n_foci=5, min_relative=0.3)
    assert [f.rank for f in foci] == [0, 1, 2]
    expect = [map_to_image(x, y, (60, 80), (240, 320)) for x, y in [(20, 15), (60, 40), (40, 50)]]
    for f, (u, v) in zip(foci, expect, strict=True):
        assert math.hypot(f.u - u, f.v - v) < 1.0
    assert foci[0].saliency > foci[1].saliency > foci[2].saliency
    assert map_to_image(0, 0, (60, 80), (240, 320)) == (1.5, 1.5)
