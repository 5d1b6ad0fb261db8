"""EGBS and EGPS (SPEC 3): ε-greedy on the observer-only posterior mean, one planner each.

After each step the agent counts the observer's transition (`observer_counts[s, a, slot]`,
unless `s` is a reset state), rewrites the row `s` of its model with the posterior mean
`(prior + observer_counts) / Σ` (Dearden 1999, SPEC 1.1), and plans from `s`: a full
Bellman sweep (EGBS) or prioritized sweeping (EGPS). It acts ε-greedily on
`Q(s, ·)` of the model and its values.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation import planning
from ppl_imitation.agents.base import (
    FullSweep,
    Knowledge,
    Observation,
    PrioritizedSweep,
    dirichlet_mean,
    epsilon_greedy,
    initial_sweep,
    static,
)


class EpsilonGreedyState(NamedTuple):
    """The state of an ε-greedy posterior-mean agent.

    Fields:
        observer_counts: [S, A, T] the observer's transition counts.
        model: [S, A, T] the posterior mean of the dynamics, kept up to date row by row.
        sweep: values [S] and the prioritized-sweeping queue [S] (stays 0 under EGBS).
    """

    observer_counts: jax.Array
    model: jax.Array
    sweep: planning.SweepState


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EpsilonGreedy:
    """ε-greedy on the posterior-mean model, planned by `planner`.

    Fields:
        name: "EGBS" or "EGPS" (for display).
        planner: `FullSweep()` or `PrioritizedSweep(...)`.
        epsilon: probability of a uniformly random action.
    """

    name: str = static()
    planner: FullSweep | PrioritizedSweep
    epsilon: float = 0.1

    def init(self, key: jax.Array, knowledge: Knowledge) -> EpsilonGreedyState:
        return EpsilonGreedyState(
            observer_counts=jnp.zeros_like(knowledge.prior),
            model=dirichlet_mean(knowledge.prior),
            sweep=initial_sweep(knowledge),
        )

    def act(
        self, key: jax.Array, state: EpsilonGreedyState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q_s = planning.state_q_values(
            state.model, knowledge.reward, knowledge.succ, state.sweep.values, knowledge.gamma, s
        )
        return epsilon_greedy(key, q_s, self.epsilon)

    def update(
        self, key: jax.Array, state: EpsilonGreedyState, knowledge: Knowledge, obs: Observation
    ) -> EpsilonGreedyState:
        observer_counts = state.observer_counts.at[obs.s, obs.a, obs.slot].add(obs.observer_valid)
        alpha_s = knowledge.prior[obs.s] + observer_counts[obs.s]
        model = state.model.at[obs.s].set(dirichlet_mean(alpha_s))
        sweep = self.planner(state.sweep, model, knowledge, obs.s)
        return EpsilonGreedyState(observer_counts=observer_counts, model=model, sweep=sweep)
