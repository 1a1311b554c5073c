"""A mission longer than the simulator's truth store keeps its detection and alignment
scores: the frames its log names are kept (evaluation.scored_frames with
synth.ground_truth.keep_truth) while the store drops older frames."""

from __future__ import annotations

import json

import cli.main as cli_main
import synth.sim_rig
from synth.ground_truth import TruthStore

#: frames the shrunken store keeps: fewer than the track alone makes (2 eyes x 40 frames)
SMALL = 30


class _SmallStore(TruthStore):
    def __init__(self, max_frames: int = SMALL, max_images: int = 16):
        super().__init__(max_frames, max_images)


def test_detection_and_alignment_scores_outlive_the_truth_store(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(synth.sim_rig, "TruthStore", _SmallStore)
    rc = cli_main.main(
        ["mission", "--scene", "flat", "--frames", "40", "--realism", "ideal"]
        + ["--no-progress", "--out", str(tmp_path)]
    )
    out = capsys.readouterr().out
    assert rc == 0, out
    d = json.loads((tmp_path / "mission.json").read_text())
    m, ev = d["mission"], d["evaluation"]
    # the detecting frame is far older than the newest SMALL frames the store keeps
    last = max(t["seq"][m["detection"]["camera"]] for t in m["track"])
    assert m["detection"]["seq"] < last - SMALL
    e = ev["detection"]["bearing_error_deg"]
    assert abs(e["azimuth"]) < 0.3 and abs(e["elevation"]) < 0.3
    assert abs(ev["alignment"]["body_error_deg"]) < 1.0
