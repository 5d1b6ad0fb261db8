"""EGBS, EGPS and EGBI (docs/agents.md §3): ε-greedy on the posterior-mean model, one planner each.

After each step the agent updates its posterior (`dynamics.DynamicsPosterior`): the
observer's counts, and for EGBI the mentor's and the weights `w` (Eq. 4). It rewrites the
rows of its model at the states whose posterior changed with their posterior mean: the
Dirichlet mean `(prior + observer_counts) / Σ` (Dearden 1999, docs/model.md §1.1) or Eq. 3's mixture
mean (docs/model.md §1.2). Then it plans from the state just left (`base.plan`): a full Bellman
sweep (EGBS) or prioritized sweeping (EGPS, EGBI). It acts ε-greedily on `Q(s, ·)` of the model.
"""

import dataclasses

import jax
import jax.numpy as jnp

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    FullSweep,
    Knowledge,
    Observation,
    PrioritizedSweep,
    epsilon_greedy,
    initial_sweep,
    plan,
    set_rows,
    static,
)
from ppl_imitation.learning.agents.dynamics import DynamicsPosterior, ModelState


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class EpsilonGreedy:
    """ε-greedy on the posterior-mean model, planned by `planner`.

    Fields:
        name: "EGBS", "EGPS" or "EGBI" (for display).
        planner: `FullSweep()` or `PrioritizedSweep(...)`.
        epsilon: probability of a uniformly random action.
        posterior: observer only (EGBS, EGPS) or with imitation (EGBI).
    """

    name: str = static()
    planner: FullSweep | PrioritizedSweep
    epsilon: float
    posterior: DynamicsPosterior = DynamicsPosterior()

    def init(self, key: jax.Array, knowledge: Knowledge) -> ModelState:
        posterior = self.posterior.init(knowledge)
        model = self.posterior.mean(posterior, knowledge, jnp.arange(knowledge.prior.shape[0]))
        return ModelState(posterior, model, initial_sweep(knowledge, model))

    def act(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q_s = planning.state_q_values(
            state.model, knowledge.reward, knowledge.succ, state.sweep.values, knowledge.gamma, s
        )
        return epsilon_greedy(key, q_s, self.epsilon)

    def update(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, obs: Observation
    ) -> ModelState:
        """`key` goes to the posterior (EGBI's sampled `w`)."""
        posterior, states, refresh = self.posterior.observe(key, state.posterior, knowledge, obs)
        rows = self.posterior.mean(posterior, knowledge, states)
        model = set_rows(state.model, states, refresh, rows)
        sweep = plan(self.planner, state.sweep, model, knowledge, states, refresh)
        return ModelState(posterior, model, sweep)

    def internals(self, state: ModelState) -> dict[str, jax.Array]:
        """The posterior's (`DynamicsPosterior.internals`) and `values [S]`."""
        return self.posterior.internals(state.posterior) | {"values": state.sweep.values}
