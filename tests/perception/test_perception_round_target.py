"""The centre of a partly hidden ball from the circle its visible outline lies on
(`perception.round_target.arc_circle`), on pixel discs drawn by hand (a pixel is the
ball's when its centre is within the radius) and hidden by boxes, slanted edges and the
image border, against the disc's known centre."""

import math

import numpy as np
import pytest

from perception.round_target import arc_circle, cut_disc_centre, outline_points

SHAPE = (100, 120)  # rows, columns
CX, CY = 60.3, 50.6


def _disc(r: float, cx: float = CX, cy: float = CY) -> np.ndarray:
    yy, xx = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    return np.hypot(xx - cx, yy - cy) <= r


def _hidden(r: float, how: str) -> np.ndarray:
    """The disc of radius r at (CX, CY) with part of it hidden `how`."""
    yy, xx = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    u, v = xx - CX, yy - CY
    hide = {
        # a box's top-left corner in front of the ball's lower right quarter
        "box corner": (u > -0.2 * r) & (v > 0.1 * r),
        # a slanted edge (a dune's flank) across the lower part, 30 deg from level
        "slanted edge": v * math.cos(math.radians(30)) + u * math.sin(math.radians(30)) > 0.2 * r,
        # a box in front of all but a sliver on the left: less than half the ball shows
        "sliver": u > -0.55 * r,
        # a box below, only a cap above it shows
        "cap": v > -0.55 * r,
        # a thin post in front of the middle
        "post": np.abs(u - 0.1 * r) < 0.25 * r,
    }[how]
    return _disc(r) & ~hide


def _err(c) -> float:
    return math.hypot(c[0] - CX, c[1] - CY)


def _centroid_err(m: np.ndarray) -> float:
    ys, xs = np.nonzero(m)
    return _err((xs.mean(), ys.mean()))


def test_a_whole_disc_gives_its_centre():
    for r in (4.0, 6.0, 10.0, 25.0):
        a = arc_circle(outline_points(_disc(r)), SHAPE[::-1])
        # measured at most 0.14 px (r = 4); margin 0.1
        assert a is not None and _err(a.center_px) < 0.25, (r, a)
        # outline pixel centres lie about half a pixel inside the disc's edge
        assert abs(a.radius_px - (r - 0.5)) < 0.6


@pytest.mark.parametrize("how", ["box corner", "slanted edge", "sliver", "cap", "post"])
@pytest.mark.parametrize("r", [6.0, 10.0])
def test_a_hidden_disc_gives_its_centre(how, r):
    m = _hidden(r, how)
    a = arc_circle(outline_points(m), SHAPE[::-1])
    assert a is not None
    # measured at most 0.87 px over these cases (r 6 and 10 px, the worst a cap of a fifth
    # of the ball), 0.5 px margin; the visible part's centroid is 1-7.5 px off
    assert _err(a.center_px) < 1.4, (how, r, a)
    assert _err(a.center_px) < 0.4 * _centroid_err(m) or how == "post"


@pytest.mark.parametrize("how", ["sliver", "cap"])
def test_less_than_half_shown_defeats_the_straight_cut_estimate(how):
    # the cut disc's extent across the cut is a chord, not the diameter, when less than
    # half of the ball shows: the older estimate is off by pixels, the arc's circle is not
    r = 10.0
    m = _hidden(r, how)
    ys, xs = np.nonzero(m)
    bbox = (int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max()))
    old = cut_disc_centre(bbox, outline_points(m))
    a = arc_circle(outline_points(m), SHAPE[::-1])
    assert old is not None and _err(old) > 1.0  # measured 1.8 and 2.1 px
    assert _err(a.center_px) < 0.5 * _err(old)


def test_the_image_border_is_not_the_ball_outline():
    # a disc centred 4 px inside the left border: the border's column of outline points
    # must not count as the ball's
    r, cx = 9.0, 4.3
    m = _disc(r, cx=cx)
    a = arc_circle(outline_points(m), SHAPE[::-1])
    # measured 0.11 px
    assert a is not None and math.hypot(a.center_px[0] - cx, a.center_px[1] - CY) < 0.4


def test_too_few_points_give_no_circle():
    m = np.zeros(SHAPE, bool)
    m[10, 10:12] = True
    assert arc_circle(outline_points(m), SHAPE[::-1]) is None


# -- rendered: balls behind the scenes' objects ------------------------------------------


def _hidden_views(scene: str, n_placements: int = 20):
    """Frames (with truth) of the experiment's hidden placements (every fourth of
    `n_placements`, 1.2-2.5 m behind an object), each eye looking at the ball with a
    random offset, at the search zoom (6 mm), 9 and 12 mm."""
    from perception_renders import capture_with_truth

    from evaluation.experiment import placements
    from synth.ground_truth import TruthRequest
    from synth.scene import compile_scene, load_scene, target_rest_position
    from synth.sim_rig import SimRig
    from synth.views import aim_eyes

    rng = np.random.default_rng(5)
    rig = SimRig(scene=scene, resolution="320x240", seed=0)
    out = []
    try:
        for p in placements(compile_scene(load_scene(scene), 0), n_placements, 0):
            if p["kind"] != "hidden":
                continue
            target = target_rest_position(rig.scene, *p["xy_m"])
            rig.set_target(target)
            for focal in (6.0, 9.0, 12.0):
                offset = np.radians(rng.uniform(-4.0, 4.0, 2))
                aim_eyes(rig, target, offset_rad=tuple(offset), focal_mm=focal)
                req = TruthRequest(target=True, mask=True)
                out.extend(capture_with_truth(rig, request=req).values())
    finally:
        rig.close()
    return out


