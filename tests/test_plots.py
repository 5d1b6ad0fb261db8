"""Figures (`plots.py`): the map of a per-state quantity on a grid domain."""

import numpy as np

from ppl_imitation import domains, plots


def test_cell_map_averages_each_cells_states_by_weight():
    flagworld = domains.make_domain("flagworld")
    no_flags = (flagworld.grid.flags == 0).astype(float)  # 1 of each cell's 8 states
    walls = flagworld.grid.walls
    uniform = plots.cell_map(flagworld, no_flags, np.ones(264))
    np.testing.assert_allclose(uniform[~walls], 1 / 8)
    assert np.isnan(uniform[walls]).all()
    weighted = plots.cell_map(flagworld, no_flags, 1 + 6 * no_flags)  # 7 : 7 x 1
    np.testing.assert_allclose(weighted[~walls], 0.5)
    assert np.isnan(plots.cell_map(flagworld, no_flags, np.zeros(264))).all()
