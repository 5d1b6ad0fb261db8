"""Drawing of grid domains: a text map (`render`, what `ppl-imitation render` prints) and
matplotlib pictures (the notebooks' maps, values over a state's successor slots, policies,
routes; `cell_map` and `plot_cell_map`, the per-cell maps `reproduce` writes). Text in the
cells is sized to the cells (`cell_fontsize`) and coloured against them (`text_colour`).

Pictures only: nothing here computes a posterior (that is `ppl_imitation.inference.posterior`).
Cells are
`(x, y)` with `y = 0` the top row, as in `ppl_imitation.learning.domains`; slot `j` of state `s` is
the
state `domain.succ[s, j]`. Actions N, E, S, W are `0, 1, 2, 3` (`domains.grid.MOVES`).
"""

import textwrap
from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap, to_rgb
from matplotlib.patches import Patch, Rectangle

from ppl_imitation.learning.domains import Domain
from ppl_imitation.learning.domains.grid import MOVES

ACTIONS = "NESW"  # action indices 0..3 of the grid domains, as letters
ARROWS = "^>v<"  # and as the arrows of `render`
WALL_COLOUR = "0.45"  # the walls of `plot_cell_map`


# ---------------------------------------------------------------- text


def render(
    domain: Domain,
    values: np.ndarray | None = None,
    marks: Mapping[str, tuple[int, int]] | None = None,
    *,
    policy: np.ndarray | None = None,
    flags: int = 0,
) -> str:
    """A text map of a grid domain.

    Each cell shows `#` for a wall, else its mark names (`S`, `G`, `F1`.., plus `marks`),
    the action's arrow and the value, or `.` when it has none of these.
    Values and arrows are those of the states holding the flag set `flags` (bit mask).

    Args:
        values: [S] optional values to print.
        marks: optional extra named cells, e.g. `{"M": (3, 2)}` (the name is printed).
        policy: int [S] optional actions, printed as `^ > v <` for N E S W.
        flags: which flag subset's states to show.
    """
    grid = domain.grid
    if grid is None:
        raise ValueError(f"render: domain {domain.name!r} is not a grid domain")
    tokens = [["#" if wall else "" for wall in row] for row in grid.walls]
    named = {**grid.marks, **(marks or {})}
    for name, (x, y) in named.items():
        tokens[y][x] += name
    for s in np.flatnonzero(grid.flags == flags):
        x, y = grid.cell[s]
        if policy is not None:
            tokens[y][x] += ARROWS[int(policy[s])]
        if values is not None:
            tokens[y][x] += f"{float(values[s]):.2f}"
    width = max(len(token) for row in tokens for token in row)
    lines = [" ".join((token or ".").rjust(width) for token in row) for row in tokens]
    return "\n".join(lines)


# ---------------------------------------------------------------- pictures (matplotlib)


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


def text_colour(background) -> str:
    """`'white'` or `'black'`, whichever contrasts more with the colour `background` (any
    matplotlib colour): by its relative luminance (WCAG 2), light text on dark, dark on light."""
    rgb = np.array(to_rgb(background))
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    luminance = float(linear @ [0.2126, 0.7152, 0.0722])
    # Contrast ratios (L1 + 0.05) / (L2 + 0.05) with white (L = 1) and black (L = 0).
    return "white" if 1.05 / (luminance + 0.05) > (luminance + 0.05) / 0.05 else "black"


def cell_fontsize(ax, chars: int, fill: float = 0.7) -> float:
    """A font size (points) at which a label of `chars` characters spans about `fill` of the
    width of one cell of `ax` (a cell: one data unit, square, at the axes' present size) and
    at most a third of its height: labels that grow with the cells instead of a fixed size."""
    fig = ax.figure
    box = ax.get_position()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    cell = 72 * min(
        box.width * fig.get_figwidth() / abs(x1 - x0),
        box.height * fig.get_figheight() / abs(y1 - y0),
    )
    return min(fill * cell / (0.62 * max(chars, 1)), cell / 3)  # a digit is about 0.62 em wide


