"""The one way this project starts Ray: on loopback unless the user names a cluster.

Ray started with ``ray.init(address="local")`` listens on every interface (its GCS server
and raylet on ``*``, its agents on the machine's address). `ray_session` starts it on
127.0.0.1 only: it sets ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` (Ray then takes the
loopback address as the node's address) and ``RAY_USAGE_STATS_ENABLED=0`` in the
environment before Ray starts, so that every process Ray spawns inherits them, and puts
Ray's session files in a fresh folder of this run (removed afterwards) instead of
``/tmp/ray``. It never runs ``ray stop``, which kills Ray processes by name machine-wide.
A cluster is joined only when the user gives its address (``--address``); a Ray the
caller has already initialised is used as it is and left running.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

#: the environment every local Ray start gets (before Ray reads it)
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
#: what `import ray` fails with names this
RAY_MISSING = "needs Ray: pip install 'chameleon-rig[ray]' (ray==2.60.0)"


class RayMissing(ImportError):
    """Ray is not installed; the message says how to install it."""


@contextmanager
def ray_session(
    address: str | None = None, num_cpus: int | None = None, **init_options: Any
) -> Iterator[Any]:
    """Yields the `ray` module, initialised, and shuts down what it started.

    address: None starts a local Ray on 127.0.0.1 (with `num_cpus` CPUs, all when None);
    a cluster address (host:port, or "auto") joins that cluster and leaves its listening
    to the cluster's own settings. If Ray is already initialised in this process, that
    session is used and left running. `init_options` go to `ray.init` (runtime_env ...).
    """
    saved = {k: os.environ.get(k) for k in LOOPBACK_ENV}
    temp_dir, patched = None, None
    if address is None:
        os.environ.update(LOOPBACK_ENV)  # before `import ray`: Ray reads them then
    try:
        try:
            import ray
        except ImportError:
            raise RayMissing(RAY_MISSING) from None
        if ray.is_initialized():
            yield ray
            return
        if address is None:
            patched = _loopback_if_imported_before()
            # a short path: Ray's Unix sockets live in it (AF_UNIX allows 107 bytes)
            base = os.environ.get("RAY_TMPDIR") or tempfile.gettempdir()
            temp_dir = tempfile.mkdtemp(prefix="chameleon-ray-", dir=base)
            ray.init(
                address="local",
                num_cpus=num_cpus,
                include_dashboard=False,
                log_to_driver=False,
                _temp_dir=temp_dir,
                **init_options,
            )
        else:
            ray.init(address=address, log_to_driver=False, **init_options)
        try:
            yield ray
        finally:
            ray.shutdown()
    finally:
        if address is None:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        if patched is not None:
            patched.ENABLE_RAY_CLUSTER = True
        if temp_dir is not None:
            shutil.rmtree(temp_dir, ignore_errors=True)


def _loopback_if_imported_before() -> Any:
    """Ray reads RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER once, when `ray._private.ray_constants`
    is first imported; where that happened before `ray_session` set it (another caller
    imported ray first), the constant it derived is set to match, so that the driver too
    takes the loopback address as the node's. Returns the module it changed (None: none),
    for the session's end to set back."""
    constants = sys.modules.get("ray._private.ray_constants")
    if constants is not None and getattr(constants, "ENABLE_RAY_CLUSTER", False):
        constants.ENABLE_RAY_CLUSTER = False
        return constants
    return None
