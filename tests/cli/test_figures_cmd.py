"""`chameleon figures`: the quick measuring run writes a results file the check accepts."""

import json

import pytest

from cli.main import main


@pytest.mark.slow
def test_quick_figures_run_writes_stamped_figures_and_the_check_reads_them(tmp_path, capsys):
    assert main(["figures", "--quick", "--group", "mission", "--root", str(tmp_path)]) == 0
    doc = json.loads((tmp_path / "docs" / "results.json").read_text())
    g = doc["groups"]["mission"]
    assert g["stamp"]["quick"] is True and g["stamp"]["cores"] >= 1
    names = set(g["figures"])
    for profile in ("ideal", "realistic"):  # quick: the flat scene under two profiles
        for fig in ("detection.bearing_deg", "alignment.heading_deg", "tracking.world_m_rms"):
            assert f"mission.flat.{profile}.{fig}" in names
    f = g["figures"]["mission.flat.realistic.tracking.refined_px_rms"]
    assert f["profile"] == "realistic" and "--scene flat --realism realistic" in f["command"]
    # a page that quotes one figure rightly passes the check; a stale quote fails it
    fig = g["figures"]["mission.flat.ideal.tracking.world_m_rms"]
    text = f"{fig['value']:.{fig['digits']}f} {fig['unit']}"
    page = tmp_path / "docs" / "page.md"
    page.write_text(
        f"world error <!--fig mission.flat.ideal.tracking.world_m_rms-->{text}<!--/fig-->\n"
    )
    capsys.readouterr()
    assert main(["figures", "--check", "--root", str(tmp_path)]) == 0
    page.write_text(
        "world error <!--fig mission.flat.ideal.tracking.world_m_rms-->9.999 m<!--/fig-->\n"
    )
    assert main(["figures", "--check", "--root", str(tmp_path)]) == 1
    assert "quoted as '9.999 m'" in capsys.readouterr().err
