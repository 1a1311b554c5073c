"""The hardware rig reads the zoom table `chameleon calibrate` writes: a rig config with
emulated Pelco-D heads (real bytes on a pty), image-sequence cameras and a
`[[cameras.<side>.zoom_table]]` per camera opens, its frames carry the table's K and dist
interpolated at the frame's focal length (checked against the interpolation worked by
hand below), `chameleon hw check` and the mission's rig opener still open it, and a bad
table is refused naming the key and the file."""

import json
import time

import cv2
import numpy as np
import pytest

from cli.main import main
from hw.conformance import CHECK_NAMES
from hw.errors import DeviceFault
from hw.hardware_rig import HardwareRig, RigConfigError, load_rig_config
from hw.interface import JOINTS
from hw.optics import intrinsics_for
from synth.emulators.ptz import SerialPtzEmulator

HEADS = """
[rig]
poll_hz = 20
[buses.ptz]
port = "{ptz}"
[heads.left]
bus = "ptz"
model = "pelco-d"
address = 1
timeout_s = 0.2
retries = 1
[heads.right]
bus = "ptz"
model = "pelco-d"
address = 2
timeout_s = 0.2
retries = 1
[neck]
driver = "fixed"
[lenses.right]
driver = "fixed"
focal_mm = 8.0
[cameras.left]
source = "{frames}"
fps = 20
loop = true
[cameras.right]
source = "{frames}"
fps = 20
loop = true
"""

# two steps per camera, as `chameleon calibrate` writes them (hw.zoom_table's layout)
TABLE = """
[[cameras.{side}.zoom_table]]
focal_mm = 6.0
width = 640
height = 480
fx = 910.0
fy = 912.0
cx = 318.0
cy = 242.0
dist = [-0.10, 0.02, 0.001, -0.002, 0.0]
rms_px = 0.05
views = 12
[[cameras.{side}.zoom_table]]
focal_mm = 12.0
width = 640
height = 480
fx = 1870.0
fy = 1876.0
cx = 324.0
cy = 236.0
dist = [-0.04, 0.08, 0.0, 0.0, 0.01]
"""


def _frames(tmp_path) -> str:
    d = tmp_path / "frames"
    d.mkdir()
    rng = np.random.default_rng(0)
    for i in range(3):
        cv2.imwrite(str(d / f"f{i}.png"), rng.integers(0, 256, (480, 640, 3), dtype=np.uint8))
    return str(d)


@pytest.fixture
def config(tmp_path):
    frames = _frames(tmp_path)
    with SerialPtzEmulator("pelco-d", [1, 2], wire_baud=9600) as ptz:
        f = tmp_path / "rig.toml"
        f.write_text(
            HEADS.format(ptz=ptz.device, frames=frames)
            + TABLE.format(side="left")
            + TABLE.format(side="right")
        )
        yield f


def _by_hand(f_mm: float) -> dict:
    """The table above interpolated linearly in focal_mm between 6 and 12 mm, by hand."""
    w = (f_mm - 6.0) / 6.0
    a = {"fx": 910.0, "fy": 912.0, "cx": 318.0, "cy": 242.0}
    b = {"fx": 1870.0, "fy": 1876.0, "cx": 324.0, "cy": 236.0}
    out = {k: a[k] + w * (b[k] - a[k]) for k in a}
    da, db = [-0.10, 0.02, 0.001, -0.002, 0.0], [-0.04, 0.08, 0.0, 0.0, 0.01]
    out["dist"] = [x + w * (y - x) for x, y in zip(da, db, strict=True)]
    return out


def _open(config) -> HardwareRig:
    """The rig of `config`, once every joint has a reading (the first poll cycle)."""
    rig = HardwareRig(load_rig_config(config))
    deadline = time.monotonic() + 5.0
    while not set(JOINTS) <= set(rig.readings().latest()):
        if time.monotonic() > deadline:
            rig.close()
            raise AssertionError("no joint readings in 5 s")
        time.sleep(0.02)
    return rig


def _frame_after(rig: HardwareRig, camera: str, t_s: float):
    """The camera's first frame exposed from `t_s` on (rig clock)."""
    for _ in range(20):
        f = rig.frame(camera, timeout_s=3.0)
        if f.stamp_s >= t_s:
            return f
    raise AssertionError(f"no {camera} frame exposed after {t_s:.3f} s in 20 frames")


def _check(intr, want: dict, tol_px: float, tol_dist: float) -> None:
    K = np.array([[want["fx"], 0, want["cx"]], [0, want["fy"], want["cy"]], [0, 0, 1]])
    assert np.allclose(intr.K, K, atol=tol_px), (intr.K, K)
    assert np.allclose(intr.dist, want["dist"], atol=tol_dist), (intr.dist, want["dist"])
    assert (intr.width, intr.height) == (640, 480)


