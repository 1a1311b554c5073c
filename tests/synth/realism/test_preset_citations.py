"""Every number of the pessimistic preset cites its source or says it is an assumption,
and each cited number is the value its comment derives (read from the file's text, not
through the profile loader)."""

import re
import tomllib

import pytest

from synth.realism.profile import PRESET_DIR, load_realism

_KEY = re.compile(r"^([a-z_0-9]+)\s*=\s*(.+)$")
_CITED = re.compile(r"->\s*([-+]?\d+(?:\.\d+)?)\s*$")


def _keys_with_comments(text: str):
    """(section, key, value text, its comment block): the comment lines above a key, which
    also stand for the keys that follow it up to a blank line or the next comment."""
    section, block, after_key = "", [], False
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            section, block, after_key = s.strip("[]"), [], False
        elif s.startswith("#"):
            if after_key:
                block, after_key = [], False
            block.append(s.lstrip("# "))
        elif not s:
            block, after_key = [], False
        else:
            m = _KEY.match(s)
            assert m, line
            yield section, m.group(1), m.group(2), list(block)
            after_key = m.group(1) != "enabled"


def _comment_of(block: list[str]) -> str:
    return " ".join(block)


def test_every_pessimistic_number_cites_a_source_or_says_assumption():
    text = (PRESET_DIR / "pessimistic.toml").read_text()
    checked = 0
    for section, key, value, block in _keys_with_comments(text):
        if key in ("enabled", "unit_seed") or key.startswith("blur_"):
            continue  # switches and the blur approximation's settings, not error figures
        comment = _comment_of(block)
        where = f"pessimistic.toml [{section}] {key}"
        if "cite:" in comment:
            m = _CITED.search(comment)
            assert m, f"{where}: a cite: comment must end '-> VALUE'"
            cited = float(m.group(1))
            assert float(value) == pytest.approx(cited, rel=1e-3, abs=1e-9), (
                f"{where} = {value} but its comment derives {cited}"
            )
            assert re.search(r"cite: .+:", comment), f"{where}: name the source and its figure"
        else:
            assert "assumption" in comment, f"{where}: cite a source or say 'assumption'"
        checked += 1
    assert checked >= 40  # every number of every source


def test_the_cited_derivations_by_hand():
    p = load_realism("pessimistic")
    # VISCA: 4 frames at 30 fps per inquiry, two inquiries a cycle
    assert p.joints.left_head_poll_hz == pytest.approx(1 / (2 * 4 / 30), rel=1e-3)
    # VISCA counts: 0xF670 is -2448 as a signed 16-bit number, for -170 deg
    assert 0xF670 - 0x10000 == -2448
    assert tomllib.loads((PRESET_DIR / "pessimistic.toml").read_text())["joints"][
        "pan_tilt_quantum_deg"
    ] == pytest.approx(170 / 2448, rel=1e-3)
    # the zoom curve reaches twice the wide focal length (12 mm) at 37.6 % of its range
    b, lo, hi, q = p.lens.curve_bow, 6.0, 36.0, 0.376
    assert (1 - b) * (lo + q * (hi - lo)) + b * lo * (hi / lo) ** q == pytest.approx(12.0, abs=0.01)
    # -9.7 % distortion at the corner radius 0.43: k1 r^2
    assert p.lens.distortion_k1 * 0.43**2 == pytest.approx(-0.097, rel=2e-3)
    # an uncalibrated skid-steer base: the wheel separation over-estimated 1.875x and 1.5x
    assert 1 - p.body.yaw_slip_sand == pytest.approx(1 / 1.875, rel=1e-3)
    assert 1 - p.body.yaw_slip_flat == pytest.approx(1 / 1.5, rel=1e-3)
    # exposure and readout fit one frame period at 30 fps, as the simulated rig requires
    assert p.exposure.exposure_s + p.exposure.readout_s <= 1 / 30 + 1e-9
