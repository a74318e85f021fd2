"""Imported by the autopilots' fork server when the launcher is ``python -m sitl.fleet``.

multiprocessing has each forked child run the launcher's main module again as ``__mp_main__``
(its "prepare" step), so every autopilot imported the whole launcher (the world, the scenario
loader, the report): about 0.2 s of CPU each. Imported once here, in the fork server, every
child finds those imports done and only runs the module's body. The module itself is taken
out of sys.modules again: runpy warns when the module it is asked to run is already there.

Reads: nothing. Writes: nothing. Parameters: none.
"""

from __future__ import annotations

import sys

import sitl.fleet  # noqa: F401  (its imports are the point)

del sys.modules["sitl.fleet"]
