"""Lens distortion, rolling shutter and motion blur drawn by synth.realism.warp, checked
against OpenCV's projection (cv2.projectPoints / cv2.undistortPoints) and against renders
made at every sub-exposure time."""

import math

import cv2
import numpy as np
import pytest
from hand_scene import TARGET_RADIUS_M, camera, yawed

from hw.optics import Intrinsics
from hw.transforms import invert_T, make_T
from synth.backend import RenderView
from synth.realism.warp import plan_frame, plan_warp, render_warped, undistort_normalised

PIXEL_UM = {"320x240": 12.8, "640x480": 6.4}


def _intr(resolution, focal_mm, dist, offset=(2.3, -1.7)) -> Intrinsics:
    w, h = (int(v) for v in resolution.split("x"))
    pm = PIXEL_UM[resolution] * 1e-6
    f = focal_mm * 1e-3 / pm
    return Intrinsics(
        w, h, f, f, (w - 1) / 2 + offset[0], (h - 1) / 2 + offset[1], focal_mm, pm, dist
    )


def _project(T_wc, K: Intrinsics, p) -> np.ndarray:
    T_cw = invert_T(T_wc)
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    uv, _ = cv2.projectPoints(
        np.asarray(p, float)[None], rvec, T_cw[:3, 3], K.K, np.asarray(K.dist)
    )
    return uv.ravel()


def _point_at_distorted_pixel(T_wc, K: Intrinsics, uv, distance) -> np.ndarray:
    n = cv2.undistortPointsIter(
        np.asarray(uv, float).reshape(1, 1, 2),
        K.K,
        np.asarray(K.dist),
        None,
        None,
        (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-14),
    ).ravel()
    ray = np.array([n[0], n[1], 1.0])
    ray /= np.linalg.norm(ray)
    return T_wc[:3, :3] @ (ray * distance) + T_wc[:3, 3]


def test_undistortion_inverts_opencv_projection():
    K = _intr("640x480", 6.0, (-0.08, 0.02, 0.0, 0.0, 0.004))
    x, y = undistort_normalised(K)
    pts = np.ascontiguousarray(np.stack([x.ravel(), y.ravel(), np.ones(x.size)], 1)[::97])
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K.K, np.asarray(K.dist))
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    grid = np.stack([u.ravel(), v.ravel()], 1)[::97]
    assert np.abs(uv.reshape(-1, 2) - grid).max() < 1e-6


def test_a_lens_that_folds_the_image_over_is_refused():
    # r (1 - 2 r^2) peaks at r_d = 0.27, short of this view's corners (r_d ~ 0.43)
    with pytest.raises(ValueError, match="folds the image over"):
        undistort_normalised(_intr("640x480", 6.0, (-2.0, 0.0, 0.0, 0.0, 0.0)))


@pytest.mark.parametrize("resolution", ["320x240", "640x480"])
@pytest.mark.parametrize(
    "dist", [(-0.05, 0.0, 0, 0, 0), (-0.12, 0.03, 0, 0, 0), (0.06, 0.0, 0, 0, 0)]
)
def test_distorted_render_lands_where_projectpoints_says(hand_backend, resolution, dist):
    """With distortion rendered, cv2.projectPoints(K, dist) of the target's centre lands
    on its rendered mask's centroid within 0.3 px, from the centre out to the corners."""
    K = _intr(resolution, 6.0, dist)
    T_wc = camera()
    plan = plan_warp(K)
    assert plan is not None and plan.source.width >= K.width
    radius_px = 8.0
    distance = K.fx * TARGET_RADIUS_M / radius_px
    shifts = []
    for frac in ((0.5, 0.5), (0.06, 0.93), (0.93, 0.07), (0.05, 0.06), (0.94, 0.92)):
        uv_aim = (frac[0] * K.width, frac[1] * K.height)
        c = _point_at_distorted_pixel(T_wc, K, uv_aim, distance)
        out = render_warped(hand_backend, RenderView(T_wc, K, make_T(t=c), want_mask=True), plan)
        assert out.radiance.shape == (K.height, K.width, 3)
        ys, xs = np.nonzero(out.mask)
        assert len(xs) > 120
        expect = _project(T_wc, K, c)
        np.testing.assert_allclose(expect, uv_aim, atol=1e-6)
        err = np.hypot(xs.mean() - expect[0], ys.mean() - expect[1])
        assert err < 0.3, f"{resolution} {dist} at {frac}: centroid off by {err:.3f} px"
        # and distortion did move it: the pinhole projection is elsewhere near the corners
        pin = _project(
            T_wc, Intrinsics(K.width, K.height, K.fx, K.fy, K.cx, K.cy, 6.0, K.pixel_m), c
        )
        shifts.append(np.hypot(*(pin - expect)))
    assert max(shifts) > 1.0  # over three times the tolerance


