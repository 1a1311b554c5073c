"""What sample i of a set looks like, drawn from (seed, i) alone.

Two levels, each from its own seeded generator:

- a *variant* (`draw_variant`, generator ``[seed, v, 101]`` with v = i // views_per_variant):
  the scene (the set's scenes in turn), the terrain's roughness, the sun and sky, the added
  distractors (some reddish, none of the target's colour: one that is gets its colour again
  from generator ``[seed, v, 103, k]``) and the target's shape, size and shade of red.
  `variant_scene` turns it into a scene definition (synth.scene.SceneDef), compiled with
  its own seed;
- a *view* (`draw_view`, generator ``[seed, i, 202]``): the robot's pose on the terrain, the
  target's place (near or far, in or out of view, or partly behind a distractor), and the
  rig's joints and zooms, tracking-like (both eyes near the target at one zoom) or
  search-like (each eye its own pan, tilt and zoom).

Every draw happens whichever branch is taken, so adding a branch never shifts the others.
World frame REP-103 (x forward, y left, z up), metres, radians inside; the config is in
degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hw.interface import JointState
from hw.kinematics import RigKinematics
from hw.optics import intrinsics_for
from hw.spec import SIDES, RigSpec
from hw.transforms import apply_T, invert_T
from synth.body import Body
from synth.compiled import CompiledScene
from synth.dataset.config import target_colour_limits
from synth.scene import ObjectDef, SceneDef, target_rest_position


def _u(rng: np.random.Generator, lo_hi) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def _log_u(rng: np.random.Generator, lo_hi) -> float:
    return float(math.exp(rng.uniform(math.log(lo_hi[0]), math.log(lo_hi[1]))))


#: draws of a target-coloured distractor's colour before giving up
REDRAWS = 1000


def target_coloured(albedo, cfg: dict) -> bool:
    """Is linear RGB `albedo` the target's colour (`target_colour_limits`; black is not)?"""
    r, g, b = albedo
    lg, lb = target_colour_limits(cfg)
    return r > 0.0 and g <= lg * r and b <= lb * r


def _distractor_colours(rng: np.random.Generator, dc: dict) -> tuple[list, list]:
    """(a reddish albedo, an other albedo): both drawn, whichever is used."""
    r = _u(rng, dc["reddish_red"])
    g, b = r * _u(rng, dc["reddish_green_of_red"]), r * _u(rng, dc["reddish_blue_of_red"])
    return [r, g, b], [_u(rng, dc["other_albedo"]) for _ in range(3)]


def variant_of(cfg: dict, i: int) -> int:
    """Index of the scene variant sample `i` belongs to."""
    return i // int(cfg["scene"]["views_per_variant"])


def draw_variant(cfg: dict, scenes: list[str], seed: int, v: int) -> dict[str, Any]:
    """Scene-level randomisation of variant `v` (JSON-able; angles in degrees)."""
    rng = np.random.default_rng([seed, v, 101])
    t, dc, L = cfg["target"], cfg["distractors"], cfg["light"]
    shape = str(t["shapes"][int(rng.integers(len(t["shapes"])))])
    target = {
        "shape": shape,
        "size_m": _u(rng, t["size_m"]),
        "albedo": [_u(rng, t["red"]), _u(rng, t["green"]), _u(rng, t["blue"])],
    }
    n = int(rng.integers(dc["count"][0], dc["count"][1] + 1))
    distractors = []
    for k in range(n):
        d, az = _u(rng, dc["distance_m"]), math.radians(_u(rng, dc["azimuth_deg"]))
        sh = str(dc["shapes"][int(rng.integers(len(dc["shapes"])))])
        size = _u(rng, dc["size_m"])
        reddish = bool(rng.random() < dc["reddish"])
        colours = _distractor_colours(rng, dc)
        albedo = colours[0] if reddish else colours[1]
        if target_coloured(albedo, cfg):  # drawn again from a stream of its own
            again = np.random.default_rng([seed, v, 103, k])
            for _ in range(REDRAWS):
                albedo = _distractor_colours(again, dc)[0 if reddish else 1]
                if not target_coloured(albedo, cfg):
                    break
            else:
                raise ValueError(
                    f"{REDRAWS} draws of a distractor's colour all fell within the target's; "
                    f"widen distractors.reddish_*/other_albedo or lower target_colour_gap"
                )
        distractors.append(
            {
                "shape": sh,
                "size_m": size,
                "position_m": [d * math.cos(az), d * math.sin(az)],
                "albedo": albedo,
                "reddish": reddish,
            }
        )
    light = {
        "sun_azimuth_deg": _u(rng, L["sun_azimuth_deg"]),
        "sun_elevation_deg": _u(rng, L["sun_elevation_deg"]),
        "sun_irradiance_scale": _u(rng, L["sun_irradiance_scale"]),
        "ambient_scale": _u(rng, L["ambient_scale"]),
        "sky_scale": _u(rng, L["sky_scale"]),
    }
    return {
        "index": v,
        "scene": scenes[v % len(scenes)],
        "scene_seed": int(rng.integers(2**31)),
        "roughness_scale": _u(rng, cfg["terrain"]["roughness_scale"]),
        "light": light,
        "target": target,
        "distractors": distractors,
    }


