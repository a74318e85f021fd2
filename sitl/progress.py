"""The fleet's progress display: one live bar on a terminal, a line now and then elsewhere.

Reads: a :class:`ProgressSample` from the launcher at every progress step of the world
(every PROGRESS_PERIOD_S simulated). Writes: to one text stream (the launcher's stderr).

- On a terminal: one tqdm bar over the simulated duration, its postfix the real-time factor,
  mission progress (min and max over the fleet: one pair of numbers however many vehicles,
  and the vehicle furthest behind by name), the vehicles down (by name, the first
  NAMED_VEHICLES_MAX of them), the worst cross-track now (by name), the coordination error,
  the acoustic broadcasts so far and the optical links up, led by "CONTACTS n" once there
  has been a hull contact. tqdm
  redraws in place at most every REFRESH_S of wall time, so a fast run costs nothing.
- Not a terminal (CI, a pipe, a file): the same fields as a plain line every
  PLAIN_LINES_PER_RUN-th of the simulated duration, so a log gets about that many lines
  whatever the run's length or fleet size.

tqdm is used rather than hand-written carriage returns because it measures the terminal,
handles resizing and non-ASCII terminals, and keeps the bar on one line while other output
(warnings) is printed through :meth:`ProgressDisplay.write`.

Wall-clock time (for the real-time factor) is measured by the launcher and passed in; this
module keeps no clock of its own.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import TextIO

from tqdm import tqdm

#: Simulated seconds between two samples the world hands the display.
PROGRESS_PERIOD_S = 10.0
#: Plain lines in a run that is not on a terminal (one per this fraction of the duration).
PLAIN_LINES_PER_RUN = 10
#: Least wall time between two redraws of the live bar, s.
REFRESH_S = 0.5
#: Width of the live bar, in columns, on a terminal that reports no size ...
FALLBACK_COLUMNS = 120
#: ... and its height in rows (tqdm hides a bar below the last row it knows of).
FALLBACK_ROWS = 24
PERCENT = 100.0
#: Vehicles named in "down ..." at most (then "+k"), so that a line stays a line.
NAMED_VEHICLES_MAX = 3


@dataclass(frozen=True)
class ProgressSample:
    t_s: float                         # simulated time now
    wall_s: float                      # wall time since the run started
    progress_min_pct: float | None     # least mission progress over the live vehicles, percent
    progress_max_pct: float | None
    vehicles_down: int                 # autopilots that have stopped answering
    coordination_error_m: float | None  # the fleet's latest coordination error (None: not running)
    broadcasts: int                    # acoustic broadcasts so far, whole fleet
    optical_up: int | None = None      # optical pairs with the link up now (None: no optical link)
    optical_pairs: int = 0             # optical pairs there are
    contacts: int = 0                  # hull contact events so far, whole fleet
    last_vehicle: int | None = None    # id of the live vehicle with the least mission progress
    down_ids: tuple[int, ...] = ()     # ids of the vehicles down
    worst_cross_track: tuple[int, float] | None = None  # (id, truth cross-track m) largest now

    @property
    def real_time_factor(self) -> float | None:
        return self.t_s / self.wall_s if self.wall_s > 0.0 else None

    def fields(self) -> str:
        """The sample as ``key value`` words, the same on the bar and on plain lines."""
        words = []
        if self.contacts:
            words.append(f"CONTACTS {self.contacts}")
        rtf = self.real_time_factor
        words.append(f"{rtf:.1f}x" if rtf is not None else "-x")
        if self.progress_min_pct is None or self.progress_max_pct is None:
            words.append("mission -")
        else:
            last = f" (last v{self.last_vehicle})" if self.last_vehicle is not None else ""
            words.append(f"mission {self.progress_min_pct:.1f}-{self.progress_max_pct:.1f}%{last}")
        if self.vehicles_down:
            named = ",".join(f"v{v}" for v in self.down_ids[:NAMED_VEHICLES_MAX])
            more = len(self.down_ids) - NAMED_VEHICLES_MAX
            names = f" ({named}{f' +{more}' if more > 0 else ''})" if named else ""
            words.append(f"down {self.vehicles_down}{names}")
        if self.worst_cross_track is not None:
            vid, xt_m = self.worst_cross_track
            words.append(f"worst v{vid} xt {xt_m:.2f} m")
        err = self.coordination_error_m
        words.append(f"coord {err:.2f} m" if err is not None and math.isfinite(err) else "coord -")
        words.append(f"acoustic tx {self.broadcasts}")
        if self.optical_up is not None:
            words.append(f"optical up {self.optical_up}/{self.optical_pairs}")
        return "  ".join(words)


def _reports_zero_size(stream: TextIO) -> bool:
    try:
        size = os.get_terminal_size(stream.fileno())
    except (AttributeError, ValueError, OSError):   # no file descriptor, or not a terminal
        return False
    return size.columns == 0 or size.lines == 0


class ProgressDisplay:
    """Shows :class:`ProgressSample` s on ``stream``; ``close()`` ends the bar (or line)."""

    def __init__(self, stream: TextIO, duration_s: float, live: bool | None = None) -> None:
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ValueError(f"duration_s must be finite and > 0, got {duration_s!r}")
        self.stream = stream
        self.duration_s = float(duration_s)
        self.live = stream.isatty() if live is None else bool(live)
        self._bar: tqdm | None = None
        self._plain_period_s = self.duration_s / PLAIN_LINES_PER_RUN
        self._next_plain_s = self._plain_period_s
        self._last: ProgressSample | None = None
        if self.live:
            # A terminal that reports no size (a pty nobody sized, as `script` makes without a
            # terminal of its own) would get an empty or hidden bar: give it a fixed size instead.
            width = ({"ncols": FALLBACK_COLUMNS, "nrows": FALLBACK_ROWS} if _reports_zero_size(stream)
                     else {"dynamic_ncols": True})
            self._bar = tqdm(total=self.duration_s, file=stream, unit="sim s", mininterval=REFRESH_S,
                             leave=True, bar_format="{l_bar}{bar}| t={n:.0f}/{total:.0f} s {postfix}", **width)

    def update(self, sample: ProgressSample) -> None:
        self._last = sample
        if self._bar is not None:
            self._bar.n = min(sample.t_s, self.duration_s)
            self._bar.set_postfix_str(sample.fields(), refresh=False)
            self._bar.update(0)   # redraws if REFRESH_S has passed
            return
        if sample.t_s + 1e-9 >= self._next_plain_s:
            while self._next_plain_s <= sample.t_s + 1e-9:
                self._next_plain_s += self._plain_period_s
            self._line(sample)

    def write(self, text: str) -> None:
        """A line of other output that must not tear the bar."""
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            if self._last is not None:
                self._bar.n = min(self._last.t_s, self.duration_s)
                self._bar.set_postfix_str(self._last.fields(), refresh=False)
            self._bar.refresh()
            self._bar.close()
            self._bar = None

    def _line(self, sample: ProgressSample) -> None:
        pct = PERCENT * sample.t_s / self.duration_s
        print(f"t={sample.t_s:7.1f} s ({pct:3.0f}% of {self.duration_s:g} s)  {sample.fields()}",
              file=self.stream, flush=True)