def test_no_distortion_no_motion_is_the_pinhole_render():
    K = _intr("320x240", 6.0, (0.0,) * 5)
    assert plan_warp(K) is None
    plan, t_ref = plan_frame(K, lambda t: np.eye(3), 0.0, 0.0, 0.0)
    assert plan is None and t_ref == 0.0


def _pan(rate_rad_s, T0):
    """A camera turning about the world's vertical at a constant rate."""
    return lambda t: yawed(T0, rate_rad_s * t)


def test_rolling_shutter_rows_see_their_own_time(hand_backend):
    """A camera panning at 60 deg/s with a 25 ms readout: the target, rendered through the
    rolling-shutter warp, sits where cv2.projectPoints puts it with the camera pose at
    the time its rows were read out (not at the frame's middle)."""
    K = _intr("640x480", 12.0, (0.0,) * 5)
    T0 = camera(roll=0.0)
    rate = math.radians(60.0)
    pose = _pan(rate, T0)
    readout = 0.025
    for v_frac in (0.15, 0.85):
        uv_aim = (0.5 * K.width, v_frac * K.height)
        c = _point_at_distorted_pixel(pose(0.0), K, uv_aim, K.fx * TARGET_RADIUS_M / 8.0)
        plan, t_ref = plan_frame(K, pose, 0.0, 0.0, readout, 1)
        out = render_warped(
            hand_backend, RenderView(pose(t_ref), K, make_T(t=c), want_mask=True), plan
        )
        ys, xs = np.nonzero(out.mask)
        # the rows' time: row v is read at v / H * readout; find the pose where the
        # projection's row matches that time (fixed point, converges in a few steps)
        t = 0.0
        for _ in range(20):
            uv = _project(pose(t), K, c)
            t = uv[1] / K.height * readout
        err = np.hypot(xs.mean() - uv[0], ys.mean() - uv[1])
        assert err < 0.3, f"row {v_frac}: centroid off by {err:.3f} px"
        mid = _project(pose(t_ref), K, c)
        assert abs(mid[0] - uv[0]) > 2.0  # the effect is real at this rate


def _blur_reference(backend, K, pose, c, exposure, n):
    acc = None
    for i in range(n):
        t = (i + 0.5) / n * exposure
        r = backend.render(RenderView(pose(t), K, make_T(t=c))).radiance
        acc = r if acc is None else acc + r
    return acc / n


@pytest.fixture(scope="module")
def msaa_backend():
    from hand_scene import hand_scene

    from synth.pyrender_backend import PyrenderBackend

    b = PyrenderBackend(hand_scene(), msaa_samples=4)
    yield b
    b.close()


