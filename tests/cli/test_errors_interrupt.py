"""An interrupted mission (Ctrl-C or a kill) leaves a mission.json marked interrupted and
a recording that is exactly what its index lists; progress goes to stderr.

The mission runs in a child process (the real entry point, real signals); the signal is
sent once its first progress line shows it is past the search."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from synth.capture_io import read_capture
from synth.replay import ReplayRig, drop_unindexed
from tests.cli.errors_support import strict_json

ROOT = Path(__file__).resolve().parents[2]


def _interrupted_mission(out: Path, sig: int) -> tuple[int, str]:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "cli.main", "mission", "--frames", "20000", "--record"]
    p = subprocess.Popen(
        [*cmd, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines: list[str] = []
    tracking = threading.Event()

    def _read() -> None:
        for line in p.stderr:
            lines.append(line)
            if "mission:" in line and "tracked" in line and "tracked 0/" not in line:
                tracking.set()

    reader = threading.Thread(target=_read, daemon=True)
    reader.start()
    try:
        assert tracking.wait(90), "".join(lines)
        p.send_signal(sig)
        code = p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    reader.join(timeout=5)
    return code, "".join(lines)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_mission_writes_a_marked_partial_log(sig, tmp_path):
    out = tmp_path / "m"
    code, err = _interrupted_mission(out, sig)
    assert code == 130, err
    assert "Traceback" not in err
    name = signal.Signals(sig).name
    assert f"interrupted by {name}" in err
    doc = strict_json((out / "mission.json").read_text())
    assert doc["interrupted"]["signal"] == name
    assert doc["mission"]["success"] is False
    assert doc["mission"]["reason"] == f"interrupted by {name}"
    n_tracked = len(doc["mission"]["track"])
    assert 0 < n_tracked < 20000
    # the recording is exactly its index, and each listed capture reads back
    rec = out / "frames"
    index = strict_json((rec / "recording.json").read_text())
    on_disk = sorted(p.name for p in rec.iterdir() if p.is_dir())
    assert on_disk == index["captures"]
    for name in index["captures"][-3:]:
        assert set(read_capture(rec / name).frames) == {"left", "right"}
    assert len(ReplayRig(rec)) == len(index["captures"])


def test_drop_unindexed_removes_a_capture_cut_short(tmp_path):
    rec = tmp_path / "rec"
    for n in ("000000", "000001", "000002"):
        (rec / n).mkdir(parents=True)
        (rec / n / "left.png").write_bytes(b"x")
    (rec / "notes").mkdir()
    (rec / "recording.json").write_text(
        json.dumps({"schema": "chameleon.recording/1", "captures": ["000000", "000001"]})
    )
    assert drop_unindexed(rec) == ["000002"]
    assert sorted(p.name for p in rec.iterdir()) == [
        "000000",
        "000001",
        "notes",
        "recording.json",
    ]
    # interrupted before the first index was written: no capture is listed
    (rec / "recording.json").unlink()
    assert drop_unindexed(rec) == ["000000", "000001"]


def test_a_dataset_stopped_mid_capture_is_exactly_its_index(tmp_path, capsys, monkeypatch):
    """Ctrl-C while sample 1's files are on disk but not yet committed: the set holds only
    whole samples (sample 0), its manifest is marked incomplete and lists exactly their
    files, and the same command finishes it without touching sample 0."""
    import synth.dataset.worker as worker
    from cli.main import main

    real = worker._fsync_path

    def sync_then_stop(path):
        # every file of sample 1 is written into its temporary folder: the interrupt
        # lands here, half a sample on disk
        if Path(path).parent.name.startswith(".tmp-000001-"):
            raise KeyboardInterrupt
        return real(path)

    monkeypatch.setattr(worker, "_fsync_path", sync_then_stop)
    out = tmp_path / "set"
    argv = ["dataset", "--count", "3", "--resolution", "320x240", "--realism", "ideal"]
    argv += ["--out", str(out)]
    assert main(argv) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err
    samples = out / "samples"
    # sample 1 is gone with its temporary folder; sample 0, and 2 if its write was already
    # under way (the writer thread finishes what it holds), are whole
    made = sorted(p.name for p in samples.iterdir())
    assert "000000" in made and "000001" not in made and set(made) <= {"000000", "000002"}
    files = set()
    for name in made:
        d = samples / name
        listed = set(strict_json((d / "sample.json").read_text())["files"])
        assert {p.name for p in d.iterdir()} == listed | {"sample.json"}
        files |= {f"samples/{name}/{p.name}" for p in d.iterdir()}
    man = strict_json((out / "manifest.json").read_text())
    assert man["status"] == "incomplete"
    assert set(man["files"]) == files  # exactly the whole samples' files
    # nothing offers the partial set as a whole one
    assert not (out / "recording.json").exists() and not (out / "coco.json").exists()
    assert main(["dataset", "--verify", str(out)]) == 1  # it says the set is incomplete
    assert "incomplete" in capsys.readouterr().err
    kept = {rel: (out / rel).read_bytes() for rel in files}

    monkeypatch.setattr(worker, "_fsync_path", real)
    assert main(argv) == 0
    index = strict_json((out / "recording.json").read_text())
    assert index["captures"] == [f"samples/{i:06d}" for i in range(3)]
    assert sorted(p.name for p in samples.iterdir()) == ["000000", "000001", "000002"]
    assert {rel: (out / rel).read_bytes() for rel in files} == kept
    assert strict_json((out / "manifest.json").read_text())["status"] == "complete"
    assert main(["dataset", "--verify", str(out)]) == 0


def test_a_record_stopped_mid_capture_is_exactly_its_index_with_a_valid_mcap(
    tmp_path, capsys, monkeypatch
):
    """Ctrl-C while the second capture's files are being written: the recording keeps
    capture 0, and the MCAP file is closed and readable with what was written."""
    from mcap.reader import make_reader

    import synth.replay as replay
    from cli.main import main

    real = replay.write_capture
    calls = []

    def write_then_stop(out_dir, *a, **kw):
        calls.append(out_dir)
        if len(calls) == 2:
            Path(out_dir).mkdir(parents=True)
            (Path(out_dir) / "left.png").write_bytes(b"partial")
            raise KeyboardInterrupt
        return real(out_dir, *a, **kw)

    monkeypatch.setattr(replay, "write_capture", write_then_stop)
    out = tmp_path / "rec"
    assert main(["record", "--scene", "flat", "--captures", "3", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    index = strict_json((out / "recording.json").read_text())
    assert index["captures"] == ["000000"]
    assert sorted(p.name for p in out.iterdir()) == [
        "000000",
        "camera_info",
        "captures.jsonl",  # the append-only index (synth.replay)
        "mcap",
        "recording.json",
    ]
    with open(out / "mcap" / "mcap.mcap", "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert "/tf_static" in topics  # written at the start; the file has its footer
    assert len(ReplayRig(out)) == 1
