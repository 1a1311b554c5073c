"""Rendering and writing samples: one `SampleWorker` per process, one renderer session each.

A sample is written into ``samples/.tmp-<id>-<random>/``, every file flushed to disk, the
folder synced, then renamed to ``samples/<id>/`` (and the parent synced): a sample appears
whole or not at all, whenever the process dies. A sample that already exists is never
rewritten. Files of sample <id> (see docs/formats/dataset.md): the capture layout of
`chameleon render` (``left.png``, ``right.png``, ``*_mask.png``, ``*_depth.png``,
``capture.json``), ``*_instances.png`` (8-bit instance ids, the legend in sample.json),
``*_semantic.png`` (8-bit category ids, synth.dataset.labels.CATEGORIES),
``*_camera_info.yaml`` (ROS camera_info: the calibration the robot has, the nominal K at
its reported zoom), ``*_camera_info_true.yaml`` (the K and lens the image was rendered
with), with ``--normals`` ``*_normals.png`` (synth.dataset.normals), with ``--flow`` the
optical flow towards the sequence's neighbours (synth.dataset.flow), and ``sample.json``
(what was drawn, the legend, every object's pose and 3-D box (synth.dataset.objects),
COCO annotations per camera and the sha256 of every other file). See
docs/formats/dataset-outputs.md.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from synth.blas_threads import blas_on_own_thread

SAMPLE_SCHEMA = "chameleon.dataset.sample/1"
SAMPLE_NAME = re.compile(r"^\d{6}$")


def sample_id(i: int) -> str:
    return f"{i:06d}"


@dataclass(frozen=True)
class Job:
    """Everything a worker needs to make any sample of a set (picklable)."""

    out: str
    scenes: tuple[str, ...]
    seed: int
    backend: str
    preset: str
    resolution: str
    realism: str
    rig: str | None
    config: dict = field(hash=False)
    count: int = 0
    #: Blender's render threads per worker (0: all cores); a pyrender worker always
    #: renders on its own thread (`renderer_on_own_thread`)
    threads: int = 0
    #: also write an MCAP file per sequence (synth.dataset.sequence_mcap) at the end
    mcap: bool = False
    #: also write each camera's surface normals (``<camera>_normals.png``)
    normals: bool = False
    #: also write optical flow between consecutive samples of a sequence
    #: (synth.dataset.flow: ``<camera>_flow_forward.flo`` and ``_backward``)
    flow: bool = False
    #: also write the BOP layout of every sequence (synth.dataset.bop) at the end
    bop: bool = False


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def complete_samples(out: Path) -> set[int]:
    """Indices of the whole samples under out/samples (a folder with its sample.json)."""
    d = out / "samples"
    if not d.is_dir():
        return set()
    return {
        int(p.name)
        for p in d.iterdir()
        if SAMPLE_NAME.match(p.name) and (p / "sample.json").is_file()
    }


def remove_partial_samples(out: Path) -> int:
    """Delete the temporary folders of samples a killed run left; returns how many."""
    d = out / "samples"
    n = 0
    for p in d.glob(".tmp-*") if d.is_dir() else ():
        shutil.rmtree(p, ignore_errors=True)
        n += 1
    return n


def keep_freed_memory() -> None:
    """Have glibc keep freed memory for reuse instead of returning it to the system: a
    sample's big temporaries (read-backs, float64 depth, PNG buffers) otherwise come back
    as fresh pages every time, ~2700 page faults per 640x480 sample (~10 MB; measured),
    ~300 with this. The price is that the process keeps its peak heap. A no-op where the
    C library is not glibc."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # malloc.h
    mallopt(M_MMAP_THRESHOLD, 32 << 20)  # blocks under 32 MB from the heap, not mmap
    mallopt(M_TRIM_THRESHOLD, 1 << 30)  # give back only when 1 GB lies free at the top


def renderer_on_own_thread() -> None:
    """Have Mesa's llvmpipe rasterise on the thread that draws (``LP_NUM_THREADS=0``)
    instead of its own rasteriser threads, so that a pyrender worker is one core's work
    and K workers scale with K cores (with its threads one worker kept ~1.4 cores busy and
    two on 2 cores made 1.3x one). Read once, when EGL first starts in the process, so it
    must run before that; a value already in the environment is kept. The pixels are the
    same either way (llvmpipe's tiles do not depend on the thread count)."""
    os.environ.setdefault("LP_NUM_THREADS", "0")


