"""Dataset throughput: samples per hour per core per backend and preset, and what the
writer adds (simulation, truth, instance ids, COCO, checksums, PNGs, fsyncs) to the bare
renderer; and --workers 2 against one worker with pyrender.

    python benchmarks/bench_dataset.py [--samples N] [--blender-samples N] [--realism P]

For each backend each sample is made by the dataset writer (one process, the default
config) and its camera views are then rendered again by the bare renderer alone (radiance
only, on the same warm renderer session), interleaved so that the load of a shared machine
weighs on both alike. Prints one JSON document:

    {"dataset": {"pyrender": {"samples_per_hour_per_core": ., "overhead": ., ...},
                 "blender_draft": {...}, "blender_validation": {...},
                 "workers": {"speedup_2_vs_1": ., ...}, "workers_speedup": .}}

`overhead` is (writer time - bare render time) / bare render time per sample with the
scene builds (one per variant of `views_per_variant` samples: pyrender re-bakes its
lighting, Blender rebuilds its scene) counted as the writer's; `overhead_per_view` leaves
them out (what a sample costs once its variant is built). "per core": a pyrender worker
is one core's work (llvmpipe rasterises on its thread); Cycles uses every core this process
may use, so Blender's rate is divided by them.

On a shared machine wall time swings with the other jobs' load, so each figure also comes
as CPU time (`cpu_*`: the seconds of every thread of the process), which the load inflates
far less: `overhead_cpu` is the overhead of the CPU seconds per sample, and
`cpu_split_ms_per_sample` the worker thread's CPU by part (scene builds, bare renderer,
simulated rig and truth, camera PNGs, other PNGs, the rest of writing) beside the bare
renderer's (with pyrender; Cycles renders in threads of its own, which it misses). For
--workers (`--workers-only` runs just that) the CPU seconds of the worker processes come
with the wall times, and `one_worker_cores` (CPU seconds per wall second) says how much of
the 2 cores one worker keeps busy; `steady_speedup_2_vs_1` compares the rates between the
first and last progress lines, without the start-up of the processes; `workers_speedup` is
the speed-up with start-up, each with the load average around it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _job(out, backend, preset, resolution, count, threads=0, realism="ideal"):
    from synth.dataset.config import load_config
    from synth.dataset.worker import Job

    return Job(
        out=str(out),
        scenes=("flat", "sand"),
        seed=1,
        backend=backend,
        preset=preset,
        resolution=resolution,
        realism=realism,
        rig=None,
        config=load_config(),
        count=count,
        threads=threads,
    )


def _bare_render_s(out: Path, job, worker, i: int) -> float:
    """Seconds the bare renderer takes for sample i's camera views (radiance only): wall
    and this thread's CPU (llvmpipe rasterises on it)."""
    import numpy as np

    from hw.optics import intrinsics_for
    from hw.transforms import make_T
    from synth.backend import RenderView

    cap = json.loads((out / "samples" / f"{i:06d}" / "capture.json").read_text())
    T_target = make_T(t=np.array(cap["target"]["position_world_m"]))
    total = cpu = 0.0
    for c in cap["cameras"].values():
        intr = intrinsics_for(worker.spec, c["focal_mm"], job.resolution)
        view = RenderView(np.array(c["T_world_cam"]), intr, T_target)
        t0, c0 = time.perf_counter(), time.thread_time()
        worker._backend.render(view)
        total += time.perf_counter() - t0
        cpu += time.thread_time() - c0
    return total, cpu


