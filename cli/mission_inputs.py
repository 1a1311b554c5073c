"""The mission's scene loading for the command line: a scene file without a [target]
table is a scene with no target in it (synth.scene), which the mission searches for
its whole budget and ends "not found"."""

from __future__ import annotations


def load_mission_inputs(args):
    """(RigSpec, CompiledScene, has_target) from the shared simulator options."""
    from cli.sim_options import load_sim_inputs

    spec, compiled = load_sim_inputs(args, allow_no_target=True)
    return spec, compiled, compiled.has_target
