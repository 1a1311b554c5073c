"""The sensor model: exposure, noise statistics, quantisation, determinism."""

import numpy as np
import pytest

from hw.spec import RigSpec
from synth.sensor import SensorModel, srgb_decode, srgb_encode

SENSOR = RigSpec().sensor


def test_noise_free_is_exposure_then_srgb():
    m = SensorModel(SENSOR, binning=4, seed=0, noise=False)
    rad = np.full((4, 4, 3), 0.5, np.float32)
    img = m.apply(rad, np.random.default_rng(0))
    expect = np.round(srgb_encode(np.round(0.5 * 0.85 * 1023) / 1023) * 255)
    assert np.all(img == expect)


def test_shot_and_read_noise_statistics():
    m = SensorModel(SENSOR, binning=2, seed=0)
    rad = np.full((240, 320, 3), 0.2, np.float32)
    img = m.apply(rad, np.random.default_rng(1))
    lin = srgb_decode(img / 255.0) * m.full_well_e  # electrons, approximately
    e = 0.2 * 0.85 * m.full_well_e
    assert lin.mean() == pytest.approx(e, rel=0.02)
    expected_std = np.sqrt(e + m.read_noise_e**2)
    assert lin.std() == pytest.approx(expected_std, rel=0.15)


def test_same_seed_same_image_other_seed_other_noise():
    rad = np.random.default_rng(5).uniform(0, 1, (240, 320, 3)).astype(np.float32)
    a = SensorModel(SENSOR, 4, seed=3).apply(rad, np.random.default_rng(9))
    b = SensorModel(SENSOR, 4, seed=3).apply(rad, np.random.default_rng(9))
    c = SensorModel(SENSOR, 4, seed=4).apply(rad, np.random.default_rng(10))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_saturation_clips():
    m = SensorModel(SENSOR, 4, seed=0)
    img = m.apply(np.full((8, 8, 3), 5.0, np.float32), np.random.default_rng(0))
    assert np.all(img == 255)


def test_binning_sums_charge_and_reads():
    for b in (1, 2, 4):
        m = SensorModel(SENSOR, binning=b, seed=0)
        assert m.full_well_e == SENSOR.full_well_e * b * b  # b^2 native pixels summed
        assert m.read_noise_e == SENSOR.read_noise_e * b  # b^2 reads in quadrature


def test_2x2_binning_doubles_the_shot_noise_limited_snr():
    """Four times the charge at the same radiance: twice the SNR (full well scaling as b
    instead of b^2 would give only sqrt(2))."""
    rad = np.full((240, 320, 3), 0.2, np.float32)
    snr = []
    for b in (1, 2):
        img = SensorModel(SENSOR, b, seed=0).apply(rad, np.random.default_rng(1))
        lin = srgb_decode(img / 255.0)
        snr.append(lin.mean() / lin.std())
    assert snr[1] / snr[0] == pytest.approx(2.0, rel=0.08)