@pytest.mark.slow
@pytest.mark.parametrize("scene", ["flat", "sand"])
def test_rendered_hidden_balls_are_centred_on_their_circle(scene):
    from perception.pipeline import Perception

    perception = Perception()
    errs, visible_part, missed = [], [], 0
    for f in _hidden_views(scene):
        t = f.truth.target
        if not (t.visible and 0.1 <= t.visible_fraction < 0.95):
            continue
        x0, y0, x1, y1 = t.bbox_px
        if x0 <= 0 or y0 <= 0 or x1 >= f.image.shape[1] - 1 or y1 >= f.image.shape[0] - 1:
            continue  # the image border's cut is the scan decision's business
        d = perception.detect(f.without_truth())
        if not d.detected:
            missed += 1
            continue
        errs.append(math.hypot(*np.subtract(d.center_px, t.center_px)))
        ys, xs = np.nonzero(f.truth.mask)  # the visible part's true centroid
        visible_part.append(math.hypot(xs.mean() - t.center_px[0], ys.mean() - t.center_px[1]))
    errs, visible_part = np.array(errs), np.array(visible_part)
    print(
        f"\n{scene}: {len(errs)} partly hidden views; centre error median {np.median(errs):.2f}"
        f" px, max {errs.max():.2f} px (the visible part's centroid: median "
        f"{np.median(visible_part):.2f} px, max {visible_part.max():.2f} px); {missed} missed"
    )
    assert len(errs) >= 6 and missed <= 0.1 * (len(errs) + missed)
    # measured median / max 0.36 / 1.38 px (flat, 29 views) and 0.45 / 0.91 px (sand, 9);
    # the visible part's extent gave 1.47 / 5.71 and 0.66 / 1.92 px. Margin 0.35 / 0.6 px
    assert errs.max() < 2.0 and np.median(errs) < 0.8
    # the visible part's own centroid is 4-6 px off in the median
    assert np.median(errs) < 0.2 * np.median(visible_part)


def _brute_longest_run(on, max_gap):
    """Longest stretch of a closed sequence whose gaps of off points are <= max_gap,
    from every start, counting the points it spans (first and last on)."""
    n = len(on)
    if not any(on):
        return 0
    best = 0
    for s in range(n):
        if not on[s]:
            continue
        end, gap = s, 0
        for k in range(1, n):
            if on[(s + k) % n]:
                end, gap = s + k, 0
            else:
                gap += 1
                if gap > max_gap:
                    break
        else:
            return n  # every gap bridged all the way round
        best = max(best, end - s + 1)
    return best


def test_longest_run_against_a_brute_force():
    from perception.round_target import longest_run

    rng = np.random.default_rng(3)
    for _ in range(300):
        n = int(rng.integers(1, 40))
        on = rng.random(n) < rng.uniform(0.1, 0.95)
        for gap in (0, 1, 2, 4):
            assert longest_run(on, gap) == _brute_longest_run(list(on), gap), (on, gap)


def _polygon(points) -> np.ndarray:
    import cv2

    m = np.zeros(SHAPE, np.uint8)
    cv2.fillPoly(m, [np.round(np.array(points)).astype(np.int32)], 1)
    return m > 0


def _box_silhouette(s: float, yaw_deg: float) -> np.ndarray:
    """A cube of edge s px seen a little from above: its top face a band over its sides."""
    a = math.radians(yaw_deg)
    w1, w2, t = s * math.cos(a), s * math.sin(a), 0.35 * s
    half = (w1 + w2) / 2
    pts = [(-half, -s / 2), (-half + w2, -s / 2 - t), (half, -s / 2 - t), (half, s / 2)]
    pts += [(half - w2, s / 2), (-half, s / 2)]
    return _polygon([(CX + u, CY + v) for u, v in pts])


def test_a_balls_rim_runs_along_its_circle_and_a_boxs_outline_does_not():
    """What tells a ball from a box where the model is not known to be round
    (`perception.pipeline.DISC_ARC_MIN`, 0.14 of the circumference): measured 0.28-0.69
    on the hidden discs here (6-25 px radius), at most 0.108 on boxes 20-60 px across.
    Smaller boxes are pixelated enough for a corner to run along a circle as far (12 px:
    up to 0.30), as the pipeline's docstring says."""
    from perception.pipeline import DISC_ARC_MIN

    for how in ["box corner", "slanted edge", "sliver", "cap", "post"]:
        for r in (6.0, 10.0, 25.0):
            a = arc_circle(outline_points(_hidden(r, how)), SHAPE[::-1])
            assert a.arc_fraction > 0.2 > DISC_ARC_MIN, (how, r, a)
    for s in (20, 30, 40, 60):
        for yaw in (0, 10, 20, 30, 45):
            a = arc_circle(outline_points(_box_silhouette(s, yaw)), SHAPE[::-1])
            assert a is None or a.arc_fraction < DISC_ARC_MIN, (s, yaw, a)
