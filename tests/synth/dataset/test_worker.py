"""The sample writer: the capture layout of `chameleon render`, whole samples only."""

import json

import cv2
import numpy as np

from synth.capture_io import read_capture, write_capture
from synth.dataset.config import load_config
from synth.dataset.worker import Job, SampleWorker, complete_samples


def _job(out, **kw):
    return Job(
        out=str(out),
        scenes=("flat",),
        seed=2,
        backend="pyrender",
        preset="draft",
        resolution="320x240",
        realism="ideal",
        rig=None,
        config=load_config(),
        count=2,
        **kw,
    )


def test_a_sample_is_a_capture_directory_as_write_capture_makes_it(tmp_path):
    w = SampleWorker(_job(tmp_path / "set"))
    try:
        r = w._render(0)
        w._commit(w._encode(r))
    finally:
        w.close()
    sdir = tmp_path / "set" / "samples" / "000000"
    doc = json.loads((sdir / "sample.json").read_text())
    ref = tmp_path / "ref"
    header = {
        k: json.loads((sdir / "capture.json").read_text())[k]
        for k in ("scene", "backend", "seed", "sample", "resolution")
    }
    t = r["compiled"].target
    header["target_info"] = {"shape": t.shape, "size_m": t.size_m}
    write_capture(ref, r["frames"], header, r["truth"])
    for p in ref.iterdir():
        if p.suffix == ".png":  # the same pixels (the dataset's RGB encoder is its own)
            a = cv2.imread(str(sdir / p.name), cv2.IMREAD_UNCHANGED)
            b = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            assert a.dtype == b.dtype and np.array_equal(a, b), p.name
        else:
            assert (sdir / p.name).read_bytes() == p.read_bytes(), p.name
    cap = read_capture(sdir)
    for side, f in cap.frames.items():
        assert np.array_equal(f.image, r["frames"][side].image)
        assert cap.truths[side].target.visible == r["truth"][side].target.visible
    assert set(doc["files"]) | {"sample.json"} == {p.name for p in sdir.iterdir()}
    assert complete_samples(tmp_path / "set") == {0}


def test_an_existing_sample_is_not_rewritten(tmp_path):
    w = SampleWorker(_job(tmp_path / "set"))
    try:
        first = w.make(1)
        before = (tmp_path / "set" / "samples" / "000001" / "left.png").stat().st_mtime_ns
        again = w.make(1)
    finally:
        w.close()
    assert not first["skipped"] and again["skipped"]
    after = (tmp_path / "set" / "samples" / "000001" / "left.png").stat().st_mtime_ns
    assert after == before


_ONE_CORE_PROBE = """
import ctypes, json, os, sys, tempfile
from pathlib import Path
sys.path.insert(0, os.getcwd())
from synth.dataset.config import load_config
from synth.dataset.worker import Job, SampleWorker
out = Path(tempfile.mkdtemp()) / "set"
job = Job(str(out), ("flat",), 2, "pyrender", "draft", "320x240", "ideal", None,
          load_config(), 1)
w = SampleWorker(job)
w.make(0)
names = []
for t in os.listdir("/proc/self/task"):
    try:
        names.append(open(f"/proc/self/task/{t}/comm").read().strip())
    except OSError:  # a thread that has just ended
        pass
blas = {}
for path in {line.split()[-1] for line in open("/proc/self/maps") if "openblas" in line.lower()}:
    lib = ctypes.CDLL(path)
    for fn in ("openblas_get_num_threads64_", "openblas_get_num_threads"):
        if hasattr(lib, fn):
            blas[path] = getattr(lib, fn)()
            break
print(json.dumps({"threads": names, "blas_threads": blas}))
"""


def test_a_pyrender_worker_renders_and_multiplies_on_its_own_thread(tmp_path):
    """In a fresh process (EGL reads LP_NUM_THREADS once, when it starts), a worker that
    has rendered a sample runs no llvmpipe rasteriser thread and OpenBLAS with one thread,
    as the OS and OpenBLAS itself report: one worker is one core's work."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[3]
    env = {k: v for k, v in os.environ.items() if k not in ("LP_NUM_THREADS",)}
    env["PYTHONPATH"] = str(root)
    r = subprocess.run(
        [sys.executable, "-c", _ONE_CORE_PROBE],
        cwd=root,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert not [n for n in got["threads"] if n.startswith("llvmpipe")], got["threads"]
    assert got["blas_threads"] and set(got["blas_threads"].values()) == {1}, got
