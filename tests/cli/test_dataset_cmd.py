"""`chameleon dataset`: a deterministic, replayable validation set with exact truth."""

import json

import cv2
import numpy as np
import pytest

from cli.main import main
from synth.replay import ReplayRig

ARGS = ["--scene", "flat", "--resolution", "320x240", "--views", "4", "--seed", "5"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "set"
    assert main(["dataset", *ARGS, "--out", str(out)]) == 0
    return out


def test_same_seed_same_set_and_replayable(dataset, tmp_path):
    again = tmp_path / "again"
    assert main(["dataset", *ARGS, "--out", str(again)]) == 0
    index = json.loads((dataset / "recording.json").read_text())
    assert index["schema"] == "chameleon.recording/1" and len(index["captures"]) == 4
    for name in index["captures"]:
        for f in ("left.png", "right.png", "left_mask.png", "capture.json"):
            assert (dataset / name / f).read_bytes() == (again / name / f).read_bytes()
    rig = ReplayRig(dataset)
    stamps = [rig.capture()["left"].stamp_s for _ in range(len(rig))]
    assert stamps == sorted(stamps)


def test_views_differ_and_truth_matches_masks(dataset):
    index = json.loads((dataset / "recording.json").read_text())
    positions = []
    for name in index["captures"]:
        doc = json.loads((dataset / name / "capture.json").read_text())
        positions.append(doc["target"]["position_world_m"])
        for side in ("left", "right"):
            t = doc["cameras"][side]["target"]
            mask = cv2.imread(str(dataset / name / f"{side}_mask.png"), cv2.IMREAD_UNCHANGED)
            assert t["visible"] == bool(mask.any())
            if t["visible"]:
                ys, xs = np.nonzero(mask)
                assert t["bbox_px"] == [xs.min(), ys.min(), xs.max(), ys.max()]
    assert len({tuple(p) for p in positions}) == 4


def test_perceive_runs_on_every_capture(dataset):
    assert main(["perceive", str(dataset)]) == 0
    index = json.loads((dataset / "recording.json").read_text())
    for name in index["captures"]:
        doc = json.loads((dataset / name / "perception.json").read_text())
        assert doc["schema"] == "chameleon.perception/1"


@pytest.mark.parametrize(
    "extra, words",
    [
        (["--views", "0"], ["--views", "0"]),
        (["--distance-m", "9,3"], ["--distance-m", "9,3"]),
        (["--focal-mm", "80"], ["80", "6..36"]),
        (["--scene", "moon"], ["moon"]),
    ],
)
def test_bad_input_writes_nothing(tmp_path, capsys, extra, words):
    out = tmp_path / "o"
    assert main(["dataset", *ARGS, *extra, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    for w in words:
        assert w in err, err
    assert not out.exists()


def test_refuses_a_non_empty_directory(dataset, capsys):
    before = (dataset / "recording.json").read_text()
    assert main(["dataset", *ARGS, "--out", str(dataset)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (dataset / "recording.json").read_text() == before


def test_blender_backend_dataset(tmp_path):
    out = tmp_path / "b"
    assert (
        main(
            [
                "dataset",
                "--scene",
                "sand",
                "--backend",
                "blender",
                "--preset",
                "draft",
                "--resolution",
                "320x240",
                "--views",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    doc = json.loads((out / "000000" / "capture.json").read_text())
    assert doc["backend"] == "blender" and doc["cameras"]["left"]["target"]["visible"]


def test_distortion_and_a_file_as_out_are_refused(tmp_path, capsys):
    rig = tmp_path / "rig.toml"
    rig.write_text("[sensor]\ndistortion = [0.1, 0, 0, 0, 0]\n")
    assert main(["dataset", *ARGS, "--rig", str(rig), "--out", str(tmp_path / "d")]) == 2
    assert "distortion" in capsys.readouterr().err
    f = tmp_path / "file"
    f.write_text("keep me")
    assert main(["dataset", *ARGS, "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_aim_offsets_follow_the_zoom(tmp_path, capsys):
    """At long focus the default offsets shrink with the field of view: the target stays
    in view (fixed 14 x 9 deg offsets left it out of 3 images in 4 at 36 mm)."""
    out = tmp_path / "tele"
    assert main(["dataset", *ARGS, "--views", "6", "--focal-mm", "36", "--out", str(out)]) == 0
    index = json.loads((out / "recording.json").read_text())
    seen = sum(
        json.loads((out / n / "capture.json").read_text())["cameras"][s]["target"]["visible"]
        for n in index["captures"]
        for s in ("left", "right")
    )
    assert seen >= 10
