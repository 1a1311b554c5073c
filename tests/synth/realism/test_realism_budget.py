"""`chameleon budget` end to end on one trial: JSON (no NaN) with every source and figure,
the plot, and the ideal case's stereo world error within what a detection pixel allows."""

import json

import pytest

from cli.main import main


@pytest.mark.slow
def test_budget_one_trial(tmp_path, capsys):
    out = tmp_path / "b"
    assert main(["budget", "--scene", "flat", "--trials", "1", "--out", str(out)]) == 0
    doc = json.loads((out / "budget.json").read_text())
    assert doc["schema"] == "chameleon.budget/1" and doc["trials"] == 1
    from tests.docs.schema_check import assert_conforms, assert_rejects

    assert_conforms(doc, "budget")
    assert_rejects(doc, "budget", ["sources", "ideal", "bearing_deg", "p95"], delete=True)
    src = doc["sources"]
    assert list(src)[0] == "ideal" and list(src)[-1] == "all"
    assert {"joints", "commands", "lens", "calibration", "exposure", "body"} <= set(src)
    for figs in src.values():
        assert set(figs) == {
            "bearing_deg", "range_pct", "world_m", "filter_px", "refined_px",
            "world_after_drive_m",
        }  # fmt: skip
    assert src["ideal"]["world_m"]["n"] == 1 and src["ideal"]["world_m"]["rms"] < 0.5
    # one trial: every statistic of a single value is that value
    w = src["ideal"]["world_m"]
    assert w["rms"] == pytest.approx(w["max"]) == w["mean"] == w["median"] == w["p95"]
    # slip and drift move the target's world position after the drive, not before it
    assert src["body"]["world_m"] == src["ideal"]["world_m"]
    assert src["body"]["world_after_drive_m"]["rms"] > src["ideal"]["world_after_drive_m"]["rms"]
    assert (out / "budget.png").stat().st_size > 1000
    assert "calibration" in capsys.readouterr().out


def test_budget_bad_input_exits_2(tmp_path, capsys):
    assert main(["budget", "--trials", "0", "--out", str(tmp_path / "x")]) == 2
    assert "--trials" in capsys.readouterr().err
    assert main(["budget", "--sources", "optics", "--out", str(tmp_path / "x")]) == 2
    assert "--sources 'optics'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