CPU_PARTS = ("scene", "render", "sim_truth", "camera_png", "other_png", "write_rest")


class SampleWorker:
    """Makes samples of one job, keeping one renderer session for all of them (pyrender
    hands its OpenGL context from one scene variant to the next; Blender keeps its one
    in-process session). Scene variants are built once per run of consecutive samples."""

    def __init__(self, job: Job):
        from hw.spec import RigSpec
        from synth.scene import load_scene

        keep_freed_memory()
        if job.backend == "pyrender":
            renderer_on_own_thread()
        blas_on_own_thread()
        self.job = job
        self.out = Path(job.out)
        self.spec = RigSpec.load(job.rig)
        self.scene_defs = {s: load_scene(s) for s in set(job.scenes)}
        self._variant_index: int | None = None
        self._variant: dict | None = None
        self._compiled = None
        self._legend: list[dict] = []
        self._backend = None
        self.timings = {"scene_s": 0.0, "render_s": 0.0, "sim_truth_s": 0.0, "write_s": 0.0}
        #: CPU seconds of the worker's thread by part (what a shared machine's load
        #: inflates least): the scene variant builds, the bare renderer (read-backs
        #: included), the simulated rig and truth (sensor model, joints, target truth),
        #: the camera PNGs, the other PNGs, the rest of writing (annotations, JSON, YAML,
        #: hashes)
        self.cpu_s = dict.fromkeys(CPU_PARTS, 0.0)
        self._png_cpu_s = 0.0
        #: synth.dataset.flow.FlowInputs of the samples next to the one being made
        self._flow_cache: dict[int, Any] = {}

    # -- the renderer session ----------------------------------------------------------

    def _backend_options(self) -> dict:
        if self.job.backend == "blender":
            opts: dict[str, Any] = {"preset": self.job.preset, "spec": self.spec}
            if self.job.threads:
                opts["threads"] = self.job.threads
            return opts
        return {}

    def _use_variant(self, v: int) -> None:
        from synth.backend import make_backend
        from synth.dataset.labels import label_parts
        from synth.dataset.randomise import draw_variant, name_instances, variant_scene
        from synth.scene import compile_scene

        if v == self._variant_index:
            return
        job = self.job
        variant = draw_variant(job.config, list(job.scenes), job.seed, v)
        base = self.scene_defs[variant["scene"]]
        variant = name_instances(base, variant)
        sdef = variant_scene(base, variant)
        compiled, legend = label_parts(compile_scene(sdef, variant["scene_seed"]))
        old = self._backend
        backend = make_backend(job.backend, compiled, **self._backend_options())
        if old is not None and hasattr(backend, "adopt_renderer"):
            backend.adopt_renderer(old)
        if old is not None and old is not backend:
            old.close()
        self._backend = backend
        self._variant_index, self._variant = v, variant
        self._compiled, self._legend = compiled, legend

    def close(self) -> None:
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    # -- samples ---------------------------------------------------------------------------

    def make(self, i: int) -> dict[str, Any]:
        """Render and write sample `i` unless it exists; returns its summary."""
        return self.make_many([i])[0]

    def make_many(self, indices, on_done=None) -> list[dict[str, Any]]:
        """Render and write the samples `indices` (those that exist are skipped); returns
        their summaries (with the seconds spent, which never go to disk), calling
        `on_done(summary)` as each is on disk.

        A worker is one core's work: it renders, encodes and hashes on its own thread
        (llvmpipe rasterises inline, see `renderer_on_own_thread`); only a sample's
        commit (write, fsync, rename: waiting on the disk, next to no CPU) goes to a
        background thread while the next sample renders, at most two waiting. So K
        workers keep K cores busy and no more."""
        from concurrent.futures import ThreadPoolExecutor

        results: list[dict[str, Any]] = []
        pending: list = []

        def finish(fut) -> None:
            r = fut.result()
            results.append(r)
            if on_done is not None:
                on_done(r)

        indices = list(indices)
        wanted = set(indices)

        def exists(i: int) -> bool:
            return (self.out / "samples" / sample_id(i) / "sample.json").is_file()

        with ThreadPoolExecutor(1, thread_name_prefix="sample-commit") as pool:

            def submit(encoded) -> None:
                encoded = self._seal(encoded)
                while len(pending) >= 2:
                    finish(pending.pop(0))
                pending.append(pool.submit(self._commit, encoded))

            # with --flow a sample waits for its successor in the sequence (its forward
            # flow needs that sample's pose and depth) when that one is made next
            waiting = None
            try:
                for i in indices:
                    if exists(i):
                        if waiting is not None:
                            submit(waiting)
                            waiting = None
                        finish(_Done({"index": i, "skipped": True}))
                        continue
                    encoded = self._encode(self._render(i))
                    if waiting is not None:
                        submit(waiting)
                        waiting = None
                    nxt = i + 1
                    if self.job.flow and self._same_sequence(i, nxt) and nxt in wanted:
                        if not exists(nxt):
                            waiting = encoded
                            continue
                    submit(encoded)
                if waiting is not None:
                    submit(waiting)
                    waiting = None
            finally:
                while pending:
                    finish(pending.pop(0))
        return results

    # -- flow between the samples of a sequence (--flow) ---------------------------------

    def _same_sequence(self, i: int, j: int) -> bool:
        from synth.dataset.randomise import variant_of

        return j >= 0 and variant_of(self.job.config, i) == variant_of(self.job.config, j)

    def _flow_inputs(self, j: int):
        """Sample j's synth.dataset.flow.FlowInputs: made this run, or read from disk, or
        (a neighbour outside this run: beyond the set's count, say) rendered for it."""
        from synth.dataset.flow import FlowInputs

        hit = self._flow_cache.get(j)
        if hit is not None:
            return hit
        sdir = self.out / "samples" / sample_id(j)
        if (sdir / "sample.json").is_file():
            got = FlowInputs.from_disk(j, sdir)
        else:
            blobs, _doc, arrays = self._files(self._render(j))
            got = FlowInputs.from_blobs(j, blobs["capture.json"], *arrays)
        self._flow_cache[j] = got
        return got

    def _flow_files(self, i: int) -> dict[str, bytes]:
        """Sample i's flow files towards its neighbours in its sequence."""
        from synth.dataset.flow import encode_flo, flow_between

        here = self._flow_inputs(i)
        out: dict[str, bytes] = {}
        for name, j in (("forward", i + 1), ("backward", i - 1)):
            if not self._same_sequence(i, j):
                continue
            there = self._flow_inputs(j)
            for side in here.capture["cameras"]:
                flow, visible = flow_between(here, there, side)
                out[f"{side}_flow_{name}.flo"] = encode_flo(flow)
                out[f"{side}_flow_{name}_visible.png"] = _png(visible.astype(np.uint8) * 255)
        for k in [k for k in self._flow_cache if abs(k - i) > 1]:
            del self._flow_cache[k]
        return out

    def _seal(self, e: dict[str, Any]) -> dict[str, Any]:
        """Add the sample's flow files (with --flow) and its sample.json (the checksum of
        every other file) to an encoded sample."""
        t0, c0 = time.perf_counter(), time.thread_time()
        blobs, doc = e["blobs"], e.pop("doc")
        if self.job.flow:
            blobs.update(self._flow_files(doc["index"]))
        doc["files"] = {n: hashlib.sha256(b).hexdigest() for n, b in sorted(blobs.items())}
        blobs["sample.json"] = (
            json.dumps(doc, separators=(",", ":"), allow_nan=False) + "\n"
        ).encode()
        dt = time.perf_counter() - t0
        self.timings["write_s"] += dt
        self.cpu_s["write_rest"] += time.thread_time() - c0
        e["summary"]["seconds"]["write"] += dt
        return e

    def _render(self, i: int) -> dict[str, Any]:
        from synth.dataset.randomise import draw_view, variant_of
        from synth.dataset.rig_access import SessionBackend, capture_sample, make_rig

        job = self.job
        t0, c0 = time.perf_counter(), time.thread_time()
        self._use_variant(variant_of(job.config, i))
        t1, c1 = time.perf_counter(), time.thread_time()
        view = draw_view(job.config, self.spec, job.resolution, self._compiled, job.seed, i)
        session = SessionBackend(self._backend)
        target_at = self._compiled.with_target_at(view.target_position_m)
        rig = make_rig(job, self.spec, target_at, view, session)
        frames, truth = capture_sample(rig, normals=job.normals)
        ids = {side: t.instance_ids for side, t in truth.items()}
        t2, c2 = time.perf_counter(), time.thread_time()
        self.cpu_s["scene"] += c1 - c0
        self.cpu_s["render"] += session.render_cpu_s
        self.cpu_s["sim_truth"] += (c2 - c1) - session.render_cpu_s
        self.timings["scene_s"] += t1 - t0
        self.timings["render_s"] += session.render_s
        self.timings["sim_truth_s"] += (t2 - t1) - session.render_s
        return {
            "i": i,
            "view": view,
            "frames": frames,
            "truth": truth,
            "ids": ids,
            "variant": self._variant,
            "compiled": target_at,
            "legend": self._legend,
            "seconds": {
                "scene": t1 - t0,
                "render": session.render_s,
                "sim_truth": (t2 - t1) - session.render_s,
            },
        }

    def _encode(self, r: dict[str, Any]) -> dict[str, Any]:
        """The sample's files as bytes and its summary (the CPU part of writing)."""
        t0, c0 = time.perf_counter(), time.thread_time()
        blobs, doc, arrays = self._files(r)
        if self.job.flow:
            from synth.dataset.flow import FlowInputs

            self._flow_cache[r["i"]] = FlowInputs.from_blobs(r["i"], blobs["capture.json"], *arrays)
        dt = time.perf_counter() - t0
        self.timings["write_s"] += dt
        self.cpu_s["write_rest"] += time.thread_time() - c0 - self._png_cpu_s
        summary = {
            "index": r["i"],
            "skipped": False,
            "scene": doc["scene"],
            "mode": doc["view"]["mode"],
            "visible": {s: bool(t.target.visible) for s, t in r["truth"].items()},
            "seconds": {**r["seconds"], "write": dt},
        }
        return {"sid": doc["id"], "blobs": blobs, "doc": doc, "summary": summary}

    def _commit(self, e: dict[str, Any]) -> dict[str, Any]:
        """Put an encoded sample on disk (background thread); its summary. An encoded
        sample not sealed yet (`_seal`) is sealed first."""
        if "doc" in e:
            e = self._seal(e)
        t0 = time.perf_counter()
        _commit_sample(self.out / "samples", e["sid"], e["blobs"])
        e["summary"]["seconds"]["commit"] = time.perf_counter() - t0
        return e["summary"]

    def _files(self, r: dict[str, Any]) -> tuple[dict[str, bytes], dict, tuple[dict, dict]]:
        """The sample's files but sample.json, its document without "files" (`_seal`
        adds both), and (depth millimetres, instance ids) by camera as written."""
        from synth.capture_io import capture_json, depth_to_png16, dumps_compact
        from synth.dataset.camera_info import camera_info_yaml
        from synth.dataset.coco import instance_annotations
        from synth.dataset.labels import semantic_from_instances
        from synth.dataset.normals import normals_to_png16
        from synth.dataset.objects import object_records

        job, variant, legend = self.job, r["variant"], r["legend"]
        i, view, frames, ids = r["i"], r["view"], r["frames"], r["ids"]
        truth = r["truth"]
        sid = sample_id(i)
        t = r["compiled"].target
        header = {
            "scene": variant["scene"],
            "backend": job.backend,
            "seed": job.seed,
            "sample": i,
            "resolution": job.resolution,
            "target_info": {"shape": t.shape, "size_m": t.size_m},
        }
        # the capture layout of synth.capture_io.write_capture, written here so that all
        # of a sample's files reach the disk in one batch of parallel fsyncs
        blobs: dict[str, bytes] = {}
        annotations = {}
        self._png_cpu_s = 0.0

        def png(img: np.ndarray, part: str = "other_png") -> bytes:
            c0 = time.thread_time()
            data = _png(img)
            dt = time.thread_time() - c0
            self.cpu_s[part] += dt
            self._png_cpu_s += dt
            return data

        depth_mm, instances = {}, {}
        for side, f in frames.items():
            ft = truth[side]
            inst = instances[side] = ids[side].astype(np.uint8)
            depth_mm[side] = depth_to_png16(ft.depth_m)
            blobs[f"{side}.png"] = png(f.image, "camera_png")
            blobs[f"{side}_mask.png"] = png(ft.mask.astype(np.uint8) * 255)
            blobs[f"{side}_depth.png"] = png(depth_mm[side])
            blobs[f"{side}_instances.png"] = png(inst)
            blobs[f"{side}_semantic.png"] = png(semantic_from_instances(inst, legend))
            # what a ROS user gets: the calibration the robot has (the nominal K at the
            # zoom it reports), and beside it the K the image was rendered with
            info = camera_info_yaml(f.intrinsics, f"{side}_camera")
            blobs[f"{side}_camera_info.yaml"] = info.encode()
            true_info = camera_info_yaml(ft.intrinsics, f"{side}_camera")
            blobs[f"{side}_camera_info_true.yaml"] = true_info.encode()
            if ft.normals_cam is not None:
                blobs[f"{side}_normals.png"] = png(normals_to_png16(ft.normals_cam))
            annotations[side] = instance_annotations(ids[side], legend)
        blobs["capture.json"] = (dumps_compact(capture_json(frames, header, truth)) + "\n").encode()
        doc = {
            "schema": SAMPLE_SCHEMA,
            "id": sid,
            "index": i,
            "scene": variant["scene"],
            "realism": job.realism,
            "variant": variant,
            "view": view.to_json(),
            "legend": legend,
            "objects": object_records(r["compiled"], legend),
            "annotations": annotations,
        }
        return blobs, doc, (depth_mm, instances)


