"""Options every simulating command shares (--scene, --backend, --preset, --resolution,
--seed, --rig, --realism), turning them into a rig spec, a compiled scene, a realism
profile and a simulated rig with clear errors, and the parsing of comma-separated numbers
all commands use."""

from __future__ import annotations

import argparse
import math
import re
import sys

from cli.main import CliError
from cli.out_dir import check_out_dir  # noqa: F401  (shared by every command)


def add_sim_options(
    p: argparse.ArgumentParser,
    resolution: str = "640x480",
    preset: str = "draft",
    realism: str = "realistic",
) -> None:
    p.add_argument("--scene", default="sand", help="built-in scene (flat, sand) or a .toml file")
    add_render_options(p, resolution, preset)
    p.add_argument("--seed", type=seed_type, default=0, help="scene layout and sensor noise seed")
    add_realism_option(p, realism)


def add_render_options(p: argparse.ArgumentParser, resolution: str, preset: str) -> None:
    """--backend, --preset, --resolution and --rig: what renders and which rig it draws."""
    p.add_argument(
        "--backend",
        default="pyrender",
        choices=["pyrender", "blender"],
        help="renderer: pyrender (fast) or blender (Cycles on the CPU, photoreal)",
    )
    p.add_argument(
        "--preset",
        default=preset,
        choices=["draft", "validation"],
        help="Blender quality: draft (fast preview) or validation (denoised, depth of field)",
    )
    p.add_argument("--resolution", default=resolution, help="sensor readout mode")
    p.add_argument("--rig", default=None, help="TOML file overriding the rig spec")


def add_realism_option(p: argparse.ArgumentParser, default: str = "realistic") -> None:
    """--realism ideal|realistic|pessimistic|FILE: which errors the simulated rig makes."""
    p.add_argument(
        "--realism",
        default=default,
        metavar="ideal|realistic|pessimistic|FILE",
        help="the simulator's error profile: ideal (exact joints, calibration, timing), "
        "realistic (a Pelco-D rig's latency, quantisation, calibration, rolling shutter, "
        "slip...), pessimistic (the bad end of the same published figures: 4-frame VISCA "
        f"replies, uncalibrated skid steering...) or a TOML file on any (default: {default})",
    )


def load_realism_arg(text: str):
    """The realism profile a --realism value names; CliError (exit 2) names the key and
    the file when it is bad."""
    from synth.realism.profile import RealismError, load_realism

    try:
        return load_realism(text)
    except RealismError as exc:
        raise CliError(f"--realism: {exc}") from None


_COUNT_WORDS = {1: "one", 2: "two", 3: "three", 4: "four"}


def parse_numbers(text: str, flag: str, counts: tuple[int, ...], what: str = "") -> list[float]:
    """'1,-2.5' -> [1.0, -2.5]: finite numbers, as many as one of `counts`; else a
    CliError naming the flag, what it takes (`what`, e.g. "X,Y,Z metres") and the value."""
    words = " or ".join(_COUNT_WORDS.get(n, str(n)) for n in counts)
    noun = "finite number" if counts == (1,) else "finite comma-separated numbers"
    takes = f"{flag} takes {words} {noun}" + (f" {what}" if what else "")
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise CliError(f"{takes}, got {text!r}") from None
    if len(vals) not in counts or not all(math.isfinite(v) for v in vals):
        raise CliError(f"{takes}, got {text!r}")
    return vals


def number_type(
    lo: float | None = None, hi: float | None = None, unit: str = "", integer: bool = False
):
    """argparse `type=`: one finite number (an integer with `integer`) within [lo, hi];
    argparse turns the error into a usage message naming the flag (exit status 2)."""
    kind = "an integer" if integer else "one finite number"
    rng = ""
    if lo is not None and hi is not None:
        rng = f" in {lo:g}..{hi:g}"
    elif lo is not None:
        rng = f" >= {lo:g}"
    elif hi is not None:
        rng = f" <= {hi:g}"
    want = f"{kind}{rng}" + (f" ({unit})" if unit else "")

    def parse(text: str) -> float | int:
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            hint = " (one value, not a list)" if "," in text else ""
            raise argparse.ArgumentTypeError(f"takes {want}{hint}, got {text!r}") from None
        if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"takes {want}, got {text!r}")
        return v

    parse.__name__ = "integer" if integer else "number"
    return parse


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: X)" only where there is a default worth showing: not for required
    options, flags, None, or help that already says its default; floats as %g."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        d = action.default
        if (
            "%(default)" in text
            or "default" in text
            or action.required
            or d is None
            or d is argparse.SUPPRESS
            or isinstance(d, bool)
            or not action.option_strings
        ):
            return text
        shown = f"{d:g}" if isinstance(d, float) else str(d)
        return f"{text} (default: {shown.replace('%', '%%')})"


_SIZE = re.compile(r"^\s*([0-9.eE+-]+)\s*(?:[xX]\s*([0-9.eE+-]+))?\s*$")


def parse_size_deg(
    text: str, flag: str, default_height: float | None = None
) -> tuple[float, float]:
    """'160x36' -> (160.0, 36.0) degrees; with `default_height`, a bare '160' is allowed
    too. A clear error otherwise."""
    m = _SIZE.match(text or "")
    try:
        w = float(m.group(1))  # type: ignore[union-attr]
        h = float(m.group(2)) if m.group(2) is not None else default_height  # type: ignore
        if h is None:
            raise ValueError
    except (AttributeError, ValueError):
        form = "WIDTHxHEIGHT" if default_height is None else "WIDTH or WIDTHxHEIGHT"
        raise CliError(f"{flag} takes {form} in degrees, e.g. 160x36; got {text!r}") from None
    if not (math.isfinite(w) and math.isfinite(h) and w > 0 and h > 0):
        raise CliError(f"{flag} sizes must be positive finite degrees, got {text!r}")
    return w, float(h)


