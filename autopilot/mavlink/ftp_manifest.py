"""The survey manifest: which files of a directory are complete, with their size and SHA-256,
so that a neighbour pulling them over MAVLink FTP knows what to fetch and can verify it.

Reads:  the files of a survey directory (``write_manifest``, ``add_to_manifest``); manifest
        bytes fetched from a neighbour (``parse_manifest``).
Writes: ``<directory>/manifest.sha256``, replaced atomically (a reader sees the old
        manifest or the new one, never half of one).
Rate:   whenever the survey writer closes a file (``add_to_manifest``).
Parameters: MANIFEST_NAME and the format below.

Format: UTF-8 text; a first line ``# MEDUSA survey manifest v1``, then one line per file,
sorted by name: ``<name>\\t<size in bytes>\\t<sha256, 64 lowercase hex digits>``.  A file is
listed only once it is complete (the survey writer writes ``name.part`` and renames it into
place before calling ``add_to_manifest``), so a listed file never changes; the puller
verifies the bytes it got against this line.  Names are plain file names: no directory
part, no leading dot, no tab, newline or other control character (``is_plain_name``).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from messages.atomic_file import write_atomic

MANIFEST_NAME = "manifest.sha256"
MANIFEST_HEADER = "# MEDUSA survey manifest v1"
#: Files being written carry this suffix and are never listed.
PARTIAL_SUFFIX = ".part"
SHA256_HEX_DIGITS = 64
_FIELD_SEPARATOR = "\t"
_FIELDS = 3
_HEX_DIGITS = frozenset("0123456789abcdef")
_HASH_BLOCK_BYTES = 1 << 16
_FIRST_PRINTABLE = 0x20
_DELETE = 0x7F


@dataclass(frozen=True)
class ManifestEntry:
    name: str
    size_bytes: int
    sha256: str  # lowercase hex


def is_plain_name(name: str) -> bool:
    """Whether ``name`` may appear in a manifest (and be written under that name)."""
    return (bool(name) and not name.startswith(".") and "/" not in name and "\\" not in name
            and all(_FIRST_PRINTABLE <= ord(c) != _DELETE for c in name))


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(_HASH_BLOCK_BYTES), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest_entry(path: Path) -> ManifestEntry:
    """The entry of an existing file."""
    path = Path(path)
    if not is_plain_name(path.name):
        raise ValueError(f"{path.name!r} is not a plain file name")
    return ManifestEntry(path.name, path.stat().st_size, file_sha256(path))


def format_manifest(entries: list[ManifestEntry]) -> bytes:
    lines = [MANIFEST_HEADER]
    for e in sorted(entries, key=lambda e: e.name):
        if not is_plain_name(e.name):
            raise ValueError(f"{e.name!r} is not a plain file name")
        lines.append(_FIELD_SEPARATOR.join((e.name, str(e.size_bytes), e.sha256)))
    return ("\n".join(lines) + "\n").encode("utf-8")


def parse_manifest(data: bytes) -> list[ManifestEntry]:
    """The entries of a manifest; ValueError naming the first bad line."""
    entries, errors = parse_manifest_lines(data)
    if errors:
        raise ValueError(errors[0])
    return entries


def parse_manifest_lines(data: bytes) -> tuple[list[ManifestEntry], list[str]]:
    """The good entries of a manifest and what is wrong with each bad line: a puller takes
    the files it can name safely and skips the rest.  A manifest without its header (or not
    UTF-8) has no good entries."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return [], ["manifest is not UTF-8"]
    lines = text.splitlines()
    if not lines or lines[0] != MANIFEST_HEADER:
        return [], [f"manifest does not start with {MANIFEST_HEADER!r}"]
    entries: dict[str, ManifestEntry] = {}
    errors: list[str] = []
    for lineno, line in enumerate(lines[1:], 2):
        if not line:
            continue
        fields = line.split(_FIELD_SEPARATOR)
        if len(fields) != _FIELDS:
            errors.append(f"manifest line {lineno}: expected name, size, sha256")
            continue
        name, size, sha = fields
        if not is_plain_name(name) or name in entries:
            errors.append(f"manifest line {lineno}: bad or repeated name {name!r}")
        elif not size.isdigit() or len(sha) != SHA256_HEX_DIGITS or not set(sha) <= _HEX_DIGITS:
            errors.append(f"manifest line {lineno}: bad size or sha256")
        else:
            entries[name] = ManifestEntry(name, int(size), sha)
    return list(entries.values()), errors


def read_manifest(directory: Path) -> list[ManifestEntry]:
    """The manifest of ``directory``; empty if it has none."""
    path = Path(directory) / MANIFEST_NAME
    if not path.exists():
        return []
    return parse_manifest(path.read_bytes())


def _replace(directory: Path, entries: list[ManifestEntry]) -> None:
    write_atomic(Path(directory) / MANIFEST_NAME, format_manifest(entries))


def write_manifest(directory: Path) -> list[ManifestEntry]:
    """List every complete plain file of ``directory`` (hashing them all) and return it."""
    directory = Path(directory)
    entries = [manifest_entry(p) for p in sorted(directory.iterdir())
               if p.is_file() and not p.is_symlink() and is_plain_name(p.name)
               and p.name != MANIFEST_NAME and not p.name.endswith(PARTIAL_SUFFIX)]
    _replace(directory, entries)
    return entries


def add_to_manifest(directory: Path, name: str) -> ManifestEntry:
    """Add (or refresh) one just-completed file in the manifest, hashing only that file."""
    directory = Path(directory)
    entry = manifest_entry(directory / name)
    entries = {e.name: e for e in read_manifest(directory)}
    entries[entry.name] = entry
    _replace(directory, list(entries.values()))
    return entry