def _png(img: np.ndarray) -> bytes:
    """PNG bytes of an RGB camera frame (HxWx3 uint8), a label image (HxW uint8: masks,
    instance and semantic ids) or 16-bit depth (HxW uint16), each with the filter and
    deflate settings that suit it (synth.dataset.png_rgb: 3-7x faster than cv2.imencode
    on 640x480 labels and depth, 3.4x on camera frames, files as small or smaller)."""
    from synth.dataset.png_rgb import (
        encode_png_gray16,
        encode_png_labels8,
        encode_png_rgb8,
        encode_png_rgb16,
    )

    if img.ndim == 3:
        return encode_png_rgb16(img) if img.dtype == np.uint16 else encode_png_rgb8(img)
    if img.dtype == np.uint16:
        return encode_png_gray16(img)
    return encode_png_labels8(img)


_SYNC_POOL = None


def _commit_sample(samples: Path, sid: str, blobs: dict[str, bytes]) -> None:
    """Write `blobs` into samples/.tmp-<sid>-*, sync every file (in parallel: the journal
    commits them together, 17 ms where one after another took 100 ms) and the folder,
    then rename it to samples/<sid> and sync samples/. If another attempt made <sid>
    first, that one stays."""
    global _SYNC_POOL
    from concurrent.futures import ThreadPoolExecutor

    if _SYNC_POOL is None:
        _SYNC_POOL = ThreadPoolExecutor(16, thread_name_prefix="fsync")
    samples.mkdir(parents=True, exist_ok=True)
    tmp = samples / f".tmp-{sid}-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        paths = []
        for name, data in blobs.items():
            (tmp / name).write_bytes(data)
            paths.append(tmp / name)
        list(_SYNC_POOL.map(_fsync_path, paths))
        _fsync_dir(tmp)
        final = samples / sid
        try:
            os.rename(tmp, final)  # atomic; fails if another attempt already made it
        except OSError:
            if not (final / "sample.json").is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
        _fsync_dir(samples)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _fsync_path(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class _Done:
    """A finished result in the shape of a future."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


def read_sample(out: Path, i: int) -> dict:
    return json.loads((out / "samples" / sample_id(i) / "sample.json").read_text())
