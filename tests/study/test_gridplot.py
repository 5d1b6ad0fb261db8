"""The drawing of grid domains (`gridplot.py`): the text map, the per-cell map of a per-state
quantity, and its pictures: the key and text colours of the per-cell map, text sized to the
cells."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from ppl_imitation.learning import domains
from ppl_imitation.learning.domains import make_domain
from ppl_imitation.study import gridplot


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


# ---------------------------------------------------------------- pictures


@pytest.mark.parametrize(
    "background, expected",
    [
        ("black", "white"),
        ("white", "black"),
        ("#440154", "white"),  # viridis at 0: dark purple
        ("#fde725", "black"),  # viridis at 1: yellow
        ("#0000ff", "white"),  # WCAG contrast 8.6 with white, 2.4 with black
        ("#ff0000", "black"),  # 4.0 with white, 5.3 with black
        ("0.3", "white"),
        ("0.8", "black"),
    ],
)
def test_text_colour_is_the_one_that_contrasts_more(background, expected):
    assert gridplot.text_colour(background) == expected


def _none_map(values):
    flagworld = make_domain("flagworld")
    fig = gridplot.plot_cell_map(flagworld, values, title="map", label="w(⊥)")
    fig.canvas.draw()
    return flagworld, fig


def _pixel(fig, ax, x, y):
    """RGB (0-1) of the figure drawn at the centre of cell `(x, y)` of `ax`."""
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3] / 255
    px, py = ax.transData.transform((x, y))
    return image[int(image.shape[0] - py), int(px)]


def test_the_none_map_has_a_key_for_walls_and_blank_cells():
    walls = make_domain("flagworld").grid.walls
    values = np.where(walls, np.nan, 0.5)
    values[2, 0] = np.nan  # a free cell without data
    flagworld, fig = _none_map(values)
    ax = fig.axes[0]
    (legend,) = fig.legends
    entries = zip(legend.texts, legend.legend_handles, strict=True)
    key = {text.get_text(): patch for text, patch in entries}
    assert set(key) == {"wall", "no visits"}
    wall = np.argwhere(walls)[0][::-1]  # (x, y) of a wall
    for name, (x, y) in (("wall", wall), ("no visits", (0, 2))):
        drawn = _pixel(fig, ax, x, y)
        np.testing.assert_allclose(key[name].get_facecolor()[:3], drawn, atol=0.02)
    assert not np.allclose(_pixel(fig, ax, *wall), _pixel(fig, ax, 0, 2), atol=0.1)
    assert ax.get_xlabel() and ax.get_ylabel()
    plt.close(fig)


@pytest.mark.parametrize("value, colour", [(0.0, "white"), (1.0, "black")])
def test_the_marks_of_the_none_map_contrast_with_their_cells(value, colour):
    walls = make_domain("flagworld").grid.walls
    flagworld, fig = _none_map(np.where(walls, np.nan, value))  # viridis: dark 0, light 1
    marks = [text for text in fig.axes[0].texts if text.get_text() in flagworld.grid.marks]
    assert len(marks) == len(flagworld.grid.marks)
    assert {text.get_color() for text in marks} == {colour}
    plt.close(fig)


@pytest.mark.parametrize("figsize, panels", [((6, 6), (1, 1)), ((13, 8), (2, 3))])
def test_the_numbers_in_the_cells_are_sized_to_the_cells(figsize, panels):
    """As notebook 5 draws them (a colour bar per row): each label fits its cell, and the
    widest takes at least half of it."""
    nosouth = make_domain("nosouth")
    states = np.arange(nosouth.succ.shape[0])
    fig, axes = plt.subplots(*panels, figsize=figsize, layout="constrained", squeeze=False)
    for ax in axes.flat:
        gridplot.draw_map(ax, nosouth, "visits")
        image = gridplot.paint_cells(ax, nosouth, 1000.0 + states, states, fmt="{:.0f}")
    for row in axes:
        fig.colorbar(image, ax=row, shrink=0.8)
    fig.canvas.draw()
    for ax in axes.flat:
        cell = ax.transData.transform((1, 0))[0] - ax.transData.transform((0, 0))[0]
        widths = [text.get_window_extent().width for text in ax.texts if text.get_text()[0] == "1"]
        assert len(widths) == len(states)
        assert max(widths) <= cell and max(widths) >= 0.5 * cell
    plt.close(fig)
