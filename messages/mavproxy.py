"""MAVProxy with the MEDUSA dialect: ``python -m messages.mavproxy ARGS``.

Reads:  the MAVLink links named in ARGS (e.g. ``--master udpin:127.0.0.1:14550``).
Writes: what MAVProxy writes (its console, telemetry logs, ``--out`` links).
Parameters: ARGS as for mavproxy.py; ``--dialect medusa`` is added unless ARGS name a
        dialect.

MAVProxy is not a dependency of the project. If it is missing this prints how to install it
and exits with status 2 (``pip install --no-deps MAVProxy``: --no-deps keeps pip from
replacing the pinned pymavlink). MAVProxy's optional ArduPilot-specific modules may report
"Failed to load module" because this dialect builds on common.xml, not ardupilotmega.xml.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Sequence

from messages.dialect import run_tool

TOOL_MODULE = "MAVProxy.mavproxy"
PROG = "mavproxy.py"
EXIT_MISSING_TOOL = 2
INSTALL_HINT = (
    "MAVProxy is not installed. Install it into this environment with:\n"
    "    pip install --no-deps MAVProxy\n"
    "(--no-deps keeps the project's pymavlink; MAVProxy also needs pyserial for serial links)."
)


def mavproxy_available() -> bool:
    """True if the MAVProxy package can be imported."""
    return importlib.util.find_spec("MAVProxy") is not None


def main(argv: Sequence[str] | None = None) -> int:
    """Run MAVProxy with ``argv`` (default: this process's arguments); return its status."""
    if not mavproxy_available():
        print(INSTALL_HINT, file=sys.stderr)
        return EXIT_MISSING_TOOL
    return run_tool(TOOL_MODULE, PROG, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
