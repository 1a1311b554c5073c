"""The error budget (`chameleon budget`) of the realism profile - which error source costs
how much accuracy.

For each error source of the profile alone (every other off), for none (the ideal rig)
and for all together, `--trials` seeded trials each place the target on the scene's
ground 4-10 m ahead (within +/-15 deg), aim both eyes at it through the nominal
kinematics, zoom to `--focal-mm` (12 mm; the search detects at 6 mm, the track at long
focus) and let the heads settle; then
- detection: the left eye's detection bearing against the true bearing (deg);
- stereo: the triangulated range from the eyes' midpoint against the true range (%), and
  the target's world position through the pose estimate against the truth (m);
- tracking: the particle filter starts on the detections and follows the target for
  `TRACK_FRAMES` frames while the heads pan at `TRACK_PAN_DEG_S` and the base drives at
  `TRACK_DRIVE_M_S` (so latency, blur, rolling shutter and slip act): the filter's centre
  and the refined centre against the true projection (px); on sand the base's vibration
  while driving dominates these;
- after a further drive of `DRIVE_ON_S` s (2 m, turning 20 deg, no frames) the heads
  re-aim by the pose estimate and a new stereo pair gives the target's world position
  through the odometry, against the truth (m).
Each figure is the statistics record of `evaluation.figures.stats` ({n, rms, mean,
median, p95, max}) over trials (and tracked frames): bearing errors are
`figures.bearing_error` (great circle, deg), range errors `figures.range_error_pct`,
world errors `figures.position_error_m`, pixel errors `figures.pixel_error_px`.
`error_budget` computes the table and the budget.json document (docs/formats/budget.md);
`plot_png` draws it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from evaluation.figures import (
    bearing_error,
    pixel_error_px,
    position_error_m,
    range_error_pct,
    stats,
)

#: frames tracked per trial, the heads' pan rate and the base's speed meanwhile
TRACK_FRAMES = 10
TRACK_PAN_DEG_S = 2.0
TRACK_DRIVE_M_S = 0.3
#: the drive after tracking (no frames): seconds, forward m/s, yaw deg/s
DRIVE_ON_S = 4.0
DRIVE_ON_M_S = 0.5
DRIVE_ON_YAW_DEG_S = 5.0
#: the default zoom of every trial (mm) and how long the heads get to settle (s)
FOCAL_MM = 12.0
SETTLE_S = 2.0
FIGURES = ("bearing_deg", "range_pct", "world_m", "filter_px", "refined_px", "world_after_drive_m")


def trial(
    profile, compiled, trial: int, resolution: str, perception_model, focal_mm: float = FOCAL_MM
) -> dict:
    """One trial's errors, {figure: [values]} (`FIGURES`; degrees, percent, metres,
    pixels): trial `trial` (its seed) of the rig under realism `profile` on `compiled`."""
    from hw.kinematics import RigKinematics
    from hw.spec import RigSpec
    from hw.transforms import apply_T, invert_T
    from perception.pipeline import Perception
    from synth.scene import target_rest_position
    from synth.sim_rig import SimRig

    rng = np.random.default_rng([trial, 97])
    r, az = rng.uniform(4.0, 10.0), math.radians(rng.uniform(-15.0, 15.0))
    spec = RigSpec()
    sim = SimRig(
        resolution=resolution,
        seed=trial,
        compiled=compiled,
        spec=spec,
        realism=profile,
    )
    out: dict[str, list[float]] = {k: [] for k in FIGURES}
    try:
        target = target_rest_position(compiled, r * math.cos(az), -r * math.sin(az))
        sim.set_target(target)
        rig = sim.rig_view()
        kin = RigKinematics(spec)
        p_robot = apply_T(invert_T(rig.pose()), np.asarray(target, float))
        aim = kin.aim_targets(p_robot)
        rig.command({**aim, "left_focal_mm": focal_mm, "right_focal_mm": focal_mm})
        rig.wait(SETTLE_S)
        perception = Perception(model=perception_model, seed=trial, spec=spec)
        pair = rig.capture_pair()
        frames = {"left": pair.left, "right": pair.right}
        dets = {c: perception.detect(f) for c, f in frames.items()}
        truths = {c: sim.truth(f) for c, f in frames.items()}
        d, t = dets["left"], truths["left"].target
        if d.detected:
            out["bearing_deg"].append(
                bearing_error(
                    d.bearing.azimuth_rad, d.bearing.elevation_rad, t.azimuth_rad, t.elevation_rad
                ).angle_deg
            )
        st = perception.stereo(pair.left, dets["left"], pair.right, dets["right"])
        if st is not None:
            tl, tr = truths["left"], truths["right"]
            mid_true = 0.5 * (tl.T_world_cam[:3, 3] + tr.T_world_cam[:3, 3])
            true_range = float(np.linalg.norm(np.asarray(target) - mid_true))
            out["range_pct"].append(range_error_pct(st.range_m, true_range))
            p_world = apply_T(pair.left.T_world_robot, np.asarray(st.position_robot_m))
            out["world_m"].append(position_error_m(p_world, target))
        tracked = [c for c in ("left", "right") if dets[c].detected]
        for c in tracked:
            perception.start_tracking(frames[c], dets[c].center_px, dets[c].bbox_px)
        if tracked:
            rig.command_velocity(
                {f"{c}_pan_rad": math.radians(TRACK_PAN_DEG_S) for c in ("left", "right")}
            )
            for _ in range(TRACK_FRAMES):
                rig.drive(TRACK_DRIVE_M_S, 0.0)
                for c in tracked:
                    f = rig.frame(c)
                    res = perception.track(f)
                    truth = sim.truth(f).target
                    if res.lost or truth.center_px is None or not truth.visible:
                        continue
                    out["filter_px"].append(pixel_error_px(res.state.center_px, truth.center_px))
                    out["refined_px"].append(pixel_error_px(res.center_px, truth.center_px))
            rig.safe_stop()
        # drive on (no frames), turning a little, then look again: the target's world
        # position through the odometry, after the heads re-aim by the pose estimate
        for _ in range(round(DRIVE_ON_S / 0.1)):
            rig.drive(DRIVE_ON_M_S, math.radians(DRIVE_ON_YAW_DEG_S))
            rig.wait(0.1)
        rig.drive(0.0, 0.0)
        rig.wait(0.5)
        p_robot = apply_T(invert_T(rig.pose()), np.asarray(target, float))
        if p_robot[0] > 1.5:
            rig.command(kin.aim_targets(p_robot))
            rig.wait(SETTLE_S)
            pair = rig.capture_pair()
            dl, dr = perception.detect(pair.left), perception.detect(pair.right)
            st = perception.stereo(pair.left, dl, pair.right, dr)
            if st is not None:
                p_world = apply_T(pair.left.T_world_robot, np.asarray(st.position_robot_m))
                out["world_after_drive_m"].append(position_error_m(p_world, target))
    finally:
        sim.close()
    return out


def cases_of(profile, sources: tuple[str, ...] | None = None) -> dict:
    """{case name: realism profile}: "ideal" (every source off), each of `sources` (default:
    every source the profile enables) alone, and "all" (the profile itself)."""
    cases = {"ideal": profile.only(name="ideal")}
    for source in profile.enabled_sources() if sources is None else sources:
        cases[source] = profile.only(source)
    cases["all"] = profile
    return cases


def error_budget(
    profile,
    compiled,
    scene: str,
    trials: int,
    resolution: str,
    perception_model,
    focal_mm: float = FOCAL_MM,
    sources: tuple[str, ...] | None = None,
    on_case: Callable[[str, dict], None] | None = None,
) -> dict:
    """The budget.json document: for each case of `cases_of`, `trials` seeded trials and
    each figure's statistics record. `on_case(name, figures)` is called as each case ends
    (the command prints its row there)."""
    table: dict[str, dict] = {}
    for name, prof in cases_of(profile, sources).items():
        acc: dict[str, list[float]] = {k: [] for k in FIGURES}
        for t in range(trials):
            for k, v in trial(prof, compiled, t, resolution, perception_model, focal_mm).items():
                acc[k] += v
        table[name] = {k: stats(v) for k, v in acc.items()}
        if on_case is not None:
            on_case(name, table[name])
    return {
        "schema": "chameleon.budget/1",
        "scene": scene,
        "profile": profile.name,
        "trials": trials,
        "resolution": resolution,
        "focal_mm": focal_mm,
        "track": {
            "frames": TRACK_FRAMES,
            "pan_deg_s": TRACK_PAN_DEG_S,
            "drive_m_s": TRACK_DRIVE_M_S,
        },
        "sources": table,
    }


def plot_png(table: dict) -> bytes:
    """The budget plot (PNG bytes): per figure, each case's rms over its max."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(table)
    fig, axes = plt.subplots(1, len(FIGURES), figsize=(3.2 * len(FIGURES), 3.6))
    for ax, k in zip(axes, FIGURES, strict=True):
        rms = [table[n][k]["rms"] or 0.0 for n in names]
        mx = [table[n][k]["max"] or 0.0 for n in names]
        y = np.arange(len(names))
        ax.barh(y, mx, color="#cfd8e3", label="max")
        ax.barh(y, rms, color="#3b6ea8", label="rms")
        ax.set_yticks(y, names if ax is axes[0] else [""] * len(names))
        ax.invert_yaxis()
        ax.set_title(k)
    axes[0].legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return buf.getvalue()
