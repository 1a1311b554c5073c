"""OpenCV <-> OpenGL camera conventions, written once for every backend.

The project's cameras are OpenCV optical frames (x right, y down, z forward) and its pixels
follow OpenCV (the centre of the top-left pixel is (0, 0)). OpenGL, pyrender and Blender
cameras look down their -z axis with y up (x right, y up, z backward), and their window
coordinates put pixel centres at half-integers (the top-left pixel's centre is (0.5, 0.5)
counted from the image's top-left corner). Both differences are fixed here and tested in
tests/synth/test_gl_conventions.py; the backends use nothing else.
"""

from __future__ import annotations

import numpy as np

#: ``T_cvcam_glcam``: maps points in the OpenGL camera frame (x right, y up, z backward) into
#: the OpenCV optical frame (x right, y down, z forward) of the same camera. A rotation of pi
#: about x; it is its own inverse, so it also maps OpenCV points into the OpenGL frame.
#: Use: ``T_world_glcam = T_world_cvcam @ T_CVCAM_GLCAM``.
T_CVCAM_GLCAM = np.diag([1.0, -1.0, -1.0, 1.0])

#: OpenGL/Blender pixel-centre coordinate minus OpenCV pixel coordinate of the same point (px),
#: along both image axes measured from the top-left corner.
PIXEL_CENTRE_OFFSET_PX = 0.5


def T_world_glcam(T_world_cvcam: np.ndarray) -> np.ndarray:
    """The OpenGL camera pose (x right, y up, z backward) of an OpenCV optical pose."""
    T = np.asarray(T_world_cvcam, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T_world_cam must be 4x4, got shape {T.shape}")
    return T @ T_CVCAM_GLCAM


def gl_principal_point(cx: float, cy: float) -> tuple[float, float]:
    """Principal point (px) to give pyrender's IntrinsicsCamera for an OpenCV (cx, cy).

    pyrender's projection maps a camera ray to window coordinates ``u_gl = fx X/Z + cx_gl``
    and, counting rows from the top of the returned image, ``v_gl = fy Y/Z + cy_gl`` (it
    flips y itself). A pixel whose OpenCV coordinate is u sits at u + 0.5 in those window
    coordinates, so ``cx_gl = cx + 0.5`` and ``cy_gl = cy + 0.5``.
    """
    return float(cx) + PIXEL_CENTRE_OFFSET_PX, float(cy) + PIXEL_CENTRE_OFFSET_PX
