"""`chameleon validate`: a small fixed set generated here and validated, as CI does."""

import json
import shutil
import textwrap

import numpy as np
import pytest

from cli.main import main

STACKS = '''
import hashlib
import json
from pathlib import Path

import cv2
import numpy as np

from hw.kinematics import pixel_to_bearing

SEEN = []
MASKS = {}


def load(set_dir):
    """Index every image of a set by its bytes, with the centroid of its target mask."""
    for cap in Path(set_dir).glob("samples/*/capture.json"):
        for side in ("left", "right"):
            img = cv2.cvtColor(cv2.imread(str(cap.parent / f"{side}.png")), cv2.COLOR_BGR2RGB)
            m = cv2.imread(str(cap.parent / f"{side}_mask.png"), cv2.IMREAD_UNCHANGED) > 0
            MASKS[hashlib.sha1(img.tobytes()).hexdigest()] = m


def oracle(frames):
    """Detects the target at the centroid of its true mask (found by the image's bytes)."""
    out = {"cameras": {}}
    for side, f in frames.items():
        SEEN.append(f)
        m = MASKS[hashlib.sha1(f.image.tobytes()).hexdigest()]
        if not m.any():
            out["cameras"][side] = {"detected": False}
            continue
        ys, xs = np.nonzero(m)
        uv = (float(xs.mean()), float(ys.mean()))
        az, el = pixel_to_bearing(np.array([uv]), f.T_robot_cam, f.intrinsics)
        out["cameras"][side] = {
            "detected": True,
            "center_px": list(uv),
            "bearing_deg": {
                "azimuth": float(np.degrees(az[0])),
                "elevation": float(np.degrees(el[0])),
            },
        }
    return out


def blind(frames):
    return {"cameras": {s: {"detected": False} for s in frames}}


def corner(frames):
    at = {"detected": True, "center_px": [0.0, 0.0]}
    at["bearing_deg"] = {"azimuth": 0.0, "elevation": 0.0}
    return {"cameras": {s: dict(at) for s in frames}}


def nan_centre(frames):
    at = {"detected": True, "center_px": [float("nan"), 1.0]}
    at["bearing_deg"] = {"azimuth": 0.0, "elevation": 0.0}
    return {"cameras": {s: dict(at) for s in frames}}


def no_bearing(frames):
    return {"cameras": {s: {"detected": True, "center_px": [1.0, 2.0]} for s in frames}}


def nothing(frames):
    return None


def bad_stereo(frames):
    return {"cameras": {s: {"detected": False} for s in frames}, "stereo": {"range_m": "far"}}


class Spy:
    def __init__(self):
        self.frames = []

    def __call__(self, frames):
        SEEN.extend(frames.values())
        return blind(frames)
'''


