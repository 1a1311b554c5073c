"""A set's optional MCAP files (`chameleon dataset --mcap`): one per sequence.

A *sequence* is the samples of one scene variant: ``views_per_variant`` consecutive samples
(the last one may be shorter) that share the scene build. Sequence ``<first>-<last>``
(sample ids) is the rosbag2 directory ``DIR/mcap/<first>-<last>/`` (``metadata.yaml`` and
``<first>-<last>.mcap``), written by `chameleon record`'s writer (hw.recording: McapWriter,
RigMcap) with its topics and ROS 2 message types: per sample and camera
``/<camera>/image/compressed`` (CompressedImage, PNG: the sample's ``<camera>.png`` file) and
``/<camera>/camera_info`` (CameraInfo, the sample's ``<camera>_camera_info.yaml``), ``/tf``
(the pose estimate and the joints the frame carries), and once per sample
``/joint_states`` (the left frame's joints); ``/tf_static`` once.

Stamps: sample k of a sequence (k = 0, 1, ...) plays at ``k * SAMPLE_PERIOD_S`` plus each
frame's start of exposure after the sample's earliest one (the rig's left-right offset
and jitter, a fraction of a millisecond), so a viewer steps through the views one a
second.

The files are written from the finished samples on disk (a sequence appears whole or not
at all: written under ``mcap/.tmp-*/``, synced, renamed): by the worker that made a scene
variant's samples, right after them (`write_sequence_of`), and at the end of the run for
any still missing (`finish_sequences`); a sequence whose folder exists is kept; folders
under ``mcap/`` that are no sequence of the set (left by a kill, or the old last sequence
of a set since extended) are removed at the end.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import uuid
from pathlib import Path

from synth.dataset.randomise import variant_of

#: seconds between consecutive samples of a sequence in its MCAP file
SAMPLE_PERIOD_S = 1.0
MCAP_DIR = "mcap"
_NAME = re.compile(r"^\d{6}-\d{6}$")


def sequences(config: dict, count: int) -> dict[str, list[int]]:
    """{"<first>-<last>": sample indices} of a set of `count` samples."""
    by_variant: dict[int, list[int]] = {}
    for i in range(count):
        by_variant.setdefault(variant_of(config, i), []).append(i)
    return {f"{ix[0]:06d}-{ix[-1]:06d}": ix for ix in by_variant.values()}


def sequence_files(out: Path, name: str) -> list[str]:
    """The paths (relative to `out`) of sequence `name`'s files."""
    return [f"{MCAP_DIR}/{name}/metadata.yaml", f"{MCAP_DIR}/{name}/{name}.mcap"]


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_sequence(out: Path, name: str, indices: list[int], spec) -> Path:
    """Write sequence `name` (samples `indices`, in order) of the set at `out` from its
    samples on disk; returns its folder."""
    from hw.recording.mcap_writer import McapWriter
    from hw.recording.rig_mcap import RigMcap
    from synth.capture_io import read_capture
    from synth.dataset.worker import sample_id

    root = out / MCAP_DIR
    stage = root / f".tmp-{uuid.uuid4().hex[:8]}"
    stage.mkdir(parents=True)
    try:
        bag = stage / name
        with McapWriter(bag, image_format="png") as writer:
            rig = RigMcap(writer, spec)
            for k, i in enumerate(indices):
                cap = read_capture(out / "samples" / sample_id(i), with_truth=False)
                t0 = k * SAMPLE_PERIOD_S - min(f.stamp_s for f in cap.frames.values())
                frames = {
                    side: dataclasses.replace(f, stamp_s=t0 + f.stamp_s)
                    for side, f in cap.frames.items()
                }
                sdir = out / "samples" / sample_id(i)
                pngs = {side: (sdir / f"{side}.png").read_bytes() for side in frames}
                rig.write_frames(frames, encoded=pngs)  # the sample's own PNG files
                first = next(iter(frames.values()))
                rig.write_joints(first.stamp_s, first.joints)
        for p in bag.iterdir():
            _fsync(p)
        _fsync(bag)
        final = root / name
        os.rename(bag, final)  # atomic: the sequence appears whole
        _fsync(root)
        return final
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def write_sequence_of(out: Path, config: dict, count: int, i: int, spec) -> Path | None:
    """Write the sequence that holds sample `i` unless its folder exists (a worker calls
    this when it has made the samples of a scene variant, so that sequences are written
    by the workers, side by side, as the set is made); every sample of that sequence must
    be on disk. Returns the folder written, or None."""
    name, indices = next((n, ix) for n, ix in sequences(config, count).items() if i in ix)
    if (out / MCAP_DIR / name).is_dir():
        return None
    return write_sequence(out, name, indices, spec)


def finish_sequences(out: Path, config: dict, count: int, spec, write: bool) -> dict[str, str]:
    """Remove what under mcap/ is no sequence of the set, write the missing sequences if
    `write`, and return {"relative/path": sha256 hex} of every sequence file there."""
    from synth.dataset.worker import sha256_file

    root = out / MCAP_DIR
    want = sequences(config, count)
    if root.is_dir():
        for p in root.iterdir():
            ours = is_sequence_name(p.name) or p.name.startswith(".tmp-")
            whole = all((out / rel).is_file() for rel in sequence_files(out, p.name))
            if ours and (p.name not in want or not whole):
                shutil.rmtree(p) if p.is_dir() else p.unlink()
    files: dict[str, str] = {}
    for name, indices in want.items():
        if not (root / name).is_dir():
            if not write:
                continue
            write_sequence(out, name, indices, spec)
        for rel in sequence_files(out, name):
            files[rel] = sha256_file(out / rel)
    return files


def is_sequence_name(name: str) -> bool:
    return bool(_NAME.match(name))
