"""Pool workers (dataset, validate, experiment) die with their parent and leave Ctrl-C
to it (synth.worker_lifetime)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli.main import main

ROOT = Path(__file__).resolve().parents[3]
ARGS = ["--resolution", "320x240", "--seed", "5", "--realism", "ideal"]


def _children(pid: int) -> set[int]:
    """Pids whose parent is `pid` (from /proc, independent of the code under test)."""
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(cfg: Path, out: Path, count: int, **kw) -> subprocess.Popen:
    cmd = [
        sys.executable,
        "-c",
        "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))",
        "dataset",
        *ARGS,
        "--config",
        str(cfg),
        "--count",
        str(count),
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(cmd, cwd=ROOT, env=env, **kw)


def _wait_for_workers(proc: subprocess.Popen, out: Path, timeout_s: float = 120) -> set[int]:
    """The two pool workers, once they are rendering (a sample is written)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and proc.poll() is None:
        if list(out.glob("samples/*/sample.json")):
            # the pool's workers run the spawn bootstrap: `-c from multiprocessing.spawn`
            kids = {
                p
                for p in _children(proc.pid)
                if b"multiprocessing.spawn" in Path(f"/proc/{p}/cmdline").read_bytes()
            }
            if len(kids) == 2:
                return kids
        time.sleep(0.05)
    pytest.fail("the dataset run never had two workers rendering")


@pytest.fixture
def cfg(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[scene]\nviews_per_variant = 1\n")
    return f


def _files(d: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(d)): p.read_bytes()
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.name != "manifest.json"
    }


@pytest.mark.slow
def test_sigkill_of_the_parent_ends_its_workers_and_the_set_resumes(cfg, tmp_path):
    out = tmp_path / "killed"
    proc = _start(cfg, out, 12, stderr=subprocess.DEVNULL)
    workers = _wait_for_workers(proc, out)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:  # do not leave them behind for the rest of the suite
        os.kill(w, signal.SIGKILL)
    assert not left, f"workers {left} still alive 5 s after their parent's SIGKILL"
    # the same command finishes the set, to the bytes of a run never interrupted
    args = ["dataset", *ARGS, "--config", str(cfg), "--count", "12"]
    assert main([*args, "--workers", "2", "--out", str(out)]) == 0
    assert main(["dataset", "--verify", str(out)]) == 0
    clean = tmp_path / "clean"
    assert main([*args, "--out", str(clean)]) == 0
    assert _files(out) == _files(clean)


@pytest.mark.slow
def test_ctrl_c_on_the_terminal_prints_one_line_and_stops_the_workers(cfg, tmp_path):
    out = tmp_path / "stopped"
    # its own process group, as a shell makes one per job: the terminal's Ctrl-C goes to
    # every process in it, the workers too
    proc = _start(cfg, out, 40, stderr=subprocess.PIPE, text=True, start_new_session=True)
    workers = _wait_for_workers(proc, out)
    os.killpg(proc.pid, signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln]
    assert lines[-1] == "chameleon dataset: interrupted", err
    assert len([ln for ln in lines if "interrupt" in ln.lower()]) == 1, err
    time.sleep(1.0)
    assert not [w for w in workers if _alive(w)]


def _pool_workers(pid: int) -> set[int]:
    """The spawned pool workers of process `pid` (`-c from multiprocessing.spawn ...`)."""
    out = set()
    for p in _children(pid):
        try:
            if b"multiprocessing.spawn" in Path(f"/proc/{p}/cmdline").read_bytes():
                out.add(p)
        except OSError:
            pass
    return out


@pytest.mark.slow
@pytest.mark.parametrize("command", ["validate", "experiment"])
def test_validate_and_experiment_workers_die_with_their_parent(command, cfg, tmp_path):
    if command == "validate":
        dset = tmp_path / "set"
        args = ["dataset", *ARGS, "--config", str(cfg), "--count", "24", "--out", str(dset)]
        assert main(args) == 0
        args = ["validate", str(dset), "--workers", "2", "--out", str(tmp_path / "v.json")]
    else:
        args = ["experiment", "search", "--trials", "6", "--scenes", "flat", "--modes"]
        args += ["negative", "--budget-s", "20", "--executor", "processes", "--workers", "2"]
        args += ["--out", str(tmp_path / "exp")]
    cmd = [
        sys.executable,
        "-c",
        "import sys; from cli.main import main; sys.exit(main(sys.argv[1:]))",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [*cmd, *args], cwd=ROOT, env=env, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL
    )
    deadline = time.monotonic() + 120
    workers: set[int] = set()
    while time.monotonic() < deadline and proc.poll() is None and len(workers) < 2:
        workers = _pool_workers(proc.pid)
        time.sleep(0.05)
    assert len(workers) == 2, "the run never had two workers"
    # killed at once, while the workers may still be starting: they must go all the same
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, f"{command} workers {left} still alive 5 s after their parent's SIGKILL"