def name_instances(base: SceneDef, variant: dict[str, Any]) -> dict[str, Any]:
    """`variant` with each added distractor named as its instance is everywhere else (the
    compiled part's name, in the legend, the masks' ids and sample.json's objects):
    ``object<k>`` with k counting the scene's own objects first, then the added ones in
    order (`variant_scene` appends them so)."""
    n = len(base.objects)
    named = [{"name": f"object{n + k}", **d} for k, d in enumerate(variant["distractors"])]
    return {**variant, "distractors": named}


def variant_scene(base: SceneDef, variant: dict[str, Any]) -> SceneDef:
    """`base` with the variant's target look, added distractors, light and roughness."""
    t = variant["target"]
    target = replace(
        base.target, shape=t["shape"], size_m=float(t["size_m"]), albedo=tuple(t["albedo"])
    )
    added = tuple(
        ObjectDef("distractor", d["shape"], d["size_m"], tuple(d["position_m"]), tuple(d["albedo"]))
        for d in variant["distractors"]
    )
    L, lv = base.light, variant["light"]
    light = replace(
        L,
        sun_azimuth_deg=lv["sun_azimuth_deg"],
        sun_elevation_deg=lv["sun_elevation_deg"],
        sun_irradiance=L.sun_irradiance * lv["sun_irradiance_scale"],
        ambient=tuple(a * lv["ambient_scale"] for a in L.ambient),
        sky=tuple(s * lv["sky_scale"] for s in L.sky),
    )
    terrain = replace(
        base.terrain, roughness_m=base.terrain.roughness_m * variant["roughness_scale"]
    )
    return replace(base, target=target, objects=base.objects + added, light=light, terrain=terrain)


@dataclass(frozen=True)
class View:
    """One view of a variant: where the robot and target are and how the rig is set."""

    index: int
    mode: str  # "tracking" or "search"
    start_pose: tuple[float, float, float]  # robot x (m), y (m), yaw (rad)
    target_position_m: tuple[float, float, float]
    occluder: str | None  # the part the target hides behind, if placed so
    joints: JointState
    sim_seed: int  # sensor noise of this sample

    def to_json(self) -> dict[str, Any]:
        x, y, yaw = self.start_pose
        return {
            "index": self.index,
            "mode": self.mode,
            "robot_pose": {"x_m": x, "y_m": y, "yaw_deg": math.degrees(yaw)},
            "target_position_m": list(self.target_position_m),
            "occluder": self.occluder,
            "joints": self.joints.to_json(),
            "sim_seed": self.sim_seed,
        }


def _occluders(compiled: CompiledScene) -> list[tuple[str, np.ndarray, float]]:
    """(name, centre, horizontal radius) of every distractor part."""
    out = []
    for p in compiled.parts:
        if p.material == "distractor":
            r = float(np.max(np.linalg.norm(p.vertices[:, :2], axis=1)))
            out.append((p.name, p.T_world_part[:3, 3].copy(), r))
    return out


