"""`chameleon render` end to end: files, capture.json contract, errors that write nothing."""

import json
import math

import cv2
import numpy as np
import pytest

from cli.main import join_negative_values, main
from hw.kinematics import pixel_to_bearing
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from hw.transforms import invert_T

ARGS = [
    "--scene",
    "sand",
    "--resolution",
    "320x240",
    "--focal-mm",
    "6",
    "--neck-deg",
    "0",
    "--tilt-deg",
    "-10,-10",
    "--target-xyz",
    "4,0.5,0.3",
    "--seed",
    "0",
]


def test_join_negative_values():
    assert join_negative_values(["--pan-deg", "-20,20", "--x", "3"]) == [
        "--pan-deg=-20,20",
        "--x",
        "3",
    ]
    assert join_negative_values(["--pan-deg=-20,20"]) == ["--pan-deg=-20,20"]
    assert join_negative_values(["--a", "-.5"]) == ["--a=-.5"]
    assert join_negative_values(["--a", "-h"]) == ["--a", "-h"]


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    out = tmp_path_factory.mktemp("cap")
    assert main(["render", *ARGS, "--pan-deg", "-20,-5", "--out", str(out)]) == 0
    return out, json.loads((out / "capture.json").read_text())


def test_negative_values_parse_both_ways(capture, tmp_path):
    out, doc = capture
    assert main(["render", *ARGS, "--pan-deg=-20,-5", "--out", str(tmp_path)]) == 0
    other = json.loads((tmp_path / "capture.json").read_text())
    assert doc["joints"] == other["joints"]
    assert doc["joints"]["pan_deg"] == {"left": -20.0, "right": -5.0}
    for side in ("left", "right"):
        assert (out / f"{side}.png").read_bytes() == (tmp_path / f"{side}.png").read_bytes()


def test_files_and_schema(capture):
    out, doc = capture
    assert doc["schema"] == "chameleon.capture/1"
    assert (doc["scene"], doc["backend"], doc["seed"]) == ("sand", "pyrender", 0)
    assert doc["target"]["position_world_m"] == [4.0, 0.5, 0.3]
    assert doc["target"]["shape"] == "sphere" and doc["target"]["size_m"] == 0.3
    assert np.array(doc["robot"]["T_world_robot"]).shape == (4, 4)
    for side in ("left", "right"):
        img = cv2.imread(str(out / f"{side}.png"), cv2.IMREAD_UNCHANGED)
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        mask = cv2.imread(str(out / f"{side}_mask.png"), cv2.IMREAD_UNCHANGED)
        assert mask.shape == (240, 320) and set(np.unique(mask)) <= {0, 255}
        depth = cv2.imread(str(out / f"{side}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16
        cam = doc["cameras"][side]
        assert cam["image"] == f"{side}.png" and (cam["width"], cam["height"]) == (320, 240)
        assert len(cam["dist"]) == 5
        t = cam["target"]
        assert set(t) >= {"visible", "center_px", "bbox_px", "bearing_deg", "range_m"}
        # mask, bbox and depth agree with one another and with the range
        ys, xs = np.nonzero(mask)
        assert t["visible"] and t["bbox_px"] == [xs.min(), ys.min(), xs.max(), ys.max()]
        u, v = (round(c) for c in t["center_px"])
        assert mask[v, u] == 255
        # the ray through the centre pixel meets the sphere range - r from the optical centre;
        # depth is along the optical axis
        ray = intrinsics_for(RigSpec(), 6.0, "320x240").rays(np.array([[u, v]]))[0]
        assert depth[v, u] / 1000 == pytest.approx((t["range_m"] - 0.15) * ray[2], abs=0.01)


def test_capture_json_projects_with_cv2(capture):
    _, doc = capture
    spec = RigSpec()
    for side in ("left", "right"):
        cam = doc["cameras"][side]
        K = np.array(cam["K"])
        np.testing.assert_allclose(K, intrinsics_for(spec, 6.0, "320x240").K)
        T_cam_world = invert_T(np.array(cam["T_world_cam"]))
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        uv, _ = cv2.projectPoints(
            np.array([doc["target"]["position_world_m"]]),
            rvec,
            T_cam_world[:3, 3],
            K,
            np.array(cam["dist"]),
        )
        np.testing.assert_allclose(cam["target"]["center_px"], uv[0, 0], atol=1e-6)
        # the written bearing follows from center_px and the joint state
        intr = intrinsics_for(spec, cam["focal_mm"], "320x240")
        az, el = pixel_to_bearing(
            np.array([cam["target"]["center_px"]]), np.array(cam["T_robot_cam"]), intr
        )
        assert math.degrees(az[0]) == pytest.approx(
            cam["target"]["bearing_deg"]["azimuth"], abs=1e-6
        )
        assert math.degrees(el[0]) == pytest.approx(
            cam["target"]["bearing_deg"]["elevation"], abs=1e-6
        )


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--pan-deg", "-120,20"], ["left_pan", "-120", "-90..90"]),
        (["--focal-mm", "50"], ["left_focal_mm", "50", "6..36"]),
        (["--resolution", "800x600"], ["800x600", "320x240, 640x480, 1280x1024"]),
        (["--scene", "moon"], ["moon", "flat, sand"]),
        (["--target-xyz", "4"], ["--target-xyz", "two or three"]),
        (["--tilt-deg", "abc"], ["--tilt-deg", "abc"]),
        (["--seed", "-1"], ["--seed", "non-negative"]),
        (["--robot-pose", "1000,0,0"], ["--robot-pose", "-400..400"]),
        (["--target-xyz", "0,-900,0"], ["--target-xyz", "-400..400"]),
    ],
)
def test_bad_input_exits_nonzero_and_writes_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "out"
    code = main(["render", *ARGS, *extra, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    for w in words:
        assert w in err, err
    assert not out.exists()


def test_rewriting_a_capture_keeps_it_whole(tmp_path):
    out = tmp_path / "c"
    assert main(["render", *ARGS, "--out", str(out)]) == 0
    before = (out / "capture.json").read_text()
    # a bad argument leaves the existing capture untouched
    assert main(["render", *ARGS, "--neck-deg", "999", "--out", str(out)]) == 2
    assert (out / "capture.json").read_text() == before
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{s}{x}.png" for s in ("left", "right") for x in ("", "_mask", "_depth")]
        + ["capture.json"]
    )


@pytest.mark.parametrize("res, focal", [("320x240", 6.0), ("640x480", 36.0), ("1280x1024", 17.0)])
def test_capture_fov_follows_sensor_and_focal(tmp_path, res, focal):
    assert (
        main(
            [
                "render",
                "--scene",
                "flat",
                "--resolution",
                res,
                "--focal-mm",
                str(focal),
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    doc = json.loads((tmp_path / "capture.json").read_text())
    spec = RigSpec()
    mode = spec.sensor.mode(res)
    sensor_w = mode.width * mode.binning * spec.sensor.pixel_um * 1e-6
    sensor_h = mode.height * mode.binning * spec.sensor.pixel_um * 1e-6
    for cam in doc["cameras"].values():
        K = np.array(cam["K"])
        fov_h = 2 * math.atan(cam["width"] / (2 * K[0, 0]))
        fov_v = 2 * math.atan(cam["height"] / (2 * K[1, 1]))
        assert fov_h == pytest.approx(2 * math.atan(sensor_w / (2 * focal * 1e-3)), rel=1e-12)
        assert fov_v == pytest.approx(2 * math.atan(sensor_h / (2 * focal * 1e-3)), rel=1e-12)
        assert cam["focal_mm"] == focal
