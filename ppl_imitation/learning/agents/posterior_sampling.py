"""PSRL and PSBI (docs/agents.md §3): posterior sampling (Strens 2000) on the observer
posterior (PSRL) or the imitation posterior (PSBI).

The agent holds one MDP sampled from its posterior (`dynamics.DynamicsPosterior`) and acts
greedily in it. Every `resample_every` steps (and at the start) it draws a fresh MDP and
solves it by `redraw_sweeps` Bellman sweeps, started from the previous values. Between
redraws the posterior counts every transition but the sample is not changed; prioritized
sweeping from the state just left keeps refining the values of the held sample.

Keys: `init` draws the first MDP with its key; `update` splits its key into
`key_posterior, key_redraw`.
"""

import dataclasses

import jax

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    initial_sweep,
    plan,
    random_argmax,
)
from ppl_imitation.learning.agents.dynamics import ModelState, SampledMDPs


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PosteriorSampling(SampledMDPs):
    """Greedy in one MDP sampled from `posterior`, redrawn and solved every `resample_every`
    steps, the held sample refined by `planner` between redraws (fields: `SampledMDPs`'s)."""

    def init(self, key: jax.Array, knowledge: Knowledge) -> ModelState:
        """An MDP drawn from the prior with `key`, solved from values 0 (`base.initial_sweep`)."""
        posterior = self.posterior.init(knowledge)
        model = self.posterior.sample_all(key, posterior, knowledge, 1)[0]
        sweep = initial_sweep(knowledge, model)
        sweep = sweep._replace(values=self._solve(model, knowledge, sweep.values))
        return ModelState(posterior=posterior, model=model, sweep=sweep)

    def act(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q = planning.state_q_values(
            state.model, knowledge.reward, knowledge.succ, state.sweep.values, knowledge.gamma, s
        )
        return random_argmax(key, q)

    def update(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, obs: Observation
    ) -> ModelState:
        key_posterior, key_redraw = jax.random.split(key)
        posterior, states, refresh = self.posterior.observe(
            key_posterior, state.posterior, knowledge, obs
        )
        sweep = plan(self.planner, state.sweep, state.model, knowledge, states, refresh)
        state = ModelState(posterior, state.model, sweep)
        return self._redraw_every(key_redraw, state, knowledge, obs)

    def _redraw(self, key: jax.Array, state: ModelState, knowledge: Knowledge) -> ModelState:
        """A fresh MDP, solved from the held one's values."""
        model = self.posterior.sample_all(key, state.posterior, knowledge, 1)[0]
        values = self._solve(model, knowledge, state.sweep.values)
        return state._replace(model=model, sweep=state.sweep._replace(values=values))
