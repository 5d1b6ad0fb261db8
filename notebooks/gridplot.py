"""Drawing helpers for the notebooks: grid-domain maps and values over a state's successor slots.

Pictures only: nothing here computes a posterior (that is `ppl_imitation.posterior`). Cells are
`(x, y)` with `y = 0` the top row, as in `ppl_imitation.domains`; slot `j` of state `s` is the
state `domain.succ[s, j]`.
"""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

ACTIONS = "NESW"  # action indices 0..3 of the grid domains


def state_at(domain, x, y, flags=0):
    """The state index of cell `(x, y)` holding the flag set `flags` (bit mask)."""
    grid = domain.grid
    at = (grid.cell[:, 0] == x) & (grid.cell[:, 1] == y) & (grid.flags == flags)
    if not at.any():
        raise ValueError(f"no state at cell {(x, y)} with flags {flags}")
    return int(np.flatnonzero(at)[0])


def supported_slots(domain, s):
    """int [k] the slots of `s` its prior supports (the same for every action)."""
    return np.flatnonzero(domain.prior[s].max(0) > 0)


def slot_label(domain, s, j):
    """`'(x,y)'` of the successor in slot `j` of `s`, with the flags it adds (e.g. `'+F2'`)."""
    grid = domain.grid
    t = domain.succ[s, j]
    x, y = grid.cell[t]
    added = grid.flags[t] & ~grid.flags[s]
    names = [name for name in grid.marks if name.startswith("F")]
    flags = "".join(f"+{name}" for i, name in enumerate(sorted(names)) if added >> i & 1)
    return f"({x},{y}){flags}"


def draw_map(ax, domain, title=None, crop=None):
    """The map of a grid domain: walls dark, named cells (start, goal, flags) in blue.

    Args:
        crop: optional `(x0, x1, y0, y1)` (inclusive) to zoom on.
    """
    grid = domain.grid
    ax.imshow(grid.walls, cmap="Greys", vmin=0, vmax=1.3)
    for name, (x, y) in grid.marks.items():
        ax.text(
            x, y - 0.32, name, ha="center", va="center", fontsize=7, color="tab:blue", clip_on=True
        )
    ax.set_xticks(np.arange(grid.width))
    ax.set_yticks(np.arange(grid.height))
    ax.set_xticks(np.arange(grid.width + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(grid.height + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="0.8", linewidth=0.5)
    ax.tick_params(which="both", length=0, labelsize=7)
    if crop is not None:
        ax.set_xlim(crop[0] - 0.5, crop[1] + 0.5)
        ax.set_ylim(crop[3] + 0.5, crop[2] - 0.5)
    if title:
        ax.set_title(title, fontsize=9)


def paint_slots(ax, domain, s, row, fmt="{:.2f}", vmax=1.0, cmap="Oranges"):
    """Paint `row [T]` (one value per slot of `s`) on the supported successor cells of `s`.

    The cell of `s` is outlined; a successor that adds a flag is marked (e.g. `+F2`).
    """
    grid = domain.grid
    colours = plt.get_cmap(cmap)
    for j in supported_slots(domain, s):
        x, y = grid.cell[domain.succ[s, j]]
        shade = colours(min(float(row[j]) / vmax, 1.0))
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color=shade, alpha=0.8))
        ax.text(x, y + 0.12, fmt.format(row[j]), ha="center", va="center", fontsize=7)
        label = slot_label(domain, s, j)
        if "+" in label:
            flag = label.split(")", 1)[1]
            ax.text(x, y + 0.36, flag, ha="center", fontsize=6, color="tab:red")
    x, y = grid.cell[s]
    ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor="black", linewidth=2))


def draw_policy(ax, domain, policy, flags=0, color="tab:green"):
    """Arrows of `policy [S]` (N E S W) on the cells of the states holding flag set `flags`."""
    grid = domain.grid
    states = np.flatnonzero((grid.flags == flags) & ~domain.reset)
    moves = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]])[np.asarray(policy)[states]]
    x, y = grid.cell[states].T
    # angles="xy": arrows point along data coordinates, where N is dy = -1 (y grows downwards).
    ax.quiver(
        x - 0.25 * moves[:, 0],
        y - 0.25 * moves[:, 1],
        moves[:, 0],
        moves[:, 1],
        color=color,
        scale=1.9,
        scale_units="xy",
        angles="xy",
        width=0.012,
    )
