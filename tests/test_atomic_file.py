"""messages.atomic_file: the order of the steps that make a write crash-safe, and what a failed
write leaves behind. (The kill test is tests/test_crash_safe_storage.py.)"""

from __future__ import annotations

import os
import stat

import pytest

from autopilot.mavlink.ftp_manifest import MANIFEST_NAME, write_manifest
from autopilot.params import ParamStore
from messages.atomic_file import atomic_writer, replace_durably, temporary_path, write_atomic
from messages.wpl import MissionItem, read_wpl, write_wpl


@pytest.fixture
def steps(monkeypatch):
    """Every fsync (of a file or of a directory) and replace, in order."""
    seen: list[tuple[str, str]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        kind = "dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file"
        seen.append(("fsync", kind))
        real_fsync(fd)

    def replace(src, dst, **kw):
        seen.append(("replace", os.path.basename(dst)))
        real_replace(src, dst, **kw)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    return seen


def test_write_atomic_fsyncs_the_data_then_renames_then_fsyncs_the_directory(tmp_path, steps):
    path = tmp_path / "a.txt"
    write_atomic(path, "héllo\n")
    assert steps == [("fsync", "file"), ("replace", "a.txt"), ("fsync", "dir")]
    assert path.read_bytes() == "héllo\n".encode()
    assert sorted(os.listdir(tmp_path)) == ["a.txt"]


def test_a_failed_streamed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path, steps):
    path = tmp_path / "a.bin"
    write_atomic(path, b"old")
    steps.clear()
    with pytest.raises(RuntimeError), atomic_writer(path) as fh:
        fh.write(b"new, half")
        raise RuntimeError("the producer failed")
    assert path.read_bytes() == b"old"
    assert not temporary_path(path).exists()
    assert steps == []


def test_the_temporary_is_hidden_beside_the_target(tmp_path):
    assert temporary_path(tmp_path / "x.param") == tmp_path / ".x.param.tmp"


def test_replace_durably_fsyncs_both_directories_of_a_move(tmp_path, steps):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "f").write_bytes(b"x")
    replace_durably(tmp_path / "a" / "f", tmp_path / "b" / "f")
    assert steps == [("replace", "f"), ("fsync", "dir"), ("fsync", "dir")]
    assert (tmp_path / "b" / "f").read_bytes() == b"x"


@pytest.mark.parametrize("writer", ["params", "wpl", "manifest"])
def test_persisted_files_go_through_the_atomic_writer(tmp_path, steps, writer):
    if writer == "params":
        ParamStore(tmp_path / "v.param").set("SURVEY_FILE_S", 12.0)
        name = "v.param"
    elif writer == "wpl":
        items = [MissionItem(seq=0, frame=0, command=16, current=1, x=38.7, y=-9.1)]
        write_wpl(items, tmp_path / "m.waypoints")
        assert read_wpl(tmp_path / "m.waypoints") == items
        name = "m.waypoints"
    else:
        (tmp_path / "sss_0001.bin").write_bytes(b"ping")
        write_manifest(tmp_path)
        name = MANIFEST_NAME
    assert steps == [("fsync", "file"), ("replace", name), ("fsync", "dir")]
