"""Starting the fleet's autopilot processes, each one `python -m autopilot.main ARGS`.

An autopilot spends about 1.1 s of CPU importing (the DroneCAN DSDL parse, scipy, numpy,
python-can, the generated MAVLink dialect) and 0.3 s designing its yaw-rate LQR schedule
before its first tick: a fifth of the CPU of a 3-vehicle, 300 s run, and half a minute for
30 vehicles. So the launcher does both once, in the standard library's fork server
(multiprocessing's "forkserver" start method, preloading `autopilot.preload`), and each
autopilot is a fork of it that runs `autopilot.main.main(ARGS)` exactly as the command line
would: its own process, its own pid, its own log file on stdout and stderr, stdin from
/dev/null, its exit status that of main. Nothing is shared between autopilots after the
fork: they talk to the world only over their sockets, as before.

`AutopilotProcess` gives the launcher what it used from `subprocess.Popen` (pid, poll,
wait, kill, terminate), so the world's fault injection and the shutdown are unchanged.
The fork server's own CPU (the one import) is reported with the autopilots' by the
launcher (`server_pid`), so no CPU goes unaccounted; `stop_server` ends it with the run.

`spawn(argv, log_path, direct=True)` starts `python -m autopilot.main` with subprocess
instead, for a run that wants nothing pre-forked.
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

#: The module every autopilot runs.
AUTOPILOT_MODULE = "autopilot.main"
#: Imported by the fork server: the autopilot, and the default control designs (see it).
PRELOAD_MODULE = "autopilot.preload"
#: Also imported by the fork server when the launcher runs as ``python -m sitl.fleet`` (see it).
LAUNCHER_PRELOAD_MODULE = "sitl.launcher_preload"
LAUNCHER_MODULE = "sitl.fleet"
_context = multiprocessing.get_context("forkserver")


def _preload_modules() -> list[str]:
    main_spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    launcher = getattr(main_spec, "name", None) == LAUNCHER_MODULE
    return [PRELOAD_MODULE, *([LAUNCHER_PRELOAD_MODULE] if launcher else [])]


_context.set_forkserver_preload(_preload_modules())
#: Every autopilot forked in this process and not yet seen to have ended: the fork server
#: lives as long as any of them (each holds its "alive" pipe), so it is stopped only after.
_forked: set[AutopilotProcess] = set()


def _run_autopilot(argv: Sequence[str], log_path: str, append: bool = False) -> None:
    """In the forked child: the command line's stdin, stdout and stderr, then main."""
    log_fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | (os.O_APPEND if append else os.O_TRUNC), 0o644)
    null_fd = os.open(os.devnull, os.O_RDONLY)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(null_fd, 0)
    os.dup2(log_fd, 1)
    os.dup2(log_fd, 2)
    os.close(log_fd)
    os.close(null_fd)
    from autopilot.main import main  # already imported by the fork server

    sys.argv = ["python -m " + AUTOPILOT_MODULE, *argv]
    code = main(list(argv))
    sys.stdout.flush()
    sys.stderr.flush()
    sys.exit(code)


class AutopilotProcess:
    """One forked autopilot, with the part of subprocess.Popen's interface the fleet uses."""

    def __init__(self, argv: Sequence[str], log_path: Path, append: bool = False) -> None:
        self.args = [AUTOPILOT_MODULE, *argv]
        self._process = _context.Process(target=_run_autopilot, args=(list(argv), str(log_path), append),
                                         name=f"autopilot {' '.join(argv[:2])}", daemon=False)
        self._process.start()
        self.pid: int = self._process.pid
        _forked.add(self)

    @property
    def returncode(self) -> int | None:
        return self._process.exitcode

    def poll(self) -> int | None:
        return self._process.exitcode

    def wait(self, timeout: float | None = None) -> int:
        self._process.join(timeout)
        if self._process.exitcode is None:
            raise subprocess.TimeoutExpired(self.args, timeout or 0.0)
        return self._process.exitcode

    def kill(self) -> None:
        if self._process.exitcode is None:
            self._process.kill()

    def terminate(self) -> None:
        if self._process.exitcode is None:
            self._process.terminate()


def server_pid() -> int | None:
    """The fork server's pid, once it runs (its CPU is the autopilots' shared import)."""
    from multiprocessing import forkserver

    pid = getattr(forkserver._forkserver, "_forkserver_pid", None)  # no public accessor
    return pid if isinstance(pid, int) else None


def stop_server() -> None:
    """Stop the fork server once its autopilots have ended, and reap it, so that whoever times
    the launcher (``time``, rusage) sees the autopilots' CPU: the server reaps them, the
    launcher reaps the server. The next spawn starts a new one. While autopilots of another
    fleet of this process still run, the server stays (waiting for it would wait for them).

    multiprocessing's resource tracker, which the fork server starts, is left alone: it may
    serve other users of multiprocessing in this process (a pool's semaphores; a pool worker
    holds its parent's), and it ends by itself when this process does."""
    from multiprocessing import forkserver

    _forked.difference_update({p for p in _forked if p.poll() is not None})
    if _forked:
        return  # another fleet of this process still runs autopilots: its close stops it
    server = forkserver._forkserver
    if getattr(server, "_forkserver_pid", None) is None:
        return  # none started by this process
    stop = getattr(server, "_stop", None)  # no public API to stop it
    if stop is not None:
        stop()


def spawn(argv: Sequence[str], log_path: Path, direct: bool = False,
          append: bool = False) -> AutopilotProcess | subprocess.Popen:
    """Start one autopilot with ``argv`` (autopilot.main's arguments), its output to log_path
    (``append``: after what is there, for a restart)."""
    if not direct:
        return AutopilotProcess(argv, log_path, append)
    with open(log_path, "a" if append else "w") as log:
        return subprocess.Popen([sys.executable, "-m", AUTOPILOT_MODULE, *argv], stdout=log,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