def bench_backend(
    backend: str, preset: str, resolution: str, count: int, warmup: int = 0, realism="ideal"
) -> dict:
    """The writer and the bare renderer interleaved sample by sample on one warm renderer
    session, so that the load of a shared machine weighs on both alike. The first `warmup`
    samples (the process's start-up: imports, EGL and shaders, the noise bank, ~0.5 s with
    pyrender, which 24 samples would share as ~20 ms each) are made first and reported
    apart, as `warmup_s`."""
    from synth.dataset.manifest import finalize
    from synth.dataset.run import prepare
    from synth.dataset.worker import SampleWorker

    cores = len(os.sched_getaffinity(0)) if backend == "blender" else 1
    tmp = Path(tempfile.mkdtemp(prefix="bench-dataset-"))
    try:
        job = _job(tmp / "set", backend, preset, resolution, warmup + count, realism=realism)
        prepare(tmp / "set", job, force=False)
        w = SampleWorker(job)
        made = bare = made_cpu = bare_cpu = bare_thread = 0.0
        split = {"scene": 0.0, "render": 0.0, "sim_truth": 0.0, "write": 0.0}
        try:
            t0 = time.perf_counter()
            for i in range(warmup):
                w.make(i)
                _bare_render_s(tmp / "set", job, w, i)
            warmup_s = time.perf_counter() - t0
            w.cpu_s = dict.fromkeys(w.cpu_s, 0.0)
            for i in range(warmup, warmup + count):
                t0, c0 = time.perf_counter(), time.process_time()
                r = w.make(i)  # waits for its own write
                made += time.perf_counter() - t0
                made_cpu += time.process_time() - c0
                for k in split:
                    split[k] += r["seconds"][k]
                c0 = time.process_time()
                wall, thread = _bare_render_s(tmp / "set", job, w, i)
                bare += wall
                bare_thread += thread
                bare_cpu += time.process_time() - c0
        finally:
            w.close()
        t0, c0 = time.perf_counter(), time.process_time()
        finalize(tmp / "set", job)
        made += time.perf_counter() - t0  # coco.json, recording.json, the manifest
        made_cpu += time.process_time() - c0
        per, bare_per = made / count, bare / count
        cpu_per, bare_cpu_per = made_cpu / count, bare_cpu / count
        return {
            "resolution": resolution,
            "realism": realism,
            "samples": count,
            "warmup_samples": warmup,
            "warmup_s": warmup_s,
            "cores": cores,
            "samples_per_hour_per_core": 3600.0 / per / cores,
            "seconds_per_sample": per,
            "bare_render_s_per_sample": bare_per,
            "overhead": (per - bare_per) / bare_per,
            "overhead_per_view": (per - split["scene"] / count - bare_per) / bare_per,
            "cpu_s_per_sample": cpu_per,
            "bare_render_cpu_s_per_sample": bare_cpu_per,
            "overhead_cpu": (cpu_per - bare_cpu_per) / bare_cpu_per,
            # CPU ms a sample of the worker's thread, by part (SampleWorker.cpu_s), and
            # of the bare renderer on the same thread
            "cpu_split_ms_per_sample": {
                **{k: 1e3 * v / count for k, v in w.cpu_s.items()},
                "total": 1e3 * sum(w.cpu_s.values()) / count,
                "bare_render": 1e3 * bare_thread / count,
            },
            "split_s_per_sample": {
                "scene_build": split["scene"] / count,
                "render": split["render"] / count,
                "sim_and_truth": split["sim_truth"] / count,
                "write": split["write"] / count,
            },
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _run_timed(cmd: list[str], env: dict) -> tuple[float, list[tuple[float, int]]]:
    """Run `cmd`; its wall time and (seconds since start, samples done) of each progress
    line it prints (`  N/TOTAL samples ...`, one per tenth of the set)."""
    import re
    import subprocess

    line = re.compile(r"^\s+(\d+)/\d+ samples")
    marks = []
    t0 = time.perf_counter()
    with subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) as p:
        assert p.stderr is not None
        for raw in p.stderr:
            m = line.match(raw.decode(errors="replace"))
            if m:
                marks.append((time.perf_counter() - t0, int(m.group(1))))
        rc = p.wait()
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {rc}")
    return time.perf_counter() - t0, marks


