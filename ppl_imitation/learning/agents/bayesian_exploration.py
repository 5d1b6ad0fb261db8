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
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    PrioritizedSweep,
    every,
    initial_sweep,
    plan,
    random_argmax,
    set_rows,
    static,
)
from ppl_imitation.learning.agents.dynamics import DynamicsPosterior, PosteriorState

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


class BayesianExplorationState(NamedTuple):
    """Fields:
    posterior: the counts (and the mentor's, with the weights, for BEBI).
    models: [M, S, A, T] the sampled MDPs.
    sweeps: values [M, S] and prioritized-sweeping queues [M, S], one per MDP.
    """

    posterior: PosteriorState
    models: jax.Array
    sweeps: planning.SweepState


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BayesianExploration:
    """Myopic-VPI action choice on `num_mdps` MDPs sampled from `posterior`.

    Fields:
        name: "BE" or "BEBI" (for display).
        posterior: observer only (BE) or with imitation (BEBI).
        planner: the prioritized sweeping of each sampled MDP.
        num_mdps: `M`, the sampled MDPs.
        resample_every: steps between full redraws.
        redraw_sweeps: Bellman sweeps of each MDP's values after a full redraw.
    """

    name: str = static()
    posterior: DynamicsPosterior
    planner: PrioritizedSweep
    num_mdps: int = static()
    resample_every: int
    redraw_sweeps: int = static()

    def init(self, key: jax.Array, knowledge: Knowledge) -> BayesianExplorationState:
        """MDPs drawn from the prior with `key`; values 0 (`base.initial_sweep`)."""
        posterior = self.posterior.init(knowledge)
        models = self.posterior.sample_all(key, posterior, knowledge, self.num_mdps)
        sweeps = jax.vmap(initial_sweep, in_axes=(None, 0))(knowledge, models)
        return BayesianExplorationState(posterior=posterior, models=models, sweeps=sweeps)

    def q_samples(
        self, state: BayesianExplorationState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        """`Q_i(s, ·)` of every sampled MDP, [M, A]."""
        return jax.vmap(planning.state_q_values, in_axes=(0, None, None, 0, None, None))(
            state.models, knowledge.reward, knowledge.succ, state.sweeps.values, knowledge.gamma, s
        )

    def act(
        self, key: jax.Array, state: BayesianExplorationState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q = self.q_samples(state, knowledge, s)
        return random_argmax(key, jnp.mean(q, axis=0) + myopic_vpi(q))

    def update(
        self,
        key: jax.Array,
        state: BayesianExplorationState,
        knowledge: Knowledge,
        obs: Observation,
    ) -> BayesianExplorationState:
        key_posterior, key_rows, key_redraw = jax.random.split(key, 3)
        posterior, states, refresh = self.posterior.observe(
            key_posterior, state.posterior, knowledge, obs
        )
        num_keys = max(MIN_ROW_KEYS, states.shape[0])
        keys = jax.random.split(key_rows, num_keys)[: states.shape[0]]
        rows = self.posterior.sample(keys, posterior, knowledge, states, self.num_mdps)
        models = jax.vmap(set_rows, in_axes=(0, None, None, 1))(state.models, states, refresh, rows)
        sweeps = jax.vmap(plan, in_axes=(None, 0, 0, None, None, None))(
            self.planner, state.sweeps, models, knowledge, states, refresh
        )
        state = BayesianExplorationState(posterior, models, sweeps)
        redraw = functools.partial(self._redraw, key_redraw, knowledge=knowledge)
        return every(self.resample_every, obs.step, redraw, state)

    def internals(self, state: BayesianExplorationState) -> dict[str, jax.Array]:
        """The posterior's (`DynamicsPosterior.internals`) and `values [M, S]`."""
        return self.posterior.internals(state.posterior) | {"values": state.sweeps.values}

    def _redraw(
        self, key: jax.Array, state: BayesianExplorationState, knowledge: Knowledge
    ) -> BayesianExplorationState:
        """Every row of every MDP redrawn; each MDP's values swept `redraw_sweeps` times."""
        models = self.posterior.sample_all(key, state.posterior, knowledge, self.num_mdps)

        def sweeps(model, values):
            return planning.bellman_sweeps(
                model, knowledge.reward, knowledge.succ, values, knowledge.gamma, self.redraw_sweeps
            )

        values = jax.vmap(sweeps)(models, state.sweeps.values)
        return state._replace(models=models, sweeps=state.sweeps._replace(values=values))
