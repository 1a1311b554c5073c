"""`chameleon bench`, in-process through cli.main.main (one timed capture per case)."""

import json

import cv2
import pytest

import cli.main as cli_main


def test_render_section_json_shape_and_side_by_side(tmp_path, capsys):
    out = tmp_path / "bench"
    rc = cli_main.main(["bench", "--frames", "1", "--resolutions", "320x240", "--out", str(out)])
    printed, _ = capsys.readouterr()
    assert rc == 0
    result = json.loads(printed)
    assert json.loads((out / "bench.json").read_text()) == result
    row = result["render"]["320x240"]
    for key in ("ms_per_frame", "peer_ms_per_frame", "backend_ms_per_frame", "speedup"):
        assert row[key] > 0
    assert row["frames"] == 2  # one stereo capture
    sheet = cv2.imread(str(out / "fast_vs_lit.png"))
    assert sheet.shape[1] == 2 * 640 + 8 and sheet.shape[0] > 480


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--resolutions", "300x200"], "300x200"),
        (["--frames", "0"], "--frames"),
        (["--sections", "nope"], "render"),
        (["--scene", "nope"], "nope"),
    ],
)
def test_bad_input_exits_2_and_writes_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "bench"
    rc = cli_main.main(["bench", "--out", str(out), *argv])
    _, err = capsys.readouterr()
    assert rc == 2 and message in err
    assert not out.exists()


@pytest.mark.slow
def test_blender_section_keeps_stdout_pure_json(tmp_path, capfd):
    """Cycles logs to the process's stdout; the bench must still print only JSON there."""
    out = tmp_path / "bench"
    argv = [
        "bench",
        "--sections",
        "blender",
        "--resolutions",
        "320x240",
        "--blender-frames",
        "1",
        "--blender-batch",
        "0",
        "--out",
        str(out),
    ]
    assert cli_main.main(argv) == 0
    printed, _ = capfd.readouterr()
    row = json.loads(printed)["blender"]["320x240"]
    for key in ("draft_s_per_frame", "validation_s_per_frame", "bare_s_per_frame"):
        assert row[key] > 0
    assert json.loads((out / "bench.json").read_text())["blender"]["320x240"] == row


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--blender-frames", "0"], "--blender-frames"),
        (["--blender-batch", "-5"], "--blender-batch"),
        (["--sections", "blender", "--scene", "nope"], "nope"),
        (["--seed", "-2"], "non-negative"),
    ],
)
def test_more_bad_input_exits_2(tmp_path, capsys, argv, message):
    out = tmp_path / "bench"
    assert cli_main.main(["bench", *argv, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()
