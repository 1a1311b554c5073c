"""Intrinsics follow from sensor and focal length, in OpenCV's pixel convention."""

import math

import numpy as np
import pytest

from hw.optics import intrinsics_for
from hw.spec import RigSpec, SpecError

SPEC = RigSpec()


@pytest.mark.parametrize("res", ["320x240", "640x480", "1280x1024"])
@pytest.mark.parametrize("f", [6.0, 12.5, 36.0])
def test_fov_equals_sensor_over_focal(res, f):
    intr = intrinsics_for(SPEC, f, res)
    mode = SPEC.sensor.mode(res)
    w_m = mode.width * mode.binning * SPEC.sensor.pixel_um * 1e-6
    h_m = mode.height * mode.binning * SPEC.sensor.pixel_um * 1e-6
    assert intr.fov_h_rad == pytest.approx(2 * math.atan(w_m / (2 * f * 1e-3)), rel=1e-12)
    assert intr.fov_v_rad == pytest.approx(2 * math.atan(h_m / (2 * f * 1e-3)), rel=1e-12)
    # the image edges (pixel borders at -0.5 and W-0.5) lie at +/- half the FOV
    edge = intr.rays(np.array([[-0.5, intr.cy], [intr.width - 0.5, intr.cy]]))
    ang = math.acos(float(edge[0] @ edge[1]))
    assert ang == pytest.approx(intr.fov_h_rad, rel=1e-9)


def test_principal_point_is_array_centre_in_opencv_convention():
    intr = intrinsics_for(SPEC, 6.0, "640x480")
    assert (intr.cx, intr.cy) == (319.5, 239.5)
    assert intr.fx == intr.fy == pytest.approx(6e-3 / 6.4e-6)


def test_project_and_rays_invert():
    intr = intrinsics_for(SPEC, 20.0, "640x480")
    rng = np.random.default_rng(1)
    uv = rng.uniform([0, 0], [640, 480], size=(100, 2))
    p = intr.rays(uv) * rng.uniform(1, 50, size=(100, 1))
    np.testing.assert_allclose(intr.project(p), uv, atol=1e-9)


def test_behind_camera_is_nan():
    intr = intrinsics_for(SPEC, 6.0, "320x240")
    assert np.isnan(intr.project(np.array([[0.0, 0.0, -1.0]]))).all()


def test_focal_outside_lens_range():
    with pytest.raises(SpecError, match="6.0..36.0"):
        intrinsics_for(SPEC, 50.0, "320x240")
