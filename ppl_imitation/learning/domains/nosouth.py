"""No-South (docs/domains.md §2; grid size reconstructed).

An open `size × size` grid (default 8), start (0, 0) top left, goal (size−1, size−1)
bottom right; in the goal every action gives reward 1 and resets to the start. Moves as in
FlagWorld (`grid.py`), except that no move goes south outside column x = 0: a southward
effect elsewhere leaves the agent in place. State = free cell (row by row), start 0. The
prior supports the 3×3 block around each cell (it believes the grid fully connected).
"""

import numpy as np

from ppl_imitation.learning.domains.base import Domain, GridLayout, check_probability, slot_domain
from ppl_imitation.learning.domains.grid import (
    block_neighbours,
    cell_moves,
    free_cells,
    slip_dynamics,
)

SOUTH = 2


def make_nosouth(*, size: int = 8, slip: float = 0.05, gamma: float = 0.99) -> Domain:
    """No-South: S = size², A = 4, T = 9.

    Args:
        size: the grid's width and height (>= 2).
        slip: probability of each perpendicular move.
    """
    if not (isinstance(size, int) and size >= 2):
        raise ValueError(f"size must be an integer >= 2, got {size!r}")
    slip = check_probability("slip", slip, upper=0.5)
    walls = np.zeros((size, size), dtype=bool)
    cells = free_cells(walls)
    blocked = np.zeros((len(cells), 4), dtype=bool)
    blocked[:, SOUTH] = cells[:, 0] != 0
    dense_probs = slip_dynamics(cell_moves(walls, blocked), slip)
    goal = len(cells) - 1
    reset = np.arange(len(cells)) == goal
    dense_reward = np.zeros((len(cells), len(cells)))
    dense_reward[goal, 0] = 1.0
    grid = GridLayout(
        width=size,
        height=size,
        walls=walls,
        cell=cells.astype(np.int32),
        flags=np.zeros(len(cells), dtype=np.int32),
        marks={"S": (0, 0), "G": (size - 1, size - 1)},
    )
    return slot_domain(
        "nosouth",
        support=block_neighbours(walls),
        dense_probs=dense_probs,
        dense_reward=dense_reward,
        reset=reset,
        start=0,
        gamma=gamma,
        grid=grid,
    )