def bench_workers(resolution: str, count: int) -> dict:
    """`chameleon dataset --workers 1` and `--workers 2` as fresh processes, each worker
    one core's work (llvmpipe rasterising on the worker's thread, the writer inline):
    wall time with start-up (imports, spawning the worker processes, EGL, the first
    scene, the noise bank) and the steady rate between the first and the last progress
    line (one per tenth of the set), which leaves the start-up out; `startup_s` is the
    wall time the steady rate does not account for."""
    import resource

    root = Path(__file__).resolve().parents[1]
    code = "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))"
    tmp = Path(tempfile.mkdtemp(prefix="bench-workers-"))
    try:
        walls, cpus, rates, loads = {}, {}, {}, {}
        for k in (1, 2):
            cmd = [sys.executable, "-c", code, "dataset", "--resolution", resolution]
            cmd += ["--count", str(count), "--seed", "1", "--realism", "ideal"]
            cmd += ["--preset", "draft", "--workers", str(k), "--out", str(tmp / f"w{k}")]
            env = {**os.environ, "PYTHONPATH": str(root)}
            env.pop("LP_NUM_THREADS", None)  # the worker's own setting
            load0 = os.getloadavg()[0]
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            walls[k], marks = _run_timed(cmd, env)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            loads[k] = [load0, os.getloadavg()[0]]
            cpus[k] = (r1.ru_utime + r1.ru_stime) - (r0.ru_utime + r0.ru_stime)
            (ta, na), (tb, nb) = marks[0], marks[-1]
            rates[k] = (nb - na) / (tb - ta) if tb > ta else None
            shutil.rmtree(tmp / f"w{k}", ignore_errors=True)
        steady = rates[2] / rates[1] if rates[1] and rates[2] else None
        return {
            "resolution": resolution,
            "samples": count,
            "one_worker_s": walls[1],
            "two_workers_s": walls[2],
            "speedup_2_vs_1": walls[1] / walls[2],
            "samples_per_hour": {
                "one_worker": 3600 * count / walls[1],
                "two_workers": 3600 * count / walls[2],
            },
            "steady_samples_per_hour": {
                "one_worker": rates[1] and 3600 * rates[1],
                "two_workers": rates[2] and 3600 * rates[2],
            },
            "steady_speedup_2_vs_1": steady,
            "startup_s": {
                "one_worker": rates[1] and walls[1] - count / rates[1],
                "two_workers": rates[2] and walls[2] - count / rates[2],
            },
            "one_worker_cpu_s": cpus[1],
            "two_workers_cpu_s": cpus[2],
            "one_worker_cores": cpus[1] / walls[1],
            "two_workers_cores": cpus[2] / walls[2],
            "load_average_1min": loads,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=12, help="pyrender samples")
    ap.add_argument(
        "--blender-samples",
        type=int,
        default=4,
        help="Blender draft samples (4: one scene variant, its build shared as in a set)",
    )
    ap.add_argument("--validation-samples", type=int, default=1, help="Blender validation")
    ap.add_argument(
        "--worker-samples", type=int, default=400, help="samples of the --workers 1/2 runs"
    )
    ap.add_argument("--resolution", default="640x480", help="pyrender resolution")
    ap.add_argument(
        "--realism",
        default="ideal",
        help="the pyrender rows' realism profile (ideal: the writer's own cost; realistic, "
        "dataset's default, adds the lens and exposure warp from a 2x source and its sensor)",
    )
    ap.add_argument("--blender-resolution", default="320x240")
    ap.add_argument("--skip-blender", action="store_true")
    ap.add_argument(
        "--workers-only", action="store_true", help="only the --workers 1 vs 2 comparison"
    )
    ap.add_argument("--skip-workers", action="store_true", help="no --workers 1 vs 2 runs")
    ap.add_argument(
        "--quick", action="store_true", help="seconds: 2 pyrender samples at 320x240, no more"
    )
    a = ap.parse_args()
    if a.quick:
        a.samples, a.resolution, a.skip_blender, a.skip_workers = 2, "320x240", True, True
    load0 = os.getloadavg()[0]
    res: dict = {}
    if a.workers_only:
        res["workers"] = bench_workers(a.resolution, a.worker_samples)
        res["workers_speedup"] = res["workers"]["speedup_2_vs_1"]
        res["load_average_1min"] = [load0, os.getloadavg()[0]]
        print(json.dumps({"dataset": res}, indent=1, allow_nan=False))
        return
    if not a.skip_workers:  # first: a Blender session left in this process takes CPU
        res["workers"] = bench_workers(a.resolution, a.worker_samples)
        res["workers_speedup"] = res["workers"]["speedup_2_vs_1"]
    res["pyrender"] = bench_backend(
        "pyrender", "draft", a.resolution, a.samples, warmup=1, realism=a.realism
    )
    if not a.skip_blender:
        res["blender_draft"] = bench_backend(
            "blender", "draft", a.blender_resolution, a.blender_samples
        )
        res["blender_validation"] = bench_backend(
            "blender", "validation", a.blender_resolution, a.validation_samples
        )
    # a shared machine: how busy it was (1-minute load average, start and end)
    res["load_average_1min"] = [load0, os.getloadavg()[0]]
    print(json.dumps({"dataset": res}, indent=1, allow_nan=False))


if __name__ == "__main__":
    main()
