"""Resolution: the synchronous closed form against triangulation, and the numeric model
against OpenCV's triangulation, across Table 2's ranges."""

import math

import cv2
import numpy as np
import pytest

from hw import resolution_model as rm

F, L, PIX = (6e-3, 36e-3), (0.09, 0.36), (2e-6, 10e-6)


def _samples(n, seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(*F, n)
    l = rng.uniform(*L, n)
    pix = rng.uniform(*PIX, n)
    z = rng.uniform(0.5, 15.0, n)
    x = rng.uniform(-0.3, 0.3, n) * z
    return x, z, f, l, pix


def test_projection_and_triangulation_round_trip():
    x, z, f, l, _ = _samples(200, seed=4)
    for alpha in (0.0, 0.2, -0.1):
        ul, ur = rm.project_pair(x, z, f, l, alpha)
        xb, zb = rm.triangulate_pair(ul, ur, f, l, alpha)
        np.testing.assert_allclose(xb, x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(zb, z, rtol=1e-9)


def test_synchronous_closed_form_matches_triangulation():
    x, z, f, l, pix = _samples(300, seed=5)
    closed = rm.resolution_synchronous_closed(x, z, f, l, pix)
    num = rm.resolution_numeric(x, z, f, l, pix, 0.0)
    np.testing.assert_allclose(num.dX, closed.dX, rtol=1e-6)
    np.testing.assert_allclose(num.dZ, closed.dZ, rtol=1e-6)


def _cv_triangulate(ul, ur, f, l, alpha):
    """OpenCV's DLT triangulation of the same two cameras (x right, y down, z forward)."""
    pts = []
    for x0, psi, u in ((-l / 2, -alpha, ul), (l / 2, alpha, ur)):
        R = cv2.Rodrigues(np.array([0.0, -psi, 0.0]))[0]  # world -> camera: turn by -psi
        C = np.array([x0, 0.0, 0.0])
        P = np.hstack([R, (-R @ C)[:, None]]) * 1.0
        K = np.diag([f, f, 1.0])
        pts.append((K @ P, np.array([[u], [0.0]])))
    X = cv2.triangulatePoints(pts[0][0], pts[1][0], pts[0][1], pts[1][1])
    X = X[:3, 0] / X[3, 0]
    return X[0], X[2]


def test_numeric_model_agrees_with_opencv_triangulation():
    x, z, f, l, pix = _samples(40, seed=6)
    for alpha in (0.0, math.radians(15)):
        ul, ur = rm.project_pair(x, z, f, l, alpha)
        for k in range(len(x)):
            for du in ((pix[k], 0.0), (0.0, -pix[k]), (pix[k], pix[k])):
                ours = rm.triangulate_pair(ul[k] + du[0], ur[k] + du[1], f[k], l[k], alpha)
                cv = _cv_triangulate(ul[k] + du[0], ur[k] + du[1], f[k], l[k], alpha)
                assert ours[0] == pytest.approx(cv[0], rel=1e-6, abs=1e-9)
                assert ours[1] == pytest.approx(cv[1], rel=1e-6)


def test_negative_mode_at_zero_angle_is_synchronous():
    x, z, f, l, pix = _samples(50, seed=7)
    a = rm.resolution_numeric(x, z, f, l, pix, 0.0)
    b = rm.resolution_synchronous_closed(x, z, f, l, pix)
    np.testing.assert_allclose(a.dZ, b.dZ, rtol=1e-6)


def test_papers_conclusions_hold():
    """Finer with larger f, smaller pixel and smaller z; in the negative-correlation mode
    dZ improves (shrinks) with |x|."""
    base = dict(x=0.3, z=4.0, f=12e-3, l=0.24, pixel=6.4e-6)
    for alpha in (0.0, math.radians(20)):
        r0 = rm.resolution_numeric(**base, outward_rad=alpha)
        for key, value in (("f", 24e-3), ("pixel", 3.2e-6), ("z", 2.0)):
            r1 = rm.resolution_numeric(**{**base, key: value}, outward_rad=alpha)
            assert r1.dX < r0.dX and r1.dZ < r0.dZ, key
    xs = np.linspace(0.0, 1.2, 7)
    dz = rm.resolution_numeric(xs, 4.0, 12e-3, 0.24, 6.4e-6, math.radians(20)).dZ
    assert np.all(np.diff(dz) < 0)
    dz_neg = rm.resolution_numeric(-xs, 4.0, 12e-3, 0.24, 6.4e-6, math.radians(20)).dZ
    np.testing.assert_allclose(dz_neg, dz, rtol=1e-9)


def test_visibility():
    assert rm.visible_in_both(0.0, 5.0, 4e-3, 6e-3, 0.24)
    assert not rm.visible_in_both(10.0, 5.0, 4e-3, 6e-3, 0.24)
