"""report.html opened in a real headless Chromium (Debian's chromium-headless-shell
through Playwright): the figures render, the evaluation table's numbers are mission.json's,
and the page asks nothing of the network."""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

import cli.main as cli_main

pytest.importorskip("playwright.sync_api")


def _chromium() -> str | None:
    for name in ("chromium-headless-shell", "chromium"):
        p = shutil.which(name)
        if p:
            return p
    try:
        out = subprocess.run(
            ["dpkg", "-L", "chromium-headless-shell"], capture_output=True, text=True, check=False
        ).stdout
    except OSError:
        return None
    for line in out.splitlines():
        if line.endswith("/headless_shell") or line.endswith("/chromium-headless-shell"):
            return line
    return None


CHROMIUM = _chromium()


def _get(doc, dotted):
    v = doc
    for k in dotted.split("."):
        v = v[int(k)] if isinstance(v, list) else v[k]
    return v


@pytest.fixture(scope="module")
def mission_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("mission")
    rc = cli_main.main(
        ["mission", "--scene", "flat", "--frames", "12", "--no-progress", "--out", str(out)]
    )
    assert rc == 0
    return out


@pytest.mark.slow
@pytest.mark.skipif(CHROMIUM is None, reason="chromium-headless-shell is not installed")
def test_report_renders_offline_and_matches_the_json(mission_dir):
    from playwright.sync_api import sync_playwright

    doc = json.loads((mission_dir / "mission.json").read_text())
    url = (mission_dir / "report.html").resolve().as_uri()
    requests: list[str] = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        page = browser.new_page()
        page.on("request", lambda r: requests.append(r.url))

        def guard(route):
            if route.request.url == url or route.request.url.startswith("data:"):
                route.continue_()
            else:
                route.abort()

        page.route("**/*", guard)
        page.goto(url)
        page.wait_for_load_state("load")
        sizes = page.eval_on_selector_all(
            "img", "els => els.map(e => [e.alt, e.complete, e.naturalWidth, e.naturalHeight])"
        )
        cells = page.eval_on_selector_all(
            "td[data-key]", "els => els.map(e => [e.dataset.key, e.textContent])"
        )
        browser.close()
    # the figures: timeline, joints, zoom/tracking, footprints, and key frames of both eyes
    alts = [a for a, *_ in sizes]
    for want in ("phase timeline", "joint angles", "zoom", "scan footprints"):
        assert want in alts
    assert sum("left eye" in a for a in alts) >= 2 and sum("right eye" in a for a in alts) >= 2
    assert all(ok and w > 0 and h > 0 for _, ok, w, h in sizes), sizes
    # the table: every number shown is the JSON's (6 significant digits shown)
    assert len(cells) >= 10
    numbers = 0
    for key, text in cells:
        v = _get(doc, key)
        if isinstance(v, bool) or v is None or isinstance(v, str):
            assert text == str(v)
        else:
            numbers += 1
            assert float(text) == pytest.approx(v, rel=1e-5, abs=1e-9), key
    assert numbers >= 8
    # nothing but the page itself (images are inline data: URLs)
    assert [r for r in requests if r != url and not r.startswith("data:")] == []


def test_telemetry_csv_has_every_frame_and_joint(mission_dir):
    import csv

    doc = json.loads((mission_dir / "mission.json").read_text())
    rows = list(csv.DictReader((mission_dir / "telemetry.csv").open()))
    cols = set(rows[0])
    for c in (
        "neck_pan_deg",
        "left_pan_deg",
        "right_tilt_deg",
        "left_focal_mm",
        "x_m",
        "yaw_deg",
        "pixel_error_px",
        "phase",
        "camera",
    ):
        assert c in cols
    # one row per captured image: scan images + two per look and tracked frame
    track = [r for r in rows if r["phase"] == "TRACK"]
    assert len(track) == 2 * len(doc["mission"]["track"])
    scan_images = sum(s["images"] for s in doc["mission"]["searches"])
    assert sum(r["phase"] == "SEARCH" for r in rows) == scan_images
    errs = [float(r["pixel_error_px"]) for r in track if r["pixel_error_px"]]
    assert errs and max(errs) == pytest.approx(
        doc["evaluation"]["tracking"]["refined_px"]["max"], abs=1e-3
    )
