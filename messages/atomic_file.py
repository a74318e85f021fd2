"""Crash-safe files: the one place the stack writes a file that must survive a kill.

A file written with :func:`write_atomic` (or :func:`atomic_writer` for streamed content) is,
after a SIGKILL or a power cut at any instant, either its old content or its new content,
never a truncated or mixed one. The steps, each needed:

1. the new bytes go into a temporary file in the SAME directory (``os.replace`` is atomic
   only within one file system), named ``.<name>.tmp``: hidden, so directory listings and
   the survey manifest never show it, and a fixed name, so the next write reuses a
   temporary left over by a killed writer instead of piling them up;
2. flush and ``os.fsync`` the temporary: without it the rename can reach the disk before
   the data, and a power cut leaves an empty file under the final name (ext4, XFS);
3. ``os.replace`` onto the final name: a reader opens either the old inode or the new one;
4. ``os.fsync`` the directory, so that the rename itself is on disk when we return.

A SIGKILL alone (the kernel keeps the page cache) is covered by steps 1 and 3; steps 2 and
4 make the same promise hold across a power cut, as a vehicle's flash storage needs.

Files that grow under their final name while a client writes them (MAVLink FTP uploads) are
the protocol's business, not atomic; :func:`fsync_file` and :func:`replace_durably` are the
pieces for those writers (make the bytes durable before a close; a durable rename).

Reads: nothing. Writes: the files it is given. Parameters: none.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

#: Suffix of the temporary file (behind a leading dot) that becomes the final file.
TMP_SUFFIX = ".tmp"
#: Mode of a newly created file before the umask, as open(path, "w") gives.
_NEW_FILE_MODE = 0o666
_TEXT_ENCODING = "utf-8"


def temporary_path(path: str | os.PathLike[str]) -> Path:
    """Where :func:`write_atomic` stages the new content of ``path``."""
    target = Path(path)
    return target.with_name(f".{target.name}{TMP_SUFFIX}")


def fsync_directory(directory: str | os.PathLike[str]) -> None:
    """Make the directory's entries (a create, rename or remove in it) durable."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_file(handle: BinaryIO) -> None:
    """Flush Python's buffer and the kernel's for an open file (call before closing it)."""
    handle.flush()
    os.fsync(handle.fileno())


def replace_durably(source: str | os.PathLike[str], target: str | os.PathLike[str]) -> None:
    """``os.replace(source, target)``, then make the rename durable (both directories)."""
    os.replace(source, target)
    source_dir, target_dir = Path(source).absolute().parent, Path(target).absolute().parent
    fsync_directory(target_dir)
    if source_dir != target_dir:
        fsync_directory(source_dir)


@contextlib.contextmanager
def atomic_writer(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Stream a file's new content; it replaces ``path`` only if the block ends normally.

    On an exception the temporary file is removed and ``path`` keeps its old content.
    """
    target = Path(path)
    tmp = temporary_path(target)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, _NEW_FILE_MODE)
    try:
        with os.fdopen(fd, "wb") as handle:
            yield handle
            fsync_file(handle)
        replace_durably(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_atomic(path: str | os.PathLike[str], data: bytes | str) -> None:
    """Replace the file at ``path`` with ``data`` (str is written as UTF-8), crash-safely."""
    raw = data.encode(_TEXT_ENCODING) if isinstance(data, str) else bytes(data)
    with atomic_writer(path) as handle:
        handle.write(raw)
