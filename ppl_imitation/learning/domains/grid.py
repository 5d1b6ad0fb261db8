"""Grid moves shared by FlagWorld and No-South (their drawing is `ppl_imitation.study.gridplot`).

Conventions: cells are `(x, y)` with `y = 0` the top row; the free cells of a map are
numbered row by row (`y`, then `x`), `C` of them. Actions N, E, S, W are `0, 1, 2, 3`; the
intended move happens with probability `1 − 2 slip`, each perpendicular one with `slip`.
"""

import numpy as np

MOVES = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]])  # [A, 2] (dx, dy) of N, E, S, W
# NE, SE, SW, NW: diagonal move `d` is the sum of the moves `d` and `d + 1 (mod 4)`.
DIAGONAL_MOVES = MOVES + np.roll(MOVES, -1, axis=0)


def free_cells(walls: np.ndarray) -> np.ndarray:
    """int [C, 2] the `(x, y)` of the free cells of `walls [H, W]`, row by row."""
    y, x = np.nonzero(~walls)
    return np.stack([x, y], axis=1)


def cell_moves(
    walls: np.ndarray, blocked: np.ndarray | None = None, moves: np.ndarray = MOVES
) -> np.ndarray:
    """int [C, D] the free cell reached by each direction (`moves [D, 2]`) from each free cell.

    A move into a wall or off the grid, or one marked in `blocked` (bool [C, D]), leaves
    the cell unchanged.
    """
    height, width = walls.shape
    cells = free_cells(walls)
    index = np.full((height, width), -1)
    index[cells[:, 1], cells[:, 0]] = np.arange(len(cells))
    target = cells[:, None, :] + moves[None]  # [C, D, 2]
    inside = (
        (target[..., 0] >= 0)
        & (target[..., 0] < width)
        & (target[..., 1] >= 0)
        & (target[..., 1] < height)
    )
    clipped = np.clip(target, 0, [width - 1, height - 1])
    reached = np.where(inside, index[clipped[..., 1], clipped[..., 0]], -1)
    if blocked is not None:
        reached = np.where(blocked, -1, reached)
    return np.where(reached >= 0, reached, np.arange(len(cells))[:, None])


def slip_dynamics(moves: np.ndarray, slip: float) -> np.ndarray:
    """float [C, 4, C] cell dynamics: intended move w.p. `1 − 2 slip`, each perpendicular `slip`.

    Args:
        moves: int [C, 4] from `cell_moves`.
    """
    num_cells = moves.shape[0]
    c = np.arange(num_cells)[:, None]
    dynamics = np.zeros((num_cells, 4, num_cells))
    for a in range(4):
        for d, weight in ((a, 1 - 2 * slip), ((a + 1) % 4, slip), ((a - 1) % 4, slip)):
            np.add.at(dynamics, (c[:, 0], a, moves[:, d]), weight)
    return dynamics


def diagonal_dynamics(walls: np.ndarray, slip: float) -> np.ndarray:
    """float [C, 4, C] the diagonal moves NE, SE, SW, NW: the intended move w.p. `1 − 2 slip`,
    each of its two orthogonal parts (NE: N, E) with `slip`; into a wall or off the grid
    the cell is unchanged (a diagonal move needs only its target cell free)."""
    num_cells = int((~walls).sum())
    c = np.arange(num_cells)
    straight, diagonal = cell_moves(walls), cell_moves(walls, moves=DIAGONAL_MOVES)
    dynamics = np.zeros((num_cells, 4, num_cells))
    for d in range(4):
        for target, weight in (
            (diagonal[:, d], 1 - 2 * slip),
            (straight[:, d], slip),
            (straight[:, (d + 1) % 4], slip),
        ):
            np.add.at(dynamics, (c, d, target), weight)
    return dynamics


def block_neighbours(walls: np.ndarray) -> list[list[int]]:
    """For each free cell, the free cells of the 3×3 block around it (itself included)."""
    cells = free_cells(walls)
    near = (np.abs(cells[:, None, :] - cells[None, :, :]) <= 1).all(axis=-1)  # [C, C]
    return [np.flatnonzero(row).tolist() for row in near]
