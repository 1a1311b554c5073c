"""A small Blender (Cycles) subset of the ground-truth checks: the pipeline, tuned and
learned on pyrender frames, must hold on the photoreal renderer too. Never skipped:
without bpy the backend fails with its install hint."""

import math

import pytest
from perception_renders import big_enough, render_views

from perception.pipeline import Perception

pytestmark = [pytest.mark.blender, pytest.mark.slow]


@pytest.mark.parametrize("scene", ["sand", "flat"])
def test_blender_frames_detection_bearing_and_no_false_detection(scene):
    p = Perception()
    views = render_views(scene, seed=111, n=1, backend="blender", distance_m=(3, 8))
    frames = [f for v in views for f in v.frames.values() if big_enough(f)]
    assert frames
    for f in frames:
        d = p.detect(f)
        t = f.truth.target
        assert d.detected
        err = math.degrees(
            math.hypot(
                d.bearing.azimuth_rad - t.azimuth_rad, d.bearing.elevation_rad - t.elevation_rad
            )
        )
        assert err < 0.3
    empty = render_views(scene, seed=112, n=1, backend="blender", with_target=False)
    assert not any(p.detect(f).detected for v in empty for f in v.frames.values())
