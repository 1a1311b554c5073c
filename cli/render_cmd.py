"""`chameleon render`: one physically configured stereo capture with exact ground truth."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from cli.main import CliError
from cli.sim_options import (
    TARGET_XYZ_HELP,
    HelpFormatter,
    add_sim_options,
    check_in_world,
    load_sim_inputs,
    make_sim_rig,
    parse_numbers,
    target_on_ground,
)


def _pair(text: str, flag: str) -> tuple[float, float]:
    """One value for both eyes, or LEFT,RIGHT."""
    v = parse_numbers(text, flag, (1, 2), "(one for both eyes, or LEFT,RIGHT)")
    return (v[0], v[-1])


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="render one stereo capture of a scene with ground truth",
        description=(
            "Render both cameras of the rig once, with the joints where you put them, and "
            "write DIR/left.png, right.png (8-bit RGB), *_mask.png (target pixels), "
            "*_depth.png (16-bit mm) and capture.json (intrinsics, poses, joint state and "
            "the target's ground truth). The robot stands at the world origin facing +x "
            "unless --robot-pose moves it. Negative values work as --pan-deg -20,20 or "
            "--pan-deg=-20,20."
        ),
        formatter_class=HelpFormatter,
    )
    add_sim_options(p, resolution="640x480", preset="draft", realism="ideal")
    p.add_argument("--focal-mm", default="6", help="focal length, one value or LEFT,RIGHT")
    p.add_argument("--neck-deg", default="0", help="neck pan (right +)")
    p.add_argument(
        "--pan-deg",
        default="0,0",
        help="camera pans: one value for both eyes, or LEFT,RIGHT (right +)",
    )
    p.add_argument(
        "--tilt-deg",
        default="-5,-5",
        help="camera tilts: one value for both eyes, or LEFT,RIGHT (up +)",
    )
    p.add_argument(
        "--target-xyz",
        default=None,
        help=TARGET_XYZ_HELP + "; with X,Y,Z its centre is put at that height as given",
    )
    p.add_argument(
        "--robot-pose", default="0,0,0", help="robot X,Y (m) and yaw (deg, left +) in the world"
    )
    p.add_argument("--no-noise", action="store_true", help="turn shot and read noise off")
    p.add_argument("--out", default="renders/capture", help="output directory")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from hw.errors import JointLimitError
    from hw.interface import JointState, check_joint_limits
    from synth.capture_io import write_capture
    from synth.ground_truth import TruthRequest

    spec, compiled = load_sim_inputs(args)
    fl, fr = _pair(args.focal_mm, "--focal-mm")
    neck = parse_numbers(args.neck_deg, "--neck-deg", (1,))[0]
    pl, pr = _pair(args.pan_deg, "--pan-deg")
    tl, tr = _pair(args.tilt_deg, "--tilt-deg")
    rx, ry, ryaw = parse_numbers(args.robot_pose, "--robot-pose", (3,), "X,Y (m),YAW (deg)")
    r = math.radians
    joints = JointState(r(neck), r(pl), r(tl), r(pr), r(tr), fl, fr)
    try:
        check_joint_limits(spec, joints.as_dict())
    except JointLimitError as exc:
        raise CliError(f"{exc} (see --rig to change the rig's limits)") from None
    check_in_world((rx, ry), "--robot-pose")
    if args.target_xyz is not None:
        txyz = target_on_ground(compiled, args.target_xyz, z_given="keep")
        compiled = compiled.with_target_at(txyz)

    rig = make_sim_rig(
        args,
        spec,
        compiled,
        start_pose=(rx, ry, r(ryaw)),
        joints=joints,
        sensor_noise=not args.no_noise,
    )
    try:
        frames, truths = rig.capture_truth(request=TruthRequest(target=True, mask=True, depth=True))
    finally:
        rig.close()
    t = compiled.target
    header = {
        "scene": compiled.name,
        "backend": args.backend,
        "seed": args.seed,
        "resolution": args.resolution,
        "target_info": {"shape": t.shape, "size_m": t.size_m},
    }
    path = write_capture(Path(args.out), frames, header, truths)
    for side in frames:
        tt = truths[side].target
        where = (
            f"at ({tt.center_px[0]:.1f}, {tt.center_px[1]:.1f}) px" if tt.visible else "not visible"
        )
        print(f"{side}: target {where}, range {tt.range_m:.2f} m")
    print(f"wrote {path}")
    return 0
