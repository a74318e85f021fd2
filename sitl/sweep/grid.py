"""What a sweep runs: seeds x communication schemes x ``--set`` grids, as a list of points.

Reads and writes nothing. Every name and scheme is checked here, before any fleet starts,
so a typo fails the sweep at once (exit 2) instead of filling sweep.csv with failed rows;
the values themselves are left to each run, whose own checks turn a bad one into that
run's error row (the rest go on).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

from messages.comms_modes import parse_comms
from sitl.scenario import SCENARIO_TABLES, Scenario
from sitl.scenario_settings import SettingError, parse_value, settings_table, split_setting, split_values

#: Most seeds one range may name (a typo such as 1-20000 should not start a month of runs).
MAX_SEEDS = 10_000
#: Most runs in one sweep, for the same reason.
MAX_RUNS = 100_000


@dataclass(frozen=True)
class RunPoint:
    """One fleet run: its seed, scheme and settings (NAME, VALUE text) in grid order."""
    seed: int
    comms: str
    settings: tuple[tuple[str, str], ...] = ()

    def config(self) -> dict[str, str]:
        """The configuration columns: everything but the seed."""
        return {"comms": self.comms, **dict(self.settings)}

    def config_key(self) -> str:
        """``comms=state,ETC_THETA=0.5``: summary.json's key of this configuration."""
        return ",".join(f"{k}={v}" for k, v in self.config().items())

    def run_name(self) -> str:
        """Folder name under runs/: the configuration and the seed, file-system safe."""
        text = "_".join([f"seed{self.seed}", self.comms, *(f"{k}{v}" for k, v in self.settings)])
        return "".join(c if c.isalnum() or c in "._-" else "_" for c in text)


def parse_seeds(text: str) -> list[int]:
    """``1-20``, ``1,3,7`` or ``1-5,10``: the seeds in the order given, each once."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, dash, hi = part.partition("-")
        try:
            first, last = (int(lo), int(hi)) if dash else (int(part), int(part))
        except ValueError:
            raise ValueError(f"--seeds: {part!r} is not a seed or a range A-B of seeds") from None
        if first < 0 or last < first:
            raise ValueError(f"--seeds: {part!r} must be seeds >= 0, a range low-high")
        if last - first + 1 > MAX_SEEDS:
            raise ValueError(f"--seeds: {part!r} names more than {MAX_SEEDS} seeds")
        seeds += [s for s in range(first, last + 1) if s not in seeds]
    return seeds


def parse_comms_list(text: str) -> list[str]:
    """``state,periodic:2``: each scheme checked as ``--comms`` checks it."""
    schemes = [s.strip() for s in text.split(",")]
    for scheme in schemes:
        try:
            parse_comms(scheme)
        except ValueError as exc:
            raise ValueError(f"--comms: {exc}") from None
    return schemes


def parse_grid(texts: list[str]) -> list[tuple[str, list[str]]]:
    """Each ``--set NAME=v1,v2``: (NAME, [value texts]); names checked against the scenario."""
    grid: list[tuple[str, list[str]]] = []
    for text in texts:
        try:
            name, values = split_setting(text)
            if name in ("seed", "comms"):
                raise SettingError(f"{name}: give it with --{'seeds' if name == 'seed' else 'comms'}")
            if any(name == n for n, _ in grid):
                raise SettingError(f"{name}: set twice")
            choices = split_values(values)
            settings_table({name: parse_value(choices[0])}, Scenario, SCENARIO_TABLES)
        except SettingError as exc:
            raise ValueError(f"--set: {exc}") from None
        grid.append((name, choices))
    return grid


def expand(seeds: list[int], schemes: list[str], grid: list[tuple[str, list[Any]]]) -> list[RunPoint]:
    """The product, configurations outermost and seeds innermost (a configuration's runs
    are submitted together, so its statistics fill in first)."""
    names = [name for name, _ in grid]
    total = len(seeds) * len(schemes) * max(1, _product_size(grid))
    if total > MAX_RUNS:
        raise ValueError(f"the sweep has {total} runs, more than {MAX_RUNS}")
    points = []
    for scheme in schemes:
        for values in itertools.product(*(v for _, v in grid)):
            settings = tuple(zip(names, values, strict=True))
            points += [RunPoint(seed, scheme, settings) for seed in seeds]
    return points


def _product_size(grid: list[tuple[str, list[Any]]]) -> int:
    size = 1
    for _, values in grid:
        size *= len(values)
    return size
