"""The Oracle (docs/agents.md §3): greedy on the exact values of the true dynamics. The mentor is
one. `oracle_rewards` is its exact expected reward per step when it acts ε-greedily: the
baseline that carries an ε-greedy learner's own exploration (docs/protocol.md §4.7)."""

import dataclasses
from typing import NamedTuple

import jax
import numpy as np

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    epsilon_greedy_probabilities,
    random_argmax,
    static,
)
from ppl_imitation.learning.domains import Domain


class OracleState(NamedTuple):
    """Fields: values [S] and q [S, A], from value iteration of the true dynamics."""

    values: jax.Array
    q: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Oracle:
    """Knows the true dynamics; acts greedily (random ties) on their solved Q; never learns.

    Fields:
        probs: [S, A, T] the true dynamics of the domain it acts in.
        tol: relative stopping tolerance of value iteration (1e-7 gets float32 values to
            about 4e-6 of the exact ones; 1e-6 only to 1e-4, coarser than some action gaps).
    """

    probs: jax.Array
    tol: float = static(1e-7)
    name: str = static("Oracle")

    def init(self, key: jax.Array, knowledge: Knowledge) -> OracleState:
        """Solve the true MDP by value iteration (`planning.value_iteration`)."""
        values, q = planning.value_iteration(
            self.probs, knowledge.reward, knowledge.succ, knowledge.gamma, tol=self.tol
        )
        return OracleState(values=values, q=q)

    def act(
        self, key: jax.Array, state: OracleState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        return random_argmax(key, state.q[s])

    def update(
        self, key: jax.Array, state: OracleState, knowledge: Knowledge, obs: Observation
    ) -> OracleState:
        return state

    def internals(self, state: OracleState) -> dict[str, jax.Array]:
        """`values [S]`."""
        return {"values": state.values}


def oracle_rewards(domain: Domain, epsilon: float, steps: int) -> np.ndarray:
    """Exact expected reward `[steps]` at each step from the start of the Oracle of `domain`
    acting ε-greedily (NumPy, float64): a uniform action with probability `epsilon`, else
    its greedy one, ties shared as `Oracle.act` breaks them (its own float32 Q, the same
    value iteration). `epsilon = 0` is the Oracle itself."""
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon!r}")
    _, q = planning.value_iteration(
        domain.probs, domain.reward, domain.succ, domain.gamma, tol=Oracle.tol
    )
    policy = epsilon_greedy_probabilities(np.asarray(q), epsilon)
    return planning.expected_rewards(domain, policy, steps)
