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
import functools
from typing import NamedTuple

import jax

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    PrioritizedSweep,
    every,
    initial_sweep,
    plan,
    random_argmax,
    static,
)
from ppl_imitation.learning.agents.dynamics import DynamicsPosterior, PosteriorState


class PosteriorSamplingState(NamedTuple):
    """Fields:
    posterior: the counts (and the mentor's, with the weights, for PSBI).
    model: [S, A, T] the held sample.
    sweep: values [S] and the prioritized-sweeping queue [S] of the held sample.
    """

    posterior: PosteriorState
    model: jax.Array
    sweep: planning.SweepState


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PosteriorSampling:
    """Greedy in one MDP sampled from `posterior`, redrawn every `resample_every` steps.

    Fields:
        name: "PSRL" or "PSBI" (for display).
        posterior: observer only (PSRL) or with imitation (PSBI).
        planner: the prioritized sweeping of the held sample between redraws.
        resample_every: steps between redraws.
        redraw_sweeps: Bellman sweeps that solve each draw.
    """

    name: str = static()
    posterior: DynamicsPosterior
    planner: PrioritizedSweep
    resample_every: int
    redraw_sweeps: int = static()

    def init(self, key: jax.Array, knowledge: Knowledge) -> PosteriorSamplingState:
        """An MDP drawn from the prior with `key`, solved from values 0 (`base.initial_sweep`)."""
        posterior = self.posterior.init(knowledge)
        model = self.posterior.sample_all(key, posterior, knowledge, 1)[0]
        sweep = initial_sweep(knowledge, model)
        sweep = sweep._replace(values=self._solve(model, knowledge, sweep.values))
        return PosteriorSamplingState(posterior=posterior, model=model, sweep=sweep)

    def act(
        self, key: jax.Array, state: PosteriorSamplingState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q = planning.state_q_values(
            state.model, knowledge.reward, knowledge.succ, state.sweep.values, knowledge.gamma, s
        )
        return random_argmax(key, q)

    def update(
        self,
        key: jax.Array,
        state: PosteriorSamplingState,
        knowledge: Knowledge,
        obs: Observation,
    ) -> PosteriorSamplingState:
        key_posterior, key_redraw = jax.random.split(key)
        posterior, states, refresh = self.posterior.observe(
            key_posterior, state.posterior, knowledge, obs
        )
        sweep = plan(self.planner, state.sweep, state.model, knowledge, states, refresh)
        state = PosteriorSamplingState(posterior, state.model, sweep)
        redraw = functools.partial(self._redraw, key_redraw, knowledge=knowledge)
        return every(self.resample_every, obs.step, redraw, state)

    def internals(self, state: PosteriorSamplingState) -> dict[str, jax.Array]:
        """The posterior's (`DynamicsPosterior.internals`) and `values [S]`."""
        return self.posterior.internals(state.posterior) | {"values": state.sweep.values}

    def _redraw(
        self, key: jax.Array, state: PosteriorSamplingState, knowledge: Knowledge
    ) -> PosteriorSamplingState:
        model = self.posterior.sample_all(key, state.posterior, knowledge, 1)[0]
        values = self._solve(model, knowledge, state.sweep.values)
        return state._replace(model=model, sweep=state.sweep._replace(values=values))

    def _solve(self, model: jax.Array, knowledge: Knowledge, values: jax.Array) -> jax.Array:
        return planning.bellman_sweeps(
            model, knowledge.reward, knowledge.succ, values, knowledge.gamma, self.redraw_sweeps
        )
