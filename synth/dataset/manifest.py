"""The set's manifest.json, coco.json and recording.json, and checking a set on disk.

``manifest.json``: {"schema", "status" ("incomplete" while samples are made and after a
run cut short, "complete" after), "fingerprint" (sha256 of the job: config, scenes, seed,
backend, preset, resolution, realism, rig file), "job", "config", "versions" (product and
dependencies), "counts", "categories", "files": {"relative/path": "sha256 hex"} for every
file of every sample plus coco.json, recording.json, the MCAP files
(synth.dataset.sequence_mcap) and the BOP layout (synth.dataset.bop) (after a run cut
short by Ctrl-C or an error: of its whole samples only)}. A run into a folder whose
manifest has another fingerprint is refused (unless forced); the count is not in the
fingerprint, so a set can be extended.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hw.atomic_io import write_text_atomic
from hw.spec import RigSpec
from synth.dataset.bop import BOP_DIR, finish_bop
from synth.dataset.coco import coco_document
from synth.dataset.labels import CATEGORIES
from synth.dataset.sequence_mcap import MCAP_DIR, finish_sequences, is_sequence_name
from synth.dataset.worker import (
    SAMPLE_NAME,
    Job,
    complete_samples,
    read_sample,
    sample_id,
    sha256_file,
)

MANIFEST_SCHEMA = "chameleon.dataset/1"
#: files other commands add to a sample (`chameleon perceive DIR`), not the set's own
DERIVED_FILES = ("perception.json",)
RECORDING_SCHEMA = "chameleon.recording/1"
_PACKAGES = (
    "chameleon-rig",
    "numpy",
    "scipy",
    "opencv-contrib-python-headless",
    "trimesh",
    "pyrender",
    "PyOpenGL",
    "zlib-ng",
)


def _dumps(doc: Any) -> str:
    return json.dumps(doc, indent=1, sort_keys=False, allow_nan=False) + "\n"


def job_identity(job: Job) -> dict[str, Any]:
    """What makes a set: everything of the job but its folder, count, threads and
    whether it writes MCAP files and the BOP layout (a set can gain them later). The
    per-sample extras (normals, flow) count where asked for only, so that a set made
    before they existed keeps its fingerprint."""
    d = asdict(job)
    for k in ("out", "count", "threads", "mcap", "bop"):
        d.pop(k)
    for k in ("normals", "flow"):
        if not d[k]:
            d.pop(k)
    d["scenes"] = list(d["scenes"])
    rig = job.rig
    d["rig_sha256"] = sha256_file(Path(rig)) if rig else None
    return d


def fingerprint(job: Job) -> str:
    text = json.dumps(job_identity(job), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def versions(backend: str) -> dict[str, str]:
    out = {"python": platform.python_version()}
    pkgs = _PACKAGES + (("bpy",) if backend == "blender" else ())
    for p in pkgs:
        try:
            out[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            out[p] = "not installed"
    return out


def read_manifest(out: Path) -> dict | None:
    p = out / "manifest.json"
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError:
        return {"schema": None, "fingerprint": None}


def differences(old: dict, job: Job) -> list[str]:
    """Names of the job fields in which a manifest's job differs from `job`."""
    new = job_identity(job)
    prev = old.get("job", {})
    return sorted(k for k in set(new) | set(prev) if new.get(k) != prev.get(k))


def write_manifest(out: Path, job: Job, status: str, files=None, counts=None) -> None:
    doc = {
        "schema": MANIFEST_SCHEMA,
        "status": status,
        "fingerprint": fingerprint(job),
        "job": job_identity(job),
        "count": job.count,
        "realism": {"profile": job.realism, "applied": True},
        "config": job.config,
        "versions": versions(job.backend),
        "categories": {str(k): v for k, v in CATEGORIES.items()},
        "counts": counts or {},
        "files": files or {},
    }
    write_text_atomic(out / "manifest.json", _dumps(doc))


def sample_files(out: Path, i: int, doc: dict | None = None) -> dict[str, str]:
    """{"samples/<id>/<name>": sha256 hex} of every file of the whole sample `i` (the list
    in its sample.json, `doc` if read already, and sample.json itself)."""
    doc = read_sample(out, i) if doc is None else doc
    rel = f"samples/{sample_id(i)}"
    files = {f"{rel}/{name}": digest for name, digest in doc["files"].items()}
    files[f"{rel}/sample.json"] = sha256_file(out / rel / "sample.json")
    return files


def record_partial(out: Path, job: Job) -> int:
    """The manifest of a run cut short (Ctrl-C, a failed unit): status "incomplete",
    listing the files of exactly the whole samples on disk, so that `--verify` checks
    them; coco.json and recording.json are left as they were. Returns how many samples
    it lists. (A killed run keeps the empty incomplete manifest `prepare` wrote.)"""
    files: dict[str, str] = {}
    done = sorted(complete_samples(out))
    for i in done:
        files.update(sample_files(out, i))
    write_manifest(out, job, "incomplete", files, {"samples": len(done)})
    return len(done)


