"""The Chain domain (Dearden, Friedman & Russell 1998; Strens 2000; docs/domains.md §2).

Five states, actions a = 0 (forward) and b = 1 (back), start 0. With probability `slip`
the other action's effect happens. Forward from 0-3 moves to the next state (reward 0),
forward at 4 stays at 4 (reward 10); back from anywhere moves to 0 (reward 2). As a
function of the transition: `r(4, 4) = 10`, `r(s, 0) = 2`, else 0. The prior supports
every state.
"""

import numpy as np

from ppl_imitation.learning.domains.base import Domain, check_probability, dense_domain

NUM_STATES = 5


def make_chain(*, slip: float = 0.2, gamma: float = 0.95) -> Domain:
    """The Chain domain: S = 5, A = 2, T = 5."""
    slip = check_probability("slip", slip)
    s = np.arange(NUM_STATES)
    forward = np.minimum(s + 1, NUM_STATES - 1)
    effect = np.zeros((NUM_STATES, 2, NUM_STATES))  # [S, effect, S]: forward, back
    effect[s, 0, forward] = 1.0
    effect[s, 1, 0] = 1.0
    dense_probs = np.stack(
        [
            (1 - slip) * effect[:, 0] + slip * effect[:, 1],
            (1 - slip) * effect[:, 1] + slip * effect[:, 0],
        ],
        axis=1,
    )
    dense_reward = np.zeros((NUM_STATES, NUM_STATES))
    dense_reward[:, 0] = 2.0
    dense_reward[NUM_STATES - 1, NUM_STATES - 1] = 10.0
    return dense_domain("chain", dense_probs, dense_reward, gamma)
