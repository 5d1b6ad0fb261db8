"""BE and BEBI (docs/agents.md §3): Bayesian exploration by myopic VPI (Dearden, Friedman & Andre
1999).

The agent's Q-value distribution at `s` is given by `M` MDPs (default 5) sampled from its
posterior (`dynamics.DynamicsPosterior`: observer only for BE, the imitation posterior for
BEBI), each with its own values. Index conventions: `q [M, A]` holds `Q_i(s, a)`, the Q-value
of `a` in sampled MDP `i`; `E[Q(s, a)]` is its mean over `i`.

* Acting: `argmax_a E[Q(s, a)] + VPI(s, a)` (`myopic_vpi`), ties at random.
* Updating: after each step, the posterior counts the observer's transition (and the
  mentor's); the rows of every changed state are redrawn in every sampled MDP, and each
  MDP's values repaired by prioritized sweeping from that state (`base.plan`). Every
  `resample_every` steps all rows of all MDPs are redrawn, followed by `redraw_sweeps`
  synchronous Bellman sweeps of each MDP's values.

Keys: `init` draws the first MDPs with its key. `update` splits its key into
`key_posterior, key_rows, key_redraw`; `key_rows` splits into one key per changed state
(the observer's first, then the mentors'), so the observer's draws are the same with or
without a mentor (BEBI without mentor observations is BE, step for step).
"""

import dataclasses

import jax
import jax.numpy as jnp

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    initial_sweep,
    plan,
    random_argmax,
    set_rows,
    static,
)
from ppl_imitation.learning.agents.dynamics import ModelState, SampledMDPs

# Row keys split from `key_rows`: at least 2 (the observer's state and one mentor's), so the
# observer's key is the same with or without one mentor; one per state with more mentors.
MIN_ROW_KEYS = 2


def myopic_vpi(q: jax.Array) -> jax.Array:
    """Myopic value of perfect information `VPI(s, ·) [A]` from Q-value samples `q [M, A]`.

    With `a1`, `a2` the best and second-best actions of `E[Q(s, ·)]` (ties: the lower index
    first), `VPI(s, a) = mean_i gain_i(a)` with `gain_i(a1) = max(E[Q(s, a2)] − Q_i(s, a1), 0)`
    and `gain_i(a) = max(Q_i(s, a) − E[Q(s, a1)], 0)` for `a != a1` (Dearden et al. 1999).
    """
    mean = jnp.mean(q, axis=0)
    a1, a2 = jnp.argsort(-mean, stable=True)[:2]
    gain = jnp.where(
        jnp.arange(q.shape[1]) == a1,
        jnp.maximum(mean[a2] - q, 0.0),
        jnp.maximum(q - mean[a1], 0.0),
    )
    return jnp.mean(gain, axis=0)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BayesianExploration(SampledMDPs):
    """Myopic-VPI action choice on `num_mdps` MDPs sampled from `posterior`, the rows of each
    changed state redrawn after every step (fields: `SampledMDPs`'s, and `num_mdps`, `M`)."""

    num_mdps: int = static()

    def init(self, key: jax.Array, knowledge: Knowledge) -> ModelState:
        """MDPs drawn from the prior with `key`; values 0 (`base.initial_sweep`)."""
        posterior = self.posterior.init(knowledge)
        models = self.posterior.sample_all(key, posterior, knowledge, self.num_mdps)
        sweeps = jax.vmap(initial_sweep, in_axes=(None, 0))(knowledge, models)
        return ModelState(posterior, models, sweeps)

    def q_samples(self, state: ModelState, knowledge: Knowledge, s: jax.Array) -> jax.Array:
        """`Q_i(s, ·)` of every sampled MDP, [M, A]."""
        return jax.vmap(planning.state_q_values, in_axes=(0, None, None, 0, None, None))(
            state.model, knowledge.reward, knowledge.succ, state.sweep.values, knowledge.gamma, s
        )

    def act(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q = self.q_samples(state, knowledge, s)
        return random_argmax(key, jnp.mean(q, axis=0) + myopic_vpi(q))

    def update(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, obs: Observation
    ) -> ModelState:
        key_posterior, key_rows, key_redraw = jax.random.split(key, 3)
        posterior, states, refresh = self.posterior.observe(
            key_posterior, state.posterior, knowledge, obs
        )
        num_keys = max(MIN_ROW_KEYS, states.shape[0])
        keys = jax.random.split(key_rows, num_keys)[: states.shape[0]]
        rows = self.posterior.sample(keys, posterior, knowledge, states, self.num_mdps)
        models = jax.vmap(set_rows, in_axes=(0, None, None, 1))(state.model, states, refresh, rows)
        sweeps = jax.vmap(plan, in_axes=(None, 0, 0, None, None, None))(
            self.planner, state.sweep, models, knowledge, states, refresh
        )
        state = ModelState(posterior, models, sweeps)
        return self._redraw_every(key_redraw, state, knowledge, obs)

    def _redraw(self, key: jax.Array, state: ModelState, knowledge: Knowledge) -> ModelState:
        """Every row of every MDP redrawn; each MDP's values swept `redraw_sweeps` times."""
        models = self.posterior.sample_all(key, state.posterior, knowledge, self.num_mdps)
        values = jax.vmap(self._solve, in_axes=(0, None, 0))(models, knowledge, state.sweep.values)
        return state._replace(model=models, sweep=state.sweep._replace(values=values))