def finalize(out: Path, job: Job) -> dict[str, Any]:
    """coco.json, recording.json and the complete manifest from the samples on disk;
    returns the counts."""
    files: dict[str, str] = {}
    images, by_scene, by_mode = [], Counter(), Counter()
    visible = 0
    names = []
    for i in range(job.count):
        doc = read_sample(out, i)
        sid = sample_id(i)
        rel = f"samples/{sid}"
        names.append(rel)
        files.update(sample_files(out, i, doc))
        cap = json.loads((out / rel / "capture.json").read_text())
        by_scene[doc["scene"]] += 1
        by_mode[doc["view"]["mode"]] += 1
        for side, anns in doc["annotations"].items():
            c = cap["cameras"][side]
            visible += bool(c["target"]["visible"])
            images.append(
                {
                    "file_name": f"{rel}/{c['image']}",
                    "width": c["width"],
                    "height": c["height"],
                    "sample": sid,
                    "camera": side,
                    "annotations": anns,
                }
            )
    coco = coco_document(
        images, {"description": "chameleon-rig synthetic validation set", "seed": job.seed}
    )
    write_text_atomic(out / "coco.json", json.dumps(coco, allow_nan=False) + "\n")
    rec = {
        "schema": RECORDING_SCHEMA,
        "resolution": job.resolution,
        "spec": "default" if job.rig is None else job.rig,
        "backend": job.backend,
        "seed": job.seed,
        "captures": names,
    }
    write_text_atomic(out / "recording.json", _dumps(rec))
    spec = RigSpec.load(job.rig)
    files.update(finish_sequences(out, job.config, job.count, spec, write=job.mcap))
    files.update(finish_bop(out, job.config, job.count, write=job.bop))
    files["coco.json"] = sha256_file(out / "coco.json")
    files["recording.json"] = sha256_file(out / "recording.json")
    counts = {
        "samples": job.count,
        "images": len(images),
        "annotations": len(coco["annotations"]),
        "target_visible_images": visible,
        "by_scene": dict(sorted(by_scene.items())),
        "by_mode": dict(sorted(by_mode.items())),
    }
    write_manifest(out, job, "complete", files, counts)
    return counts


#: missing samples `verify` names before it says "..."
MISSING_SHOWN = 5


def verify(out: Path) -> list[str]:
    """Every problem of the set at `out` (empty: every checksum and count holds)."""
    man = read_manifest(out)
    if man is None:
        return [f"{out}: no manifest.json (not a dataset)"]
    if man.get("schema") != MANIFEST_SCHEMA:
        return [f"{out}/manifest.json: unreadable or schema {man.get('schema')!r}"]
    problems = []
    if man.get("status") != "complete":
        problems.append(
            f"{out}: the set is incomplete (status {man.get('status')!r}); run the same "
            "command again to finish it"
        )
    files: dict[str, str] = man.get("files", {})
    for rel, digest in sorted(files.items()):
        p = out / rel
        if not p.is_file():
            problems.append(f"{rel}: missing")
        elif sha256_file(p) != digest:
            problems.append(f"{rel}: checksum differs from the manifest (changed or corrupt)")
    count = int(man.get("count", 0))
    have = complete_samples(out)
    missing = sorted(set(range(count)) - have)
    if missing:  # one line, however many: a count and the first few
        first = ", ".join(sample_id(i) for i in missing[:MISSING_SHOWN])
        more = ", ..." if len(missing) > MISSING_SHOWN else ""
        problems.append(f"samples: {len(missing)} of {count} missing ({first}{more})")
    sdir = out / "samples"
    for p in sorted(sdir.iterdir()) if sdir.is_dir() else ():
        if not SAMPLE_NAME.match(p.name):
            problems.append(f"samples/{p.name}: not a sample (left by an interrupted run?)")
        elif int(p.name) >= count:
            problems.append(f"samples/{p.name}: beyond the manifest's count {count}")
        else:
            for f in sorted(p.iterdir()):
                rel = f"samples/{p.name}/{f.name}"
                derived = f.name in DERIVED_FILES
                if rel not in files and not derived and man.get("status") == "complete":
                    problems.append(f"{rel}: not in the manifest")
    mdir = out / MCAP_DIR
    for p in sorted(mdir.iterdir()) if mdir.is_dir() and man.get("status") == "complete" else ():
        if not is_sequence_name(p.name):
            problems.append(f"{MCAP_DIR}/{p.name}: not a sequence (left by an interrupted run?)")
            continue
        for f in sorted(p.iterdir()) if p.is_dir() else ():
            rel = f"{MCAP_DIR}/{p.name}/{f.name}"
            if rel not in files:
                problems.append(f"{rel}: not in the manifest")
    bdir = out / BOP_DIR
    for f in sorted(bdir.rglob("*")) if bdir.is_dir() and man.get("status") == "complete" else ():
        rel = str(f.relative_to(out))
        if f.is_file() and rel not in files:
            problems.append(f"{rel}: not in the manifest")
    return problems
