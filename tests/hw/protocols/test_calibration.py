"""Head calibration: both directions of every conversion, and bad tables refused with
the key."""

import math

import pytest

from hw.protocols.calibration import CalibrationError, HeadCalibration, load_head_calibration


def test_pelco_tilt_counts_upward_as_36000_minus_x():
    cal = HeadCalibration.from_table({"model": "pelco-d"})
    # docs/hardware.md: many units treat positive tilt as down and write upward x as 36000 - x
    assert cal.tilt.to_counts(math.radians(30.0)) == 36000 - 3000
    assert cal.tilt.to_counts(math.radians(-10.0)) == 1000
    assert math.degrees(cal.tilt.from_counts(33000)) == pytest.approx(30.0)
    assert cal.pan.to_counts(math.radians(-0.5)) == 35950
    assert math.degrees(cal.pan.from_counts(35950)) == pytest.approx(-0.5)
    for deg in (-170.0, -12.34, 0.0, 45.67, 170.0):
        assert math.degrees(cal.pan.from_counts(cal.pan.to_counts(math.radians(deg)))) == (
            pytest.approx(deg, abs=0.005)  # half a count of 0.01 deg
        )
    with pytest.raises(ValueError, match="outside"):
        cal.tilt.to_counts(math.radians(61.0))


def test_visca_signed_counts_offsets_and_speeds():
    cal = HeadCalibration.from_table(
        {"model": "visca", "pan": {"offset_deg": 2.0, "sign": -1}, "address": 2}
    )
    # (10 - 2) * -1 * 14.4 = -115.2 -> -115
    assert cal.pan.to_counts(math.radians(10.0)) == -115
    assert math.degrees(cal.pan.from_counts(-115)) == pytest.approx(-115 / -14.4 + 2.0)
    assert cal.pan.speed_code(math.radians(100.0)) == 0x18
    assert cal.pan.speed_code(math.radians(1e-3)) == 1  # never 0 for a move
    assert math.degrees(cal.pan.speed_rad_s(0x0C)) == pytest.approx(50.0)


def test_zoom_table_both_directions():
    cal = HeadCalibration.from_table(
        {"model": "visca", "zoom": {"counts": [0, 8000, 16384], "focal_mm": [6.0, 12.0, 36.0]}}
    )
    z = cal.zoom
    assert z.focal_from_counts(4000) == pytest.approx(9.0)
    assert z.focal_from_counts(12192) == pytest.approx(24.0)
    assert z.counts_from_focal(24.0) == 12192
    assert z.counts_from_focal(6.0) == 0
    with pytest.raises(ValueError, match="focal length"):
        z.counts_from_focal(40.0)


@pytest.mark.parametrize(
    "table, match",
    [
        ({"model": "nope"}, "model 'nope' is unknown"),
        ({}, "give `protocol`"),
        ({"model": "pelco-d", "adress": 1}, "unknown key"),
        ({"model": "pelco-d", "address": 0}, "address 0 is out of range"),
        ({"model": "pelco-p", "address": 40}, "address 40"),
        ({"model": "visca", "pan": {"sign": 2}}, "pan.sign must be 1 or -1"),
        ({"model": "visca", "tilt": {"min_deg": 10, "max_deg": 0}}, "tilt: min_deg"),
        ({"model": "visca", "zoom": {"counts": [0, 5], "focal_mm": [6.0]}}, "same length"),
        ({"model": "visca", "zoom": {"counts": [5, 0], "focal_mm": [6, 9]}}, "increase"),
        ({"model": "visca", "baud": 1234}, "baud 1234"),
        ({"model": "visca", "baud": "fast"}, "baud must be a finite integer"),
    ],
)
def test_bad_tables_name_the_key(table, match):
    with pytest.raises(CalibrationError, match=match):
        HeadCalibration.from_table(table, where="rig.toml: heads.left")


def test_load_from_toml(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text('[heads.left]\nmodel = "pelco-d"\naddress = 3\n[heads.left.pan]\nsign = -1\n')
    cal = load_head_calibration(f, "heads.left")
    assert (cal.protocol, cal.address, cal.pan.sign, cal.tilt.sign) == ("pelco-d", 3, -1, -1)
    with pytest.raises(CalibrationError, match=r"no table \[heads.right\]"):
        load_head_calibration(f, "heads.right")
    with pytest.raises(CalibrationError, match="rig.toml: heads.left.baud"):
        f.write_text('[heads.left]\nmodel = "pelco-d"\nbaud = 1\n')
        load_head_calibration(f, "heads.left")
