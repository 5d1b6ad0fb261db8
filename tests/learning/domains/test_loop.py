"""The Loop domain (`domains/loop.py`): its sizes, discount and resets as docs/domains.md §2.2
states them, and its two loops."""

import numpy as np
import pytest

from ppl_imitation.learning.domains import make_domain
from ppl_imitation.learning.planning import average_reward_per_step


def test_loop_sizes_discount_and_resets():
    domain = make_domain("loop")
    assert domain.probs.shape == (9, 2, 9)  # S, A, T: every state's prior supports all nine
    assert domain.gamma == 0.95
    assert not domain.reset.any()


def test_the_two_loops_pay_one_every_five_steps_and_two_every_five():
    """Action a from 0 goes round the first loop (5 steps, reward 1 at its end); action b
    always goes round the second (5 steps, reward 2); a anywhere in the second goes back to
    0 for nothing."""
    domain = make_domain("loop")
    always_a, always_b = np.zeros(9, int), np.ones(9, int)
    assert average_reward_per_step(domain, always_a) == pytest.approx(1 / 5)
    assert average_reward_per_step(domain, always_b) == pytest.approx(2 / 5)
    assert np.all(domain.probs.max(axis=-1) == 1.0)  # deterministic