def draw_view(
    cfg: dict, spec: RigSpec, resolution: str, compiled: CompiledScene, seed: int, i: int
) -> View:
    """The view of sample `i` in its variant's compiled scene."""
    rng = np.random.default_rng([seed, i, 202])
    t, rc = cfg["target"], cfg["rig"]
    rb = cfg["robot"]
    # every draw, in a fixed order
    pose = (_u(rng, rb["x_m"]), _u(rng, rb["y_m"]), math.radians(_u(rng, rb["yaw_deg"])))
    want_occluded = bool(rng.random() < t["occluded"])
    dist, az = _u(rng, t["distance_m"]), math.radians(_u(rng, t["azimuth_deg"]))
    pick, gap, off = rng.random(), _u(rng, t["occluder_gap_m"]), _u(rng, t["occluder_offset"])
    off_side = 1.0 if rng.random() < 0.5 else -1.0
    tracking = bool(rng.random() < rc["tracking_fraction"])
    tr, se = rc["tracking"], rc["search"]
    tr_focal, tr_off = _log_u(rng, tr["focal_mm"]), _u(rng, tr["offset"])
    tr_theta, tr_neck = rng.uniform(0, 2 * math.pi), math.radians(_u(rng, tr["neck_deg"]))
    se_neck = math.radians(_u(rng, se["neck_deg"]))
    se_eyes = {
        s: (
            math.radians(_u(rng, se["pan_deg"])),
            math.radians(_u(rng, se["tilt_deg"])),
            _log_u(rng, se["focal_mm"]),
        )
        for s in SIDES
    }
    sim_seed = int(rng.integers(2**31))

    T_world_robot = Body(spec, compiled.terrain, 0, pose).pose_estimate()  # at rest
    heading = np.array([math.cos(pose[2]), math.sin(pose[2])])
    robot_xy = np.array(pose[:2])
    r_target = compiled.target.bounding_radius_m
    occluder = None
    xy = robot_xy + dist * np.array([math.cos(pose[2] + az), math.sin(pose[2] + az)])
    if want_occluded:
        ahead = []
        for name, c, r in _occluders(compiled):
            rel = c[:2] - robot_xy
            d = float(np.linalg.norm(rel))
            bearing = math.atan2(heading[0] * rel[1] - heading[1] * rel[0], heading @ rel)
            lo, hi = (math.radians(a) for a in t["azimuth_deg"])
            if t["distance_m"][0] <= d <= t["distance_m"][1] and lo <= bearing <= hi:
                ahead.append((name, c, r, rel / d))
        if ahead:
            name, c, r, u = ahead[min(int(pick * len(ahead)), len(ahead) - 1)]
            side = np.array([-u[1], u[0]]) * off_side
            xy = c[:2] + u * (r + gap + r_target) + side * off * (r + r_target)
            occluder = name
    target = target_rest_position(compiled, float(xy[0]), float(xy[1]))

    kin = RigKinematics(spec)
    if tracking:
        p_robot = apply_T(invert_T(T_world_robot), np.asarray(target))
        neck = spec.clamp_joint(
            "neck_pan_rad", -math.atan2(p_robot[1], p_robot[0]) + tr_neck
        )  # pan right +: a target on the left (azimuth +) needs a negative pan
        focal = spec.clamp_joint("left_focal_mm", tr_focal)
        intr = intrinsics_for(spec, focal, resolution)
        offset = (
            tr_off * math.cos(tr_theta) * intr.fov_h_rad / 2,
            tr_off * math.sin(tr_theta) * intr.fov_v_rad / 2,
        )
        aim = kin.aim_targets(p_robot, neck, SIDES, offset)
        joints = JointState(
            neck_pan_rad=neck,
            left_focal_mm=focal,
            right_focal_mm=focal,
            **{k: v for k, v in aim.items()},
        )
    else:
        c = spec.clamp_joint
        joints = JointState(
            neck_pan_rad=c("neck_pan_rad", se_neck),
            **{
                k: c(k, v)
                for s, (pan, tilt, f) in se_eyes.items()
                for k, v in ((f"{s}_pan_rad", pan), (f"{s}_tilt_rad", tilt), (f"{s}_focal_mm", f))
            },
        )
    return View(
        index=i,
        mode="tracking" if tracking else "search",
        start_pose=pose,
        target_position_m=tuple(float(v) for v in target),
        occluder=occluder,
        joints=joints,
        sim_seed=sim_seed,
    )
