"""The coordination graph file: an explicit neighbour graph for a fleet of any size.

    # coordination graph of 5 vehicles (undirected: "1 2" makes 1 and 2 neighbours)
    1 2
    2 3
    3 4
    4 5
    1 5

One edge a line, two vehicle ids (MAVLink system ids 1..255) separated by spaces; ``#``
starts a comment; blank lines are ignored. The same file goes to every vehicle (the ground
puts it on board over MAVLink FTP as ``upload/coord_graph.txt``), each of which takes its
own neighbours from it (COOP_NBR_MODE 2). The launcher writes it from a scenario's
``coord_graph`` key. Shared by the ground side, which writes it, and the vehicle, which reads
it, so that both agree on the format.

Reads/writes: the file given. Errors: :class:`CoordGraphError` with the line number.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from messages.atomic_file import write_atomic

#: Where the ground puts the graph on a vehicle's FTP root, and where the vehicle reads it.
REMOTE_COORD_GRAPH = "/upload/coord_graph.txt"
COORD_GRAPH_FILE = "coord_graph.txt"
SYSTEM_ID_MIN = 1
SYSTEM_ID_MAX = 255
#: A graph file larger than this is refused before it is parsed (a complete graph of 255
#: vehicles is about 260 kB).
MAX_FILE_BYTES = 1_000_000


class CoordGraphError(ValueError):
    """A graph file that is not one (the message names the line and what is wrong)."""


def parse_coord_graph(text: str) -> list[tuple[int, int]]:
    """The edges of a graph file, each once, as (low id, high id), in file order."""
    edges: list[tuple[int, int]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) != 2 or not all(p.isascii() and p.isdigit() for p in parts):
            raise CoordGraphError(f"line {number}: expected two vehicle ids, got {raw.strip()!r}")
        i, j = int(parts[0]), int(parts[1])
        for v in (i, j):
            if not SYSTEM_ID_MIN <= v <= SYSTEM_ID_MAX:
                raise CoordGraphError(f"line {number}: vehicle id {v} is not {SYSTEM_ID_MIN}..{SYSTEM_ID_MAX}")
        if i == j:
            raise CoordGraphError(f"line {number}: vehicle {i} cannot be its own neighbour")
        edge = (min(i, j), max(i, j))
        if edge not in edges:
            edges.append(edge)
    if not edges:
        raise CoordGraphError("the graph has no edge")
    return edges


def read_coord_graph(path: str | os.PathLike) -> list[tuple[int, int]]:
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_FILE_BYTES:
        raise CoordGraphError(f"{path} is {size} bytes, more than a graph file's {MAX_FILE_BYTES}")
    return parse_coord_graph(path.read_text(encoding="ascii", errors="replace"))


def neighbours_of(vehicle_id: int, edges: Iterable[tuple[int, int]]) -> list[int]:
    return sorted({j for i, j in edges if i == vehicle_id} | {i for i, j in edges if j == vehicle_id})


def format_coord_graph(edges: Iterable[tuple[int, int]], comment: str = "") -> str:
    lines = [f"# {comment}"] if comment else []
    lines += [f"{i} {j}" for i, j in edges]
    return "\n".join(lines) + "\n"


def write_coord_graph(path: str | os.PathLike, edges: Iterable[tuple[int, int]], comment: str = "") -> None:
    edges = list(edges)
    parse_coord_graph(format_coord_graph(edges))  # never write a file the vehicle would refuse
    write_atomic(path, format_coord_graph(edges, comment).encode("ascii"))  # never a half-written file
