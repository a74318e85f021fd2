"""Where the world's lockstep server listens, as an autopilot's ``--lockstep`` names it.

    HOST:PORT     TCP, on loopback (any platform)
    unix:@NAME    a Unix stream socket in Linux's abstract namespace: no file to clean up,
                  gone when the server closes it
    unix:PATH     a Unix stream socket at PATH

The fleet listens on a Unix socket on Linux: a tick's round trip through the kernel's TCP
stack cost the world, the serial part of a run, a sixth of its time, and a Unix stream
socket carries the same bytes with the same ordering guarantees for less. The framing
above the socket (messages.lockstep.FramedSocket) is the same for both.
"""

from __future__ import annotations

import itertools
import os
import socket
import sys

UNIX_PREFIX = "unix:"
#: Marks a name in Linux's abstract socket namespace (its first byte is NUL on the wire).
ABSTRACT_MARK = "@"
#: Pending connections the server keeps while autopilots start (a fleet of 30 and more).
LISTEN_BACKLOG = 128

_names = itertools.count()


def unix_supported() -> bool:
    """Whether this platform has abstract Unix sockets (Linux)."""
    return sys.platform.startswith("linux") and hasattr(socket, "AF_UNIX")


def _unix_address(spec: str) -> str:
    return "\0" + spec[len(ABSTRACT_MARK):] if spec.startswith(ABSTRACT_MARK) else spec


def parse(text: str) -> tuple[socket.AddressFamily, str | tuple[str, int]]:
    """(family, address) of a ``--lockstep`` value; ValueError naming what is wrong."""
    if text.startswith(UNIX_PREFIX):
        spec = text[len(UNIX_PREFIX):]
        if not spec or spec == ABSTRACT_MARK:
            raise ValueError(f"lockstep address {text!r}: no socket name after {UNIX_PREFIX!r}")
        return socket.AF_UNIX, _unix_address(spec)
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"lockstep address {text!r} is neither HOST:PORT nor unix:NAME")
    return socket.AF_INET6 if ":" in host else socket.AF_INET, (host.strip("[]"), int(port))


def connect(text: str, timeout_s: float) -> socket.socket:
    """A connected stream socket to the server ``text`` names."""
    family, address = parse(text)
    if family == socket.AF_UNIX:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        sock.settimeout(timeout_s)
        try:
            sock.connect(address)
        except OSError:
            sock.close()
            raise
        return sock
    return socket.create_connection(address, timeout=timeout_s)


def listen_unix() -> tuple[socket.socket, str]:
    """A listening abstract Unix socket with a name of its own, and its ``--lockstep`` text."""
    name = f"medusa-lockstep-{os.getpid()}-{next(_names)}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.bind("\0" + name)
    sock.listen(LISTEN_BACKLOG)
    return sock, f"{UNIX_PREFIX}{ABSTRACT_MARK}{name}"
