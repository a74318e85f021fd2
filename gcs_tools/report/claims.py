"""Paper vs this run: each claim of the paper's section 5, its measured number, a verdict.

Reads:   the tables (Fig. 5's power curves, Fig. 9's misalignment) and the runs' report.json.
Writes:  nothing; ``paper_claims`` returns one ``Claim`` per statement.
Params:  ``REFINEMENT_MAX_RATIO``: "confines Delta-phi near zero" is read as refinement at
         least halving the rough alignment's misalignment RMS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs_tools.report.metrics import BIT_S_PER_KBIT_S, BYTES_PER_MB, bulk, total_broadcasts
from gcs_tools.report.run_folder import RunFolder
from gcs_tools.report.tables_links import MisalignmentTable, PowerCurveTable

HOLDS = "holds"
DOES_NOT_HOLD = "does not hold"
NO_BASELINE = "no baseline"
NO_DATA = "no data"
REFINEMENT_MAX_RATIO = 0.5


@dataclass(frozen=True)
class Claim:
    paper: str           # what the paper says, and where
    measured: str        # the numbers of this run
    verdict: str         # HOLDS, DOES_NOT_HOLD, NO_BASELINE or NO_DATA


def pooled_rms_deg(table: MisalignmentTable, rough: bool) -> float | None:
    """The in-range-time-weighted RMS over the pairs of the table (None: no data)."""
    series = table.rough if rough else table.refined
    if not series:
        return None
    sum_sq, total_s = 0.0, 0.0
    for s in series.values():
        if s.rms_deg is not None:
            sum_sq += s.rms_deg ** 2 * s.in_range_s
            total_s += s.in_range_s
    return math.sqrt(sum_sq / total_s) if total_s > 0.0 else None


def cpf_claim(main: RunFolder, periodic: RunFolder | None) -> Claim:
    paper = ("Sec. 5, Fig. 7: CPF is achieved with state-triggered communication, each vehicle "
             "transmitting only a few times rather than continuously (vs a periodic scheme).")
    converged = main.report.get("fleet", {}).get("converged_s")
    rms = main.report.get("fleet", {}).get("coordination_error_rms_m")
    n_main = total_broadcasts(main)
    text = (f"converged at {_fmt(converged, 1)} s, coordination error RMS {_fmt(rms, 3)} m, "
            f"{n_main} broadcasts ({main.report.get('comms', '?')})")
    if periodic is None:
        return Claim(paper, text, NO_BASELINE)
    n_per = total_broadcasts(periodic)
    per_rms = periodic.report.get("fleet", {}).get("coordination_error_rms_m")
    text += (f"; periodic twin ({periodic.report.get('comms', '?')}): {n_per} broadcasts, "
             f"RMS {_fmt(per_rms, 3)} m")
    holds = converged is not None and n_main < n_per
    return Claim(paper, text, HOLDS if holds else DOES_NOT_HOLD)


def refinement_claim(table: MisalignmentTable) -> Claim:
    paper = ("Sec. 5, Fig. 9: the refined alignment keeps Δφ in a neighbourhood of zero "
             f"(read here as: misalignment RMS at most {REFINEMENT_MAX_RATIO:g} x the rough one).")
    if not table.pairs:
        return Claim(paper, "no pair was ever in optical range", NO_DATA)
    refined = pooled_rms_deg(table, rough=False)
    per_pair = ", ".join(f"{p} {_fmt(table.refined[p].rms_deg, 1)}°" for p in table.pairs)
    if table.rough is None:
        return Claim(paper, f"refined RMS {_fmt(refined, 2)}° ({per_pair})", NO_BASELINE)
    rough = pooled_rms_deg(table, rough=True)
    rough_pairs = ", ".join(f"{p} {_fmt(table.rough[p].rms_deg, 1)}°" for p in table.pairs if p in table.rough)
    if refined is None or rough is None or rough <= 0.0:
        return Claim(paper, f"refined ({per_pair}), rough ({rough_pairs})", NO_DATA)
    ratio = refined / rough
    text = (f"pooled RMS {refined:.2f}° refined vs {rough:.2f}° rough, ratio {ratio:.2f} "
            f"(per pair refined: {per_pair}; rough: {rough_pairs})")
    return Claim(paper, text, HOLDS if ratio <= REFINEMENT_MAX_RATIO else DOES_NOT_HOLD)


def power_curve_claim(table: PowerCurveTable) -> Claim:
    paper = ("Sec. 5 with Fig. 5: the power curve narrows with range (very narrow at 2 m), so "
             "the results deteriorate as the range increases.")
    widths = table.usable_width_deg()
    text = "; ".join(f"{d:g} m: {w:.1f}° above sensitivity" for d, w in zip(table.ranges_m, widths, strict=True))
    text += " (transmitter off boresight, channel model defaults)"
    narrows = all(a > b for a, b in zip(widths, widths[1:], strict=False)) and len(widths) > 1
    return Claim(paper, text, HOLDS if narrows else DOES_NOT_HOLD)


def data_flow_claim(main: RunFolder) -> Claim:
    paper = ("Sec. 5, Fig. 8: with the beams aligned, the optical link carries large volumes of "
             "mission data during the mission.")
    b = bulk(main)
    if not b:
        return Claim(paper, "no optical bulk transfer in this run", NO_DATA)
    delivered = int(b.get("bytes_delivered") or 0)
    text = (f"{delivered / BYTES_PER_MB:.2f} MB in {b.get('files_completed', 0)} verified files, "
            f"{b.get('resumes', 0)} resumes, goodput while up {_fmt(_kbit(b.get('goodput_bit_s')), 1)} kbit/s")
    return Claim(paper, text, HOLDS if delivered > 0 else DOES_NOT_HOLD)


def paper_claims(main: RunFolder, periodic: RunFolder | None, misalignment: MisalignmentTable,
                 power: PowerCurveTable) -> list[Claim]:
    return [cpf_claim(main, periodic), refinement_claim(misalignment), power_curve_claim(power),
            data_flow_claim(main)]


def _kbit(bit_s) -> float | None:
    return None if bit_s is None else float(bit_s) / BIT_S_PER_KBIT_S


def _fmt(value, digits: int) -> str:
    return "n/a" if value is None else f"{float(value):.{digits}f}"
