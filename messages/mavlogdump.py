"""pymavlink's mavlogdump with the MEDUSA dialect: ``python -m messages.mavlogdump ARGS``.

Reads:  a MAVLink log (.tlog, or any file mavlogdump accepts) named in ARGS.
Writes: what mavlogdump writes (stdout, or the -o/--mat_file output it is given).
Parameters: ARGS as for pymavlink's mavlogdump.py; ``--dialect medusa`` is added unless
        ARGS name a dialect.

The dialect is registered in-process (messages.dialect.install), so nothing is generated
into site-packages. MEDUSA messages (ids above 255) exist only in MAVLink 2.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from messages.dialect import run_tool

TOOL_MODULE = "pymavlink.tools.mavlogdump"
PROG = "mavlogdump.py"


def main(argv: Sequence[str] | None = None) -> int:
    """Run mavlogdump with ``argv`` (default: this process's arguments); return its status."""
    return run_tool(TOOL_MODULE, PROG, sys.argv[1:] if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
