"""FlagWorld and its variants (`domains/flagworld.py`): their sizes, discount and resets as
docs/domains.md §2.4-2.5 states them, the goal pays the number of flags held, the moved goal
shares the mentor's state indexing, the diagonal mentor moves diagonally within the learner's
slots, the reward on arrival is the default's reward moved onto the move into the goal."""

import numpy as np
import pytest

from ppl_imitation.learning import domains
from ppl_imitation.learning.domains import (
    DOMAIN_NAMES,
    dense_transitions,
    make_domain,
    mentor_domain,
)
from ppl_imitation.learning.planning import average_reward_per_step, value_iteration

FLAGWORLDS = [name for name in DOMAIN_NAMES if name.startswith("flagworld")]


@pytest.mark.parametrize(
    "name, actions",
    [("flagworld", 4), ("flagworld-moved-goal", 4), ("flagworld-diagonal", 8)],
)
def test_sizes_discount_and_resets(name, actions):
    domain = make_domain(name)
    # S = 33 free cells x 2^3 flag sets; T: the 3 x 3 block around a cell.
    assert domain.probs.shape == (264, actions, 9)
    assert domain.gamma == 0.99
    assert domain.reset.sum() == 8  # the goal cell, with each of the 8 flag sets


@pytest.mark.parametrize("name", FLAGWORLDS)
def test_the_goal_pays_the_number_of_flags_held(name):
    domain = make_domain(name)
    paid = domain.reward[domain.reset, 0]
    held = [bin(f).count("1") for f in domain.grid.flags[domain.reset]]
    np.testing.assert_array_equal(paid, held)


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


@pytest.mark.parametrize("name", ["flagworld", "flagworld-moved-goal"])
def test_reward_on_arrival_moves_the_goals_reward_onto_the_move_into_it(name):
    # Built from the default domain, densely: every move into a goal state goes to the start
    # instead, with the reward the goal's action would have given; nothing else changes.
    default, arrival = make_domain(name), make_domain(name, reward_on_arrival=True)
    p0, p1 = dense_transitions(default), dense_transitions(arrival)
    goal, ordinary = default.reset, ~default.reset
    assert np.array_equal(arrival.reset, goal) and arrival.start == default.start == 0
    expected = p0[ordinary].copy()
    expected[..., 0] += expected[..., goal].sum(-1)
    expected[..., goal] = 0.0
    np.testing.assert_allclose(p1[ordinary], expected, atol=1e-12)
    held = default.grid.flags.astype(np.int64)
    flags = np.array([bin(f).count("1") for f in held], dtype=np.float64)
    r1 = (arrival.probs * arrival.reward[:, None, :]).sum(-1)  # expected reward [S, A]
    np.testing.assert_allclose(r1[ordinary], p0[ordinary][..., goal] @ flags[goal], atol=1e-12)
    assert np.allclose(p1[ordinary][..., goal], 0.0)  # a goal state is never entered
    # The Oracle's lap is one step shorter: a higher long-run rate than the default's.
    rates = [200 * average_reward_per_step(d, _oracle_policy(d)) for d in (default, arrival)]
    assert rates[1] > rates[0]


def _oracle_policy(domain):
    _, q = value_iteration(domain.probs, domain.reward, domain.succ, domain.gamma)
    return np.asarray(q).argmax(axis=1)
