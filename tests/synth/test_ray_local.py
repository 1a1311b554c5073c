"""A local Ray that `synth.ray_local.ray_session` starts listens on 127.0.0.1 only.

A fresh interpreter (as a user's `chameleon ... --executor ray` is) imports Ray first, the
worst case for the environment variable Ray reads at import, starts a session, runs a
small job, and while Ray runs lists the listening TCP sockets of every process Ray
started (its descendants), once through psutil and once through `ss -ltnp` (iproute2, an
independent reader of the kernel's socket table)."""

from __future__ import annotations

import ipaddress
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import json, os, subprocess, sys
import ray  # imported before the session sets the environment: the worst case
import psutil
from synth.ray_local import ray_session

before = {k: os.environ.get(k) for k in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER",)}
with ray_session(num_cpus=1) as r:
    @r.remote
    def square(x):
        return x * x
    assert r.get([square.remote(i) for i in range(4)]) == [0, 1, 4, 9]
    temp_dir = r._private.worker._global_node.get_temp_dir_path()
    kids = psutil.Process().children(recursive=True)
    pids = {p.pid for p in kids}
    listen = []
    for p in kids:
        try:
            for c in p.net_connections(kind="inet"):
                if c.status == psutil.CONN_LISTEN:
                    listen.append([p.name(), c.laddr.ip, c.laddr.port])
        except psutil.Error:
            pass
    ss = subprocess.run(["ss", "-ltnpH"], capture_output=True, text=True).stdout
print(json.dumps({"pids": sorted(pids), "listen": listen, "ss": ss, "temp_dir": temp_dir,
                  "env_after": {k: os.environ.get(k) for k in before}, "env_before": before}))
"""


@pytest.mark.slow
def test_a_local_ray_session_listens_on_loopback_only(tmp_path):
    pytest.importorskip("ray")
    pytest.importorskip("psutil")
    if shutil.which("ss") is None:
        pytest.skip("ss (iproute2) is not installed")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env.update(PYTHONPATH=str(ROOT), HOME=str(tmp_path))  # Ray writes $HOME/.ray
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    doc = json.loads(proc.stdout.strip().splitlines()[-1])
    names = {n for n, _, _ in doc["listen"]}
    # Ray's servers were found listening (so the check below looks at something) ...
    assert {"gcs_server", "raylet"} <= names, doc["listen"]
    # ... and every one of them on loopback
    assert all(_is_ipv4_loopback(ip) for _, ip, _ in doc["listen"]), doc["listen"]
    # the same from the kernel's table through ss: each socket of a Ray process is local
    ours = [
        line
        for line in doc["ss"].splitlines()
        if any(int(p) in doc["pids"] for p in re.findall(r"pid=(\d+)", line))
    ]
    assert len(ours) >= len(doc["listen"]) > 0, doc["ss"]
    for line in ours:
        local = line.split()[3]  # State Recv-Q Send-Q Local:Port Peer:Port Process
        assert _is_ipv4_loopback(local.rsplit(":", 1)[0].strip("[]")), line
    # the session's files were in a folder of the run, gone now; the environment restored
    assert Path(doc["temp_dir"]).name.startswith("chameleon-ray-")
    assert not Path(doc["temp_dir"]).exists()
    assert doc["env_after"] == doc["env_before"] == {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": None}


def _is_ipv4_loopback(text: str) -> bool:
    """127.0.0.1, or the same as an IPv4-mapped IPv6 address (::ffff:127.0.0.1: a dual-stack
    socket bound to it takes IPv4 loopback connections only); never '*', 0.0.0.0 or ::."""
    addr = ipaddress.ip_address(text)
    if isinstance(addr, ipaddress.IPv6Address) and addr.ipv4_mapped is not None:
        addr = addr.ipv4_mapped
    return addr == ipaddress.IPv4Address("127.0.0.1")
