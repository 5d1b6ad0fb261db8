"""FlagWorld and its variants (`domains/flagworld.py`): the moved goal shares the mentor's state
indexing, the diagonal mentor moves diagonally within the learner's slots."""

import numpy as np
import pytest

from ppl_imitation import domains
from ppl_imitation.domains import DOMAIN_NAMES, make_domain, mentor_domain


def test_moved_goal_shares_the_mentor_state_indexing():
    assert mentor_domain("flagworld-moved-goal") == "flagworld"
    assert all(mentor_domain(name) == name for name in DOMAIN_NAMES if "moved" not in name)
    learner, mentor = make_domain("flagworld-moved-goal"), make_domain("flagworld")
    np.testing.assert_array_equal(learner.grid.cell, mentor.grid.cell)
    np.testing.assert_array_equal(learner.grid.flags, mentor.grid.flags)
    assert learner.grid.marks["G"] == (3, 5) and mentor.grid.marks["G"] == (6, 0)
    ordinary = ~learner.reset & ~mentor.reset
    np.testing.assert_array_equal(learner.succ[ordinary], mentor.succ[ordinary])
    np.testing.assert_array_equal(learner.probs[ordinary], mentor.probs[ordinary])


def test_diagonal_mentor_moves_diagonally_and_shares_the_learners_slots():
    flagworld = domains.make_domain("flagworld")
    diagonal = domains.make_domain("flagworld-diagonal")
    assert diagonal.probs.shape == (264, 8, 9)
    np.testing.assert_array_equal(diagonal.succ, flagworld.succ)
    np.testing.assert_array_equal(diagonal.probs[:, :4], flagworld.probs)
    # From (2, 2) NE reaches (3, 1) w.p. 0.9, else N (2, 1) or E (3, 2) w.p. 0.05 each.
    s = int(
        np.flatnonzero((flagworld.grid.cell == [2, 2]).all(-1) & (flagworld.grid.flags == 0))[0]
    )
    reached = {
        tuple(int(v) for v in flagworld.grid.cell[t]): p
        for t, p in zip(diagonal.succ[s], diagonal.probs[s, 4], strict=True)
        if p
    }
    assert reached == pytest.approx({(3, 1): 0.9, (2, 1): 0.05, (3, 2): 0.05})
    # The learner's actions never move diagonally: that slot has true probability 0 for all.
    slot = list(diagonal.succ[s]).index(
        int(np.flatnonzero((flagworld.grid.cell == [3, 1]).all(-1))[0])
    )
    assert flagworld.probs[s, :, slot].max() == 0 and flagworld.prior[s, :, slot].min() > 0