def draw_map(ax, domain, title=None, crop=None):
    """The map of a grid domain: walls dark, named cells (start, goal, flags) in blue.

    Args:
        crop: optional `(x0, x1, y0, y1)` (inclusive) to zoom on.
    """
    grid = domain.grid
    ax.imshow(grid.walls, cmap="Greys", vmin=0, vmax=1.3)
    ax.set_xticks(np.arange(grid.width))
    ax.set_yticks(np.arange(grid.height))
    ax.set_xticks(np.arange(grid.width + 1) - 0.5, minor=True)
    ax.set_yticks(np.arange(grid.height + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="0.8", linewidth=0.5)
    ax.tick_params(which="both", length=0, labelsize=7)
    if crop is not None:
        ax.set_xlim(crop[0] - 0.5, crop[1] + 0.5)
        ax.set_ylim(crop[3] + 0.5, crop[2] - 0.5)
    mark = dict(ha="center", va="center", fontsize=cell_fontsize(ax, 3, fill=0.6), clip_on=True)
    for name, (x, y) in grid.marks.items():
        ax.text(x, y - 0.32, name, color="tab:blue", **mark)
    if title:
        ax.set_title(title, fontsize=9)


def paint_slots(ax, domain, s, row, fmt="{:.2f}", vmax=1.0, cmap="Oranges"):
    """Paint `row [T]` (one value per slot of `s`) on the supported successor cells of `s`.

    The cell of `s` is outlined; a successor that adds a flag is marked (e.g. `+F2`).
    """
    grid = domain.grid
    colours = plt.get_cmap(cmap)
    slots = supported_slots(domain, s)
    size = cell_fontsize(ax, max(len(fmt.format(row[j])) for j in slots))
    for j in slots:
        x, y = grid.cell[domain.succ[s, j]]
        shade = colours(min(float(row[j]) / vmax, 1.0))
        ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, color=shade, alpha=0.8))
        text = dict(ha="center", va="center", fontsize=size, color=text_colour(shade))
        ax.text(x, y + 0.12, fmt.format(row[j]), **text)
        label = slot_label(domain, s, j)
        if "+" in label:
            flag = label.split(")", 1)[1]
            ax.text(x, y + 0.36, flag, ha="center", fontsize=0.8 * size, color="tab:red")
    x, y = grid.cell[s]
    ax.add_patch(Rectangle((x - 0.5, y - 0.5), 1, 1, fill=False, edgecolor="black", linewidth=2))


def draw_policy(ax, domain, policy, flags=0, color="tab:green"):
    """Arrows of `policy [S]` (N E S W) on the cells of the states holding flag set `flags`."""
    grid = domain.grid
    states = layer_states(domain, flags)
    moves = MOVES[np.asarray(policy)[states]]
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


def flag_names(domain, flags):
    """The flags held in the flag set `flags` (bit mask), e.g. `'F1 F2'`, or `'no flags'`."""
    names = sorted(name for name in domain.grid.marks if name.startswith("F"))
    held = [name for i, name in enumerate(names) if flags >> i & 1]
    return " ".join(held) or "no flags"


def layer_states(domain, flags=0):
    """int [k] the non-reset states holding the flag set `flags` (bit mask)."""
    return np.flatnonzero((domain.grid.flags == flags) & ~domain.reset)


def draw_route(ax, domain, states, cmap="plasma", linewidth=2.0):
    """The path of the states `states [N]` on the map, coloured by the flag set held.

    Each flag set is drawn with a small offset, so that a cell crossed again with more flags
    shows one line per pass; the start and end of the path are marked.
    """
    grid = domain.grid
    states = np.asarray(states)
    layers = sorted(set(grid.flags[states].tolist()))
    colours = plt.get_cmap(cmap)(np.linspace(0.05, 0.85, len(layers)))
    offset = {f: 0.12 * (i - (len(layers) - 1) / 2) for i, f in enumerate(layers)}
    xy = grid.cell[states].astype(float)
    shift = np.array([offset[f] for f in grid.flags[states]])
    xy = xy + shift[:, None]
    for i in range(len(states) - 1):
        # A segment takes the colour of the flags held on arrival, so entering a flag cell
        # already shows the new flag set.
        f = grid.flags[states[i + 1]]
        ax.plot(*xy[i : i + 2].T, color=colours[layers.index(f)], linewidth=linewidth)
    for f, colour in zip(layers, colours, strict=True):
        ax.plot([], [], color=colour, linewidth=linewidth, label=flag_names(domain, f))
    ax.plot(*xy[0], "o", color="black", markersize=5)
    ax.plot(*xy[-1], "s", color="black", markersize=5)


