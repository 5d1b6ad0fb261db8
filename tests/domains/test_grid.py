"""The grid helpers (`domains/grid.py`): the text map of a grid domain."""

import numpy as np
import pytest

from ppl_imitation.domains import make_domain, render


def test_render_draws_the_map():
    domain = make_domain("flagworld")
    lines = render(domain).splitlines()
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
    shown = render(domain, values, {"M": (3, 2)}, policy=policy, flags=1)
    assert shown.splitlines()[0].split()[0] == f"Sv{33:.2f}"  # state 1·C + 0
    assert f"Mv{33 + 13:.2f}" in shown  # (3, 2) is free cell 13


def test_render_rejects_non_grid_domains():
    with pytest.raises(ValueError, match="not a grid domain"):
        render(make_domain("tutoring"))
