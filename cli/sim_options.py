"""Options every simulating command shares (--scene, --backend, --preset, --resolution,
--seed, --rig), and turning them into a rig spec and a compiled scene with clear errors."""

from __future__ import annotations

import argparse

from cli.main import CliError


def add_sim_options(
    p: argparse.ArgumentParser, resolution: str = "640x480", preset: str = "draft"
) -> None:
    p.add_argument("--scene", default="sand", help="built-in scene (flat, sand) or a .toml file")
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
    p.add_argument("--seed", type=int, default=0, help="scene layout and sensor noise seed")
    p.add_argument("--rig", default=None, help="TOML file overriding the rig spec")


def load_sim_inputs(args: argparse.Namespace):
    """(RigSpec, CompiledScene) from the shared options; CliError names what is wrong."""
    from hw.spec import RigSpec, SpecError
    from synth.scene import SceneError, compile_scene, load_scene

    try:
        spec = RigSpec.load(args.rig)
        spec.sensor.mode(args.resolution)
        compiled = compile_scene(load_scene(args.scene), args.seed)
    except (SpecError, SceneError) as exc:
        raise CliError(str(exc)) from None
    return spec, compiled


def backend_options(args: argparse.Namespace) -> dict:
    """Options for synth.backend.make_backend: the Blender preset, when Blender renders."""
    return {"preset": args.preset} if args.backend == "blender" else {}
