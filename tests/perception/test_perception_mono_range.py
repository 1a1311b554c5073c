"""The monocular range against truth, with the robot standing on slopes.

Between views the robot drives to a new place (on sand its attitude follows the dunes);
the target rests on the terrain 2.5-14 m ahead and one eye looks near it. Perception's
`range_mono_m` with the packaged model comes from the target's known size (the model's
`diameter_m`, the angle its corrected apparent width subtends: ``"known size"``). The
same detections through the fallback (a model without a size: the level ground plane at
the wheels' contact, from the attitude in `frame.T_world_robot`) and two references: the
plane of the robot's own axes (which ignored the attitude) and, as an instrument only,
the level plane at the terrain's true height under the target (the map, which the robot
does not have). Truth is the simulator's range from the optical centre to the target's
centre.

Measured (40 views a scene, both eyes, seeds 3 / 7 / 11: 78 / 76 / 75 detections on flat,
76 / 70 / 67 on sand), median |error| / range:
- known size: flat 1.5 / 1.4 / 2.3 % (p90 4.5 %, max 13 %), sand 1.3 / 1.8 / 1.8 % (p90
  6.1 / 4.6 %, max 13 %): the dunes play no part;
- ground plane with the attitude (the same corrected width for the ball's radius): flat
  0.6 / 0.6 / 0.8 %, sand 24.3 / 14.1 / 18.9 % (p90 75 %, max 175 %): the dunes' relief
  between robot and target, which no attitude removes; through the true terrain height
  (the map) 0.8 / 0.6 %; without the attitude 48 / 56 % (and in 10-14 detections the ray
  never meets the tilted plane).
- Combining the two (`perception.mono_range` tried it: inverse-variance mean with 0.5 px of
  width error and a ground level to 1 cm against the camera's 0.6 m height, used only where
  the two agree within 2 sigma) gave flat 0.75 / 0.99 / 1.07 % and sand 1.47 / 1.84 / 2.11
  % (max 20 against 13 %: a dune that agrees by chance); on the realistic rig (its attitude
  and calibration errors) flat 2.9 / 1.5 % against the size's 2.4 / 1.9 %, sand 2.9 / 2.2
  against 2.7 / 2.9 %. Better on a level floor of the ideal rig only, so the known size is
  used alone where the model has it; the ground plane is the fallback.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from perception_renders import capture_with_truth

from hw.interface import JointState
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import RigSpec
from perception.bearing import angular_radius, ground_point, size_range, up_in_robot
from perception.mono_range import mono_range
from perception.pipeline import Perception, apparent_width_px
from perception.target_model import TargetModel
from synth.ground_truth import TruthRequest
from synth.scene import target_rest_position
from synth.sim_rig import SimRig
from synth.views import aim_eyes

pytestmark = pytest.mark.slow  # renders frames; still run by default


def _capture_with_truth(rig: SimRig) -> dict:
    """Both eyes' next frames, each with its truth (`.truth`): the one place that touches
    the simulator's truth API."""
    return capture_with_truth(rig, request=TruthRequest(target=True))


def _errors(scene: str, seed: int = 3, n: int = 40) -> dict[str, np.ndarray]:
    model = TargetModel.load()
    assert model.diameter_m is not None  # the packaged model knows its target's size
    perception = Perception(model=model)
    ground = Perception(model=dataclasses.replace(model, diameter_m=None))
    rig = SimRig(scene, "320x240", seed=seed)
    rng = np.random.default_rng([seed, 5])
    err = {"size": [], "ground": [], "level_robot": [], "map": []}
    try:
        for _ in range(n):
            T = rig.true_pose()
            x, y, yaw = T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])
            home = math.atan2(-y, 4.0 - x)  # turn back towards the terrain's middle
            turn = (home - yaw + math.pi) % (2 * math.pi) - math.pi
            w = (
                float(np.clip(turn, -0.6, 0.6))
                if math.hypot(x - 4, y) > 5
                else rng.uniform(-0.6, 0.6)
            )
            v, t_drive = rng.uniform(0.3, 0.8), rng.uniform(1.0, 3.0)
            for _ in range(int(t_drive / 0.1)):  # within the base's watchdog
                rig.drive(v, w)
                rig.wait(0.1)
            rig.drive(0.0, 0.0)
            rig.wait(0.3)
            T = rig.pose()
            x, y, yaw = T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])
            d, a = rng.uniform(2.5, 14.0), yaw + rng.uniform(-0.5, 0.5)
            t = target_rest_position(rig.scene, x + d * math.cos(a), y + d * math.sin(a))
            rig.set_target(t)
            offset = tuple(np.radians(rng.uniform([-12, -8], [12, 8])))
            aim_eyes(rig, np.array(t), offset_rad=offset)
            for tf in _capture_with_truth(rig).values():
                truth = tf.truth.target
                if not truth.visible or truth.visible_fraction < 0.9:
                    continue
                f = tf.without_truth()
                det = perception.detect(f)
                if not det.detected or det.truncated or det.range_mono_m is None:
                    continue
                assert det.range_source == "known size"

                def rel(r, true=truth.range_m):
                    return abs(r - true) / true

                err["size"].append(rel(det.range_mono_m))
                gd = ground.detect(f)
                assert gd.center_px == det.center_px and gd.bbox_px == det.bbox_px
                if gd.range_mono_m is not None:
                    assert gd.range_source == "ground plane"
                    err["ground"].append(rel(gd.range_mono_m))
                # the same detection through the two reference planes
                width = apparent_width_px(det.bbox_px, model.round_target) + model.width_bias_px
                alpha = angular_radius(det.center_px, width, f.T_robot_cam, f.intrinsics)
                o = f.T_robot_cam[:3, 3]
                args = (det.center_px, alpha, f.T_robot_cam, f.intrinsics)
                gp = ground_point(*args, perception.ground_z_m)
                if gp is not None:
                    err["level_robot"].append(rel(float(np.linalg.norm(gp - o))))
                Tt = tf.truth.T_world_robot
                up = up_in_robot(Tt)
                contact = Tt[:3, :3] @ [0.0, 0.0, perception.ground_z_m] + Tt[:3, 3]
                p = tf.truth.target_position_world_m
                dz = float(rig.scene.terrain.height_at(p[0], p[1])) - contact[2]
                gp = ground_point(*args, perception.ground_z_m + dz / up[2], up)
                err["map"].append(rel(float(np.linalg.norm(gp - o))))
    finally:
        rig.close()
    return {k: np.array(v) for k, v in err.items()}


