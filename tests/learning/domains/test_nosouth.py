"""No-South (`domains/nosouth.py`): its sizes, discount and resets as docs/domains.md §2.7
states them, and the south moves that only the first column allows."""

import numpy as np
import pytest

from ppl_imitation.learning.domains import dense_transitions, make_domain

SOUTH = 2


def test_nosouth_sizes_discount_and_resets():
    domain = make_domain("nosouth")
    assert domain.probs.shape == (64, 4, 9)  # S = 8 x 8 cells, T: the 3 x 3 block of a cell
    assert domain.gamma == 0.99
    assert np.flatnonzero(domain.reset).tolist() == [63]  # the goal, bottom right


@pytest.mark.parametrize("x, south", [(0, 0.9), (1, 0.0), (2, 0.0)])
def test_only_the_first_column_moves_south(x, south):
    """From cell (x, 1) of a 4 x 4 grid, the intended move south reaches (x, 2) w.p.
    `1 − 2 slip` in the first column and never elsewhere (it stays instead)."""
    domain = make_domain("nosouth", size=4, slip=0.05)
    s = 4 + x  # row by row: (x, 1)
    assert dense_transitions(domain)[s, SOUTH, s + 4] == pytest.approx(south)
