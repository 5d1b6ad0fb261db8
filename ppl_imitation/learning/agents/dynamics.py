"""The agents' posterior over the dynamics: observer only (docs/model.md §1.1) or with `J`
mentors (1.2, 1.4).

`DynamicsPosterior` keeps the counts and the mentor-action weights, and gives the rows
`[A, T]` of a state: their posterior mean (EGPS, EGBI) or draws (BE, BEBI). The mathematics
is `ppl_imitation.inference.posterior`'s (Eq. 3-5: `mentor_action_posterior`, `posterior_moments`,
`sample_dynamics`); this module decides what is recomputed when.

The posterior models the first `num_mentors` mentors of the observations (`J`); `J = 0` is
the observer-only posterior (docs/model.md §1.2 with no mentor is 1.1), so BE and BEBI share
one sampler and one mean, and BEBI with no mentor in the observations is BE. The mentors'
counts are `[J, S, T]`; the weights are the joint over the mentors' actions, `[S, A', ...,
A']` with one axis per mentor: `[S]` (all 1) for `J = 0`, Eq. 4's `[S, A']` for `J = 1`
(sampled, Eq. 5, or exact), the exact joint assignment posterior for `J >= 2`
(`joint_mentor_posterior`). `none_of_the_above` adds ⊥ (docs/model.md §1.3) as the last
candidate, `A' = A + 1`, with the prior `Dir(n_⊥^s)`, `n_⊥^s = max_a n^{s,a}` (the locally
uniform prior of the state: every successor some action may reach).

The prior is the agent's belief: the domain's locally uniform prior (`Knowledge.prior`, unit
strength) times the agent's `prior_strength` (docs/agents.md §3).

`ModelState` is what an agent that plans in models of this posterior holds; `SampledMDPs`
is the part BE and BEBI share with PSRL and PSBI: MDPs drawn from it, redrawn every
`resample_every` steps.
"""

import dataclasses
import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation.inference import posterior as closed_form
from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    PrioritizedSweep,
    every,
    set_rows,
    static,
)


class PosteriorState(NamedTuple):
    """Fields:
    observer_counts: [S, A, T] the observer's transition counts `c_o`.
    mentor_counts: [J, S, T] the mentors', `c_m` (`J = 0`: none).
    weights: [S, A', ..., A'] (one axis per mentor) the joint `P(π_m(s) = a | H)` (Eq. 4),
        as last computed at `s`: after each change of the counts at `s`; uniform until then.
        `A' = A + 1` with ⊥ (last).
    """

    observer_counts: jax.Array
    mentor_counts: jax.Array
    weights: jax.Array


