"""The Loop domain (Dearden, Friedman & Russell 1998; docs/domains.md §2).

Nine states, actions a = 0 and b = 1, deterministic, start 0. From 0: a -> 1, b -> 5.
States 1-3: any action -> next; 4: any action -> 0 with reward 1. States 5-7: b -> next,
a -> 0; 8: any action -> 0 with reward 2. The prior supports every state.
"""

import numpy as np

from ppl_imitation.learning.domains.base import Domain, dense_domain

NUM_STATES = 9


def make_loop(*, gamma: float = 0.95) -> Domain:
    """The Loop domain: S = 9, A = 2, T = 9."""
    next_state = np.array(
        [  # [S, A]
            [1, 5],
            [2, 2],
            [3, 3],
            [4, 4],
            [0, 0],
            [0, 6],
            [0, 7],
            [0, 8],
            [0, 0],
        ]
    )
    dense_probs = np.zeros((NUM_STATES, 2, NUM_STATES))
    s, a = np.indices(next_state.shape)
    dense_probs[s, a, next_state] = 1.0
    dense_reward = np.zeros((NUM_STATES, NUM_STATES))
    dense_reward[4, 0] = 1.0
    dense_reward[8, 0] = 2.0
    return dense_domain("loop", dense_probs, dense_reward, gamma)
