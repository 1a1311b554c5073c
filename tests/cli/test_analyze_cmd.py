"""`chameleon analyze fov|search`, in-process, into tmp_path."""

import json

import cli.main as cli_main
from tests.figure_bands import check


def _png(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, path


def test_analyze_fov_reproduces_the_papers_finding(tmp_path, capsys):
    assert cli_main.main(["analyze", "fov", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "fov_study.json").read_text())
    for key, sign in (("overlap", "negative"), ("merge", "positive")):
        assert d["fov"][key]["dominant"] == "outward"
        share = d["outward_share_percent"][key]
        assert share["sign"] == sign
        check(f"analyze_fov.{key}.outward_share_pct", share["ours_ss"])
    assert d["checks"]["fov_radii_max_abs_diff_m"] < 1e-7
    assert d["checks"]["resolution_sync_max_rel_diff"] < 1e-6
    # the resolution conclusions: finer with larger f, smaller pixel and smaller z
    neg = d["resolution"]["full"]["negative"]
    for resp in ("dX", "dZ"):
        f = neg[resp]["factors"]
        assert f["f"]["sign"] == "negative" and f["pixel"]["sign"] == "positive"
        assert f["z"]["sign"] == "positive"
    assert neg["dZ"]["factors"]["x"]["sign"] == "negative"  # dZ improves with |x|
    for name in (
        "fov_surfaces",
        "fov_main_effects",
        "fov_pareto",
        "resolution_surfaces",
        "resolution_main_effects",
        "resolution_pareto",
    ):
        _png(tmp_path / f"{name}.png")
    assert "paper 68 %" in capsys.readouterr().out


def test_analyze_search(tmp_path, capsys):
    rc = cli_main.main(
        [
            "analyze",
            "search",
            "--out",
            str(tmp_path),
            "--roi-widths-deg",
            "60,160,300",
            "--focal-mm",
            "6,12",
        ]
    )
    assert rc == 0
    d = json.loads((tmp_path / "search_sweep.json").read_text())
    assert len(d["sweep"]) == 6
    for row in d["sweep"]:
        neg, syn = row["negative"], row["synchronous"]
        assert syn["rotations"] >= 2 * neg["rotations"] - neg["rows"]
        assert syn["images"] >= neg["images"]
    ex = d["example"]
    assert (ex["negative"]["positions"], ex["negative"]["images"]) == (2, 4)
    assert (ex["synchronous"]["positions"], ex["synchronous"]["images"]) == (4, 8)
    _png(tmp_path / "search_sweep.png")
    _png(tmp_path / "search_footprint.png")


def test_analyze_errors(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert cli_main.main(["analyze", "fov", "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert cli_main.main(["analyze", "search", "--out", str(tmp_path), "--focal-mm", "99"]) == 2
    assert "lens range" in capsys.readouterr().err
