"""`chameleon budget`: the error budget of the realism profile - which error source costs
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
Each figure is {"rms", "max"} over trials (and tracked frames). Writes DIR/budget.json
and DIR/budget.png; prints the table.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from cli.main import CliError
from cli.sim_options import (
    HelpFormatter,
    add_realism_option,
    check_out_dir,
    load_realism_arg,
    number_type,
    seed_type,
)
from hw.atomic_io import write_text_atomic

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


def _angle_deg(az1, el1, az2, el2) -> float:
    def unit(az, el):
        return np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])

    c = float(np.clip(unit(az1, el1) @ unit(az2, el2), -1.0, 1.0))
    return math.degrees(math.acos(c))


def _trial(
    profile, compiled, trial: int, resolution: str, perception_model, focal_mm: float = FOCAL_MM
) -> dict:
    """One trial's errors: {figure: [values]}."""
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
                _angle_deg(
                    d.bearing.azimuth_rad, d.bearing.elevation_rad, t.azimuth_rad, t.elevation_rad
                )
            )
        st = perception.stereo(pair.left, dets["left"], pair.right, dets["right"])
        if st is not None:
            tl, tr = truths["left"], truths["right"]
            mid_true = 0.5 * (tl.T_world_cam[:3, 3] + tr.T_world_cam[:3, 3])
            true_range = float(np.linalg.norm(np.asarray(target) - mid_true))
            out["range_pct"].append(100.0 * abs(st.range_m - true_range) / true_range)
            p_world = apply_T(pair.left.T_world_robot, np.asarray(st.position_robot_m))
            out["world_m"].append(float(np.linalg.norm(p_world - np.asarray(target))))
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
                    cu, cv = truth.center_px
                    fu, fv = res.state.center_px
                    out["filter_px"].append(math.hypot(fu - cu, fv - cv))
                    out["refined_px"].append(
                        math.hypot(res.center_px[0] - cu, res.center_px[1] - cv)
                    )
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
                out["world_after_drive_m"].append(
                    float(np.linalg.norm(p_world - np.asarray(target)))
                )
    finally:
        sim.close()
    return out


def _summary(values: list[float]) -> dict:
    if not values:
        return {"rms": None, "max": None, "n": 0}
    a = np.asarray(values, float)
    return {"rms": float(np.sqrt(np.mean(a**2))), "max": float(a.max()), "n": int(a.size)}


def run(args: argparse.Namespace) -> int:
    from synth.scene import SceneError, compile_scene, load_scene

    if not 1 <= args.trials <= 1000:  # a bound against a typo's endless run
        raise CliError(f"--trials must be in 1..1000, got {args.trials}")
    check_out_dir(args.out)
    from hw.spec import RigSpec, SpecError

    try:
        RigSpec().sensor.mode(args.resolution)
    except SpecError as exc:
        raise CliError(f"--resolution: {exc}") from None
    profile = load_realism_arg(args.realism)
    try:
        compiled = compile_scene(load_scene(args.scene), args.seed)
    except SceneError as exc:
        raise CliError(f"--scene: {exc}") from None
    from perception.target_model import TargetModel

    model = TargetModel.load()
    sources = profile.enabled_sources()
    if args.sources is not None:
        wanted = [x.strip() for x in args.sources.split(",") if x.strip()]
        unknown = [x for x in wanted if x not in sources]
        if unknown or not wanted:
            raise CliError(
                f"--sources {args.sources!r}: choose from the profile's enabled sources "
                f"{', '.join(sources) or '(none)'}"
            )
        sources = tuple(wanted)
    cases = {"ideal": profile.only(name="ideal")}
    for source in sources:
        cases[source] = profile.only(source)
    cases["all"] = profile
    table: dict[str, dict] = {}
    for name, prof in cases.items():
        acc: dict[str, list[float]] = {k: [] for k in FIGURES}
        for trial in range(args.trials):
            for k, v in _trial(
                prof, compiled, trial, args.resolution, model, args.focal_mm
            ).items():
                acc[k] += v
        table[name] = {k: _summary(v) for k, v in acc.items()}
        print(_row(name, table[name]), flush=True)
    doc = {
        "schema": "chameleon.budget/1",
        "scene": args.scene,
        "profile": profile.name,
        "trials": args.trials,
        "resolution": args.resolution,
        "focal_mm": args.focal_mm,
        "track": {
            "frames": TRACK_FRAMES,
            "pan_deg_s": TRACK_PAN_DEG_S,
            "drive_m_s": TRACK_DRIVE_M_S,
        },
        "sources": table,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "budget.json", json.dumps(doc, indent=2, allow_nan=False) + "\n")
    _plot(table, out / "budget.png")
    return 0


def _row(name: str, figs: dict) -> str:
    cells = []
    for k in FIGURES:
        s = figs[k]
        cells.append("-" if s["rms"] is None else f"{s['rms']:.3g}/{s['max']:.3g}")
    return f"{name:12s} " + " ".join(f"{c:>16s}" for c in cells)


def _plot(table: dict, path: Path) -> None:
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
    fig.savefig(path, dpi=100)
    plt.close(fig)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "budget",
        help="error budget: accuracy lost to each realism error source",
        description=(
            "Run detection, stereo ranging and tracking against truth with each error "
            "source of the realism profile alone, none, and all together; write "
            "DIR/budget.json and DIR/budget.png and print the table (rms/max per figure)."
        ),
        formatter_class=HelpFormatter,
    )
    p.add_argument("--scene", default="sand", help="built-in scene or a .toml file")
    p.add_argument("--trials", type=int, default=5, help="seeded trials per source (1..1000)")
    p.add_argument("--seed", type=seed_type, default=0, help="scene seed")
    p.add_argument("--resolution", default="320x240", help="sensor readout mode")
    p.add_argument("--out", default="renders/budget", help="output folder")
    p.add_argument(
        "--focal-mm",
        type=number_type(6.0, 36.0, "mm"),
        default=FOCAL_MM,
        help="both lenses' focal length in every trial (the search detects at 6 mm)",
    )
    p.add_argument(
        "--sources",
        default=None,
        help="comma-separated error sources to run alone (default: every enabled one)",
    )
    add_realism_option(p, "realistic")
    p.set_defaults(func=run)
