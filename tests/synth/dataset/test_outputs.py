"""The dataset's truth beyond images: every object's pose and 3-D box (against its mask,
through cv2.projectPoints), one instance naming, both camera_info files, and optical flow
(against points projected with cv2 in both frames). Sets of a few 320x240 samples."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from cli.main import main
from synth.dataset.flow import UNKNOWN_FLOW

ARGS = ["dataset", "--resolution", "320x240", "--seed", "7", "--scene", "flat"]


def _cfg(tmp: Path) -> Path:
    """Tracking views (both eyes on the target), two per variant, some distractors near."""
    f = tmp / "c.toml"
    f.write_text(
        "[scene]\nviews_per_variant = 2\n[target]\noccluded = 0.0\ndistance_m = [3.0, 6.0]\n"
        "[rig]\ntracking_fraction = 1.0\n[rig.tracking]\noffset = [0.0, 0.3]\n"
        "focal_mm = [6.0, 8.0]\n[distractors]\ncount = [3, 5]\ndistance_m = [3.0, 7.0]\n"
        "azimuth_deg = [-25.0, 25.0]\n"
    )
    return f


@pytest.fixture(scope="module")
def outputs_set(tmp_path_factory):
    """4 samples (2 sequences), realistic rig (lens distortion, rig errors), with flow."""
    tmp = tmp_path_factory.mktemp("outputs")
    out = tmp / "set"
    args = [*ARGS, "--realism", "realistic", "--config", str(_cfg(tmp)), "--count", "4"]
    assert main([*args, "--flow", "--out", str(out)]) == 0
    return out


def _sample(d: Path, i: int) -> tuple[Path, dict, dict]:
    sdir = d / "samples" / f"{i:06d}"
    return (
        sdir,
        json.loads((sdir / "sample.json").read_text()),
        json.loads((sdir / "capture.json").read_text()),
    )


def _png(p: Path) -> np.ndarray:
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert img is not None, p
    return img


def _project(points_world: np.ndarray, cam: dict) -> np.ndarray:
    """Pixels of world points in a capture.json camera (true pose and lens), by OpenCV."""
    T_cam_world = np.linalg.inv(np.array(cam["T_world_cam"]))
    rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
    uv, _ = cv2.projectPoints(
        np.asarray(points_world, np.float64).reshape(-1, 1, 3),
        rvec,
        T_cam_world[:3, 3],
        np.array(cam["K"]),
        np.array(cam["dist"]),
    )
    return uv.reshape(-1, 2)


def test_one_instance_naming_in_legend_objects_and_variant(outputs_set):
    for i in range(4):
        _, doc, _ = _sample(outputs_set, i)
        legend = {e["name"]: e["id"] for e in doc["legend"]}
        objects = {o["name"]: o["id"] for o in doc["objects"]}
        assert objects == {n: k for n, k in legend.items() if n != "terrain"}
        added = [d["name"] for d in doc["variant"]["distractors"]]
        assert added and set(added) <= set(objects)  # the variant names its instances so
        assert {o["category"] for o in doc["objects"]} == {"target", "distractor", "rock"}


def test_object_boxes_project_around_their_masks(outputs_set):
    """Each object's 8 corners through cv2.projectPoints (the camera's true K, lens and
    pose) bound its pixels in the instance image; and tightly: where the target is wholly
    in view, its mask's own bounding box covers most of the projected box's (rocks sit
    partly buried and distractors are often cut by the border or hidden in part)."""
    checked = tight = 0
    for i in range(4):
        sdir, doc, cap = _sample(outputs_set, i)
        for side, cam in cap["cameras"].items():
            ids = _png(sdir / f"{side}_instances.png")
            T_world_cam = np.array(cam["T_world_cam"])
            for o in doc["objects"]:
                T = np.array(o["T_world_obj"])
                assert np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)
                corners = np.array(o["box"]["corners_world_m"])
                z = ((corners - T_world_cam[:3, 3]) @ T_world_cam[:3, :3])[:, 2]
                mask = ids == o["id"]
                if mask.sum() < 30 or (z < 0.3).any():
                    continue
                hull = cv2.convexHull(_project(corners, cam).astype(np.float32))
                v, u = np.nonzero(mask)
                inside = [
                    cv2.pointPolygonTest(hull, (float(a), float(b)), True)
                    for a, b in zip(u, v, strict=True)
                ]
                # measured: pixel centres at most 0.46 px outside (a mask pixel is set where
                # its centre sees the object, and the hull runs through the corners)
                assert min(inside) > -1.0, (i, side, o["name"], min(inside))
                checked += 1
                if o["name"] == "target" and cam["target"]["visible_fraction"] >= 0.99:
                    _, _, w, h = cv2.boundingRect(hull)
                    cover = (np.ptp(u) + 1) * (np.ptp(v) + 1) / (w * h)
                    # measured 0.56 to 0.78 (a sphere's cube projects larger than it)
                    assert cover > 0.45, (i, side, cover)
                    tight += 1
    assert checked >= 20 and tight >= 4  # objects in both eyes of every sample


def test_box_sizes_are_the_drawn_sizes(outputs_set):
    _, doc, _ = _sample(outputs_set, 0)
    t = next(o for o in doc["objects"] if o["name"] == "target")
    size = doc["variant"]["target"]["size_m"]
    extents = np.array(t["box"]["size_m"])
    # an icosphere's vertices reach within 3 % of its radius along the axes; a box or a
    # cylinder spans exactly its size
    assert np.all(extents <= size + 1e-9) and np.all(extents >= 0.97 * size)
    for d in doc["variant"]["distractors"]:
        o = next(o for o in doc["objects"] if o["name"] == d["name"])
        assert max(o["box"]["size_m"]) == pytest.approx(d["size_m"], rel=0.03)
        assert np.array(o["T_world_obj"])[:2, 3] == pytest.approx(d["position_m"])


def test_camera_info_is_the_robots_calibration_and_the_true_one_beside_it(outputs_set):
    differ = 0
    for i in range(4):
        sdir, _, cap = _sample(outputs_set, i)
        for side, cam in cap["cameras"].items():
            ros = yaml.safe_load((sdir / f"{side}_camera_info.yaml").read_text())
            true = yaml.safe_load((sdir / f"{side}_camera_info_true.yaml").read_text())
            K_ros = np.array(ros["camera_matrix"]["data"]).reshape(3, 3)
            K_true = np.array(true["camera_matrix"]["data"]).reshape(3, 3)
            assert np.array_equal(K_ros, np.array(cam["reported"]["K"]))  # the robot's
            assert np.array_equal(K_true, np.array(cam["K"]))  # what was rendered
            assert true["distortion_coefficients"]["data"] == cam["dist"]
            differ += not np.array_equal(K_ros, K_true)
    assert differ  # the realistic rig's calibration is off the truth


def test_flow_matches_points_projected_in_both_frames(outputs_set):
    """Forward flow of sample 0 and backward flow of sample 1: a pixel's surface point
    (from its depth, undistorted by cv2.undistortPoints, taken into the world, moved with
    the target where the pixel is the target's) projected by cv2.projectPoints into the
    other frame lands at the pixel plus its flow."""
    rng = np.random.default_rng(0)
    for a, b, name in ((0, 1, "forward"), (1, 0, "backward"), (2, 3, "forward")):
        sa, _, ca = _sample(outputs_set, a)
        _, _, cb = _sample(outputs_set, b)
        shift = np.array(cb["target"]["position_world_m"]) - np.array(
            ca["target"]["position_world_m"]
        )
        for side in ("left", "right"):
            flow = cv2.readOpticalFlow(str(sa / f"{side}_flow_{name}.flo"))
            seen = _png(sa / f"{side}_flow_{name}_visible.png") > 0
            depth = _png(sa / f"{side}_depth.png").astype(float) / 1000.0
            ids = _png(sa / f"{side}_instances.png")
            cam_a, cam_b = ca["cameras"][side], cb["cameras"][side]
            valid = (depth > 0) & (depth < 65.535)
            assert np.array_equal(flow[..., 0] < 1e9, valid)
            assert (flow[~valid] == UNKNOWN_FLOW).all()
            target = np.argwhere(valid & (ids == 1))
            other = np.argwhere(valid & (ids != 1))
            pick = np.concatenate(
                [
                    target[rng.choice(len(target), min(200, len(target)), replace=False)],
                    other[rng.choice(len(other), 300, replace=False)],
                ]
            )
            v, u = pick[:, 0], pick[:, 1]
            norm = cv2.undistortPoints(
                np.stack([u, v], 1).astype(np.float64).reshape(-1, 1, 2),
                np.array(cam_a["K"]),
                np.array(cam_a["dist"]),
            ).reshape(-1, 2)
            z = depth[v, u]
            p_cam = np.stack([norm[:, 0] * z, norm[:, 1] * z, z], 1)
            Ta = np.array(cam_a["T_world_cam"])
            p = p_cam @ Ta[:3, :3].T + Ta[:3, 3]
            p[ids[v, u] == 1] += shift
            want = _project(p, cam_b) - np.stack([u, v], 1)
            err = np.linalg.norm(flow[v, u] - want, axis=1)
            # measured: median 5e-6 px, at most 0.009 px (cv2's iterative undistortion
            # against the warp's inverse table, far off the image's centre)
            assert err.max() < 0.02, (a, b, side, err.max())
            # the target is in both views (tracking): its flow lands on it, and is seen
            if len(target):
                t_seen = seen[target[:, 0], target[:, 1]]
                # the views look from other places: the part of the target seen in both is
                # its side facing both (measured 28 % and more)
                assert t_seen.mean() > 0.1
                end = np.rint(target + flow[target[:, 0], target[:, 1]][:, ::-1]).astype(int)
                idb = _png(outputs_set / "samples" / f"{b:06d}" / f"{side}_instances.png")
                ok = t_seen
                assert (idb[end[ok, 0], end[ok, 1]] == 1).mean() > 0.9


def test_first_and_last_of_a_sequence_lack_the_flow_beyond_it(outputs_set):
    names = lambda i: set(_sample(outputs_set, i)[1]["files"])  # noqa: E731
    assert "left_flow_backward.flo" not in names(0) and "left_flow_forward.flo" in names(0)
    assert "left_flow_forward.flo" not in names(1) and "left_flow_backward.flo" in names(1)
    assert "left_flow_backward.flo" not in names(2) and "left_flow_forward.flo" in names(2)


def test_flow_sets_made_in_pieces_are_the_one_shot_set(outputs_set, tmp_path):
    """Sample 2's forward flow needs sample 3, beyond a set of 3 (rendered for it, not
    kept): extending that set to 4, and remaking a deleted sample between two on disk
    (its flow read from their files), give the one-shot set's bytes."""
    out = tmp_path / "pieces"
    args = [*ARGS, "--realism", "realistic", "--config", str(_cfg(tmp_path)), "--flow"]
    assert main([*args, "--count", "3", "--out", str(out)]) == 0
    assert main([*args, "--count", "4", "--out", str(out)]) == 0
    for sub in ("000001",):
        for p in (out / "samples" / sub).iterdir():
            p.unlink()
        (out / "samples" / sub).rmdir()
    assert main([*args, "--count", "4", "--out", str(out)]) == 0
    for i in range(4):
        sdir = outputs_set / "samples" / f"{i:06d}"
        for p in sdir.iterdir():
            assert (out / "samples" / sdir.name / p.name).read_bytes() == p.read_bytes(), p
    assert main(["dataset", "--verify", str(out)]) == 0


def test_extras_are_the_same_bytes_from_two_workers(tmp_path):
    """Normals, flow and the BOP layout depend on (seed, i) alone: two worker processes
    make the serial set's bytes."""
    cfg = _cfg(tmp_path)
    args = [*ARGS, "--realism", "ideal", "--config", str(cfg), "--count", "4"]
    args += ["--normals", "--flow", "--bop"]
    assert main([*args, "--out", str(tmp_path / "serial")]) == 0
    assert main([*args, "--workers", "2", "--out", str(tmp_path / "two")]) == 0

    def files(d: Path) -> dict[str, bytes]:
        return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}

    one, two = files(tmp_path / "serial"), files(tmp_path / "two")
    assert one.keys() == two.keys() and all(one[k] == two[k] for k in one)
    assert any(k.endswith("_normals.png") for k in one) and any(k.startswith("bop/") for k in one)
