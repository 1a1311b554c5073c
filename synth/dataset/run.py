"""Making a set: check the folder, render the missing samples on an executor, finish.

Executors: ``serial`` (this process), ``processes`` (K local processes started with
`spawn`, as EGL contexts do not survive a fork, each keeping one renderer session) and
``ray`` (K Ray actors, each holding its renderer; a failed actor is restarted and its
unit retried, up to 2 times). Work goes out in units of one scene variant (the samples
that share a scene build), so each variant is built once per unit. Whatever the executor,
sample i is the same: it depends on (seed, i) alone.
"""

from __future__ import annotations

import shutil
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from synth.dataset.bop import BOP_DIR
from synth.dataset.manifest import (
    differences,
    finalize,
    fingerprint,
    read_manifest,
    record_partial,
    write_manifest,
)
from synth.dataset.randomise import variant_of
from synth.dataset.sequence_mcap import MCAP_DIR
from synth.dataset.worker import (
    Job,
    SampleWorker,
    complete_samples,
    remove_partial_samples,
    sample_id,
)

EXECUTORS = ("serial", "processes", "ray")
#: what a forced run deletes of an old set (nothing else in the folder is touched)
_SET_FILES = ("manifest.json", "coco.json", "recording.json", "validation.json", "validation.png")
#: and the validations of stacks on it (`chameleon validate`: validation-STACK.json, .png)
_SET_GLOBS = ("validation-*.json", "validation-*.png")


class DatasetError(ValueError):
    """The output folder or the request is wrong; the message says what to do."""


def prepare(out: Path, job: Job, force: bool) -> set[int]:
    """Check `out` against the job, clear what a killed run left; the samples done."""
    man = read_manifest(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"{out} is a file; give a directory")
    # hidden files alone (.keep, .DS_Store) leave a folder empty
    held = (
        sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) if out.is_dir() else []
    )
    if held and man is None:
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise DatasetError(
            f"{str(out)!r} is not empty (it holds {shown}) and holds no dataset (no "
            "manifest.json); give a new or empty directory"
        )
    if man is not None and man.get("fingerprint") != fingerprint(job):
        if not force:
            what = ", ".join(differences(man, job)) or "its manifest"
            raise DatasetError(
                f"{out} holds a set made with another config (differs in: {what}); give "
                "another --out, or --force to replace it"
            )
        shutil.rmtree(out / "samples", ignore_errors=True)
        shutil.rmtree(out / MCAP_DIR, ignore_errors=True)
        shutil.rmtree(out / BOP_DIR, ignore_errors=True)
        for name in _SET_FILES:
            (out / name).unlink(missing_ok=True)
        for pattern in _SET_GLOBS:
            for p in out.glob(pattern):
                p.unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    done = complete_samples(out)
    beyond = sorted(i for i in done if i >= job.count)
    if beyond:
        if not force:
            raise DatasetError(
                f"{out} holds {len(done)} samples, up to {sample_id(max(done))}, more than "
                f"--count {job.count}; give --count {max(done) + 1} or more, or --force to "
                "drop the extra ones"
            )
        for i in beyond:
            shutil.rmtree(out / "samples" / sample_id(i))
        done -= set(beyond)
    remove_partial_samples(out)
    write_manifest(out, job, "incomplete")
    return done


def units_of(job: Job, todo: Iterable[int]) -> list[list[int]]:
    """The missing samples grouped by scene variant, in order."""
    units: dict[int, list[int]] = {}
    for i in sorted(todo):
        units.setdefault(variant_of(job.config, i), []).append(i)
    return list(units.values())


# --- executors ---------------------------------------------------------------------------

_WORKER: SampleWorker | None = None


def _init_process(job: Job) -> None:
    global _WORKER
    _WORKER = SampleWorker(job)


def _init_pool_process(job: Job) -> None:
    """A process pool's worker: bound to its parent's life (synth.worker_lifetime)."""
    from synth.worker_lifetime import bind_to_parent

    bind_to_parent()
    _init_process(job)


def _make_unit(w: SampleWorker, unit: list[int], on_done=None) -> list[dict]:
    """The samples of one scene variant, then (with --mcap) its sequence's MCAP file."""
    out = w.make_many(unit, on_done)
    if w.job.mcap and unit:
        from synth.dataset.sequence_mcap import write_sequence_of

        write_sequence_of(w.out, w.job.config, w.job.count, unit[0], w.spec)
    return out


def _process_unit(unit: list[int]) -> list[dict]:
    assert _WORKER is not None
    return _make_unit(_WORKER, unit)


def _run_serial(job, units, done_cb) -> None:
    w = SampleWorker(job)
    try:
        for unit in units:
            _make_unit(w, unit, on_done=lambda r: done_cb([r]))
    finally:
        w.close()


