"""--target-path files: both forms against hand-computed positions, and bad files named."""

from __future__ import annotations

import json
import math

import pytest

from evaluation.errors import InputError
from evaluation.target_path import load_target_path


def _write(tmp_path, doc) -> str:
    p = tmp_path / "path.json"
    p.write_text(json.dumps(doc) if not isinstance(doc, str) else doc)
    return str(p)


def test_waypoints_interpolate_linearly_and_rest_at_the_ends(tmp_path):
    f = load_target_path(_write(tmp_path, {"waypoints": [[2, 4, 0], [6, 4, 2], [8, 3, 2]]}))
    assert f(0.0) == (4.0, 0.0)  # rests at the first until its time
    assert f(4.0) == pytest.approx((4.0, 1.0))
    assert f(7.0) == pytest.approx((3.5, 2.0))
    assert f(100.0) == (3.0, 2.0)


def test_speed_profile_turns_and_stops(tmp_path):
    doc = {
        "start_xy_m": [1.0, 0.0],
        "heading_deg": 90,
        "segments": [
            {"duration_s": 2, "speed_m_s": 0.5},
            {"duration_s": 1, "speed_m_s": 0.0},
            # a quarter circle left: radius v / w = 0.4 / (pi/2 / 3) m
            {"duration_s": 3, "speed_m_s": 0.4, "turn_deg_s": 30},
        ],
    }
    f = load_target_path(_write(tmp_path, doc))
    assert f(2.0) == pytest.approx((1.0, 1.0))
    assert f(3.0) == pytest.approx((1.0, 1.0))
    r = 0.4 / math.radians(30)
    # heading +y turning left by 90 deg: the centre lies at -x of the start of the arc
    assert f(6.0) == pytest.approx((1.0 - r, 1.0 + r), abs=1e-4)
    assert f(60.0) == pytest.approx(f(6.0))


@pytest.mark.parametrize(
    ("doc", "msg"),
    [
        ("{not json", "not valid JSON"),
        ({"waypoints": [[0, 0, 0]], "segments": []}, "exactly one of"),
        ({"waypoints": [[0, 0, 0], [1, 2, 0]]}, "at most 0.5 m/s"),
        ({"waypoints": [[0, 0, 0], [0, 0.1, 0]]}, "waypoints[1][0] times must increase"),
        ({"waypoints": [[0, 0]]}, "waypoints[0] must be [t_s, x_m, y_m]"),
        (
            {"start_xy_m": [0, 0], "segments": [{"duration_s": 1, "speed_m_s": 0.9}]},
            "segments[0].speed_m_s must lie in 0..0.5",
        ),
        (
            {"start_xy_m": [0, 0], "segments": [{"duration_s": 1, "sped_m_s": 0.1}]},
            "segments[0].sped_m_s is not a segment key",
        ),
        ({"waypoints": [[0, 0, 0]], "speed": 1}, "speed is not a key"),
    ],
)
def test_bad_files_are_named(tmp_path, doc, msg):
    path = _write(tmp_path, doc)
    with pytest.raises(InputError) as e:
        load_target_path(path)
    assert msg in str(e.value) and str(path) in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        load_target_path(tmp_path / "nope.json")
