"""FOV radii: closed forms against the clipped-wedge geometry across Table 2's ranges."""

import math

import numpy as np
import pytest

from hw import fov_model as fm

# Table 2 of the paper, in metres: a 3.6-12.7 mm, f 6-36 mm, l 90-360 mm
A, F, L = (3.6e-3, 12.7e-3), (6e-3, 36e-3), (0.09, 0.36)


def _samples(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        a, f, l = rng.uniform(*A), rng.uniform(*F), rng.uniform(*L)
        h = fm.half_fov_rad(a, f)
        d = rng.uniform(0.2, 20.0)
        alpha = rng.uniform(0.0, min(math.radians(40), math.pi / 2 - h - 0.05))
        yield a, f, l, d, alpha


def test_isosceles_triangle_by_hand():
    # a = 2f: half angle 45 deg, so the wedge cut at d is a right isosceles triangle with
    # legs d*sqrt(2) and hypotenuse 2d: inradius = (leg + leg - hyp) / 2
    d = 3.0
    r = fm.radii_synchronous_closed(0.012, 0.006, 0.2, d)
    assert r.mono == pytest.approx((2 * d * math.sqrt(2) - 2 * d) / 2, rel=1e-12)
    assert fm.radii_numeric(0.012, 0.006, 0.2, d).mono == pytest.approx(r.mono, rel=1e-9)


def test_synchronous_closed_forms_match_geometry():
    for a, f, l, d, _ in _samples(150, seed=1):
        c = fm.radii_synchronous_closed(a, f, l, d)
        n = fm.radii_numeric(a, f, l, d, 0.0)
        for name in ("mono", "overlap", "merge"):
            assert getattr(n, name) == pytest.approx(getattr(c, name), rel=1e-7, abs=1e-9), (
                name,
                a,
                f,
                l,
                d,
            )


def test_negative_closed_forms_match_geometry():
    hits_zero = 0
    for a, f, l, d, alpha in _samples(300, seed=2):
        c = fm.radii_negative_closed(a, f, l, d, alpha)
        n = fm.radii_numeric(a, f, l, d, alpha)
        hits_zero += c.overlap == 0.0
        for name in ("mono", "overlap", "merge"):
            assert getattr(n, name) == pytest.approx(getattr(c, name), rel=1e-7, abs=1e-9), (
                name,
                a,
                f,
                l,
                d,
                alpha,
            )
    assert 0 < hits_zero < 300  # both regimes (some overlap, none) were exercised


def test_negative_mode_reduces_to_eq7_at_zero_angle():
    for a, f, l, d, _ in _samples(50, seed=3):
        s = fm.radii_synchronous_closed(a, f, l, d)
        g = fm.radii_negative_closed(a, f, l, d, 0.0)
        assert g.mono == pytest.approx(s.mono, rel=1e-12)
        assert g.overlap == pytest.approx(s.overlap, rel=1e-12, abs=1e-15)
        assert g.merge == pytest.approx(s.merge, rel=1e-12)


def test_no_overlap_before_the_apex_or_when_the_wedges_diverge():
    a, f, l = 5.8e-3, 6e-3, 0.24
    apex = l * f / a
    assert fm.radii_synchronous_closed(a, f, l, 0.9 * apex).overlap == 0.0
    assert fm.radii_numeric(a, f, l, 0.9 * apex).overlap == 0.0
    h = fm.half_fov_rad(a, f)
    assert fm.radii_negative_closed(a, f, l, 10.0, h + 0.01).overlap == 0.0
    assert fm.radii_numeric(a, f, l, 10.0, h + 0.01).overlap == 0.0


def test_circles_lie_in_what_the_cameras_see():
    """The overlap disc lies in both wedges; far enough out, the merge disc lies in their
    union (the merge wedge's notch between the cameras is behind it)."""
    a, f, l, d = 5.8e-3, 8e-3, 0.24, 6.0
    for alpha in (0.0, 0.1, 0.25):
        polys = fm.fov_polygons(a, f, l, d, alpha)
        for key, region in (("overlap", "both"), ("merge", "union")):
            r = fm.inscribed_radius(polys[key])
            # the disc touches the cut line and the two edges symmetric about x = 0
            centre = np.array([0.0, d - r])
            t = np.linspace(0, 2 * np.pi, 720, endpoint=False)
            pts = centre + 0.999 * r * np.stack([np.cos(t), np.sin(t)], axis=1)
            if region == "union":
                assert fm.point_in_union(pts, a, f, l, alpha).all()
            else:
                h = fm.half_fov_rad(a, f)
                for x0, ax in ((-l / 2, -alpha), (l / 2, alpha)):
                    for nx, nz, b in fm.camera_wedge(x0, ax, h):
                        assert (pts @ np.array([nx, nz]) <= b).all()


def test_outward_angle_trades_overlap_for_merge():
    a, f, l, d = 5.8e-3, 6e-3, 0.24, 5.0
    angles = np.radians(np.linspace(0, 20, 9))
    r = fm.radii_negative_closed(a, f, l, d, angles)
    assert np.all(np.diff(r.overlap) < 0)
    assert np.all(np.diff(r.merge) > 0)


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="90 deg"):
        fm.radii_negative_closed(5.8e-3, 6e-3, 0.24, 5.0, math.radians(70))
    with pytest.raises(ValueError, match="focal"):
        fm.half_fov_rad(5.8e-3, 0.0)
    with pytest.raises(ValueError, match="distance"):
        fm.radii_numeric(5.8e-3, 6e-3, 0.24, -1.0)
