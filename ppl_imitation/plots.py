"""Figures: learning curves of an experiment (mean windowed reward and 95% band per agent).

Maps of grid domains are drawn by `ppl_imitation.gridplot`."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from ppl_imitation.results import Z95

AGENT_STYLE = {
    "Oracle": dict(color="black", linestyle="--"),
    "EGBS": dict(color="tab:gray"),
    "EGPS": dict(color="tab:brown"),
    "BE": dict(color="tab:blue"),
    "BEBI": dict(color="tab:red"),
    "EGBI": dict(color="tab:orange"),
    "EGNBI": dict(color="tab:green"),
    "PSRL": dict(color="tab:purple"),
    "PSBI": dict(color="tab:pink"),
}
# Experiment variants (e.g. "BEBI-none") take these, in order, so no two curves share a colour.
VARIANT_COLORS = ("tab:cyan", "tab:olive", "gold", "navy", "teal", "crimson", "darkviolet")


def plot_learning_curves(ds: xr.Dataset, path: str | Path | None = None, ax=None):
    """Mean reward over the last window, with a 95% band over runs, for every agent.

    Returns the matplotlib Figure; saved as PNG when `path` is given.
    """
    fig = None
    if ax is None:
        fig, ax = plt.subplots(figsize=(8, 4.8), layout="constrained")
    steps = ds["step"].values
    runs = ds.sizes["run"]
    variants = [str(a) for a in ds["agent"].values if str(a) not in AGENT_STYLE]
    for agent in ds["agent"].values:
        curves = ds["windowed"].sel(agent=agent).values
        mean = curves.mean(axis=0)
        half = Z95 * curves.std(axis=0, ddof=1) / np.sqrt(runs) if runs > 1 else 0 * mean
        style = AGENT_STYLE.get(str(agent)) or dict(
            color=VARIANT_COLORS[variants.index(str(agent)) % len(VARIANT_COLORS)],
            linestyle="-.",
        )
        ax.plot(steps, mean, label=str(agent), linewidth=1.4, **style)
        ax.fill_between(steps, mean - half, mean + half, alpha=0.2, color=style.get("color"))
    ax.set_xlabel("step")
    ax.set_ylabel(f"reward over the last {ds.attrs.get('window', 200)} steps")
    ax.set_title(f"{ds.attrs.get('experiment', '')}: {runs} runs (mean and 95% band)")
    ax.set_xlim(steps[0], steps[-1])
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize="small", ncols=2)
    fig = fig or ax.figure
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
