"""The results file and the docs' check against it (evaluation.results)."""

import json

import pytest

from evaluation.measurements import mission_figures
from evaluation.results import (
    SCHEMA,
    Figure,
    all_figures,
    check_docs,
    put_group,
    read_results,
    requote_docs,
    write_results,
)

STAMP = {"commit": "abc", "cpu_model": "CPU", "cores": 2, "load_1m": 0.5, "date_utc": "now"}


def _doc():
    figs = [
        Figure("mission.flat.ideal.tracking.refined_px_rms", 0.2549, "px", "ideal", "cmd a", 2),
        Figure("bench.frame_ms", 11.04, "ms", None, "cmd b", 1),
    ]
    return put_group({"schema": SCHEMA, "groups": {}}, "g", figs, STAMP)


def test_write_read_and_render(tmp_path):
    doc = _doc()
    j, m = write_results(tmp_path, doc)
    assert read_results(j) == json.loads(j.read_text()) == doc
    md = m.read_text()
    assert "| `mission.flat.ideal.tracking.refined_px_rms` | 0.25 px | ideal | `cmd a` |" in md
    assert "| `bench.frame_ms` | 11.0 ms | - | `cmd b` |" in md
    assert "commit `abc` on CPU (2 cores, load 0.5" in md
    # a second group keeps the first
    doc2 = put_group(doc, "h", [Figure("x.y", 1.0, "s", None, "c")], STAMP)
    assert set(all_figures(doc2)) == {*all_figures(doc), "x.y"}
    with pytest.raises(ValueError, match="not finite"):
        put_group(doc, "h", [Figure("x.y", float("nan"), "s", None, "c")], STAMP)


def test_check_docs_finds_every_kind_of_drift(tmp_path):
    page = tmp_path / "p.md"
    page.write_text(
        "\n".join(
            [
                "refined <!--fig mission.flat.ideal.tracking.refined_px_rms-->0.25 px<!--/fig-->",
                "stale <!--fig bench.frame_ms-->12.0 ms<!--/fig-->",
                "gone <!--fig no.such.figure-->1.00 m<!--/fig-->",
                "a bare figure of 0.43 deg in prose",
                "a setting: a 0.30 m ball <!--not-a-figure-->",
                "a flag `--search-budget-s 2.5 s` in code",
                "```",
                "wrote 3.25 px in a code block",
                "```",
            ]
        )
    )
    problems = check_docs([page], _doc())
    assert len(problems) == 3, problems
    assert (
        "p.md:2: bench.frame_ms quoted as '12.0 ms', the results file says '11.0 ms'"
        in (problems[0])
    )
    assert "p.md:3: figure no.such.figure is not in the results file" in problems[1]
    assert "p.md:4: '0.43 deg' looks like a measured figure" in problems[2]


def test_mission_figures_read_mission_json():
    doc = {
        "evaluation": {
            "detection": {"bearing_error_deg": {"angle": 0.2, "azimuth": 0.1}},
            "alignment": {"body_error_deg": -0.39},
            "tracking": {"refined_px": {"rms": 0.39}, "world_m": None},
        },
        "benchmark": {"rig_per_wall": 3.2},
    }
    figs = {f.name: f for f in mission_figures(doc, "m", "realistic", "cmd")}
    assert figs["m.detection.bearing_deg"].value == 0.2
    assert figs["m.alignment.heading_deg"].value == 0.39  # the magnitude
    assert figs["m.tracking.refined_px_rms"].text() == "0.39 px"
    assert "m.tracking.world_m_rms" not in figs  # no figure where the file has none
    assert figs["m.speed_rig_per_wall"].profile == "realistic"


def test_requote_rewrites_marks_to_the_files_values(tmp_path):
    page = tmp_path / "p.md"
    page.write_text(
        "a <!--fig bench.frame_ms-->12.0 ms<!--/fig--> b <!--fig gone-->1 m<!--/fig-->\n"
    )
    assert requote_docs([page], _doc()) == [page]
    assert page.read_text() == (
        "a <!--fig bench.frame_ms-->11.0 ms<!--/fig--> b <!--fig gone-->1 m<!--/fig-->\n"
    )
    assert requote_docs([page], _doc()) == []  # nothing more to change
    assert check_docs([page], _doc()) == [f"{page}:1: figure gone is not in the results file"]
