"""The learning-curve figure (`plots.py`): its legend stays off the data, and curves that lie
on one another stay visible."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgb

from ppl_imitation.study import plots, results


def _dataset(steps=1000, runs=3):
    """Oracle earning 1 every 20 steps; BE and BEBI at 0 all along (No-South's first steps)."""
    oracle = np.zeros((runs, steps))
    oracle[:, ::20] = 1.0
    rewards = {"Oracle": oracle, "BE": np.zeros((runs, steps)), "BEBI": np.zeros((runs, steps))}
    return results.make_dataset(rewards, experiment="nosouth", domain="nosouth", seed=0, config={})


@pytest.fixture
def drawn():
    fig = plots.plot_learning_curves(_dataset())
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def test_the_legend_is_outside_the_data_area(drawn):
    ax = drawn.axes[0]
    legend = ax.get_legend()
    assert [text.get_text() for text in legend.get_texts()] == ["Oracle", "BE", "BEBI"]
    assert not legend.get_window_extent().overlaps(ax.get_window_extent())


def test_a_curve_under_another_still_shows(drawn):
    """BE lies exactly under BEBI (both 0): pixels of BE's colour must show in the data area
    (outside the legend)."""
    ax = drawn.axes[0]
    image = np.asarray(drawn.canvas.buffer_rgba())[..., :3].astype(float)
    height = image.shape[0]
    inside = np.zeros(image.shape[:2], bool)
    box = ax.get_window_extent()
    inside[int(height - box.y1) : int(height - box.y0), int(box.x0) : int(box.x1)] = True
    legend = ax.get_legend().get_window_extent()
    inside[int(height - legend.y1) : int(height - legend.y0), int(legend.x0) : int(legend.x1)] = 0
    for agent in ("BE", "BEBI"):
        colour = 255 * np.array(to_rgb(plots.AGENT_STYLE[agent]["color"]))
        close = np.abs(image - colour).max(-1) < 12
        assert (close & inside).sum() > 20, f"{agent}'s curve is hidden"


@pytest.mark.parametrize("num_steps", [200, 1000, 3000])
def test_no_two_curves_put_a_marker_at_the_same_step(num_steps):
    for count in range(1, 10):
        steps = [plots.marker_steps(num_steps, i, count) for i in range(count)]
        every = np.concatenate(steps)
        assert len(set(every.tolist())) == len(every) == count * plots.MARKERS_PER_CURVE
        assert every.min() >= 0 and every.max() < num_steps
