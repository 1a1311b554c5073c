"""The colour particle filter on a synthetic moving disc."""

import math

import numpy as np
import pytest
from perception_synthetic import RED_RGB, add_disc, textured_ground

from perception.tracker import ColourParticleFilter, TrackerConfig, systematic_resample


def frame(k: int, cx: float, cy: float, r: float = 9.0, occluder=None, gain: float = 1.0):
    img = add_disc(textured_ground(k), cx, cy, r, RED_RGB)
    if occluder is not None:
        img = add_disc(img, *occluder, (90, 88, 85))
    return np.clip(np.rint(img * gain), 0, 255).astype(np.uint8)


def path(k: int) -> tuple[float, float]:
    return 160 + 60 * math.sin(k / 25), 120 + 30 * math.sin(k / 17)


def run(n: int, seed: int = 1, config=None, hide=None, gains=None):
    cx, cy = path(0)
    pf = ColourParticleFilter(frame(0, cx, cy), (cx, cy), (10.0, 10.0), seed=seed, config=config)
    out = []
    for k in range(1, n):
        cx, cy = path(k)
        if hide is not None and hide[0] <= k < hide[1]:
            img = np.clip(np.rint(textured_ground(k)), 0, 255).astype(np.uint8)
        else:
            img = frame(k, cx, cy, gain=1.0 if gains is None else gains(k))
        out.append((pf.step(img), (cx, cy)))
    return pf, out


def test_systematic_resampling_counts():
    rng = np.random.default_rng(3)
    w = rng.random(50)
    w /= w.sum()
    idx = systematic_resample(w, np.random.default_rng(0))
    counts = np.bincount(idx, minlength=50)
    assert counts.sum() == 50
    assert np.all(counts >= np.floor(50 * w)) and np.all(counts <= np.ceil(50 * w))
    np.testing.assert_array_equal(idx, systematic_resample(w, np.random.default_rng(0)))


def test_tracks_a_moving_disc_through_a_lighting_change():
    _, out = run(120, gains=lambda k: 1.0 - 0.4 * min(1.0, max(0.0, (k - 40) / 40)))
    errs = [math.hypot(s.center_px[0] - c[0], s.center_px[1] - c[1]) for s, c in out]
    assert np.mean(errs) < 1.5 and max(errs) < 5
    assert not any(s.lost for s, _ in out)
    assert any(s.model_updated for s, _ in out) and any(s.resampled for s, _ in out)
    # the filter resamples exactly when the effective sample size drops below half of N
    n = TrackerConfig().n_particles
    assert all(s.resampled == (s.ess < 0.5 * n) for s, _ in out)
    assert any(not s.resampled for s, _ in out)


@pytest.mark.slow
def test_same_seed_same_track_other_seed_other_track():
    _, a = run(30, seed=4)
    _, b = run(30, seed=4)
    _, c = run(30, seed=5)
    assert [s.center_px for s, _ in a] == [s.center_px for s, _ in b]
    assert [s.center_px for s, _ in a] != [s.center_px for s, _ in c]


def test_reports_lost_and_freezes_the_model_while_the_target_is_gone():
    cfg = TrackerConfig()
    pf, out = run(60, hide=(30, 60), config=cfg)
    states = [s for s, _ in out]
    assert not any(s.lost for s in states[:28])
    assert all(s.lost for s in states[29 + cfg.lost_frames :])
    assert not any(s.model_updated for s in states[30:])


@pytest.mark.slow
def test_gated_update_resists_drift_ungated_update_drifts():
    # a grey rock covers most of the disc for 40 frames; the gated model keeps the target's
    # colours, an update that accepts any match learns the rock
    def occluded_run(rho_min: float):
        cfg = TrackerConfig(update_period=1, update_alpha=0.3, update_rho_min=rho_min)
        cx, cy = 160.0, 120.0
        pf = ColourParticleFilter(frame(0, cx, cy), (cx, cy), (10.0, 10.0), seed=2, config=cfg)
        ref0 = pf.reference.copy()
        for k in range(1, 41):
            pf.step(frame(k, cx, cy, occluder=(cx + 2, cy, 9.5)))
        return float(np.sqrt(pf.reference * ref0).sum())

    assert occluded_run(0.8) > 0.99
    assert occluded_run(0.0) < 0.8


def test_bad_arguments():
    img = frame(0, 100, 100)
    with pytest.raises(ValueError, match="half_size_px"):
        ColourParticleFilter(img, (100, 100), (0.5, 3))
    with pytest.raises(ValueError, match="n_particles"):
        ColourParticleFilter(img, (100, 100), (5, 5), config=TrackerConfig(n_particles=1))
