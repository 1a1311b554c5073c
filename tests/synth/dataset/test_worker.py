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
