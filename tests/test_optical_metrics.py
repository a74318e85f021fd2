"""report.json's optical metrics (sitl.optical_metrics) on hand-made rows."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from messages import lockstep as ls
from messages.medusa_dialect import MEDUSA_ALIGN_STATE_LOCKED, MEDUSA_ALIGN_STATE_ROUGH, MEDUSA_ALIGN_STATE_SWEEPING
from sitl.optical_metrics import OpticalRow, bulk_metrics, optical_report, pair_key, pairs_metrics

RANGE_M = 2.0
DT_S = 0.1
NEAR_M = 1.5
FAR_M = 2.5


def row(k: int, **changes) -> OpticalRow:
    """Row k (t = k DT_S) of pair 1-2: scheduled, near, misaligned 3 and 4 deg, link up, rough."""
    base = OpticalRow(t_s=k * DT_S, vehicle_i=1, vehicle_j=2, range_m=NEAR_M, misalign_i_deg=3.0,
                      misalign_j_deg=-4.0, power_i_dbm=-33.0, power_j_dbm=-34.0,
                      align_state_i=MEDUSA_ALIGN_STATE_ROUGH, partner_i=2,
                      align_state_j=MEDUSA_ALIGN_STATE_ROUGH, partner_j=1,
                      rx_i_from_j=True, rx_j_from_i=True)
    return replace(base, **changes)


def test_in_range_needs_both_ends_scheduled_with_each_other_and_the_range() -> None:
    rows = [row(0), row(1), row(2, partner_j=3), row(3, partner_i=0), row(4, range_m=FAR_M),
            row(5), row(6)]
    m = pairs_metrics(rows, RANGE_M)["1-2"]
    # rows 0, 1 and 5 count (row 6, the last, stands for no time)
    assert m["in_range_s"] == pytest.approx(3 * DT_S)
    assert m["link_up_s"] == pytest.approx(3 * DT_S)
    assert m["uptime_percent"] == pytest.approx(100.0)


def test_uptime_is_link_up_time_over_in_range_time() -> None:
    rows = [row(0), row(1, rx_i_from_j=False), row(2, rx_j_from_i=False), row(3),
            row(4, range_m=FAR_M), row(5)]
    m = pairs_metrics(rows, RANGE_M)["1-2"]
    assert m["in_range_s"] == pytest.approx(4 * DT_S)
    assert m["link_up_s"] == pytest.approx(2 * DT_S)            # one direction is not a link
    assert m["uptime_percent"] == pytest.approx(50.0)
    assert m["link_up_total_s"] == pytest.approx(3 * DT_S)      # up out of range too


def test_misalignment_rms_is_over_both_heads_and_in_range_time_only() -> None:
    rows = [row(0), row(1, misalign_i_deg=1.0, misalign_j_deg=7.0),
            row(2, misalign_i_deg=90.0, range_m=FAR_M), row(3)]
    m = pairs_metrics(rows, RANGE_M)["1-2"]
    expected = math.sqrt(((3 ** 2 + 4 ** 2) / 2 + (1 ** 2 + 7 ** 2) / 2) / 2)
    assert m["misalignment_rms_deg"] == pytest.approx(expected)


def test_locks_count_rising_edges_of_both_ends_locked() -> None:
    locked = {"align_state_i": MEDUSA_ALIGN_STATE_LOCKED, "align_state_j": MEDUSA_ALIGN_STATE_LOCKED}
    rows = [row(0), row(1, align_state_i=MEDUSA_ALIGN_STATE_LOCKED, align_state_j=MEDUSA_ALIGN_STATE_SWEEPING),
            row(2, **locked), row(3, **locked), row(4), row(5, **locked),
            row(6, **locked, partner_j=3), row(7, **locked)]
    m = pairs_metrics(rows, RANGE_M)["1-2"]
    assert m["locks"] == 3
    assert m["first_lock_s"] == pytest.approx(2 * DT_S)


def test_a_pair_never_in_range_has_no_ratio_and_no_rms() -> None:
    rows = [row(k, partner_i=0, partner_j=0) for k in range(5)]
    m = pairs_metrics(rows, RANGE_M)["1-2"]
    assert m["in_range_s"] == 0.0 and m["link_up_s"] == 0.0
    assert m["uptime_percent"] is None and m["misalignment_rms_deg"] is None
    assert m["locks"] == 0 and m["first_lock_s"] is None


def test_pairs_are_keyed_low_high_and_rows_sorted_by_time() -> None:
    other = [row(k, vehicle_i=2, vehicle_j=3, partner_i=3, partner_j=2) for k in (2, 0, 1)]
    pairs = pairs_metrics([row(0), row(1), *other], RANGE_M)
    assert sorted(pairs) == ["1-2", "2-3"]
    assert pairs["2-3"]["in_range_s"] == pytest.approx(2 * DT_S)
    assert pair_key(3, 1) == "1-3"


def test_bulk_sums_the_vehicles_counters_and_goodput_is_over_link_up_time() -> None:
    beliefs = [ls.Belief(files_completed=2, bytes_delivered=10_000, bytes_corrupted=0, bytes_lost=5, resumes=1),
               ls.Belief(files_completed=1, bytes_delivered=2_500, resumes=2)]
    bulk = bulk_metrics(beliefs, link_up_s=10.0)
    assert bulk == {"files_completed": 3, "bytes_delivered": 12_500, "bytes_corrupted": 0,
                    "bytes_lost": 5, "resumes": 3, "goodput_bit_s": pytest.approx(12_500 * 8 / 10.0)}
    assert bulk_metrics(beliefs, link_up_s=0.0)["goodput_bit_s"] is None


def test_report_puts_range_pairs_and_bulk_together() -> None:
    rows = [row(k) for k in range(11)]
    report = optical_report(rows, RANGE_M, [ls.Belief(bytes_delivered=1_000)])
    assert report["range_m"] == RANGE_M
    assert report["pairs"]["1-2"]["link_up_s"] == pytest.approx(1.0)
    assert report["bulk"]["goodput_bit_s"] == pytest.approx(8_000.0)