def test_motion_blur_matches_many_sub_frame_renders(msaa_backend):
    """Blur by warping (8 samples) against 48 real renders across the exposure: a camera
    panning at 100 deg/s at 12 mm for 4 ms smears the target over ~7 px. Both with 4x MSAA,
    so that the single-render aliasing (at 1 sample a pixel the target's centre jitters by
    ~0.1 px from frame to frame) does not hide the approximation's own error. Measured on
    the target's red signal over the sky (linear in radiance): centre 0.001 px, total
    signal 0.3 %, max pixel error 5.5 % of the target's contrast (rms 0.3 %); the
    unblurred frame is 43 % off. Tolerances: 0.02 px, 1 %, 10 %."""
    hand_backend = msaa_backend
    K = _intr("320x240", 12.0, (0.0,) * 5)
    T0 = camera(roll=0.0)
    pose = _pan(math.radians(100.0), T0)
    exposure = 0.004
    c = _point_at_distorted_pixel(pose(exposure / 2), K, (160.0, 120.0), 6.0)
    plan, t_ref = plan_frame(K, pose, 0.0, exposure, 0.0, 8)
    fast = render_warped(hand_backend, RenderView(pose(t_ref), K, make_T(t=c)), plan).radiance
    ref = _blur_reference(hand_backend, K, pose, c, exposure, 48)
    sharp = hand_backend.render(RenderView(pose(t_ref), K, make_T(t=c))).radiance
    win = (slice(95, 145), slice(125, 195))
    sky_red = ref[win][0, 0, 0]
    assert np.allclose(ref[win][:, 0, 0], sky_red, atol=1e-3)  # the window's edge is sky

    def signal(img):
        return img[win][..., 0] - sky_red

    def moment(w):
        ys, xs = np.mgrid[: w.shape[0], : w.shape[1]]
        return np.array([(w * xs).sum(), (w * ys).sum()]) / w.sum(), w.sum()

    (c_ref, m_ref), (c_fast, m_fast) = moment(signal(ref)), moment(signal(fast))
    contrast = np.abs(signal(sharp)).max()
    err = np.abs(signal(fast) - signal(ref)).max() / contrast
    sharp_err = np.abs(signal(sharp) - signal(ref)).max() / contrast
    centre_err = float(np.hypot(*(c_ref - c_fast)))
    print(
        f"blur: centre {centre_err:.3f} px, signal {m_fast / m_ref - 1:+.4f}, max pixel "
        f"error {err:.3f} of contrast (unblurred frame: {sharp_err:.3f})"
    )
    assert sharp_err > 0.3  # blur matters here
    assert centre_err < BLUR_CENTRE_TOL_PX
    assert m_fast == pytest.approx(m_ref, rel=0.01)
    assert err < BLUR_MAX_ERR


BLUR_CENTRE_TOL_PX = 0.02
BLUR_MAX_ERR = 0.1


def test_margins_cover_the_map_and_only_grow_per_rig():
    """The source render is wide enough for every ray (the map stays a pixel inside it),
    and with a rig's margin record two eyes of slightly different distortion share one
    render size."""
    wide = _intr("640x480", 6.0, (-0.065, 0.0, 0, 0, 0))
    narrow = _intr("640x480", 6.0, (-0.045, 0.0, 0, 0, 0))
    for K in (wide, narrow):
        p = plan_warp(K)
        mx, my = p.maps[0]
        assert mx.min() >= 1.0 and mx.max() <= p.source.width - 2
        assert my.min() >= 1.0 and my.max() <= p.source.height - 2
    assert plan_warp(wide).margins != plan_warp(narrow).margins
    record = {}
    sizes = {
        (p.source.width, p.source.height)
        for p in (plan_warp(K, None, record) for K in (wide, narrow))
    }
    assert len(sizes) == 1 and record[(640, 480)] == plan_warp(wide).margins[:2]


def test_warped_instance_ids_follow_opencv_distortion_and_the_mask(flat_scene):
    """Instance ids through the lens warp (the supersampled source a mask asks for): each
    output pixel's id is the one a pinhole render shows at the pixel OpenCV's
    cv2.undistortPoints maps it to, but at object edges (the two sample the scene at
    points up to a pixel apart), and the target's id is exactly the warped mask."""
    from synth.compiled import INDEX_TARGET
    from synth.dataset.labels import label_parts
    from synth.pyrender_backend import PyrenderBackend
    from synth.scene import target_rest_position

    K = _intr("320x240", 6.0, (-0.12, 0.03, 0.0, 0.0, 0.0))
    pinhole = Intrinsics(K.width, K.height, K.fx, K.fy, K.cx, K.cy, 6.0, K.pixel_m)
    scene, _ = label_parts(flat_scene)  # every part its own instance id
    b = PyrenderBackend(scene)
    try:
        agree, edges = [], []
        for i, (x, y) in enumerate(((2.2, 0.4), (3.0, -0.9), (1.6, 1.2))):
            t = np.array(target_rest_position(scene, x, y))
            cam = np.array([0.0, 0.0, 0.55])
            f = (t - cam) / np.linalg.norm(t - cam)
            xa = np.cross(f, [0.0, 0.0, 1.0])
            xa /= np.linalg.norm(xa)
            T_wc = make_T(np.stack([xa, np.cross(f, xa), f], axis=1), cam)
            T_t = make_T(t=t)
            # the target off-centre, where distortion moves it several pixels
            T_wc = yawed(T_wc, (-1) ** i * 0.25)
            warped = render_warped(
                b, RenderView(T_wc, K, T_t, want_mask=True, want_instances=True), plan_warp(K)
            )
            ref = b.render(RenderView(T_wc, pinhole, T_t, want_instances=True)).instance_ids
            ids = warped.instance_ids
            assert ids.shape == (K.height, K.width) and ids.dtype == np.uint16
            assert np.array_equal(ids == INDEX_TARGET, warped.mask)
            assert warped.mask.sum() > 50
            u, v = np.meshgrid(np.arange(K.width, dtype=float), np.arange(K.height, dtype=float))
            n = cv2.undistortPointsIter(
                np.stack([u.ravel(), v.ravel()], 1)[:, None],
                K.K,
                np.asarray(K.dist),
                None,
                None,
                (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12),
            ).reshape(-1, 2)
            pu = np.rint(n[:, 0] * K.fx + K.cx).astype(int)
            pv = np.rint(n[:, 1] * K.fy + K.cy).astype(int)
            inside = (pu >= 0) & (pu < K.width) & (pv >= 0) & (pv < K.height)
            expect = ref[pv[inside], pu[inside]]
            got = ids.ravel()[inside]
            # a pixel next to another object in the reference is an edge pixel
            ref_edge = cv2.dilate(ref, np.ones((3, 3), np.uint8)) != cv2.erode(
                ref, np.ones((3, 3), np.uint8)
            )
            at_edge = ref_edge[pv[inside], pu[inside]]
            agree.append(float(np.mean(got[~at_edge] == expect[~at_edge])))
            edges.append(float(np.mean(at_edge)))
            assert len(np.unique(expect)) >= 3  # target, ground and more in view
    finally:
        b.close()
    # measured: 1.0, 1.0 and 0.99999 off the edges (the edges: 1.6-2.1 % of the pixels)
    assert min(agree) >= 0.999, (agree, edges)