def make_sim_rig(args: argparse.Namespace, spec, compiled, **options):
    """The simulated rig the shared options describe (`options` go to SimRig as well)."""
    from synth.sim_rig import SimRig

    realism = getattr(args, "realism_profile", None)
    if realism is None:
        realism = load_realism_arg(getattr(args, "realism", "ideal"))
    return SimRig(
        realism=realism,
        resolution=args.resolution,
        seed=args.seed,
        backend=args.backend,
        spec=spec,
        compiled=compiled,
        backend_options=backend_options(args),
        **options,
    )


#: how far from the world origin positions may lie (m): the ground's far skirt
WORLD_RADIUS_M = 400.0


def seed_type(text: str) -> int:
    """argparse type: a seed is a non-negative integer."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"a seed is a non-negative integer, got {text!r}"
        ) from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"a seed is a non-negative integer, got {v}")
    return v


def check_in_world(xy: tuple[float, float], flag: str) -> None:
    """Positions must lie on the ground the scene has (within WORLD_RADIUS_M of the origin)."""
    if max(abs(xy[0]), abs(xy[1])) > WORLD_RADIUS_M:
        raise CliError(
            f"{flag} {xy[0]:g},{xy[1]:g} lies off the ground; x and y must be within "
            f"-{WORLD_RADIUS_M:g}..{WORLD_RADIUS_M:g} m"
        )


def check_above_ground(compiled, xyz: tuple[float, float, float], flag: str) -> None:
    """The target's centre at `xyz` (world m) must not lie under the terrain there."""
    from synth.scene import target_rest_position

    ground = float(compiled.terrain.height_at(xyz[0], xyz[1]))
    if xyz[2] < ground:
        rest = target_rest_position(compiled, xyz[0], xyz[1])[2]
        raise CliError(
            f"{flag} {xyz[0]:g},{xyz[1]:g},{xyz[2]:g} lies {ground - xyz[2]:.2f} m under the "
            f"ground (the terrain there is at Z = {ground:.3f} m); give Z >= {ground:.3f}, "
            f"e.g. {rest:.3f} to rest the target on the ground"
        )


#: the help text of --target-xyz, the same in every command that places a target
TARGET_XYZ_HELP = (
    "the target's ground position X,Y (world metres): it rests on the ground there; "
    "X,Y,ground says the same; a placement inside an object or a rock is refused, naming it"
)
#: how far (m) a given Z may lie from the resting height before a moving target says so
REST_Z_NOTE_M = 0.01


def target_on_ground(
    compiled, text: str, flag: str = "--target-xyz", z_given: str = "rest"
) -> tuple[float, float, float]:
    """The target's centre (world m) from 'X,Y', 'X,Y,ground' or 'X,Y,Z': on the ground at
    (X, Y), clear of every object (synth.placement). A numeric Z is taken as given where the
    command can hold it (`z_given="keep"`: a still render; it must not lie under the
    ground) and otherwise (`"rest"`: the target moves on the ground) replaced by the
    resting height, with a note on stderr when they differ by more than REST_Z_NOTE_M."""
    from synth.placement import PlacementError, place_target

    words = text.split(",")
    ground = len(words) == 3 and words[2].strip().lower() == "ground"
    vals = parse_numbers(
        ",".join(words[:2]) if ground else text, flag, (2, 3), "X,Y[,Z|ground] (m)"
    )
    check_in_world((vals[0], vals[1]), flag)
    try:
        rest = place_target(compiled, vals[0], vals[1], flag)
    except PlacementError as exc:
        raise CliError(str(exc)) from None
    if len(vals) == 2:
        return rest
    if z_given == "keep":
        check_above_ground(compiled, tuple(vals), flag)
        return (vals[0], vals[1], vals[2])
    if abs(vals[2] - rest[2]) > REST_Z_NOTE_M:
        print(
            f"note: {flag} Z = {vals[2]:g} m replaced by {rest[2]:.3f} m, the height at which "
            "the target rests on the ground there (give X,Y alone)",
            file=sys.stderr,
        )
    return rest


def load_sim_inputs(args: argparse.Namespace, allow_no_target: bool = False):
    """(RigSpec, CompiledScene) from the shared options; CliError names what is wrong.
    Also checks `args.out` (when there is one) before anything is rendered. A scene
    without a [target] table is refused unless `allow_no_target` (a command that can run
    on one, such as the mission)."""
    if getattr(args, "out", None) is not None:
        check_out_dir(args.out)
    from hw.spec import RigSpec, SpecError
    from synth.scene import SceneError, compile_scene, load_scene

    try:
        spec = RigSpec.load(args.rig)
        spec.sensor.mode(args.resolution)
        if any(spec.sensor.distortion):
            raise SpecError(
                "the simulator renders no lens distortion; set [sensor] distortion to "
                "[0, 0, 0, 0, 0] in the rig file for simulation"
            )
        scene = load_scene(args.scene, require_target=False)
        if scene.target is None and not allow_no_target:
            raise SceneError(
                f"{scene.source}: target is missing: this command needs a scene with a "
                "[target] table (`chameleon mission` runs on a scene without one)"
            )
        compiled = compile_scene(scene, args.seed)
    except (SpecError, SceneError) as exc:
        raise CliError(str(exc)) from None
    if hasattr(args, "realism"):
        args.realism_profile = load_realism_arg(args.realism)
    return spec, compiled


def backend_options(args: argparse.Namespace) -> dict:
    """Options for synth.backend.make_backend: the Blender preset, when Blender renders."""
    return {"preset": args.preset} if args.backend == "blender" else {}
