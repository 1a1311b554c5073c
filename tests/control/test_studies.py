"""Orthogonal-experiment machinery and the paper's qualitative findings."""

import itertools
import math

import numpy as np
import pytest

from control import studies as st
from hw.spec import RigSpec


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6, 7])
def test_orthogonal_arrays_are_balanced_pairwise(k):
    oa = st.orthogonal_array(k)
    assert oa.shape == ((9 if k <= 4 else 27), k)
    per_pair = len(oa) // 9
    for i, j in itertools.combinations(range(k), 2):
        counts = np.zeros((3, 3), dtype=int)
        for a, b in oa[:, [i, j]]:
            counts[a, b] += 1
        assert (counts == per_pair).all()


def test_main_effects_of_an_additive_response_are_exact():
    f = tuple(st.Factor(n, (0.0, 1.0, 2.0), "-", 1.0) for n in "pqrs")
    me = st.main_effects("y", f, lambda p, q, r, s: 3 * p - q + 0 * r + 0 * s)
    np.testing.assert_allclose(me.effect, [6, -2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(me.share_ss, [0.9, 0.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(me.share_range, [0.75, 0.25, 0, 0], atol=1e-12)
    full = st.main_effects("y", f, lambda p, q, r, s: 3 * p - q + 0 * r + 0 * s, "full")
    np.testing.assert_allclose(full.share_ss, me.share_ss, atol=1e-12)


def test_fov_study_outward_angle_dominates():
    for design in ("full", "orthogonal"):
        s = st.fov_study(5.0, design, signed_overlap=True)
        assert s["overlap"].dominant() == "outward" and s["overlap"].effect[-1] < 0
        assert s["merge"].dominant() == "outward" and s["merge"].effect[-1] > 0
    full = st.fov_study(5.0, "full")
    assert 0.55 < full["overlap"].share_ss[-1] < 0.75  # paper: about 68 %
    assert 0.55 < full["merge"].share_ss[-1] < 0.80  # paper: about 73 %
    # the physical (clamped) overlap still shrinks with the outward angle
    assert st.fov_study(5.0, "full", signed_overlap=False)["overlap"].effect[-1] < 0


def test_resolution_study_signs_and_absent_factors():
    res = st.resolution_study("full")
    syn = res["synchronous"]
    names = [f.name for f in syn["dX"].factors]
    for resp, absent in (("dX", ("a", "l", "x")), ("dZ", ("a", "x"))):
        for n in absent:  # these factors do not enter the closed form at all
            assert syn[resp].share_ss[names.index(n)] == pytest.approx(0, abs=1e-12)
    neg = res["negative"]
    nn = [f.name for f in neg["dX"].factors]
    for resp in ("dX", "dZ"):
        e = dict(zip(nn, neg[resp].effect, strict=True))
        assert e["f"] < 0 and e["pixel"] > 0 and e["z"] > 0
        assert neg[resp].share_ss[nn.index("a")] == pytest.approx(0, abs=1e-12)
    assert dict(zip(nn, neg["dZ"].effect, strict=True))["x"] < 0  # dZ improves with |x|


def test_response_surface_holds_others_mid_range():
    X, Y, Z = st.response_surface(
        lambda p, q: p + 10 * q,
        (st.Factor("p", (0.0, 1.0, 2.0), "-", 1.0), st.Factor("q", (5.0, 6.0, 7.0), "-", 1.0)),
        "p",
        "q",
        n=5,
    )
    np.testing.assert_allclose(Z, X + 10 * Y)


def test_search_sweep_halves_rotations_and_images():
    rows = st.search_sweep(RigSpec(), [80, 160, 320], [6.0, 12.0])
    assert len(rows) == 6
    for row in rows:
        neg, syn = row["negative"], row["synchronous"]
        assert neg["rows"] == syn["rows"]
        assert 2 * neg["positions"] - 1 <= syn["positions"] <= 2 * neg["positions"]
        assert neg["images"] <= syn["images"]
        assert neg["scan_time_s"] < syn["scan_time_s"]
        assert row["overlap_deg"] == pytest.approx(min(row["fov_deg"]) / 6)
    assert math.isclose(rows[0]["fov_deg"][0], math.degrees(2 * math.atan(2.048 / 6)))
