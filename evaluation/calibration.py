"""A simulated calibration run scored against the intrinsics the renderer drew.

`chameleon calibrate` on the simulator calibrates each zoom step from checkerboard views
(perception.calibration); here each step's fitted intrinsics, and the nominal ones the rig
believed before it, are compared with the true intrinsics of the step's last view:
relative focal errors (`fx_rel`, `fy_rel`: estimate / truth - 1), principal point errors
(`cx_px`, `cy_px`: estimate - truth, px) and the distortion's effect
(`dist_px`: perception.calibration.distortion_shift_px, the largest pixel shift between
the two distortion models over the image).
"""

from __future__ import annotations

from collections.abc import Callable


def intrinsics_errors(fx, fy, cx, cy, dist, true, size: tuple[int, int]) -> dict[str, float]:
    """The errors of one set of intrinsics against the true ones (module doc)."""
    from perception.calibration import distortion_shift_px

    return {
        "fx_rel": fx / true.fx - 1.0,
        "fy_rel": fy / true.fy - 1.0,
        "cx_px": cx - true.cx,
        "cy_px": cy - true.cy,
        "dist_px": distortion_shift_px(true.K, dist, true.dist, size),
    }


def score_steps(run, rows: list[dict], camera: str, truth: Callable) -> None:
    """Add to each step's report row (in the order of `run.steps`) its `truth`, `error`
    and `nominal_error`; `truth((camera, seq))` is the simulator's FrameTruth."""
    for row, s in zip(rows, run.steps, strict=True):
        seqs = [v.seq for v in run.views[s.focal_mm]]
        true = truth((camera, seqs[-1])).intrinsics
        nominal = run.believed[s.focal_mm]
        size = (s.width, s.height)
        row["truth"] = {
            "fx": true.fx,
            "fy": true.fy,
            "cx": true.cx,
            "cy": true.cy,
            "dist": list(true.dist),
            "focal_mm": true.focal_mm,
        }
        row["error"] = intrinsics_errors(s.fx, s.fy, s.cx, s.cy, s.dist, true, size)
        row["nominal_error"] = intrinsics_errors(
            nominal.fx, nominal.fy, nominal.cx, nominal.cy, nominal.dist, true, size
        )
