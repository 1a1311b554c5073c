"""The one place the dataset writer touches the simulated rig and its ground truth.

Truth comes from the simulator by frame (`SimRig.capture_truth`, the rig interface of
issue 8); code that changes with the simulator's API changes here only.
"""

from __future__ import annotations

from synth.backend import Backend, RenderOutput, RenderView


class SessionBackend(Backend):
    """Forwards to a worker's long-lived renderer and times it; closing it leaves the
    renderer open."""

    def __init__(self, inner: Backend):
        super().__init__(inner.scene)
        self.inner = inner
        self.name = inner.name
        self.render_s = 0.0  # time spent in the bare renderer
        self.render_cpu_s = 0.0  # CPU time of this thread in it (llvmpipe rasterises here)

    def render(self, view: RenderView) -> RenderOutput:
        import time

        t0, c0 = time.perf_counter(), time.thread_time()
        out = self.inner.render(view)
        self.render_s += time.perf_counter() - t0
        self.render_cpu_s += time.thread_time() - c0
        return out

    def close(self) -> None:  # the worker closes the real renderer
        pass


_PROFILES: dict = {}


def make_rig(job, spec, compiled, view, renderer: Backend):
    """The simulated rig of one sample: the view's robot pose and joints, its own noise
    generator and rig errors (`view.sim_seed`), the set's realism profile, drawn by the
    worker's `renderer` with the worker's sensor noise bank (seeded by the set's seed:
    drawing a bank costs ~70 ms, three times a 320x240 stereo render)."""
    from synth.realism.profile import load_realism
    from synth.sim_rig import SimRig

    if job.realism not in _PROFILES:
        _PROFILES[job.realism] = load_realism(job.realism)
    return SimRig(
        resolution=job.resolution,
        seed=view.sim_seed,
        backend=job.backend,
        spec=spec,
        start_pose=view.start_pose,
        joints=view.joints,
        compiled=compiled,
        realism=_PROFILES[job.realism],
        noise_bank_seed=job.seed,
        renderer=renderer,
    )


def capture_sample(rig, normals: bool = False):
    """One stereo exposure of `rig` (a synth.sim_rig.SimRig not yet rendered with): (frames
    by camera as the rig reported them, truth by camera: synth.ground_truth.FrameTruth
    with the target's truth, mask, depth and instance ids, and with `normals` the
    surface normals, all on the frame's pixels)."""
    from hw.spec import SIDES
    from synth.ground_truth import TruthRequest

    request = TruthRequest(target=True, mask=True, depth=True, instances=True, normals=normals)
    return rig.capture_truth(SIDES, request)