def _run_processes(job, units, done_cb, workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ctx = multiprocessing.get_context("spawn")
    ex = ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_pool_process, initargs=(job,)
    )
    try:
        pending = {ex.submit(_process_unit, u) for u in units}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                done_cb(f.result())
    except KeyboardInterrupt:  # Ctrl-C or a stop signal: the workers go now, one line is said
        from synth.worker_lifetime import stop_pool

        stop_pool(ex)
        raise
    except BaseException:
        ex.shutdown(wait=True, cancel_futures=True)  # a failed unit stops the rest
        raise
    ex.shutdown(wait=True)


class _ActorBody:
    """A Ray actor's state: one SampleWorker (and its renderer) for its whole life."""

    def __init__(self, job: Job):
        _init_process(job)

    def make_unit(self, unit: list[int]) -> list[dict]:
        return _process_unit(unit)


def _run_ray(job, units, done_cb, workers: int, address: str | None) -> None:
    """K actors on a local Ray (loopback only) or, with `address`, on that cluster."""
    from synth.ray_local import RayMissing, ray_session

    try:
        with ray_session(address) as ray:
            Actor = ray.remote(max_restarts=2, max_task_retries=2, num_cpus=1)(_ActorBody)
            actors = [Actor.remote(job) for _ in range(max(1, min(workers, len(units))))]
            queue = list(units)
            running: dict[Any, Any] = {}
            for a in actors:
                if queue:
                    running[a.make_unit.remote(queue.pop(0))] = a
            while running:
                ready, _ = ray.wait(list(running), num_returns=1)
                for ref in ready:
                    a = running.pop(ref)
                    done_cb(ray.get(ref))
                    if queue:
                        running[a.make_unit.remote(queue.pop(0))] = a
            for a in actors:
                ray.kill(a)
    except RayMissing as exc:
        raise DatasetError(f"--executor ray {exc}") from None


# --- progress ----------------------------------------------------------------------------


class Progress:
    """A tqdm bar (rate, time left) on a terminal, else a plain line every `every` samples."""

    def __init__(self, total: int, already: int, stream=None, every: int | None = None):
        self.stream = stream or sys.stderr
        self.total, self.n = total, already
        self.start_n = already
        self.t0 = time.perf_counter()
        self.every = every or max(1, total // 10)
        self.bar = None
        if self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(
                total=total, initial=already, unit="sample", file=self.stream, smoothing=0.1
            )

    def update(self, k: int) -> None:
        before = self.n
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
        elif self.n // self.every != before // self.every or self.n == self.total:
            dt = time.perf_counter() - self.t0
            made = self.n - self.start_n
            rate = made / dt if dt > 0 else 0.0
            left = (self.total - self.n) / rate if rate > 0 else float("nan")
            eta = f", {left:.0f} s left" if left == left else ""
            print(
                f"  {self.n}/{self.total} samples ({rate * 3600:.0f}/h{eta})",
                file=self.stream,
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def generate(
    job: Job,
    executor: str = "serial",
    workers: int = 1,
    address: str | None = None,
    force: bool = False,
    on_progress: Callable[[int], None] | None = None,
    stream=None,
) -> dict[str, Any]:
    """Make (or finish) the set `job` describes; returns the summary."""
    if executor not in EXECUTORS:
        raise DatasetError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")
    out = Path(job.out)
    done = prepare(out, job, force)
    todo = sorted(set(range(job.count)) - done)
    units = units_of(job, todo)
    progress = Progress(job.count, len(done), stream)
    results: list[dict] = []
    seconds: dict[str, float] = {}

    def done_cb(batch: list[dict]) -> None:
        results.extend(batch)
        for r in batch:
            for k, v in r.get("seconds", {}).items():
                seconds[k] = seconds.get(k, 0.0) + v
        progress.update(len(batch))
        if on_progress is not None:
            on_progress(len(batch))

    t0 = time.perf_counter()
    try:
        if not units:
            pass
        elif executor == "serial" or (executor == "processes" and workers <= 1):
            _run_serial(job, units, done_cb)
        elif executor == "processes":
            _run_processes(job, units, done_cb, workers)
        else:
            _run_ray(job, units, done_cb, workers, address)
    except BaseException:  # Ctrl-C or a failed unit: the manifest lists the whole samples
        progress.close()
        try:
            record_partial(out, job)
        except OSError as exc:  # the disk is what failed: the error in hand says so
            print(f"could not list the samples made in manifest.json: {exc}", file=sys.stderr)
        raise
    progress.close()
    wall = time.perf_counter() - t0
    counts = finalize(out, job)
    made = [r for r in results if not r.get("skipped")]
    return {
        "made": len(made),
        "already": len(done) + len(results) - len(made),
        "wall_s": wall,
        "seconds": seconds,
        "counts": counts,
    }
