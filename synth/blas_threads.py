"""OpenBLAS on the calling thread.

The simulator's products are small (rays times a target's faces, a scene bake's vertex
transforms); OpenBLAS's worker threads, woken by the larger of them, spin after each and
take the cores that llvmpipe's rasteriser, the lens warp and the sensor model need.
"""

from __future__ import annotations

import sys

#: len(sys.modules) when the loaded libraries were last looked through
_modules_seen = -1


def blas_on_own_thread() -> None:
    """Have OpenBLAS (numpy's and scipy's bundled copies, where loaded) compute on the
    calling thread: its worker thread otherwise spins after each larger product (the scene
    bake's vertex transforms) and took ~8 ms of a second core per 640x480 sample, as
    much as a tenth of the worker's own CPU (measured: 72 -> 62 ms of process CPU a
    sample), and a SimRig's realistic frames ~10 % of their time. Set at run time, as numpy
    is loaded before; for the whole process. A copy loads with the module that imports it,
    so a call after no new import returns at once (looking through the process's
    libraries took ~3 ms, which every SimRig of a dataset worker paid).
    """
    global _modules_seen
    import ctypes

    if len(sys.modules) == _modules_seen:
        return
    _modules_seen = len(sys.modules)
    try:
        with open("/proc/self/maps") as fh:
            libs = {line.split()[-1] for line in fh if "openblas" in line.lower()}
    except OSError:
        return
    for path in sorted(libs):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(1)
                break