class ModelState(NamedTuple):
    """What an agent that plans in models of its `DynamicsPosterior` holds (EGBS, EGPS, EGBI;
    BE, BEBI; PSRL, PSBI).

    Fields:
        posterior: the counts (and the mentor's, with the weights, for the imitators).
        model: [S, A, T] the model planned in: the posterior mean, kept row by row (EGBS,
            EGPS, EGBI), or the held sample (PSRL, PSBI); [M, S, A, T] the sampled MDPs (BE,
            BEBI).
        sweep: values and prioritized-sweeping queues, [S] each ([M, S]: one per sampled MDP).
    """

    posterior: PosteriorState
    model: jax.Array
    sweep: planning.SweepState


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DynamicsPosterior:
    """The posterior over the dynamics of an agent (Dirichlet, or the Eq. 3 mixture).

    Fields:
        num_mentors: `J`, the mentors modelled (the first `J` of the observations); 0: the
            observer-only posterior (docs/model.md §1.1); `J >= 2` needs
            `mentor_likelihood="exact"` (the joint posterior is exact only).
        mentor_likelihood: how `w` is computed for `J = 1`, "sampled" (Eq. 5, the paper) or
            "exact".
        num_likelihood_samples: `K` of Eq. 5 (the paper: 10).
        coupled: draws from the exact joint (one mentor action per state) or factored.
        none_of_the_above: add ⊥ to the mentors' candidate actions (docs/model.md §1.3).
        prior_strength: the pseudo-count of the prior on every supported slot (`prior`).
    """

    num_mentors: int = static(0)
    mentor_likelihood: str = static("sampled")
    num_likelihood_samples: int = static(10)
    coupled: bool = static(True)
    none_of_the_above: bool = static(False)
    prior_strength: float = static(1.0)

    def prior(self, knowledge: Knowledge, states=slice(None)) -> jax.Array:
        """The agent's Dirichlet prior at `states` (default all): `prior_strength` times the
        domain's unit-strength `knowledge.prior`."""
        return knowledge.prior[states] * self.prior_strength

    def init(self, knowledge: Knowledge) -> PosteriorState:
        """No counts; uniform weights."""
        num_states, num_actions, num_slots = knowledge.prior.shape
        dtype = knowledge.prior.dtype
        choices = (num_actions + self.none_of_the_above,) * self.num_mentors
        return PosteriorState(
            observer_counts=jnp.zeros_like(knowledge.prior),
            mentor_counts=jnp.zeros((self.num_mentors, num_states, num_slots), dtype),
            weights=jnp.full((num_states, *choices), 1 / math.prod(choices), dtype),
        )

    def observe(
        self, key: jax.Array, state: PosteriorState, knowledge: Knowledge, obs: Observation
    ) -> tuple[PosteriorState, jax.Array, jax.Array]:
        """Count the step's transitions and recompute `w` where the counts changed.

        `key` draws the Eq. 5 samples (one call for all states).

        Returns:
            The new state; `states`, int32 [C], the states whose rows the step may change:
            `[s]`, or `[s, mentor_s^1, ..., mentor_s^J]` with mentors; `refresh`, bool [C],
            whether they did: True for `s` (at a reset state its rows are known exactly, so
            refreshing them changes nothing), `mentor_valid` for the mentors' states.
        """
        observer_counts = state.observer_counts.at[obs.s, obs.a, obs.slot].add(obs.observer_valid)
        state = state._replace(observer_counts=observer_counts)
        num_seen, num_mentors = obs.mentor_s.shape[0], self.num_mentors
        if num_mentors == 0 or num_seen == 0:
            return state, obs.s[None], jnp.ones(1, bool)
        if num_seen < num_mentors:
            raise ValueError(
                f"num_mentors: the posterior models {num_mentors} mentors, the observations "
                f"hold {num_seen}"
            )
        m, slot, m_valid = (
            x[:num_mentors] for x in (obs.mentor_s, obs.mentor_slot, obs.mentor_valid)
        )
        mentor_counts = state.mentor_counts.at[jnp.arange(num_mentors), m, slot].add(m_valid)
        states = jnp.concatenate([obs.s[None], m])
        prior, counts = self.prior(knowledge, states), observer_counts[states]
        none_prior = self._none_prior(knowledge, states)
        if num_mentors == 1:  # Eq. 4, sampled (Eq. 5) or exact
            weights = closed_form.mentor_action_posterior(
                prior,
                counts,
                mentor_counts[0, states],
                none_prior=none_prior,
                method=self.mentor_likelihood,
                key=key,
                num_samples=self.num_likelihood_samples,
            )
        else:
            weights = closed_form.joint_mentor_posterior(
                prior, counts, mentor_counts[:, states], none_prior=none_prior
            )
        changed = jnp.concatenate([obs.observer_valid[None], m_valid])
        weights = set_rows(state.weights, states, changed, weights)
        state = PosteriorState(observer_counts, mentor_counts, weights)
        return state, states, jnp.concatenate([jnp.ones(1, bool), m_valid])

    def internals(self, state: PosteriorState) -> dict[str, jax.Array]:
        """`observer_counts [S, A, T]`, `mentor_counts [J, S, T]` and the joint `weights`."""
        return state._asdict()

    def mean(self, state: PosteriorState, knowledge: Knowledge, states: jax.Array) -> jax.Array:
        """The posterior mean rows [C, A, T] of `states [C]` (Eq. 3's mixture mean; the
        Dirichlet mean for `J = 0`)."""
        mean, _ = closed_form.posterior_moments(
            self.prior(knowledge, states),
            state.observer_counts[states],
            state.mentor_counts[:, states],
            state.weights[states],
        )
        return mean

    def sample(
        self,
        keys: jax.Array,
        state: PosteriorState,
        knowledge: Knowledge,
        states: jax.Array,
        num_samples: int,
    ) -> jax.Array:
        """Rows [C, N, A, T] of `states [C]` drawn from the posterior, `N = num_samples`.

        State `c` is drawn with `keys[c]` alone, so its rows do not depend on the others.
        """

        def draw(key, s):
            return closed_form.sample_dynamics(
                key,
                self.prior(knowledge, s),
                state.observer_counts[s],
                state.mentor_counts[:, s],
                state.weights[s],
                num_samples=num_samples,
                coupled=self.coupled,
            )

        return jax.vmap(draw)(keys, states)

    def sample_all(
        self, key: jax.Array, state: PosteriorState, knowledge: Knowledge, num_samples: int
    ) -> jax.Array:
        """`num_samples` MDPs [N, S, A, T] drawn from the posterior."""
        return closed_form.sample_dynamics(
            key,
            self.prior(knowledge),
            state.observer_counts,
            state.mentor_counts,
            state.weights,
            num_samples=num_samples,
            coupled=self.coupled,
            support=knowledge.support,
        )

    def _none_prior(self, knowledge: Knowledge, states: jax.Array) -> jax.Array | None:
        """⊥'s Dirichlet prior `[C, T]` at `states` (`max_a n^{s,a}`), None without ⊥."""
        if not self.none_of_the_above:
            return None
        return closed_form.state_prior(self.prior(knowledge, states))