def draw_action_weights(ax, domain, weights, states, highlight=None, scale=0.45):
    """Four bars from the centre of each cell of `states`, towards N E S W, of length
    `scale · weights[s, a]` (a compass glyph of `weights [S, A]`).

    Args:
        highlight: optional int [S], an action per state drawn in red (e.g. the mentor's).
    """
    grid = domain.grid
    for s in np.asarray(states):
        x, y = grid.cell[s]
        for a in range(4):
            colour = "tab:red" if highlight is not None and highlight[s] == a else "0.35"
            dx, dy = scale * weights[s, a] * MOVES[a]
            ax.plot([x, x + dx], [y, y + dy], color=colour, linewidth=3, solid_capstyle="butt")
        ax.plot(x, y, "o", color="0.35", markersize=1.5)


def paint_cells(
    ax, domain, values, states, cmap="viridis", vmin=None, vmax=None, norm=None, fmt=None
):
    """A heatmap of `values [S]` over the cells of `states` (one state per cell).

    Cells of other states stay blank; `norm` (e.g. a `LogNorm`) replaces `vmin`, `vmax`;
    `fmt` (e.g. `'{:.1f}'`) writes the values in the cells. Returns the image, for a colour bar.
    """
    grid = domain.grid
    picture = np.full((grid.height, grid.width), np.nan)
    x, y = grid.cell[np.asarray(states)].T
    picture[y, x] = np.asarray(values)[np.asarray(states)]
    image = ax.imshow(picture, cmap=cmap, vmin=vmin, vmax=vmax, norm=norm)
    if fmt is not None:
        labels = [fmt.format(picture[yi, xi]) for xi, yi in zip(x, y, strict=True)]
        size = cell_fontsize(ax, max(map(len, labels)))
        for xi, yi, label in zip(x, y, labels, strict=True):
            colour = text_colour(image.cmap(image.norm(picture[yi, xi])))
            ax.text(xi, yi, label, ha="center", va="center", fontsize=size, color=colour)
    return image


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
    domain: Domain,
    values: np.ndarray,
    path: str | Path | None = None,
    *,
    title: str,
    label: str,
    blank: str = "no visits",
):
    """Heat map of `values [height, width]` (from `cell_map`) with walls and marks drawn.

    A legend tells the walls (grey) from the blank cells, where `values` is NaN (white; `blank`
    says why: for `cell_map`, the cells whose weights sum to 0). Marks (`S`, `G`, `F1`..) are
    written light on dark cells and dark on light ones (`text_colour`).
    Returns the matplotlib Figure; saved as PNG when `path` is given.
    """
    grid = domain.grid
    fig, ax = plt.subplots(
        figsize=(1.0 * grid.width + 1.5, 1.0 * grid.height + 0.8), layout="constrained"
    )
    image = ax.imshow(values, cmap="viridis", vmin=0.0, vmax=1.0)
    walls = np.where(grid.walls, 1.0, np.nan)
    ax.imshow(walls, cmap=ListedColormap([WALL_COLOUR]), vmin=0.0, vmax=1.0)
    for name, (x, y) in grid.marks.items():
        value = values[y, x]
        background = "white" if np.isnan(value) else image.cmap(image.norm(value))
        colour = text_colour(background)
        ax.text(x, y, name, ha="center", va="center", color=colour, fontsize=9, weight="bold")
    ax.set_xticks(range(grid.width))
    ax.set_yticks(range(grid.height))
    ax.set_xlabel("x (column)")
    ax.set_ylabel("y (row, 0 at the top)")
    ax.set_title(textwrap.fill(title, int(12 * fig.get_figwidth())), fontsize="small")
    fig.colorbar(image, ax=ax, label=label)
    key = [
        Patch(facecolor=WALL_COLOUR, edgecolor="0.3", label="wall"),
        Patch(facecolor="white", edgecolor="0.3", label=blank),
    ]
    fig.legend(handles=key, loc="outside lower center", ncols=2, fontsize="small")
    if path is not None:
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return fig
