"""Search-model counts and slots: the paper's example and the coverage they imply."""

import itertools
import math

import numpy as np
import pytest

from control import search_model as sm
from hw.optics import intrinsics_for
from hw.spec import RigSpec

R = math.radians


def test_papers_example_counts_and_slots():
    c = sm.counts(R(160), R(36), R(48), R(36), R(8))
    assert (c.positions_negative, c.positions_synchronous, c.rows) == (2, 4, 1)
    assert c.images("negative") == 4 and c.images("synchronous") == 8
    np.testing.assert_allclose(np.degrees(sm.slot_centres(R(160), R(48), R(8), 2)), [56, 16])
    np.testing.assert_allclose(
        np.degrees(sm.slot_centres(R(160), R(48), R(8), 4)), [56, 16, -24, -64]
    )
    slots = sm.camera_slots(R(160), R(48), R(8), "negative")
    np.testing.assert_allclose(np.degrees(slots["left"]), [-56, -16])
    np.testing.assert_allclose(np.degrees(slots["right"]), [56, 16])


def _covers(centres, fov, roi, delta):
    iv = sorted((c - fov / 2, c + fov / 2) for c in centres)
    gaps_ok = all(hi0 - lo1 >= delta - 1e-9 for (_, hi0), (lo1, _) in itertools.pairwise(iv))
    return gaps_ok and iv[0][0] <= -roi / 2 + 1e-9 and iv[-1][1] >= roi / 2 - 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_counts_are_the_fewest_that_cover(seed):
    rng = np.random.default_rng(seed)
    for _ in range(100):
        fov = R(rng.uniform(5, 60))
        delta = rng.uniform(0, 0.5) * fov
        roi = R(rng.uniform(1, 360))
        r_ng = sm.positions_negative(roi, fov, delta)
        c = sm.slot_centres(roi, fov, delta, r_ng)
        assert _covers(np.concatenate([c, -c]), fov, roi, delta)
        if r_ng > 1:  # one position fewer does not cover
            assert 2 * (r_ng - 1) * fov - (2 * (r_ng - 1) - 1) * delta < roi - 1e-9
        r_co = sm.positions_synchronous(roi, fov, delta)
        assert _covers(sm.slot_centres(roi, fov, delta, r_co), fov, roi, delta)
        if r_co > 1:
            assert (r_co - 1) * fov - (r_co - 2) * delta < roi - 1e-9
        assert r_co <= 2 * r_ng <= r_co + 1  # negative correlation halves the positions


def test_exact_multiples_do_not_gain_a_position_from_rounding():
    # (88 - 8) / (2 * (48 - 8)) is exactly 1 in degrees; in radians it must stay 1
    assert sm.positions_negative(R(88), R(48), R(8)) == 1
    assert sm.positions_synchronous(R(128), R(48), R(8)) == 3


def test_fov_defaults_from_the_camera_model():
    spec = RigSpec()
    intr = intrinsics_for(spec, 6.0, "320x240")
    assert sm.camera_fov_rad(spec, 6.0, "320x240") == (intr.fov_h_rad, intr.fov_v_rad)


def test_bad_input_is_named():
    with pytest.raises(sm.SearchModelError, match="overlap"):
        sm.positions_negative(R(160), R(48), R(48))
    with pytest.raises(sm.SearchModelError, match="ROI"):
        sm.positions_synchronous(0.0, R(48), R(8))
    with pytest.raises(sm.SearchModelError, match="mode"):
        sm.camera_slots(R(160), R(48), R(8), "sideways")