def test_frames_carry_the_zoom_table_interpolated_at_their_focal_length(config):
    rig = _open(config)
    try:
        # the fixed right lens at 8 mm: a third of the way from 6 to 12 mm, exactly
        fr = rig.frame("right", timeout_s=3.0)
        assert fr.joints.focal_mm("right") == 8.0
        _check(fr.intrinsics, _by_hand(8.0), 1e-9, 1e-12)  # e.g. fx = 910 + 960/3 = 1230
        assert fr.intrinsics.fx == pytest.approx(1230.0)
        nominal = intrinsics_for(rig.spec, 8.0, "640x480")
        assert abs(nominal.fx - 1230.0) > 10 and not any(nominal.dist)  # not the spec's K

        # the left head's zoom, moved to 9 mm over Pelco-D and read back
        rig.command({"left_focal_mm": 9.0})
        # settled within what is asserted below (the default 0.1 mm lets a zoom still
        # creeping in count as arrived), then a frame exposed after that: the one the
        # camera buffered before may have been exposed mid-zoom (measured: 0.003 mm short)
        assert rig.wait_settled(timeout_s=5.0, tol_mm=0.002)
        fl = _frame_after(rig, "left", rig.now_s())
        f_mm = fl.joints.focal_mm("left")
        # Pelco-D zoom counts are 30 mm / 65535 = 0.0005 mm; measured within 0.0002 mm
        # over 16 moves on a loaded machine, so 0.01 mm leaves a wide margin
        assert f_mm == pytest.approx(9.0, abs=0.01)
        _check(fl.intrinsics, _by_hand(f_mm), 1e-9, 1e-12)  # at the focal length it read
        # and within the quantisation of 9 mm's hand values: 0.01 mm x 160 px/mm = 1.6 px
        _check(fl.intrinsics, _by_hand(9.0), 1.7, 1e-4)
        assert fl.intrinsics.focal_mm == f_mm
    finally:
        rig.close()


@pytest.mark.slow
def test_hw_check_and_the_mission_rig_open_a_calibrated_config(config, capsys):
    assert main(["hw", "check", "--rig-config", str(config), "--json", "--move-deg", "1"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and {"left_camera", "right_camera"} <= {
        d["device"] for d in report["devices"]
    }
    # then the rig conformance checks on its HardwareRig, each with its result: a fixed
    # neck and lens cannot move, and no fault can be injected into real devices
    by = {c["check"]: c for c in report["rig_checks"]}
    assert list(by) == list(CHECK_NAMES)
    assert {k for k, c in by.items() if c["status"] != "pass"} == {"health_reports_fault"}
    assert "neck_pan_rad: cannot move" in by["speed_caps"]["message"]
    # in text, one line per check
    assert main(["hw", "check", "--rig-config", str(config), "--move-deg", "1"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("rig check ")]
    assert [ln.split()[2:4] for ln in lines] == [
        [n, "skip" if n == "health_reports_fault" else "pass"] for n in CHECK_NAMES
    ]
    assert main(["hw", "check", "--rig-config", str(config), "--devices-only", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["rig_checks"] == [] and report["rig_checks_skipped"] == "--devices-only"

    import argparse

    from cli.mission_rig import open_rig

    rig, _ = open_rig(argparse.Namespace(rig_config=str(config), truth=None))
    try:
        f = rig.frame("right", timeout_s=3.0)
        assert f.intrinsics.fx == pytest.approx(1230.0)  # the table's, through the mission rig
    finally:
        rig.safe_stop()
        rig.close()


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda t: t.replace("fx = 1870.0\n", ""), r"\[cameras.left.zoom_table\]\[1\]: missing fx"),
        (lambda t: t.replace("cx = 318.0", "cx = 700.0"), r"zoom_table\]\[0\].cx: must be a pixel"),
        (lambda t: t.replace("views = 12", "view = 12"), r"unknown key\(s\) \['view'\]"),
        (
            lambda t: t.replace(
                "width = 640\nheight = 480\nfx = 1870", "width = 800\nheight = 600\nfx = 1870"
            ),
            "mix image sizes",
        ),  # fmt: skip
    ],
)
def test_a_bad_table_is_refused_naming_the_key_and_file(tmp_path, edit, match):
    f = tmp_path / "rig.toml"
    f.write_text(HEADS.format(ptz="/dev/null", frames=tmp_path) + edit(TABLE.format(side="left")))
    with pytest.raises(RigConfigError, match=match) as e:
        load_rig_config(f)
    assert str(f) in str(e.value) and "chameleon calibrate --camera left" in str(e.value)


def test_a_table_for_another_image_size_is_refused(tmp_path, config):
    text = config.read_text()
    sized = text.replace('loop = true\n[cameras.right]', 'loop = true\nwidth = 320\n'
                         'height = 240\n[cameras.right]')  # fmt: skip
    config.write_text(sized)
    with pytest.raises(RigConfigError, match=r"\[cameras.left.zoom_table\] holds for 640x480"):
        load_rig_config(config)
    # a camera whose frames are not the table's size: named, not given the wrong K
    small = tmp_path / "small"
    small.mkdir()
    cv2.imwrite(str(small / "f0.png"), np.zeros((240, 320, 3), np.uint8))
    config.write_text(text.replace(f'source = "{tmp_path / "frames"}"', f'source = "{small}"', 1))
    rig = _open(config)
    try:
        with pytest.raises(DeviceFault, match="left_camera.*gives 320x240 frames"):
            rig.frame("left", timeout_s=3.0)
    finally:
        rig.close()


def test_no_table_keeps_the_nominal_intrinsics(tmp_path, config):
    config.write_text(config.read_text().split("\n[[cameras.left.zoom_table]]")[0])
    cfg = load_rig_config(config)
    assert cfg.zoom_tables == {}
    rig = _open(config)
    try:
        f = rig.frame("right", timeout_s=3.0)
        want = intrinsics_for(rig.spec, 8.0, "640x480")
        assert np.array_equal(f.intrinsics.K, want.K) and f.intrinsics.dist == want.dist
    finally:
        rig.close()
