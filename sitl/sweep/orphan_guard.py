"""``python -m sitl.sweep.orphan_guard PARENT_PID -- COMMAND...``: run COMMAND, which the
kernel stops (SIGTERM) if the process that started it dies.

A sweep's fleet is started by a Dask worker. When that worker is killed (lost, or stopped by
its nanny), its fleet must not run on, orphaned, holding its ports and a core: Linux's
``prctl(PR_SET_PDEATHSIG)`` asks the kernel for a signal when the parent goes, and it lasts
across ``exec``. It is set here, in the new process, rather than in a ``preexec_fn`` of the
worker, because the worker has threads. On a system without prctl the command just runs.

Reads: its arguments. Writes nothing; becomes COMMAND.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import signal
import sys

PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
EXIT_USAGE = 2
EXIT_PARENT_GONE = 143  # as if SIGTERM had arrived


def set_parent_death_signal(sig: int = signal.SIGTERM) -> bool:
    """True when the kernel will send ``sig`` at the parent's death."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    return libc.prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0) == 0


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] != "--" or not argv[0].isdigit():
        print("usage: python -m sitl.sweep.orphan_guard PARENT_PID -- COMMAND...", file=sys.stderr)
        return EXIT_USAGE
    set_parent_death_signal()
    if os.getppid() != int(argv[0]):
        return EXIT_PARENT_GONE  # the parent died before the signal was asked for
    os.execvp(argv[2], argv[2:])
    return EXIT_USAGE  # not reached: execvp raises on failure


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
