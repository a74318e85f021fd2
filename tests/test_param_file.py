"""Tests of messages.param_file: the MAVProxy `.param` and QGC parameter file formats."""

import pytest

from messages.dialect import load
from messages.param_file import (
    QGC_HEADER,
    QgcParamRow,
    format_param_file,
    format_qgc_param_rows,
    read_param_file,
    read_qgc_param_file,
)

mav = load()


def test_param_file_round_trip_keeps_order_and_float32_precision(tmp_path):
    values = [("PF_K2", 0.45), ("YAW_R_N", 1.0 / 3.0), ("SCHED_LOOP_HZ", 40.0), ("SPD_FMAX_N", -1e-7)]
    path = tmp_path / "v1.param"
    path.write_text(format_param_file(values))
    back = read_param_file(path)
    assert [name for name, _ in back] == [name for name, _ in values]
    for (_, got), (_, want) in zip(back, values, strict=True):
        assert got == pytest.approx(want, rel=1e-8)  # 9 significant digits: any float32 survives


def test_param_file_lines_are_name_padded_then_value():
    assert format_param_file([("PF_K2", 0.3)]) == "PF_K2            0.3\n"


def test_param_file_reads_comments_blank_lines_and_commas(tmp_path):
    path = tmp_path / "mavproxy.param"
    path.write_text("# saved by MAVProxy\n\nPF_K1 1.5  # trailing comment\nPF_K2,0.25\n  CAN_NODE_ID\t11\n")
    assert read_param_file(path) == [("PF_K1", 1.5), ("PF_K2", 0.25), ("CAN_NODE_ID", 11.0)]


@pytest.mark.parametrize("line, match", [("PF_K1", "expected 'NAME VALUE'"), ("PF_K1 abc", "'abc' is not a number")])
def test_param_file_names_the_file_and_line_of_a_bad_row(tmp_path, line, match):
    path = tmp_path / "bad.param"
    path.write_text(f"PF_K2 0.3\n{line}\n")
    with pytest.raises(ValueError, match=f"{path}:2: {match}"):
        read_param_file(path)


def test_qgc_rows_round_trip_with_integers_written_as_integers(tmp_path):
    rows = [QgcParamRow(3, 1, "CAN_NODE_ID", 11.0, mav.MAV_PARAM_TYPE_INT32),
            QgcParamRow(3, 1, "PF_K2", 0.1 + 0.2, mav.MAV_PARAM_TYPE_REAL32),
            QgcParamRow(3, 1, "SMALL_INT", 7.0, mav.MAV_PARAM_TYPE_UINT8)]
    text = format_qgc_param_rows(rows, 3)
    assert text.startswith("# Onboard parameters for Vehicle 3\n") and QGC_HEADER in text
    assert "3\t1\tCAN_NODE_ID\t11\t6\n" in text and "3\t1\tSMALL_INT\t7\t1\n" in text
    assert f"3\t1\tPF_K2\t{0.1 + 0.2!r}\t9\n" in text
    path = tmp_path / "v3.params"
    path.write_text(text)
    assert read_qgc_param_file(path) == rows  # repr round-trips the float exactly
