"""The search experiment's library: seeded placements, and the summary's records against
an independent recount (the statistics module) of hand-made rows."""

from __future__ import annotations

import math
import statistics

import pytest

from evaluation.experiment import METRICS, metric_record, placements, summarise
from synth.scene import compile_scene, load_scene


def test_placements_are_seeded_and_hidden_ones_lie_behind_an_object():
    sc = compile_scene(load_scene("flat"), 0)
    a, b = placements(sc, 8, 3), placements(sc, 8, 3)
    assert a == b and placements(sc, 8, 4) != a
    for p in a:
        x, y = p["xy_m"]
        if p["kind"] == "hidden":
            # some object lies near the line of sight, nearer to the robot than the target
            r = math.hypot(x, y)
            assert any(
                0 < (q[0] * x + q[1] * y) / r < r and abs(q[0] * y - q[1] * x) / r < rad + 0.35
                for q, rad in sc.occluder_spheres
                if rad >= 0.15
            )
        else:
            assert abs(math.degrees(math.atan2(-y, x))) <= 80.0


def _row(mode, scene, detected, k):
    row = {m: float(k + i) for i, m in enumerate(METRICS)}
    return {"mode": mode, "scene": scene, "detected": detected, **row}


def test_summary_records_are_the_stats_record_with_the_spread_beside_it():
    rows = [_row("negative", "flat", True, k) for k in (1, 2, 7)]
    rows += [_row("negative", "sand", False, 100), _row("synchronous", "flat", True, 4)]
    rows[1]["bearing_error_deg"] = None  # detected, but no truth to score it: not counted
    s = summarise(rows)
    neg = s["modes"]["negative"]
    assert (neg["trials"], neg["detected"], neg["detection_rate"]) == (4, 3, 0.75)
    images = [r["images"] for r in rows[:3]]  # the detected ones only
    rec = neg["images"]
    assert rec["n"] == 3 and rec["max"] == max(images)
    assert rec["mean"] == pytest.approx(statistics.fmean(images))
    assert rec["median"] == pytest.approx(statistics.median(images))
    assert rec["std"] == pytest.approx(statistics.pstdev(images))
    assert rec["rms"] == pytest.approx(math.sqrt(statistics.fmean(v * v for v in images)))
    assert neg["bearing_error_deg"]["n"] == 2
    assert s["by_scene"]["sand"]["negative"]["images"]["n"] == 0
    assert s["by_scene"]["sand"]["negative"]["images"]["std"] is None
    syn = s["modes"]["synchronous"]["images"]["mean"]
    assert s["negative_over_synchronous"]["images"] == pytest.approx(rec["mean"] / syn)
    empty = {"n": 0, "rms": None, "mean": None, "median": None, "p95": None, "max": None}
    assert metric_record([]) == {**empty, "std": None}