def _fixed_set(tmp_path_factory, realism: str):
    d = tmp_path_factory.mktemp("val")
    cfg = d / "c.toml"
    cfg.write_text(
        textwrap.dedent(
            """
            [scene]
            views_per_variant = 2
            [target]
            shapes = ["sphere"]
            occluded = 0.0
            distance_m = [3.0, 8.0]
            [rig]
            tracking_fraction = 1.0
            [rig.tracking]
            offset = [0.0, 0.4]
            focal_mm = [6.0, 12.0]
            """
        )
    )
    out = d / "set"
    args = ["dataset", "--resolution", "320x240", "--count", "4", "--seed", "11"]
    assert main([*args, "--realism", realism, "--config", str(cfg), "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def fixed_set(tmp_path_factory):
    """The CI set: pyrender, 320x240, 4 samples of both scenes, the target (a sphere) in
    view of tracking-like eyes, the ideal rig."""
    return _fixed_set(tmp_path_factory, "ideal")


@pytest.fixture(scope="module")
def realistic_set(tmp_path_factory):
    """The same set from the realistic rig (`dataset`'s default): lens, exposure, sensor,
    and the calibration and joint readings the rig reports off the truth."""
    return _fixed_set(tmp_path_factory, "realistic")


@pytest.fixture()
def stacks(tmp_path, monkeypatch, fixed_set):
    (tmp_path / "val_stacks.py").write_text(STACKS)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    import val_stacks

    importlib.reload(val_stacks)
    val_stacks.load(fixed_set)
    return val_stacks


def _no_nan(text: str) -> dict:
    def refuse(c):
        raise ValueError(f"non-finite constant {c} in validation.json")

    return json.loads(text, parse_constant=refuse)


def _validations(d) -> dict:
    """Every validation file in a set's folder, by name, with its bytes."""
    return {p.name: p.read_bytes() for p in sorted(d.glob("validation*"))}


def test_the_project_stack_passes_the_fixed_set(fixed_set, capsys):
    # the gate: measured median 0.026, p95 0.039 deg (max 0.040) on this set (4 samples, 8
    # images, all detected), stereo range error median 0.04 %; 0.1 deg is 2.5x the p95, and
    # a bearing off by a pixel at 6 mm (0.12 deg) fails
    assert main(["validate", str(fixed_set), "--max-bearing-error-deg", "0.1"]) == 0
    doc = _no_nan((fixed_set / "validation-project.json").read_text())
    assert doc["schema"] == "chameleon.validation/1" and doc["passed"] is True
    from tests.docs.schema_check import assert_conforms, assert_rejects

    assert_conforms(doc, "validation")
    assert_rejects(doc, "validation", ["images", 0, "zoom"], "6 mm")
    assert_rejects(doc, "validation", ["overall", "bearing_error_deg", "rms"], delete=True)
    o = doc["overall"]
    assert o["bearing_error_deg"]["median"] <= 0.035 and o["bearing_error_deg"]["p95"] <= 0.05
    assert o["stereo_range_error_pct"]["median"] <= 0.1
    assert o["images"] == 8 and o["visible"] >= 6
    assert o["detection_rate"] >= 0.75  # measured 1.0; one image in four may be missed
    assert set(doc["by"]) == {"scene", "zoom", "distance", "occlusion", "realism", "shape"}
    assert set(doc["by"]["scene"]) == {"flat", "sand"} and set(doc["by"]["realism"]) == {"ideal"}
    assert set(doc["by"]["shape"]) == {"sphere"} and doc["model"] is None
    out = capsys.readouterr().out
    g = doc["by"]["shape"]["sphere"]
    seen = f"{round(g['detection_rate'] * g['visible'])}/{g['visible']} detected"
    assert f"by shape: sphere {seen}, bearing p95 {g['bearing_error_deg']['p95']:.2f} deg" in out
    assert f"by occlusion: unoccluded {seen}" in out  # the fixed set hides nothing
    assert len(doc["images"]) == 8
    assert (fixed_set / "validation-project.png").read_bytes()[:4] == b"\x89PNG"


def test_the_project_stack_on_the_realistic_set(realistic_set):
    # measured on this set: 8/8 detected, none false, pixel error p95 0.38 px, bearing
    # error median 0.094, p95 0.222, max 0.242 deg (the rig's reported calibration and
    # joints are off the truth), stereo range error median 3.2 %, max 8.5 %; the gate at
    # 0.3 deg is 1.35x the p95, and the bounds below 1.3-1.5x the measured figures
    assert main(["validate", str(realistic_set), "--max-bearing-error-deg", "0.3"]) == 0
    doc = _no_nan((realistic_set / "validation-project.json").read_text())
    o = doc["overall"]
    assert set(doc["by"]["realism"]) == {"realistic"}
    assert o["images"] == 8 and o["detection_rate"] == 1.0 and o["false_detections"] == 0
    assert o["pixel_error_px"]["p95"] <= 0.6
    assert o["bearing_error_deg"]["max"] <= 0.35
    assert o["stereo_range_error_pct"]["median"] <= 4.5
    assert main(["validate", str(realistic_set), "--max-bearing-error-deg", "0.15"]) == 1


def test_an_oracle_scores_near_zero_and_sees_no_truth(fixed_set, stacks):
    assert main(["validate", str(fixed_set), "--perception", "val_stacks:oracle"]) == 0
    o = _no_nan((fixed_set / "validation-val_stacks.oracle.json").read_text())["overall"]
    assert o["detection_rate"] == 1.0 and o["false_detections"] == 0
    # the mask centroid of an unoccluded sphere sits within a fraction of a pixel of its
    # projected centre: measured max 0.11 px and 0.013 deg here; ~4x margins
    assert o["pixel_error_px"]["max"] < 0.5
    assert o["bearing_error_deg"]["max"] < 0.05
    # it detects at the visible pixels' centre, which the scorer reads from the same masks
    assert o["visible_pixel_error_px"]["n"] == 8 and o["visible_pixel_error_px"]["max"] < 1e-9
    from dataclasses import fields

    from hw.interface import Frame
    from synth.ground_truth import FrameTruth

    for f in stacks.SEEN:  # the stack got rig frames, and nothing of the truth
        assert type(f) is Frame
        assert not any(isinstance(getattr(f, k.name), FrameTruth) for k in fields(f))


def test_a_blind_stack_fails_the_gate_and_a_wrong_one_counts_false_detections(
    fixed_set, stacks, capsys
):
    args = ["validate", str(fixed_set), "--max-bearing-error-deg", "1"]
    assert main([*args, "--perception", "val_stacks:blind"]) == 1
    assert "no true detections" in capsys.readouterr().err
    o = _no_nan((fixed_set / "validation-val_stacks.blind.json").read_text())["overall"]
    assert o["detection_rate"] == 0.0 and o["bearing_error_deg"]["p95"] is None
    assert main([*args, "--perception", "val_stacks:corner"]) == 1
    o = _no_nan((fixed_set / "validation-val_stacks.corner.json").read_text())["overall"]
    assert o["false_detections"] == o["images"]  # the target is never at the corner


def test_frames_carry_the_reported_calibration(fixed_set, stacks, tmp_path):
    d = tmp_path / "rep"
    shutil.copytree(fixed_set, d)
    cap_path = d / "samples" / "000000" / "capture.json"
    cap = json.loads(cap_path.read_text())
    K = np.array(cap["cameras"]["left"]["K"])
    K[0, 2] += 5.0
    T = np.array(cap["cameras"]["left"]["T_robot_cam"])
    T[1, 3] += 0.01
    joints = cap["joints"] | {"neck_deg": cap["joints"]["neck_deg"] + 0.5}
    cap["cameras"]["left"]["reported"] = {
        "K": K.tolist(),
        "dist": [0.01, 0, 0, 0, 0],
        "joints": joints,
        "T_robot_cam": T.tolist(),
        "stamp_s": 0.0,
        "exposure_s": 0.01,
    }
    cap_path.write_text(json.dumps(cap))
    assert main(["validate", str(d), "--perception", "val_stacks:Spy"]) == 0
    left = stacks.SEEN[0]
    assert left.camera == "left" and np.allclose(left.intrinsics.K, K)
    assert left.intrinsics.dist[0] == 0.01 and np.allclose(left.T_robot_cam, T)
    assert np.isclose(np.degrees(left.joints.neck_pan_rad), joints["neck_deg"])
    right = stacks.SEEN[1]
    assert np.allclose(right.intrinsics.K, cap["cameras"]["right"]["K"])


def test_the_project_stack_with_another_target_model(fixed_set, tmp_path):
    """--model replaces the packaged model: one that calls every colour background finds
    nothing where the packaged one finds every target."""
    from perception.target_model import DEFAULT_MODEL_PATH

    doc = json.loads(DEFAULT_MODEL_PATH.read_text())
    doc["llr"] = [-1.0] * len(doc["llr"])
    model = tmp_path / "nothing.json"
    model.write_text(json.dumps(doc))
    assert main(["validate", str(fixed_set), "--model", str(model)]) == 0
    v = _no_nan((fixed_set / "validation-project-nothing.json").read_text())
    assert v["model"] == str(model) and v["overall"]["detection_rate"] == 0.0
    assert v["overall"]["false_detections"] == 0


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--model", "missing.json"], ["--model", "cannot read"]),
        (["--model", "m.json", "--perception", "json:dumps"], ["give one of them"]),
        (["--perception", "nope"], ["MODULE:CALLABLE"]),
        (["--perception", "json:nothing_here"], ["cannot load"]),
        (["--max-bearing-error-deg", "-1"], ["positive"]),
    ],
)
def test_bad_input(fixed_set, capsys, extra, words):
    assert main(["validate", str(fixed_set), *extra]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err


def test_not_a_set(tmp_path, capsys):
    assert main(["validate", str(tmp_path)]) == 2
    assert "recording.json" in capsys.readouterr().err


def test_records_are_grouped_by_the_targets_shape(tmp_path):
    from evaluation.validation import groups_of

    for target, shape in [({"shape": "box"}, "box"), ({}, "unknown"), (None, "unknown")]:
        g = groups_of(tmp_path, "s", {"scene": "flat", "target": target}, "ideal")
        assert g == {"sample": "s", "scene": "flat", "realism": "ideal", "shape": shape}


@pytest.fixture(scope="module")
def default_sets(tmp_path_factory):
    """Two sets of `dataset`'s default randomisation (balls, boxes and cylinders of several
    sizes and shades, occluders, reddish distractors; the realistic rig), 320x240, 100
    samples each: one to learn a target model from (seed 100), one to validate (seed 5)."""
    d = tmp_path_factory.mktemp("default")
    for name, seed in (("train", "100"), ("val", "5")):
        args = ["dataset", "--resolution", "320x240", "--count", "100", "--seed", seed]
        assert main([*args, "--workers", "2", "--out", str(d / name)]) == 0
    return d


@pytest.mark.slow
def test_a_model_learned_for_the_default_randomisation(default_sets, capsys):
    """The packaged model is the scenes' ball; on the default mix a model learned from
    another seed's set finds more targets and measures them better. Measured here:
    learned, detection 0.957 (2 false), unoccluded targets' bearing error p95 0.191 deg,
    balls' pixel error p95 0.8 px (centred on their circle though the model is not round);
    packaged, detection 0.884, unoccluded p95 0.70 deg (boxes of other shades break up).
    Bounds ~1.3x the measured figures."""
    d = default_sets
    model = d / "model.json"
    assert main(["learn-target", str(d / "train"), "--views", "0", "--out", str(model)]) == 0
    assert "learned from 200 images" in capsys.readouterr().out  # the set's 100 captures
    assert json.loads(model.read_text())["round_target"] is False
    assert main(["validate", str(d / "val"), "--model", str(model)]) == 0
    learned = _no_nan((d / "val" / "validation-project-model.json").read_text())
    assert "note:" not in capsys.readouterr().err
    assert main(["validate", str(d / "val")]) == 0
    assert "include box/cylinder: learn a model" in capsys.readouterr().err
    packaged = _no_nan((d / "val" / "validation-project.json").read_text())
    lo, po = learned["overall"], packaged["overall"]
    assert lo["detection_rate"] >= 0.92 and lo["false_detections"] <= 4
    assert 0.8 <= po["detection_rate"] <= 0.92 and po["false_detections"] <= 6
    assert lo["detection_rate"] > po["detection_rate"]
    assert 0.8 <= lo["bearing_error_deg"]["p95"] <= 1.4  # measured 1.116 (occluded boxes)
    assert 1.0 <= po["bearing_error_deg"]["p95"] <= 1.7  # measured 1.344
    assert packaged["by"]["shape"]["sphere"]["pixel_error_px"]["p95"] <= 1.1  # measured 0.8
    assert packaged["by"]["occlusion"]["unoccluded"]["bearing_error_deg"]["p95"] >= 0.5
    un = learned["by"]["occlusion"]["unoccluded"]
    assert un["bearing_error_deg"]["p95"] <= 0.25
    assert (
        un["bearing_error_deg"]["p95"]
        < packaged["by"]["occlusion"]["unoccluded"]["bearing_error_deg"]["p95"]
    )
    assert learned["by"]["shape"]["sphere"]["pixel_error_px"]["p95"] <= 1.1
    # what it sees of a box or a cylinder it centres within a pixel or two (measured p95
    # 1.35 and 1.07 px); against the whole target's centre they are off by 40 and 22 px
    for shape in ("box", "cylinder"):
        g = learned["by"]["shape"][shape]
        assert g["visible_pixel_error_px"]["p95"] <= 1.8 < 10 < g["pixel_error_px"]["p95"]
    assert set(learned["by"]["shape"]) == {"sphere", "box", "cylinder"}


@pytest.mark.parametrize(
    "stack, words",
    [
        ("nan_centre", "cameras.left is detected but its center_px [nan, 1.0] is not two finite"),
        ("no_bearing", "its bearing_deg None lacks a finite azimuth or elevation"),
        ("nothing", "returned NoneType, not a dict"),
        ("bad_stereo", "its stereo {'range_m': 'far'} has no finite range_m"),
    ],
)
def test_a_stacks_malformed_output_is_named_and_nothing_is_written(
    fixed_set, stacks, tmp_path, capsys, stack, words
):
    d = tmp_path / "set"
    shutil.copytree(fixed_set, d)
    before = _validations(d)
    assert main(["validate", str(d), "--perception", f"val_stacks:{stack}"]) == 2
    err = capsys.readouterr().err
    assert words in err and "on samples/000000" in err and "nothing was written" in err
    assert _validations(d) == before


def test_workers_give_the_serial_validation(fixed_set, stacks, tmp_path, capsys):
    """--workers 2 runs the stack in two processes (each loads it by name) and writes the
    same validation.json byte for byte; a malformed output there stops the run too."""
    assert main(["validate", str(fixed_set)]) == 0
    serial = (fixed_set / "validation-project.json").read_bytes()
    d = tmp_path / "set"
    shutil.copytree(fixed_set, d)
    for p in d.glob("validation*"):
        p.unlink()
    assert main(["validate", str(d), "--workers", "2"]) == 0
    assert (d / "validation-project.json").read_bytes() == serial
    for p in d.glob("validation*"):
        p.unlink()
    assert main(["validate", str(d), "--workers", "2", "--perception", "val_stacks:nothing"]) == 2
    assert "returned NoneType, not a dict" in capsys.readouterr().err
    assert _validations(d) == {}
    assert main(["validate", str(d), "--workers", "0"]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err


def test_two_stacks_write_side_by_side_and_out_names_the_file(fixed_set, stacks, tmp_path, capsys):
    """Each stack's run has its own default file (the name carries the stack), so a second
    stack's run leaves the first one's; --out puts it (and the plot beside it) elsewhere."""
    d = tmp_path / "set"
    shutil.copytree(fixed_set, d)
    for p in d.glob("validation*"):
        p.unlink()
    assert main(["validate", str(d)]) == 0
    assert main(["validate", str(d), "--perception", "val_stacks:blind"]) == 0
    names = {p.name for p in d.glob("validation*")}
    assert names == {
        "validation-project.json", "validation-project.png",
        "validation-val_stacks.blind.json", "validation-val_stacks.blind.png",
    }  # fmt: skip
    project = json.loads((d / "validation-project.json").read_text())
    blind = json.loads((d / "validation-val_stacks.blind.json").read_text())
    assert project["perception"] == "perception.perception_doc:ProjectPerception"
    assert blind["perception"] == "val_stacks:blind"
    assert project["overall"]["detection_rate"] > 0 == blind["overall"]["detection_rate"]
    out = tmp_path / "elsewhere" / "mine.json"
    assert main(["validate", str(d), "--perception", "val_stacks:blind", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == blind
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {out} and {out.with_suffix('.png')}" in capsys.readouterr().out
    assert main(["validate", str(d), "--out", str(tmp_path / "v.txt")]) == 2
    assert "give a .json file" in capsys.readouterr().err
    assert not (tmp_path / "v.txt").exists()
