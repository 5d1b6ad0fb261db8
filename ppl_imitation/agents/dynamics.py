"""The agents' posterior over the dynamics: observer only (SPEC 1.1) or with a mentor (1.2).

`DynamicsPosterior` keeps the counts and, for imitation, the mentor-action weights, and gives
the rows `[A, T]` of a state: their posterior mean (EGPS, EGBI) or draws (BE, BEBI). The
mathematics is `ppl_imitation.posterior`'s (Eq. 3-5: `mentor_action_posterior`,
`posterior_moments`, `sample_dynamics`); this module decides what is recomputed when.

Without imitation the mentor counts are 0 and the weights uniform, where SPEC 1.2 reduces to
1.1; draws go through `sample_dynamics` either way, so that BE and BEBI share one sampler.
The imitation posterior models one mentor: mentor 0 of the observations (`J = 1`); with no
mentor (`J = 0`) it is the observer-only posterior, and `J > 1` raises ValueError.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation import posterior as closed_form
from ppl_imitation.agents.base import (
    Knowledge,
    Observation,
    dirichlet_mean,
    set_rows,
    single_mentor,
    static,
)


class PosteriorState(NamedTuple):
    """Fields:
    observer_counts: [S, A, T] the observer's transition counts `c_o`.
    mentor_counts: [S, T] the mentor's, `c_m` (None without imitation).
    weights: [S, A] `w_s(a) = P(π_m(s) = a | H)` (Eq. 4) as last computed at `s`: after
        each change of the counts at `s`; uniform until then (None without imitation).
    """

    observer_counts: jax.Array
    mentor_counts: jax.Array | None
    weights: jax.Array | None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class DynamicsPosterior:
    """The posterior over the dynamics of an agent (Dirichlet, or the Eq. 3 mixture).

    Fields:
        imitation: also count the mentor's transitions (SPEC 1.2); False: SPEC 1.1.
        mentor_likelihood: how `w` is computed, "sampled" (Eq. 5, the paper) or "exact".
        num_likelihood_samples: `K` of Eq. 5 (the paper: 10).
        coupled: draws from the exact joint (one mentor action per state) or factored.
    """

    imitation: bool = static(False)
    mentor_likelihood: str = static("sampled")
    num_likelihood_samples: int = static(10)
    coupled: bool = static(True)

    def init(self, knowledge: Knowledge) -> PosteriorState:
        """No counts; uniform weights."""
        num_states, num_actions, num_slots = knowledge.prior.shape
        if not self.imitation:
            return PosteriorState(jnp.zeros_like(knowledge.prior), None, None)
        return PosteriorState(
            observer_counts=jnp.zeros_like(knowledge.prior),
            mentor_counts=jnp.zeros((num_states, num_slots), knowledge.prior.dtype),
            weights=jnp.full((num_states, num_actions), 1 / num_actions, knowledge.prior.dtype),
        )

    def observe(
        self, key: jax.Array, state: PosteriorState, knowledge: Knowledge, obs: Observation
    ) -> tuple[PosteriorState, jax.Array, jax.Array]:
        """Count the step's transitions and recompute `w` where the counts changed.

        `key` draws the Eq. 5 samples (one call for both states).

        Returns:
            The new state; `states`, int32 [C], the states whose rows the step may change:
            `[s]`, or `[s, mentor_s]` with a mentor; `refresh`, bool [C], whether they did:
            True for `s` (at a reset state its rows are known exactly, so refreshing them
            changes nothing), `mentor_valid` for `mentor_s`.
        """
        observer_counts = state.observer_counts.at[obs.s, obs.a, obs.slot].add(obs.observer_valid)
        state = state._replace(observer_counts=observer_counts)
        if not (self.imitation and single_mentor(obs, "the imitation posterior")):
            return state, obs.s[None], jnp.ones(1, bool)
        m, m_valid = obs.mentor_s[0], obs.mentor_valid[0]
        mentor_counts = state.mentor_counts.at[m, obs.mentor_slot[0]].add(m_valid)
        states = jnp.stack([obs.s, m])
        weights = closed_form.mentor_action_posterior(
            knowledge.prior[states],
            observer_counts[states],
            mentor_counts[states],
            method=self.mentor_likelihood,
            key=key,
            num_samples=self.num_likelihood_samples,
        )
        changed = jnp.stack([obs.observer_valid, m_valid])
        weights = set_rows(state.weights, states, changed, weights)
        state = PosteriorState(observer_counts, mentor_counts, weights)
        return state, states, jnp.stack([jnp.ones((), bool), m_valid])

    def mean(self, state: PosteriorState, knowledge: Knowledge, states: jax.Array) -> jax.Array:
        """The posterior mean rows [C, A, T] of `states [C]` (Eq. 3's mixture mean)."""
        if not self.imitation:
            return dirichlet_mean(knowledge.prior[states] + state.observer_counts[states])
        mean, _ = closed_form.posterior_moments(
            knowledge.prior[states],
            state.observer_counts[states],
            state.mentor_counts[states],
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
        mentor_counts, weights = self._mentor(state, knowledge)

        def draw(key, s):
            return closed_form.sample_dynamics(
                key,
                knowledge.prior[s],
                state.observer_counts[s],
                mentor_counts[s],
                weights[s],
                num_samples=num_samples,
                coupled=self.coupled,
            )

        return jax.vmap(draw)(keys, states)

    def sample_all(
        self, key: jax.Array, state: PosteriorState, knowledge: Knowledge, num_samples: int
    ) -> jax.Array:
        """`num_samples` MDPs [N, S, A, T] drawn from the posterior."""
        mentor_counts, weights = self._mentor(state, knowledge)
        return closed_form.sample_dynamics(
            key,
            knowledge.prior,
            state.observer_counts,
            mentor_counts,
            weights,
            num_samples=num_samples,
            coupled=self.coupled,
        )

    def _mentor(self, state: PosteriorState, knowledge: Knowledge):
        """Mentor counts [S, T] and weights [S, A] (0 and uniform without imitation)."""
        if self.imitation:
            return state.mentor_counts, state.weights
        num_states, num_actions, num_slots = knowledge.prior.shape
        dtype = knowledge.prior.dtype
        return (
            jnp.zeros((num_states, num_slots), dtype),
            jnp.full((num_states, num_actions), 1 / num_actions, dtype),
        )
