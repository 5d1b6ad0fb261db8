"""The pieces the agents share (`agents/base.py`): tie-breaking and ε-greedy action choice."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ppl_imitation.learning import agents
from ppl_imitation.learning.agents.base import TIE_RTOL


def test_random_argmax_breaks_ties_uniformly():
    scores = jnp.array([1.0, 3.0, 3.0 * (1 - TIE_RTOL / 2), 3.0 * (1 - 2 * TIE_RTOL)])
    num = 4000
    picks = jax.vmap(agents.random_argmax, in_axes=(0, None))(
        jax.random.split(jax.random.key(1), num), scores
    )
    counts = np.bincount(np.asarray(picks), minlength=4)
    assert counts[0] == 0 and counts[3] == 0  # below the best, beyond the tie tolerance
    se = np.sqrt(num * 0.5 * 0.5)  # binomial SE of each tied action's count
    assert abs(counts[1] - num / 2) < 4 * se


@pytest.mark.parametrize("epsilon", [0.0, 0.2, 1.0])
def test_epsilon_greedy_explores_with_probability_epsilon(epsilon):
    q_s = jnp.array([0.0, 2.0, 1.0, -1.0, 0.5])
    num = 4000
    picks = jax.vmap(agents.epsilon_greedy, in_axes=(0, None, None))(
        jax.random.split(jax.random.key(2), num), q_s, epsilon
    )
    counts = np.bincount(np.asarray(picks), minlength=5)
    p_other = epsilon / 5  # each non-greedy action: explored, then drawn uniformly
    expected = np.full(5, p_other * num)
    expected[1] = (1 - epsilon + p_other) * num
    se = np.sqrt(num * p_other * (1 - p_other))
    np.testing.assert_allclose(counts, expected, atol=4 * se + 1e-9)
