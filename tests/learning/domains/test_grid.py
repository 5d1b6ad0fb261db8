"""The grid moves FlagWorld and No-South share (`domains/grid.py`), on a map small enough to
write every answer out by hand:

    . # .      free cells, row by row: 0 (0, 0), 1 (2, 0),
    . . .                              2 (0, 1), 3 (1, 1), 4 (2, 1)
"""

import numpy as np
import pytest

from ppl_imitation.learning.domains import grid

WALLS = np.array([[False, True, False], [False, False, False]])
N, E, S, W = range(4)


def test_free_cells_row_by_row():
    np.testing.assert_array_equal(grid.free_cells(WALLS), [[0, 0], [2, 0], [0, 1], [1, 1], [2, 1]])


def test_a_move_into_a_wall_off_the_grid_or_blocked_stays():
    moves = [[0, 0, 2, 0], [1, 1, 4, 1], [0, 3, 2, 2], [3, 4, 3, 2], [1, 4, 4, 3]]  # N E S W
    np.testing.assert_array_equal(grid.cell_moves(WALLS), moves)
    blocked = np.zeros((5, 4), bool)
    blocked[2, E] = True
    moves[2][E] = 2
    np.testing.assert_array_equal(grid.cell_moves(WALLS, blocked), moves)


def _row(dynamics, cell, action):
    return {
        int(c): float(dynamics[cell, action, c]) for c in np.flatnonzero(dynamics[cell, action])
    }


def test_slips_go_to_either_side_of_the_intended_move():
    dynamics = grid.slip_dynamics(grid.cell_moves(WALLS), 0.1)
    assert dynamics.shape == (5, 4, 5)
    np.testing.assert_allclose(dynamics.sum(-1), 1.0)
    assert _row(dynamics, 3, N) == pytest.approx({3: 0.8, 4: 0.1, 2: 0.1})  # into the wall
    assert _row(dynamics, 2, E) == pytest.approx({3: 0.8, 0: 0.1, 2: 0.1})  # N slip; S: off
    assert _row(dynamics, 0, W) == pytest.approx({0: 0.9, 2: 0.1})  # only the S slip moves


def test_a_diagonal_move_needs_only_its_target_cell_free():
    dynamics = grid.diagonal_dynamics(WALLS, 0.1)  # NE, SE, SW, NW
    np.testing.assert_allclose(dynamics.sum(-1), 1.0)
    assert _row(dynamics, 3, 0) == pytest.approx({1: 0.8, 3: 0.1, 4: 0.1})  # past the wall
    assert _row(dynamics, 2, 0) == pytest.approx({2: 0.8, 0: 0.1, 3: 0.1})  # NE is a wall
    assert _row(dynamics, 1, 2) == pytest.approx({3: 0.8, 4: 0.1, 1: 0.1})  # SW; W is a wall


def test_the_block_around_a_cell():
    assert grid.block_neighbours(WALLS) == [
        [0, 2, 3],
        [1, 3, 4],
        [0, 2, 3],
        [0, 1, 2, 3, 4],
        [1, 3, 4],
    ]
