"""The mission's scene loading for the command line: a scene file without a [target]
table is a scene with no target in it."""

from __future__ import annotations

import tomllib
from pathlib import Path

from cli.main import CliError

_PLACEHOLDER_TARGET = {
    "shape": "sphere",
    "size_m": 0.3,
    "position_m": [0.0, 0.0],
    "albedo": [0.6, 0.02, 0.02],
}


def load_mission_inputs(args):
    """(RigSpec, CompiledScene, has_target). A scene file without [target] loads with a
    placeholder target that the mission command buries under the ground (never seen)."""
    from cli.sim_options import load_sim_inputs

    p = Path(str(args.scene))
    if p.suffix == ".toml" and p.is_file():
        try:
            data = tomllib.loads(p.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError):
            data = None  # load_sim_inputs names the error
        if isinstance(data, dict) and "target" not in data:
            from cli.sim_options import check_out_dir
            from hw.spec import RigSpec, SpecError
            from synth.scene import SceneError, _parse, compile_scene

            if getattr(args, "out", None):
                check_out_dir(args.out)
            data["target"] = dict(_PLACEHOLDER_TARGET)
            try:
                spec = RigSpec.load(args.rig)
                spec.sensor.mode(args.resolution)
                compiled = compile_scene(_parse(data, str(p)), args.seed)
            except (SpecError, SceneError) as exc:
                raise CliError(str(exc)) from None
            return spec, compiled, False
    spec, compiled = load_sim_inputs(args)
    return spec, compiled, True
