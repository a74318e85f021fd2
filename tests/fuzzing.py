"""What the fuzz tests (tests/test_fuzz_*.py) share: hypothesis settings that make a run
reproducible, and a strategy that mutates valid frames so that the fuzzed bytes get past the
first checks of a parser and reach the code behind them.

Each fuzz test states, for one parser the vehicle exposes, that any input is either decoded
or rejected through the parser's documented error path, that nothing else is raised, and
that a rejected input changes none of the parser's state.
"""

from __future__ import annotations

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

#: The number of examples of each fuzz test; all of them together run in well under a minute.
FEW_EXAMPLES = 200
SOME_EXAMPLES = 500
MANY_EXAMPLES = 1000


def fuzz_settings(max_examples: int) -> settings:
    """Derandomized (the same examples on every run, so CI is reproducible), no example
    database (nothing written into the work tree), no per-example deadline (the machine is
    shared; the example count bounds the time)."""
    return settings(max_examples=max_examples, derandomize=True, database=None, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def mutated(draw: st.DrawFn, frames: st.SearchStrategy[bytes], max_mutations: int = 4) -> bytes:
    """A frame from ``frames`` with 0..max_mutations edits: a bit flipped, a byte set, bytes
    inserted, deleted or duplicated, the frame cut short, garbage appended."""
    data = bytearray(draw(frames))
    for _ in range(draw(st.integers(0, max_mutations))):
        kind = draw(st.sampled_from(("flip", "set", "insert", "delete", "truncate", "append", "duplicate")))
        at = draw(st.integers(0, len(data)))
        if kind == "flip" and data:
            at = min(at, len(data) - 1)
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "set" and data:
            data[min(at, len(data) - 1)] = draw(st.integers(0, 255))
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
        elif kind == "delete":
            del data[at:at + draw(st.integers(1, 8))]
        elif kind == "truncate":
            del data[at:]
        elif kind == "append":
            data += draw(st.binary(min_size=1, max_size=16))
        elif kind == "duplicate":
            data += data[at:]
    return bytes(data)


def single_bit_flip(draw: st.DrawFn, frame: bytes, first: int = 0, end: int | None = None) -> bytes:
    """``frame`` with one bit flipped, in byte range [first, end)."""
    end = len(frame) if end is None else end
    data = bytearray(frame)
    data[draw(st.integers(first, end - 1))] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)