def test_the_windowed_supersampled_mask_is_the_whole_source_one(flat_scene):
    """The mask a distorted frame asks for is drawn only in the window of the 2x source the
    target's bounding sphere can cover (synth.realism.warp._target_window): every target
    pixel of the whole 2x source lies inside it, and the warped mask is the one from the
    whole source, near, far and cut by the image's border."""
    from synth.pyrender_backend import PyrenderBackend
    from synth.realism.warp import _target_window
    from synth.scene import target_rest_position

    K = _intr("320x240", 6.0, (-0.12, 0.03, 0.0, 0.0, 0.0))
    b = PyrenderBackend(flat_scene)
    try:
        plan = plan_warp(K)
        sup = plan.supersampled()
        differ, sizes = [], []
        views = ((0.8, 0.1, 0.0), (2.2, 0.4, 0.3), (6.0, -1.0, -0.2), (1.2, -0.3, 0.45))
        for x, y, yaw in (*views, (2.0, 0.0, 0.55)):  # the last out of view
            t = np.array(target_rest_position(flat_scene, x, y))
            cam = np.array([0.0, 0.0, 0.55])
            f = (t - cam) / np.linalg.norm(t - cam)
            xa = np.cross(f, [0.0, 0.0, 1.0])
            xa /= np.linalg.norm(xa)
            T_wc = yawed(make_T(np.stack([xa, np.cross(f, xa), f], axis=1), cam), yaw)
            view = RenderView(T_wc, K, make_T(t=t), want_mask=True)
            got = render_warped(b, view, plan).mask
            full = b.render(RenderView(T_wc, sup.source, make_T(t=t), want_mask=True)).mask
            x0, y0, w, h = _target_window(b, view, sup.source)
            ys, xs = np.nonzero(full)
            if yaw == 0.55:
                assert w == 0 and not full.any() and not got.any()
                continue
            assert xs.min() >= x0 and xs.max() < x0 + w, (x0, w, xs.min(), xs.max())
            assert ys.min() >= y0 and ys.max() < y0 + h, (y0, h, ys.min(), ys.max())
            mx, my = sup.maps[sup.mid]
            ref = (
                cv2.remap(
                    cv2.blur(full.astype(np.float32), (2, 2)),
                    mx,
                    my,
                    cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0,
                )
                >= 0.5
            )
            differ.append(int((got != ref).sum()))
            sizes.append(int(ref.sum()))
    finally:
        b.close()
    assert min(sizes) > 300 and max(sizes) > 15000  # near and far, two cut by the border
    # measured: 0 pixels differ in every view
    assert max(differ) <= 2, (differ, sizes)
