"""Regenerate the Python MAVLink module of the MEDUSA dialect.

Reads:  messages/medusa.xml and the common.xml (plus its includes) that the installed
        pymavlink ships in pymavlink/dialects/v20/.
Writes: messages/medusa_dialect.py (or the path given), via pymavlink's mavgen
        (language Python, wire protocol 2.0, schema validation with strict units).
Parameters: ``--output PATH`` to write elsewhere, ``--check`` to only compare with the
        committed file (exit status 1 if it is stale).

Usage: ``python -m messages.generate [--output PATH] [--check]``.

The output is reproducible: mavgen runs in a scratch directory on a copy of the XML named
``medusa.xml`` (so the module's DIALECT is "medusa" whatever the output path), and the
result is checked for the scratch path so that no absolute path can leak into it.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pymavlink
from pymavlink.generator import mavgen, mavparse

from messages.atomic_file import write_atomic

MESSAGES_DIR = Path(__file__).resolve().parent
DIALECT_XML = MESSAGES_DIR / "medusa.xml"
GENERATED_MODULE = MESSAGES_DIR / "medusa_dialect.py"
PYMAVLINK_XML_DIR = Path(pymavlink.__file__).resolve().parent / "dialects" / "v20"

# mavgen names the dialect after the output file, and mavutil knows it by this name.
DIALECT_NAME = "medusa"

HEADER = (
    "# GENERATED FILE, DO NOT EDIT. Made by `python -m messages.generate` from "
    "messages/medusa.xml with pymavlink {version} mavgen; edit the XML and regenerate.\n"
)

def _includes(xml_path: Path) -> list[str]:
    return [(inc.text or "").strip() for inc in ET.parse(xml_path).getroot().findall("include")]


def _stage(scratch: Path) -> Path:
    """Copy medusa.xml and, transitively, every XML it includes into ``scratch``."""
    staged = scratch / f"{DIALECT_NAME}.xml"
    shutil.copyfile(DIALECT_XML, staged)
    pending = _includes(DIALECT_XML)
    seen: set[str] = set()
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        if os.path.basename(name) != name:
            raise ValueError(f"include {name!r}: only bare file names from pymavlink's dialects are supported")
        source = PYMAVLINK_XML_DIR / name
        if not source.is_file():
            raise FileNotFoundError(f"included {name!r} not found in {PYMAVLINK_XML_DIR}")
        shutil.copyfile(source, scratch / name)
        pending.extend(_includes(source))
    return staged


def render() -> str:
    """Run mavgen on medusa.xml and return the post-processed module text."""
    with tempfile.TemporaryDirectory(prefix="medusa_mavgen_") as tmp:
        scratch = Path(tmp)
        staged = _stage(scratch)
        out_py = scratch / f"{DIALECT_NAME}.py"
        opts = mavgen.Opts(
            str(out_py),
            wire_protocol=mavparse.PROTOCOL_2_0,
            language="Python",
            validate=True,
            strict_units=True,
        )
        log = io.StringIO()
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                ok = mavgen.mavgen(opts, [str(staged)])
        except SystemExit as exc:  # mavgen exits on some validation errors
            raise RuntimeError(f"mavgen failed ({exc}):\n{log.getvalue()}") from exc
        if not ok or not out_py.is_file():
            raise RuntimeError(f"mavgen failed:\n{log.getvalue()}")
        text = out_py.read_text(encoding="utf-8")
        # Why: the committed file must not depend on where it was generated.
        for leak in (tmp, os.path.realpath(tmp)):
            if leak in text:
                raise RuntimeError(f"mavgen output embeds the scratch path {leak!r}")
    return HEADER.format(version=pymavlink.__version__) + text


def generate(output_path: str | os.PathLike[str]) -> None:
    """Write the generated dialect module to ``output_path``."""
    output = Path(output_path)
    if output.suffix != ".py":
        raise ValueError(f"output_path must name a .py file, got {str(output)!r}")
    text = render()
    write_atomic(output, text)  # bytes as rendered ("\n" newlines), whatever the platform


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m messages.generate", description=__doc__.splitlines()[0])
    parser.add_argument("--output", default=str(GENERATED_MODULE), help="where to write the module")
    parser.add_argument("--check", action="store_true", help="only report whether the committed module is stale")
    args = parser.parse_args(argv)
    if args.check:
        current = GENERATED_MODULE.read_bytes() if GENERATED_MODULE.is_file() else b""
        if current != render().encode("utf-8"):
            print(f"{GENERATED_MODULE} is stale: run python -m messages.generate", file=sys.stderr)
            return 1
        print(f"{GENERATED_MODULE} is up to date")
        return 0
    generate(args.output)
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
