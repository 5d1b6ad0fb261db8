"""Figures: learning curves of an experiment (mean windowed reward and 95% band per agent), and
maps of a per-state quantity on a grid domain (e.g. where the ⊥ weight goes, docs/model.md)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from ppl_imitation.domains import Domain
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


def cell_map(domain: Domain, per_state: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """`[height, width]`: the `weight`-weighted mean of `per_state [S]` over the states of
    each cell (all flag subsets); NaN on walls and where the weights sum to 0."""
    grid = domain.grid
    if grid is None:
        raise ValueError(f"domain: {domain.name!r} is not a grid domain")
    total = np.zeros((grid.height, grid.width))
    mass = np.zeros((grid.height, grid.width))
    x, y = grid.cell[:, 0], grid.cell[:, 1]
    np.add.at(total, (y, x), np.asarray(weight) * np.asarray(per_state))
    np.add.at(mass, (y, x), np.asarray(weight))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(mass > 0, total / mass, np.nan)


def plot_cell_map(
    domain: Domain, values: np.ndarray, path: str | Path | None = None, *, title: str, label: str
):
    """Heat map of `values [height, width]` (from `cell_map`) with walls and marks drawn.

    Returns the matplotlib Figure; saved as PNG when `path` is given.
    """
    grid = domain.grid
    fig, ax = plt.subplots(
        figsize=(1.0 * grid.width + 1.5, 1.0 * grid.height), layout="constrained"
    )
    image = ax.imshow(values, cmap="viridis", vmin=0.0, vmax=1.0)
    ax.imshow(np.where(grid.walls, 1.0, np.nan), cmap="Greys", vmin=0.0, vmax=1.5)
    for name, (x, y) in grid.marks.items():
        ax.text(x, y, name, ha="center", va="center", color="red", fontsize=9, weight="bold")
    ax.set_xticks(range(grid.width))
    ax.set_yticks(range(grid.height))
    ax.set_title(title, fontsize="small")
    fig.colorbar(image, ax=ax, label=label)
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
