"""Atomic writes: the old file survives a failed write, the new one appears whole."""

import pytest

from hw.atomic_io import write_bytes_atomic, write_text_atomic


def test_replaces_whole_and_leaves_no_temporaries(tmp_path):
    p = tmp_path / "a.json"
    write_text_atomic(p, "old")
    write_text_atomic(p, "new")
    assert p.read_text() == "new"
    assert [q.name for q in tmp_path.iterdir()] == ["a.json"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    p = tmp_path / "a.bin"
    write_bytes_atomic(p, b"old")
    import os

    def boom(*args):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        write_bytes_atomic(p, b"new")
    assert p.read_bytes() == b"old"
    assert [q.name for q in tmp_path.iterdir()] == ["a.bin"]
