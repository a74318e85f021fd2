"""Crash safety of persisted files: a writer SIGKILLed at a random instant leaves the old content
or the new content, never a torn file.

Each round forks a child that rewrites one file forever, alternating two contents through the
real writer (messages.atomic_file.write_atomic, or ParamStore.set for the `.param` file), kills
it with SIGKILL after a seeded random delay, and loads the file: it must be exactly one of the
two contents. The kill instant on the wall clock is not reproducible (scheduling decides it);
the sequence of delays is. A control round with a naive writer (open, write, close) shows that
the harness does catch torn files, and every run checks that some kills did land mid-write
(the writer's temporary file was left behind).
"""

from __future__ import annotations

import multiprocessing
import os
import random
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from autopilot.params import PARAMETERS, ParamStore
from messages.atomic_file import temporary_path, write_atomic
from messages.param_file import format_param_file

# fork: a child starts in milliseconds (no re-import), so many rounds fit in a few seconds.
FORK = multiprocessing.get_context("fork")
SEED = 11
ROUNDS = 80
CONTROL_ROUNDS = 20
#: Longest wait between the child's first complete write and the kill.
KILL_DELAY_MAX_S = 0.005
#: Time the child may take to fork and finish its first write.
CHILD_START_TIMEOUT_S = 10.0
PLAIN_FILE_BYTES = 256 * 1024
NAIVE_CHUNK_BYTES = 4096

Writer = Callable[[Path, bytes], None]


def _rewrite_forever(path: Path, contents: tuple[bytes, bytes], write: Writer, ready_fd: int) -> None:
    """The child: write contents[1], contents[0], contents[1], ... until killed."""
    k = 1
    while True:
        write(path, contents[k % 2])
        if k == 1:
            os.write(ready_fd, b"!")  # one whole write done: the file is old or new from now on
        k += 1


def _kill_rounds(path: Path, contents: tuple[bytes, bytes], write: Writer, rounds: int,
                 load: Callable[[Path], bytes]) -> tuple[list[bytes], int]:
    """Run ``rounds`` kill rounds; return every load after a kill, and how many left a temporary."""
    rng = random.Random(SEED)
    loads: list[bytes] = []
    tmp_left = 0
    for _ in range(rounds):
        ready_r, ready_w = os.pipe()
        child = FORK.Process(target=_rewrite_forever, args=(path, contents, write, ready_w), daemon=True)
        child.start()
        try:
            os.close(ready_w)
            assert os.read(ready_r, 1) == b"!", "the writer died before its first write"
            time.sleep(rng.uniform(0.0, KILL_DELAY_MAX_S))  # the harness waits; the writer never does
            child.kill()
            child.join(CHILD_START_TIMEOUT_S)
        finally:
            os.close(ready_r)
            if child.is_alive():
                child.kill()
                child.join()
        assert child.exitcode == -9
        tmp_left += temporary_path(path).exists()
        loads.append(load(path))
    return loads, tmp_left


def _two_contents(seed: int, size_bytes: int) -> tuple[bytes, bytes]:
    rng = random.Random(seed)
    return rng.randbytes(size_bytes), rng.randbytes(size_bytes)


def _naive_write(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        for start in range(0, len(data), NAIVE_CHUNK_BYTES):
            fh.write(data[start:start + NAIVE_CHUNK_BYTES])
            fh.flush()


@pytest.fixture(autouse=True)
def _bounded():
    # The child must not outlive a failing test.
    yield
    for child in FORK.active_children():
        child.kill()
        child.join()


def test_a_killed_atomic_writer_leaves_the_old_or_the_new_file(tmp_path):
    path = tmp_path / "plain.bin"
    contents = _two_contents(SEED, PLAIN_FILE_BYTES)
    write_atomic(path, contents[0])
    loads, tmp_left = _kill_rounds(path, contents, write_atomic, ROUNDS, Path.read_bytes)
    torn = [k for k, data in enumerate(loads) if data not in contents]
    assert torn == []
    assert set(loads) == set(contents)  # both contents were seen: the kills landed apart
    assert tmp_left > 0  # and some landed mid-write, where a naive writer tears the file
    write_atomic(path, b"after")  # a temporary left by a killed writer is no obstacle
    assert path.read_bytes() == b"after" and not temporary_path(path).exists()


def test_the_harness_catches_a_naive_writer_tearing_the_file(tmp_path):
    path = tmp_path / "plain.bin"
    contents = _two_contents(SEED, PLAIN_FILE_BYTES)
    write_atomic(path, contents[0])
    loads, _ = _kill_rounds(path, contents, _naive_write, CONTROL_ROUNDS, Path.read_bytes)
    assert any(data not in contents for data in loads)


# --------------------------------------------------------------------- parameters
TOGGLED = PARAMETERS[0]
VALUES = (float(TOGGLED.minimum), float(TOGGLED.maximum))


def _set_param(path: Path, data: bytes) -> None:
    """The real writer: the parameter store's set, which persists the whole file."""
    store = ParamStore(path)
    store.set(TOGGLED.name, VALUES[int(data)])


def _param_text(value: float) -> bytes:
    store = ParamStore(None)
    store.set(TOGGLED.name, value, persist=False)
    return format_param_file((p.name, v) for p, v in store).encode()


def test_a_killed_parameter_save_leaves_the_old_or_the_new_parameters(tmp_path):
    assert VALUES[0] != VALUES[1]
    path = tmp_path / "vehicle.param"
    texts = tuple(_param_text(v) for v in VALUES)
    loaded_values: list[float] = []

    def load(p: Path) -> bytes:
        loaded_values.append(ParamStore(p)[TOGGLED.name])  # what the autopilot would boot with
        return p.read_bytes()

    # The child is handed b"0" / b"1": which of VALUES to set.
    write_atomic(path, texts[0])
    loads, tmp_left = _kill_rounds(path, (b"0", b"1"), _set_param, ROUNDS, load)
    assert [text for text in loads if text not in texts] == []
    assert set(loaded_values) == set(VALUES)
    for text, value in zip(loads, loaded_values, strict=True):
        assert text == texts[VALUES.index(value)]
    assert tmp_left > 0
