"""Figures: learning curves of an experiment (mean windowed reward and 95% band per agent).

Maps of grid domains are drawn by `ppl_imitation.study.gridplot`."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.lines import Line2D

from ppl_imitation.study.results import Z95

# Each agent has its own colour and marker, so that curves that lie on one another (BE and BEBI
# at 0 in a short No-South run) stay told apart: the markers of the agents sit at staggered
# steps (`marker_steps`) and are drawn above every line.
AGENT_STYLE = {
    "Oracle": dict(color="black", linestyle="--", marker="*"),
    "EGBS": dict(color="tab:gray", marker="v"),
    "EGPS": dict(color="tab:brown", marker="^"),
    "BE": dict(color="tab:blue", marker="o"),
    "BEBI": dict(color="tab:red", marker="s"),
    "EGBI": dict(color="tab:orange", marker="D"),
    "EGNBI": dict(color="tab:green", marker="P"),
    "PSRL": dict(color="tab:purple", marker="X"),
    "PSBI": dict(color="tab:pink", marker="<"),
}
# Experiment variants (e.g. "BEBI-none") take these, in order, so no two curves share a colour.
VARIANT_COLORS = ("tab:cyan", "tab:olive", "gold", "navy", "teal", "crimson", "darkviolet")
VARIANT_MARKERS = (">", "h", "d", "p", "8", "H", "1")
MARKERS_PER_CURVE = 8


def marker_steps(num_steps: int, index: int, count: int) -> np.ndarray:
    """int [MARKERS_PER_CURVE]: where curve `index` of `count` puts its markers, evenly spread
    over `num_steps` steps and shifted by `index / count` of the gap, so that no two curves
    put a marker at the same step (while the gap is at least `count` steps)."""
    gap = num_steps / MARKERS_PER_CURVE
    return ((np.arange(MARKERS_PER_CURVE) + (index + 0.5) / count) * gap).astype(int)


def plot_learning_curves(ds: xr.Dataset, path: str | Path | None = None, ax=None):
    """Mean reward over the last window, with a 95% band over runs, for every agent.

    Returns the matplotlib Figure; saved as PNG when `path` is given.
    """
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 4.8), layout="constrained")
    steps = ds["step"].values
    runs = ds.sizes["run"]
    agents = [str(a) for a in ds["agent"].values]
    variants = [a for a in agents if a not in AGENT_STYLE]
    handles = []
    for index, agent in enumerate(agents):
        curves = ds["windowed"].sel(agent=agent).values
        mean = curves.mean(axis=0)
        half = Z95 * curves.std(axis=0, ddof=1) / np.sqrt(runs) if runs > 1 else 0 * mean
        variant = variants.index(agent) if agent in variants else None
        style = AGENT_STYLE.get(agent) or dict(
            color=VARIANT_COLORS[variant % len(VARIANT_COLORS)],
            linestyle="-.",
            marker=VARIANT_MARKERS[variant % len(VARIANT_MARKERS)],
        )
        ax.fill_between(
            steps, mean - half, mean + half, alpha=0.2, color=style["color"], linewidth=0, zorder=1
        )
        line = dict(color=style["color"], linestyle=style.get("linestyle", "-"), linewidth=1.4)
        marks = dict(marker=style["marker"], markersize=6, markeredgecolor="white", mew=0.5)
        ax.plot(steps, mean, zorder=2, **line)
        at = marker_steps(len(steps), index, len(agents))
        ax.plot(steps[at], mean[at], linestyle="none", color=style["color"], zorder=3, **marks)
        handles.append(Line2D([], [], label=agent, **line, **marks))
    ax.set_xlabel("step")
    ax.set_ylabel(f"reward over the last {ds.attrs.get('window', 200)} steps")
    ax.set_title(f"{ds.attrs.get('experiment', '')}: {runs} runs (mean and 95% band)")
    ax.set_xlim(steps[0], steps[-1])
    ax.grid(alpha=0.3)
    # Outside the axes, on the right: a legend never hides a curve.
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        fontsize="small",
    )
    fig = fig or ax.figure
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
