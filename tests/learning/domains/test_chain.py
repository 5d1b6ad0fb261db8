"""The Chain domain (`domains/chain.py`): its sizes, discount and resets as docs/domains.md §2.3
states them, and its reward as a function of the transition."""

import numpy as np

from ppl_imitation.learning.domains import make_domain


def test_chain_reward_is_a_function_of_the_transition():
    domain = make_domain("chain")
    dense = np.zeros((5, 5))
    dense[np.arange(5)[:, None], domain.succ] = domain.reward
    expected = np.zeros((5, 5))
    expected[:, 0] = 2.0  # back to 0
    expected[4, 4] = 10.0  # forward at 4
    np.testing.assert_array_equal(dense, expected)


def test_chain_sizes_discount_and_resets():
    domain = make_domain("chain")
    assert domain.probs.shape == (5, 2, 5)  # S, A, T: every state's prior supports all five
    assert domain.gamma == 0.95
    assert not domain.reset.any()
