"""A vehicle row of the run log, formatted from printf templates, is the text csv.writer wrote
for the same row of fixed-precision fields (the files stay byte-identical)."""

from __future__ import annotations

import csv
import io

from hypothesis import given
from hypothesis import strategies as st

from messages import lockstep as ls
from sitl.run_log import CSV_COLUMNS, _f, _vehicle_row

from .fuzzing import MANY_EXAMPLES, fuzz_settings

values = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                   st.sampled_from([0.0, -0.0, 0.00005, -0.00005, 1e300, -1e-300]))
beliefs = st.one_of(st.none(), st.builds(ls.Belief, values, values, values, values, values, values, values,
                                         st.integers(0, 255)))


def _reference_row(t_s, x, cur, thrust, rpm, cmd, b, cross_m, straight, alive, gamma) -> str:
    """The row as RunLog.sample wrote it through csv.writer before the templates."""
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow((
        _f(t_s, 2), _f(x[0]), _f(x[1]), _f(x[2]), _f(x[3]), _f(x[4]), _f(x[5]),
        _f(cur[0]), _f(cur[1]),
        _f(thrust[0], 3), _f(thrust[1], 3), _f(rpm[0], 1), _f(rpm[1], 1),
        _f(cmd[0], 2), _f(cmd[1], 2),
        _f(b.north_m) if b else "", _f(b.east_m) if b else "", _f(b.psi_rad) if b else "",
        _f(b.u_m_s) if b else "", _f(b.s_m, 3) if b else "", _f(b.cross_track_m) if b else "",
        b.mission_state if b else "",
        _f(cross_m) if cross_m is not None else "", int(straight), alive,
        _f(gamma, 6),
    ))
    return out.getvalue()


@fuzz_settings(MANY_EXAMPLES)
@given(values, st.lists(values, min_size=6, max_size=6), st.tuples(values, values),
       *(st.lists(values, min_size=2, max_size=2) for _ in range(3)), beliefs, st.one_of(st.none(), values),
       st.booleans(), st.integers(0, 1), values)
def test_the_templated_row_is_the_csv_writer_row(t_s, x, cur, thrust, rpm, cmd, b, cross_m, straight, alive, gamma):
    row = (t_s, x, cur, thrust, rpm, cmd, b, cross_m, straight, alive, gamma)
    line = _vehicle_row(*row)
    assert line == _reference_row(*row)
    assert line.count(",") == len(CSV_COLUMNS) - 1
