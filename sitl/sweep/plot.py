"""sweep.png: box plots of a sweep's main metrics, one box per configuration.

Reads: the rows of sitl.sweep.task. Writes: ``DIR/sweep.png`` (matplotlib's Agg canvas
through ``matplotlib.figure.Figure``: no pyplot state, no display). Only runs that
succeeded are drawn; a configuration without a value of a metric has an empty slot.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from sitl.sweep.results import config_columns, config_key
from sitl.sweep.task import STATUS_OK

PLOT_FILE = "sweep.png"
DPI = 110
#: (metric column, axis label) of each panel.
PANELS = (
    ("coordination_error_rms_m", "coordination error RMS (m)"),
    ("converged_s", "time to converge (s)"),
    ("broadcasts", "acoustic broadcasts"),
    ("airtime_percent", "channel airtime (%)"),
)
PANEL_WIDTH_IN = 4.2
PANEL_HEIGHT_IN = 3.6
#: Least width per configuration, so that labels stay legible in a wide sweep.
WIDTH_PER_CONFIG_IN = 0.9


def write_plot(rows: list[dict[str, Any]], out_dir: Path) -> Path:
    columns = config_columns(rows)
    keys: list[str] = []
    for row in rows:
        key = config_key(row, columns)
        if key not in keys:
            keys.append(key)
    # One column of the label a line per setting; a configuration of comms alone, its scheme.
    labels = [key.replace(",", "\n") for key in keys]
    width_in = max(PANEL_WIDTH_IN, WIDTH_PER_CONFIG_IN * len(keys))
    fig = Figure(figsize=(width_in * 2, PANEL_HEIGHT_IN * 2), layout="constrained")
    axes = fig.subplots(2, 2).ravel()
    ok = [r for r in rows if r["status"] == STATUS_OK]
    for ax, (metric, label) in zip(axes, PANELS, strict=True):
        data = [[r[metric] for r in ok if config_key(r, columns) == k and r.get(metric) is not None]
                for k in keys]
        ax.boxplot(data, tick_labels=labels, showmeans=True)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
        ax.tick_params(axis="x", labelsize=7)
    n_seeds = len({r["seed"] for r in rows})
    fig.suptitle(f"sweep: {len(rows)} runs, {len(keys)} configurations, {n_seeds} seeds "
                 f"({len(rows) - len(ok)} failed); box = quartiles, triangle = mean")
    path = out_dir / PLOT_FILE
    fig.savefig(path, dpi=DPI, format="png")
    return path
