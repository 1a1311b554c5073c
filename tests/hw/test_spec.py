"""The rig spec: the paper's preset, TOML overrides and errors that name key and file."""

import math

import pytest

from hw.optics import intrinsics_for
from hw.spec import RigSpec, SpecError


def test_preset_is_the_papers_hardware():
    s = RigSpec()
    assert (s.lens.focal_min_mm, s.lens.focal_max_mm, s.lens.min_focus_m) == (6.0, 36.0, 1.3)
    assert s.sensor.pixel_um == 3.2
    assert (s.sensor.native_width, s.sensor.native_height) == (1280, 1024)
    assert s.sensor.mode("640x480").binning == 2
    assert s.sensor.mode("320x240").binning == 4
    # 37.7 deg horizontal at 6 mm over the binned central 1280 columns
    fov = math.degrees(intrinsics_for(s, 6.0, "320x240").fov_h_rad)
    assert fov == pytest.approx(37.69, abs=0.01)


def test_toml_overrides_values(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text(
        "[lens]\nfocal_max_mm = 30.0\n[geometry]\nbaseline_m = 0.3\n"
        "[limits.pan_deg]\nmin = -45\nmax = 45\n[actuators.pan]\nmax_speed_deg_s = 50\n"
        "max_accel_deg_s2 = 100\n"
    )
    s = RigSpec.load(f)
    assert s.lens.focal_max_mm == 30.0
    assert s.geometry.baseline_m == 0.3
    assert (s.limits["pan_deg"].min, s.limits["pan_deg"].max) == (-45.0, 45.0)
    assert s.actuators["pan"].max_speed_deg_s == 50.0
    assert s.lens.focal_min_mm == 6.0  # untouched values keep the preset


@pytest.mark.parametrize(
    "text, words",
    [
        ("[lens]\nfocal_maxx_mm = 30\n", ["lens.focal_maxx_mm", "unknown"]),
        ("[lens]\nfocal_max_mm = 'long'\n", ["lens.focal_max_mm", "number"]),
        ("[lens]\nfocal_max_mm = 3.0\n", ["focal_max_mm", "focal_min_mm"]),
        ("[geometry]\nbaseline_m = -0.1\n", ["geometry.baseline_m", "> 0"]),
        ("[sensor]\nnative_width = 1280.5\n", ["sensor.native_width", "integer"]),
        ("[limits.tilt_deg]\nmin = 10\nmax = -10\n", ["limits.tilt_deg", "below"]),
        ("[geometry]\nneck_xyz_m = [0, 1]\n", ["geometry.neck_xyz_m", "3"]),
        (
            "[sensor.modes.2560x2048]\nwidth = 2560\nheight = 2048\nbinning = 1\nfps = 5.0\n",
            ["2560x2048", "native"],
        ),
        ("lens = 3\n", ["lens", "table"]),
        ("[lens\n", ["TOML"]),
    ],
)
def test_bad_spec_files_name_key_and_file(tmp_path, text, words):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(SpecError) as e:
        RigSpec.load(f)
    msg = str(e.value)
    assert str(f) in msg
    for w in words:
        assert w in msg, msg


def test_missing_file():
    with pytest.raises(SpecError, match="does not exist"):
        RigSpec.load("/nonexistent/rig.toml")


def test_new_mode_from_toml(tmp_path):
    f = tmp_path / "rig.toml"
    f.write_text("[sensor.modes.160x120]\nwidth = 160\nheight = 120\nbinning = 8\nfps = 60.0\n")
    s = RigSpec.load(f)
    intr = intrinsics_for(s, 12.0, "160x120")
    assert intr.pixel_m == pytest.approx(25.6e-6)


def test_unknown_resolution_lists_modes():
    with pytest.raises(SpecError, match="320x240, 640x480, 1280x1024"):
        intrinsics_for(RigSpec(), 6.0, "800x600")
