"""The drawing of grid domains (`gridplot.py`): the text map, the per-cell map of a per-state
quantity."""

import numpy as np
import pytest

from ppl_imitation import domains, gridplot
from ppl_imitation.domains import make_domain


def test_render_draws_the_map():
    domain = make_domain("flagworld")
    lines = gridplot.render(domain).splitlines()
    assert [line.split() for line in lines] == [
        ["S", "#", "F2", ".", "#", ".", "G"],
        [".", "#", ".", ".", "#", ".", "."],
        [".", ".", ".", ".", ".", ".", "."],
        ["#", "#", ".", ".", ".", "#", "#"],
        [".", ".", ".", ".", ".", ".", "F3"],
        ["F1", ".", ".", ".", ".", ".", "#"],
    ]
    values = np.arange(domain.succ.shape[0], dtype=float)
    policy = np.full(domain.succ.shape[0], 2)
    shown = gridplot.render(domain, values, {"M": (3, 2)}, policy=policy, flags=1)
    assert shown.splitlines()[0].split()[0] == f"Sv{33:.2f}"  # state 1·C + 0
    assert f"Mv{33 + 13:.2f}" in shown  # (3, 2) is free cell 13


def test_render_rejects_non_grid_domains():
    with pytest.raises(ValueError, match="not a grid domain"):
        gridplot.render(make_domain("tutoring"))


def test_cell_map_averages_each_cells_states_by_weight():
    flagworld = domains.make_domain("flagworld")
    no_flags = (flagworld.grid.flags == 0).astype(float)  # 1 of each cell's 8 states
    walls = flagworld.grid.walls
    uniform = gridplot.cell_map(flagworld, no_flags, np.ones(264))
    np.testing.assert_allclose(uniform[~walls], 1 / 8)
    assert np.isnan(uniform[walls]).all()
    weighted = gridplot.cell_map(flagworld, no_flags, 1 + 6 * no_flags)  # 7 : 7 x 1
    np.testing.assert_allclose(weighted[~walls], 0.5)
    assert np.isnan(gridplot.cell_map(flagworld, no_flags, np.zeros(264))).all()