@dataclasses.dataclass(frozen=True)
class SampledMDPs:
    """What BE, BEBI (`BayesianExploration`) and PSRL, PSBI (`PosteriorSampling`) share: the
    MDPs they hold are drawn from `posterior`, planned in by `planner` after each step, and
    all redrawn every `resample_every` steps (`_redraw`, each agent's own), each redrawn MDP's
    values then swept `redraw_sweeps` times from the previous ones (`_solve`).

    Fields:
        name: for display ("BE", "BEBI", "PSRL", "PSBI").
        posterior: observer only (BE, PSRL) or with imitation (BEBI, PSBI).
        planner: the prioritized sweeping of each held MDP after a step.
        resample_every: steps between full redraws.
        redraw_sweeps: Bellman sweeps of each MDP's values after a full redraw.
    """

    name: str = static()
    posterior: DynamicsPosterior
    planner: PrioritizedSweep
    resample_every: int
    redraw_sweeps: int = static()

    def internals(self, state: ModelState) -> dict[str, jax.Array]:
        """The posterior's (`DynamicsPosterior.internals`) and the held MDPs' `values`."""
        return self.posterior.internals(state.posterior) | {"values": state.sweep.values}

    def _redraw_every(
        self, key: jax.Array, state: ModelState, knowledge: Knowledge, obs: Observation
    ) -> ModelState:
        """`state`, or after every `resample_every`-th step its MDPs redrawn with `key`."""
        redraw = functools.partial(self._redraw, key, knowledge=knowledge)
        return every(self.resample_every, obs.step, redraw, state)

    def _redraw(self, key: jax.Array, state: ModelState, knowledge: Knowledge) -> ModelState:
        """Every held MDP redrawn with `key`, and solved (each agent's own)."""
        raise NotImplementedError

    def _solve(self, model: jax.Array, knowledge: Knowledge, values: jax.Array) -> jax.Array:
        """The values `[S]` of `model [S, A, T]` after `redraw_sweeps` Bellman sweeps."""
        return planning.bellman_sweeps(
            model, knowledge.reward, knowledge.succ, values, knowledge.gamma, self.redraw_sweeps
        )
