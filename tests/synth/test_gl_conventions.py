"""The one OpenCV -> OpenGL camera constant and the half-pixel principal-point shift."""

import cv2
import numpy as np
import pytest

from hw.transforms import invert_T, make_T, rot_x, rot_y, rot_z
from synth.gl_conventions import T_CVCAM_GLCAM, T_world_glcam, gl_principal_point


def test_cv_to_gl_axes():
    R = T_CVCAM_GLCAM[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3))
    assert np.linalg.det(R) == pytest.approx(1.0)  # a rotation, not a mirror
    np.testing.assert_allclose(T_CVCAM_GLCAM @ T_CVCAM_GLCAM, np.eye(4))
    T_gl_cv = invert_T(T_CVCAM_GLCAM)
    # OpenCV forward (+z) is OpenGL's -z; OpenCV down (+y) is OpenGL's -y; x stays right
    np.testing.assert_allclose(T_gl_cv[:3, :3] @ [0, 0, 1], [0, 0, -1])
    np.testing.assert_allclose(T_gl_cv[:3, :3] @ [0, 1, 0], [0, -1, 0])
    np.testing.assert_allclose(T_gl_cv[:3, :3] @ [1, 0, 0], [1, 0, 0])


def test_pyrender_projection_with_shift_equals_cv2_projectpoints():
    """pyrender's IntrinsicsCamera matrix + GL viewport + pixel-centre rule, fed the
    shifted principal point and the converted pose, lands where cv2.projectPoints does."""
    import pyrender

    import synth.pyrender_backend  # noqa: F401 - sets PYOPENGL_PLATFORM before pyrender

    rng = np.random.default_rng(3)
    for _ in range(20):
        W, H = int(rng.integers(100, 1500)), int(rng.integers(100, 1200))
        fx, fy = rng.uniform(200, 12000, 2)
        cx, cy = rng.uniform(0.3 * W, 0.7 * W), rng.uniform(0.3 * H, 0.7 * H)
        T_world_cam = make_T(
            rot_z(rng.uniform(-3, 3)) @ rot_y(rng.uniform(-1, 1)) @ rot_x(rng.uniform(-3, 3)),
            rng.uniform(-5, 5, 3),
        )
        p_cam = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(2, 50)])
        p_world = T_world_cam[:3, :3] @ p_cam + T_world_cam[:3, 3]

        cam = pyrender.IntrinsicsCamera(fx, fy, *gl_principal_point(cx, cy), 0.05, 1000.0)
        P = cam.get_projection_matrix(W, H)
        V = invert_T(T_world_glcam(T_world_cam))
        clip = P @ V @ np.append(p_world, 1.0)
        ndc = clip[:3] / clip[3]
        x_win, y_win = (ndc[0] + 1) / 2 * W, (ndc[1] + 1) / 2 * H  # GL: origin bottom-left
        u = x_win - 0.5  # GL pixel centres at half-integers
        v = (H - y_win) - 0.5  # rows counted from the top, as pyrender returns them

        T_cam_world = invert_T(T_world_cam)
        rvec, _ = cv2.Rodrigues(T_cam_world[:3, :3])
        K = np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])
        uv, _ = cv2.projectPoints(p_world[None], rvec, T_cam_world[:3, 3], K, np.zeros(5))
        np.testing.assert_allclose([u, v], uv.ravel(), atol=1e-6 * max(fx, fy))
        # without the shift it is half a pixel off: the test can tell
        assert abs(u - (fx * p_cam[0] / p_cam[2] + cx)) < 1e-6 * fx
