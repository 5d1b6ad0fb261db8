"""The Chain domain (`domains/chain.py`)."""

import numpy as np

from ppl_imitation.domains import make_domain


def test_chain_reward_is_a_function_of_the_transition():
    domain = make_domain("chain")
    dense = np.zeros((5, 5))
    dense[np.arange(5)[:, None], domain.succ] = domain.reward
    expected = np.zeros((5, 5))
    expected[:, 0] = 2.0  # back to 0
    expected[4, 4] = 10.0  # forward at 4
    np.testing.assert_array_equal(dense, expected)
