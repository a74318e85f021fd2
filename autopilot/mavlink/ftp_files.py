"""The file side of the vehicle's MAVLink FTP server: which paths a request may reach, and
the directory listing in the form the clients parse.

Reads:  the directory tree under the FTP root (stat, listdir, realpath).
Writes: the root and the upload areas, created at construction if missing; otherwise
        nothing: it only says which path a write may use (the server writes).
Parameters: the root directory and the upload areas (root-relative directories), given at
        construction; MAX_NAME_BYTES comes from the wire format.

Path rules (a refusal raises FtpRefusal with the NAK code the clients expect):

* A request's path is root-relative, whether or not it starts with ``/`` ("/" is the root,
  as on ArduPilot).  Empty and ``.`` components are dropped.
* A name is the request data up to ``size``, with one trailing NUL allowed (MAVSDK and QGC
  count it).  Size 0, or a size that stops short of the name's end (the next payload byte
  is not NUL; ArduPilot's check), is InvalidDataSize.  A NUL inside the name is
  FileProtected: in C the name would end there, so the path the client meant and the one
  we would open differ.
* Any ``..`` component is FileProtected, even one that would stay inside the root: a
  client never needs it and refusing it outright leaves nothing to get wrong.
* Reads resolve every symlink and must land inside the root, else FileProtected.  A name
  that is not UTF-8 cannot name one of our files: FileNotFound.
* Writes (create, open for writing, truncate, remove, mkdir, rmdir, rename) are allowed only
  strictly inside an upload area (never on the area itself), anything else FileProtected.
  The directory part is resolved (symlinks included) and must be inside an area; the last
  component is used as it is, so a remove or rename acts on a link itself, and opening a
  symlink for writing is refused (FileProtected) rather than followed.
* OS errors map as ArduPilot maps them: ENOENT FileNotFound, EEXIST FileExists, anything
  else FailErrno with the errno in the second data byte.

Listing (ListDirectory): entries sorted by name (byte order), so the same tree always gives
the same listing; ``F<name>\\t<size>`` for a regular file, ``D<name>`` for a directory,
``S`` (skip) for anything else, for a symlink leading out of the root and for a name too long
for one packet, so that entry indices stay stable.  ``.`` and ``..`` are not listed.
"""

from __future__ import annotations

import errno as errno_codes
import os
import stat
from collections.abc import Sequence
from pathlib import Path

from autopilot.mavlink.ftp_wire import (
    ERR_FAIL_ERRNO,
    ERR_FILE_EXISTS,
    ERR_FILE_NOT_FOUND,
    ERR_FILE_PROTECTED,
    ERR_INVALID_DATA_SIZE,
    MAX_DATA_BYTES,
)

#: Longest listing entry: it and its NUL terminator must fit in one packet's data.
MAX_ENTRY_BYTES = MAX_DATA_BYTES - 1
ENTRY_FILE = b"F"
ENTRY_DIRECTORY = b"D"
ENTRY_SKIP = b"S"
ENTRY_SIZE_SEPARATOR = b"\t"
_NUL = b"\0"
_PARENT = ".."
_CURRENT = "."
_SEPARATOR = "/"


class FtpRefusal(Exception):
    """A request refused with NAK ``code`` (and ``errno`` for FailErrno)."""

    def __init__(self, code: int, why: str, errno: int | None = None) -> None:
        super().__init__(why)
        self.code = code
        self.errno = errno


def refusal_of(exc: OSError) -> FtpRefusal:
    """The NAK for an OS error (see module docstring)."""
    if exc.errno == errno_codes.ENOENT:
        return FtpRefusal(ERR_FILE_NOT_FOUND, "no such file or directory")
    if exc.errno == errno_codes.EEXIST:
        return FtpRefusal(ERR_FILE_EXISTS, "already exists")
    return FtpRefusal(ERR_FAIL_ERRNO, exc.strerror or str(exc),
                      exc.errno if exc.errno is not None else errno_codes.EIO)


