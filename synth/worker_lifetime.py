"""Worker processes that live no longer than their parent and leave Ctrl-C to it.

`bind_to_parent()` runs first in every worker process the product starts (the dataset's,
validate's and the experiment's process pools): a worker whose parent dies (even by
`kill -9`, which runs no clean-up in the parent) ends within `POLL_S` seconds, and a Ctrl-C
on the terminal, which the terminal sends to every process of the foreground group, is left
to the parent, which stops its workers and prints one line (the workers print no
traceback). Whatever a worker was writing is written atomically by its writer, so a set
whose workers die this way resumes as one whose parent was killed.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
import time

#: seconds between a worker's checks that its parent still lives
POLL_S = 0.5
#: prctl(2)'s option that sends the caller a signal when its parent thread dies (Linux)
_PR_SET_PDEATHSIG = 1


def bind_to_parent() -> None:
    """In a worker process: ignore SIGINT, and end (SIGTERM, or exit 1) when the parent
    process dies: through Linux's parent-death signal where there is one, and a daemon
    thread that polls the parent's pid every `POLL_S` s everywhere (a parent-death signal
    follows the thread that started the worker, not the process)."""
    import multiprocessing

    # the pid of the process that started this one (multiprocessing knows it even when that
    # process died before this line ran, where getppid() would already name its reaper)
    started_by = multiprocessing.parent_process()
    parent = started_by.pid if started_by is not None else os.getppid()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
        except (OSError, AttributeError):  # no prctl: the poll below still holds
            pass
    if os.getppid() != parent:  # died before the signal was armed
        os._exit(1)
    threading.Thread(target=_watch, args=(parent,), name="parent-watch", daemon=True).start()


def _watch(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(POLL_S)
    os._exit(1)


def stop_pool(pool) -> None:
    """Stop a `concurrent.futures.ProcessPoolExecutor` now: cancel what has not started and
    terminate its workers (their current unit is lost; it is redone on resume), rather
    than wait for the units they are running."""
    pool.shutdown(wait=False, cancel_futures=True)
    # the executor keeps its live workers in `_processes` (pid -> Process); Python 3.14's
    # terminate_workers() does the same through the public API
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.terminate()
    for proc in list((getattr(pool, "_processes", None) or {}).values()):
        proc.join(timeout=5)
