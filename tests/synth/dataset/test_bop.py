"""`chameleon dataset --bop` against the BOP format's published description (the BOP
toolkit's docs/bop_datasets_format.md): a reader written here from that text alone checks
the layout, the key names, the units (mm) and that K [R_m2c | t_m2c] takes model points to
where the object appears in the image."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from cli.main import main


@pytest.fixture(scope="module")
def bop_set(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bop")
    cfg = tmp / "c.toml"
    cfg.write_text(
        "[scene]\nviews_per_variant = 2\n[target]\noccluded = 0.0\ndistance_m = [3.0, 6.0]\n"
        "[rig]\ntracking_fraction = 1.0\n[rig.tracking]\noffset = [0.0, 0.3]\n"
        "focal_mm = [6.0, 8.0]\n"
    )
    out = tmp / "set"
    args = ["dataset", "--resolution", "320x240", "--seed", "3", "--realism", "ideal"]
    assert main([*args, "--config", str(cfg), "--count", "3", "--bop", "--out", str(out)]) == 0
    return out


def _read_ply(p: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (mm) and normals of an ascii PLY, read from its header's own layout."""
    lines = p.read_text().splitlines()
    assert lines[0] == "ply" and lines[1] == "format ascii 1.0"
    n = next(int(s.split()[2]) for s in lines if s.startswith("element vertex"))
    props = [
        s.split()[2] for s in lines[: lines.index("end_header")] if s.startswith("property float")
    ]
    rows = np.array(
        [[float(x) for x in s.split()] for s in lines[lines.index("end_header") + 1 :][:n]]
    )
    col = {k: i for i, k in enumerate(props)}
    return rows[:, [col["x"], col["y"], col["z"]]], rows[:, [col["nx"], col["ny"], col["nz"]]]


def _png(p: Path) -> np.ndarray:
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    assert img is not None, p
    return img


def test_layout_and_keys_are_bops(bop_set):
    root = bop_set / "bop"
    scenes = sorted(p.name for p in (root / "train_pbr").iterdir())
    assert scenes == ["000000", "000001"]  # one per sequence (variants of 2 samples)
    for s in scenes:
        d = root / "train_pbr" / s
        cams = json.loads((d / "scene_camera.json").read_text())
        gts = json.loads((d / "scene_gt.json").read_text())
        assert set(cams) == set(gts)
        for k, cam in cams.items():
            assert (d / "rgb" / f"{int(k):06d}.png").is_file()
            assert (d / "depth" / f"{int(k):06d}.png").is_file()
            assert len(cam["cam_K"]) == 9 and cam["depth_scale"] == 1.0
            assert len(cam["cam_R_w2c"]) == 9 and len(cam["cam_t_w2c"]) == 3
            for g in gts[k]:
                assert set(g) == {"obj_id", "cam_R_m2c", "cam_t_m2c"}
                R = np.array(g["cam_R_m2c"]).reshape(3, 3)
                assert np.allclose(R @ R.T, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0
                assert (root / "models" / f"obj_{g['obj_id']:06d}.ply").is_file()
    info = json.loads((root / "models" / "models_info.json").read_text())
    for oid, m in info.items():
        v, _ = _read_ply(root / "models" / f"obj_{int(oid):06d}.ply")
        # the model's origin is the centre of its 3-D box (BOP's model frame)
        assert np.allclose(v.min(axis=0) + v.max(axis=0), 0.0, atol=1e-3)
        assert m["size_x"] == pytest.approx(np.ptp(v[:, 0]), abs=1e-3)
        assert m["diameter"] >= max(m["size_x"], m["size_y"], m["size_z"]) - 1e-6
    assert main(["dataset", "--verify", str(bop_set)]) == 0


def test_poses_project_model_points_onto_their_object_in_mm(bop_set):
    """Every model vertex facing the camera, taken by cam_R_m2c, cam_t_m2c (mm) and cam_K
    into the image, lands on its object's pixels where the depth image (mm, times
    depth_scale) says that vertex is the surface seen; and the target's translation's z
    is its centre's depth, behind the depth seen at its centre's pixel by up to its
    radius."""
    root = bop_set / "bop"
    checked = 0
    for d in sorted((root / "train_pbr").iterdir()):
        cams = json.loads((d / "scene_camera.json").read_text())
        gts = json.loads((d / "scene_gt.json").read_text())
        for k, cam in cams.items():
            i, side = divmod(int(k), 2)
            sdir = bop_set / "samples" / f"{i:06d}"
            ids = _png(sdir / f"{('left', 'right')[side]}_instances.png")
            depth_mm = _png(d / "depth" / f"{int(k):06d}.png").astype(float) * cam["depth_scale"]
            K = np.array(cam["cam_K"]).reshape(3, 3)
            h, w = ids.shape
            for g in gts[k]:
                R = np.array(g["cam_R_m2c"]).reshape(3, 3)
                t = np.array(g["cam_t_m2c"])
                v, n = _read_ply(root / "models" / f"obj_{g['obj_id']:06d}.ply")
                p = v @ R.T + t  # camera frame, mm
                facing = (n @ R.T * p).sum(axis=1) < 0
                uv, _ = cv2.projectPoints(v, cv2.Rodrigues(R)[0], t, K, None)
                uv = uv.reshape(-1, 2)
                u, vv = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
                ok = facing & (p[:, 2] > 0) & (u >= 0) & (u < w) & (vv >= 0) & (vv < h)
                ok[ok] &= np.abs(depth_mm[vv[ok], u[ok]] - p[ok, 2]) < 5.0  # seen, 5 mm
                if ok.sum() < 5:
                    continue
                instance = g["obj_id"] % 1000
                # a vertex on the silhouette may round to the pixel beside it
                hit = np.zeros(ok.sum(), bool)
                for du in (-1, 0, 1):
                    for dv in (-1, 0, 1):
                        uu = np.clip(u[ok] + du, 0, w - 1)
                        vvv = np.clip(vv[ok] + dv, 0, h - 1)
                        hit |= ids[vvv, uu] == instance
                assert hit.mean() > 0.98, (d.name, k, g["obj_id"], hit.mean())
                checked += 1
                if instance == 1:  # the target: z of its centre, mm
                    cu, cv = np.rint(K @ (t / t[2]))[:2].astype(int)
                    if 0 <= cu < w and 0 <= cv < h and ids[cv, cu] == 1:
                        gap = t[2] - depth_mm[cv, cu]
                        r = np.ptp(v, axis=0).max() / 2
                        assert 0 < gap <= r * 1.05, (gap, r)
    assert checked >= 6