def _show(scene: str, e: dict[str, np.ndarray]) -> dict[str, float]:
    med = {k: float(np.median(v)) for k, v in e.items()}
    shown = ", ".join(f"{k} {100 * v:.1f} %" for k, v in med.items())
    p90 = 100 * np.percentile(e["size"], 90)
    print(f"\n{scene}: mono range error median {shown}; known size p90 {p90:.1f} %")
    return med


def test_mono_range_on_flat_ground():
    e = _errors("flat")
    med = _show("flat", e)
    assert len(e["size"]) >= 40
    # known size: measured median 1.5 / 1.4 / 2.3 % (seeds 3 / 7 / 11), p90 4.5 %, max
    # 13 %; the bounds allow about 1.5-2x the worst
    assert med["size"] <= 0.035
    assert np.percentile(e["size"], 90) <= 0.09
    assert e["size"].max() <= 0.25
    # the fallback, the level ground plane, is good on level ground (measured 0.6-0.8 %)
    assert med["ground"] <= 0.02


def test_mono_range_on_sand_is_as_good_as_on_flat():
    e = _errors("sand")
    med = _show("sand", e)
    assert len(e["size"]) >= 40
    # known size: measured median 1.3 / 1.8 / 1.8 % (seeds 3 / 7 / 11), p90 6.1 / 4.6 %,
    # max 13 %: as on flat; the bounds are flat's
    assert med["size"] <= 0.035
    assert np.percentile(e["size"], 90) <= 0.09
    assert e["size"].max() <= 0.25
    # the ground plane's geometry is right: through the true terrain height it is as
    # good as on the floor (measured 0.8 / 0.6 %)
    assert med["map"] <= 0.02
    # the fallback without the map: the dunes' relief is left (measured 24.3 / 14.1 %),
    # still better than ignoring the attitude (the plane of the robot's own axes)
    assert med["ground"] <= 0.40
    assert med["ground"] <= 0.9 * med["level_robot"]
    # the known size does what the ground plane cannot (measured 1.3 against 24.3 %,
    # 1.8 against 14.1 %)
    assert med["size"] <= 0.25 * med["ground"]


def test_size_range_is_the_tangent_geometry():
    """A ball of diameter D at distance r: brute force over points of its surface, the
    widest angle between the line of sight to its centre and the line to any of them is
    the half-angle its outline subtends; `size_range` turns it back into r."""
    u = np.random.default_rng(0).normal(size=(400000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for r, d in [(2.0, 0.3), (7.5, 0.3), (1.0, 0.9)]:
        p = u * (d / 2) + [0.0, 0.0, r]
        alpha = float(np.arccos(p[:, 2] / np.linalg.norm(p, axis=1)).max())
        # sampled points fall just short of the tangent circle: within 1e-4 of r here
        assert size_range(alpha, d) == pytest.approx(r, rel=2e-4)
    assert size_range(0.0, 0.3) is None and size_range(math.pi, 0.3) is None


def test_a_cut_ball_falls_back_to_the_ground_plane():
    """Level ground, the camera tilted down at a ball of radius R whose centre lies on the
    optical axis: the range t is where the axis rises R above the ground (by hand, a line
    meeting a horizontal plane); the ball's whole width at the principal point is 2 fx
    tan(asin(R / t)). A third of that width (a ball mostly hidden) makes the size range 3x
    too far; the ground plane takes over."""
    spec = RigSpec()
    joints = JointState(left_tilt_rad=-0.15)
    T = RigKinematics(spec).T_robot_cam(joints, "left")
    intr = intrinsics_for(spec, 6.0, "320x240")
    gz, R = -spec.geometry.wheel_radius_m, 0.15
    o, axis = T[:3, 3], T[:3, 2]
    t = (gz + R - o[2]) / axis[2]
    uv = (float(intr.K[0, 2]), float(intr.K[1, 2]))
    w = 2 * intr.fx * math.tan(math.asin(R / t))
    up = np.array([0.0, 0.0, 1.0])
    r, src = mono_range(uv, w, T, intr, gz, up, 2 * R)
    assert src == "known size" and r == pytest.approx(t, rel=1e-6)
    assert mono_range(uv, w, T, intr, gz, up, None) == (pytest.approx(t, rel=1e-6), "ground plane")
    r, src = mono_range(uv, w / 3, T, intr, gz, up, 2 * R)
    # the cut width also shrinks the radius r sin(a) the ground plane lifts the centre by:
    # o_z + r axis_z = gz + r sin(a), by hand
    a = math.atan(w / 3 / (2 * intr.fx))
    t_cut = (gz - o[2]) / (axis[2] - math.sin(a))
    assert src == "ground plane" and r == pytest.approx(t_cut, rel=1e-6)
    assert abs(r - t) < 0.25 * t < abs(size_range(a, 2 * R) - t)  # far nearer than 3x
