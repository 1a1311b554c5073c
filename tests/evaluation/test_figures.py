"""evaluation.figures against independent derivations (scipy rotations, hand-computed
values, numpy percentiles of a brute sort)."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from evaluation.figures import (
    STATS_KEYS,
    bearing_error,
    centring_px,
    gaze_error_deg,
    position_error_m,
    range_error_pct,
    stats,
)
from hw.transforms import wrap_angle_rad


def test_bearing_error_is_the_great_circle_angle_with_signed_components():
    rng = np.random.default_rng(3)
    for _ in range(200):
        az, el = rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2)
        daz, dl = rng.normal(0, 0.05), rng.normal(0, 0.05)
        e = bearing_error(az + daz, el + dl, az, el)

        # independent: the robot-frame direction of a bearing is +x pitched by -el (up +)
        # then yawed by -az (right +), intrinsic Z-Y by scipy's rotations
        def ray(a, b):
            return Rotation.from_euler("ZY", [-a, -b]).apply([1.0, 0.0, 0.0])

        want = math.degrees(math.acos(np.clip(ray(az + daz, el + dl) @ ray(az, el), -1, 1)))
        assert e.angle_deg == pytest.approx(want, abs=1e-6)
        assert e.azimuth_deg == pytest.approx(math.degrees(daz), abs=1e-9)
        assert e.elevation_deg == pytest.approx(math.degrees(dl), abs=1e-9)


def test_bearing_error_by_hand():
    # one degree of elevation alone is one degree; one degree of azimuth at 60 deg
    # elevation is about half a degree of arc (cos 60), not one
    assert bearing_error(0.0, math.radians(1), 0.0, 0.0).angle_deg == pytest.approx(1.0)
    e = bearing_error(math.radians(1), math.radians(60), 0.0, math.radians(60))
    assert e.azimuth_deg == pytest.approx(1.0)
    assert e.angle_deg == pytest.approx(0.5, rel=1e-3)
    # the azimuth component wraps: 179 deg against -179 deg is -2 deg, not 358
    w = bearing_error(math.radians(179), 0.0, math.radians(-179), 0.0)
    assert w.azimuth_deg == pytest.approx(-2.0)
    assert w.angle_deg == pytest.approx(2.0)


def test_wrap_angle():
    assert wrap_angle_rad(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle_rad(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle_rad(-0.25) == pytest.approx(-0.25)


def test_gaze_position_range_centring_by_hand():
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()  # optical axis +x
    T[:3, 3] = [1.0, 2.0, 0.5]
    assert gaze_error_deg(T, [11.0, 2.0, 0.5]) == pytest.approx(0.0, abs=1e-9)
    assert gaze_error_deg(T, [11.0, 12.0, 0.5]) == pytest.approx(45.0)
    assert position_error_m([1, 2, 3], [4, 6, 3]) == pytest.approx(5.0)
    assert range_error_pct(10.5, 10.0) == pytest.approx(5.0)
    assert range_error_pct(9.5, 10.0) == pytest.approx(5.0)
    assert centring_px((319.5, 239.5), 640, 480) == 0.0
    assert centring_px((322.5, 243.5), 640, 480) == pytest.approx(5.0)


def test_stats_record():
    v = [3.0, -4.0, 1.0, 2.0, -2.0]
    s = stats(v)
    assert tuple(s) == STATS_KEYS
    assert s["n"] == 5
    assert s["rms"] == pytest.approx(math.sqrt((9 + 16 + 1 + 4 + 4) / 5))
    assert s["mean"] == pytest.approx(0.0)
    assert s["median"] == pytest.approx(1.0)  # signed: sorted -4 -2 1 2 3
    assert s["max"] == pytest.approx(4.0)  # of the magnitudes
    # p95 of the magnitudes 1 2 2 3 4, linear interpolation: 3 + 0.8 * (4 - 3)
    assert s["p95"] == pytest.approx(3.8)
    empty = stats([])
    assert empty["n"] == 0 and all(empty[k] is None for k in STATS_KEYS[1:])