def decode_name(data: bytes, next_byte: int = 0) -> str:
    """The path named by a request's data (already cut to its ``size``); ``next_byte`` is
    the payload byte after it, which must end the name if ``data`` does not."""
    raw = data[:-1] if data.endswith(_NUL) else data
    if not raw:
        raise FtpRefusal(ERR_INVALID_DATA_SIZE, "empty name")
    if not data.endswith(_NUL) and next_byte != 0:
        raise FtpRefusal(ERR_INVALID_DATA_SIZE, "size ends the name before its end")
    if _NUL in raw:
        raise FtpRefusal(ERR_FILE_PROTECTED, "NUL inside a name")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FtpRefusal(ERR_FILE_NOT_FOUND, "name is not UTF-8") from None


def _components(name: str) -> list[str]:
    parts = [p for p in name.split(_SEPARATOR) if p not in ("", _CURRENT)]
    if _PARENT in parts:
        raise FtpRefusal(ERR_FILE_PROTECTED, "'..' in a path")
    return parts


def _inside(path: Path, base: Path) -> bool:
    return path == base or base in path.parents


class FtpFileSystem:
    """The tree one FTP server serves: a root, and the upload areas inside it."""

    def __init__(self, root: Path, upload_dirs: Sequence[str] = ("upload",)) -> None:
        root = Path(root)
        root.mkdir(parents=True, exist_ok=True)
        self.root = Path(os.path.realpath(root))
        areas = []
        for rel in upload_dirs:
            try:
                parts = _components(rel) if isinstance(rel, str) else []
            except FtpRefusal:
                parts = []
            if not parts:
                raise ValueError(f"an upload area must be a directory inside the root, got {rel!r}")
            area = self.root.joinpath(*parts)
            area.mkdir(parents=True, exist_ok=True)
            real = Path(os.path.realpath(area))
            if not _inside(real, self.root) or real == self.root:
                raise ValueError(f"upload area {rel!r} resolves outside the root")
            areas.append(real)
        self.upload_areas: tuple[Path, ...] = tuple(areas)

    def readable(self, name: str) -> Path:
        """The real path a read of ``name`` uses (may not exist)."""
        real = Path(os.path.realpath(self.root.joinpath(*_components(name))))
        if not _inside(real, self.root):
            raise FtpRefusal(ERR_FILE_PROTECTED, "path leads out of the root")
        return real

    def writable(self, name: str) -> Path:
        """The path a write of ``name`` uses: its directory resolved, its last part as given."""
        parts = _components(name)
        if not parts:
            raise FtpRefusal(ERR_FILE_PROTECTED, "the root is not writable")
        parent = Path(os.path.realpath(self.root.joinpath(*parts[:-1])))
        if not any(_inside(parent, area) for area in self.upload_areas):
            raise FtpRefusal(ERR_FILE_PROTECTED, "writes only inside an upload area")
        return parent / parts[-1]

    @staticmethod
    def no_symlink(path: Path) -> Path:
        """``path`` itself, refused if it is a symlink (opening it would follow the link)."""
        if path.is_symlink():
            raise FtpRefusal(ERR_FILE_PROTECTED, "will not write through a symlink")
        return path

    def list_entries(self, name: str) -> list[bytes]:
        """The encoded entries of the directory ``name`` (without NUL terminators)."""
        directory = self.readable(name)
        try:
            names = sorted(os.listdir(directory), key=os.fsencode)
        except OSError as exc:
            raise refusal_of(exc) from None
        return [self._entry(directory, entry) for entry in names]

    def _entry(self, directory: Path, entry: str) -> bytes:
        path = directory / entry
        if not _inside(Path(os.path.realpath(path)), self.root):
            return ENTRY_SKIP
        try:
            st = os.stat(path)
        except OSError:
            return ENTRY_SKIP  # a dangling link, or gone since listdir
        raw = os.fsencode(entry)
        if stat.S_ISDIR(st.st_mode):
            encoded = ENTRY_DIRECTORY + raw
        elif stat.S_ISREG(st.st_mode):
            encoded = ENTRY_FILE + raw + ENTRY_SIZE_SEPARATOR + str(st.st_size).encode("ascii")
        else:
            return ENTRY_SKIP
        return encoded if len(encoded) <= MAX_ENTRY_BYTES else ENTRY_SKIP
