"""EGNBI (docs/agents.md §3): implicit imitation, reconstructed from Price & Boutilier (ICML 1999).

The observer's model is the Dirichlet posterior mean `P̂_o(s, a, ·)` of its own counts
(docs/model.md §1.1). The mentor model `P̂_m(s, ·)` is the Dirichlet mean of the mentor's counts at
`s` under the prior `n_m(s) = max_a n(s, a)`: `prior_strength` on every slot some action
supports (**reconstructed**). With `x_t = r(s, t) + γ V(t)` over the slots of `s`:

    Q_o(s, a) = Σ_t P̂_o(s, a, t) x_t,     Q_m(s) = Σ_t P̂_m(s, t) x_t,
    V(s) = max{ max_a Q_o(s, a), Q_m(s) }                      (the augmented backup)

where the mentor term counts only at states where the mentor was seen and passes the
confidence test: it is dropped while `max_a (Q_o(s, a) − z σ_o(s, a)) > Q_m(s) + z σ_m(s)`,
`σ²` the variance of the term under its Dirichlet with `V` fixed,
`Var[Σ_t D_t x_t] = (Σ_t m_t x_t² − (Σ_t m_t x_t)²) / (α_0 + 1)` (`m = α / α_0`), `z = 1.96`.
When the mentor term wins at `s` (it counts and `Q_m(s) > max_a Q_o(s, a)`), the greedy action
is the observer action whose row is closest to `P̂_m(s, ·)` in L1 distance (total variation;
**reconstructed**, as is the rest of this reading of the paper); otherwise it is greedy on
`Q_o`. Acting is ε-greedy; planning is prioritized sweeping with the augmented backup, its
priorities taken over the rows that backup reads (`backup_rows`: the observer's actions and
the mentor's row).
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation.inference.posterior import state_prior
from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import (
    Knowledge,
    Observation,
    PrioritizedSweep,
    check_single_mentor,
    dirichlet_mean,
    epsilon_greedy,
    initial_sweep,
    plan,
    set_rows,
    static,
)
from ppl_imitation.learning.agents.dynamics import DynamicsPosterior, PosteriorState


class ImplicitImitationState(NamedTuple):
    """Fields:
    posterior: the observer's counts (observer-only posterior).
    mentor_counts: [S, T] the mentor's transition counts `c_m`.
    observer_model: [S, A, T] the observer's posterior-mean rows `P̂_o(s, a)`.
    mentor_model: [S, T] the mentor's rows `P̂_m(s)` (0 where the mentor was never seen).
    sweep: values [S] and the prioritized-sweeping queue [S].
    """

    posterior: PosteriorState
    mentor_counts: jax.Array
    observer_model: jax.Array
    mentor_model: jax.Array
    sweep: planning.SweepState


def backup_rows(state: ImplicitImitationState) -> tuple[jax.Array, jax.Array]:
    """The rows through which the augmented backup reads a state's successors: the
    observer's actions `[S, A, T]` and the mentor's row `[S, 1, T]`, as the two blocks the
    planner takes (kept apart: joining them would copy the whole model at every step).

    They are the planner's `probs`: a change of `V(t)` reaches a predecessor `s` through them,
    and prioritized sweeping queues `s` by the largest. The mentor's row counts wherever the
    mentor was seen, whether or not its term passes the confidence test at the moment; where
    it was never seen the row is 0 and adds nothing.
    """
    return state.observer_model, state.mentor_model[:, None]


def dirichlet_linear_moments(alpha: jax.Array, x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Mean and variance of `Σ_t D_t x_t` for `D ~ Dir(alpha)` (`alpha [..., T]`, `x [T]`)."""
    mean = dirichlet_mean(alpha)
    first = mean @ x
    second = mean @ (x * x)
    return first, jnp.maximum(second - first**2, 0.0) / (jnp.sum(alpha, axis=-1) + 1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ImplicitImitation:
    """ε-greedy with the augmented Bellman backup and the mentor-action estimate.

    Fields:
        planner: prioritized sweeping (with the augmented backup).
        epsilon: probability of a uniformly random action.
        confidence_z: `z` of the confidence test.
        observer: the observer-only posterior, with the agent's prior (`DynamicsPosterior`).
        name: "EGNBI" (for display).
    """

    planner: PrioritizedSweep
    epsilon: float
    confidence_z: float
    observer: DynamicsPosterior = DynamicsPosterior()
    name: str = static("EGNBI")

    def init(self, key: jax.Array, knowledge: Knowledge) -> ImplicitImitationState:
        num_states, _, num_slots = knowledge.prior.shape
        observer_model = dirichlet_mean(self.observer.prior(knowledge))
        return ImplicitImitationState(
            posterior=self.observer.init(knowledge),
            mentor_counts=jnp.zeros((num_states, num_slots), knowledge.prior.dtype),
            observer_model=observer_model,
            mentor_model=jnp.zeros((num_states, num_slots), knowledge.prior.dtype),
            sweep=initial_sweep(knowledge, observer_model),
        )

    def terms(
        self,
        state: ImplicitImitationState,
        knowledge: Knowledge,
        values: jax.Array,
        s: jax.Array,
    ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """`Q_o(s, ·) [A]`, `Q_m(s) []` at the values `values [S]`, and whether `Q_m` counts."""
        x = knowledge.reward[s] + knowledge.gamma * values[knowledge.succ[s]]
        prior = self.observer.prior(knowledge, s)
        alpha_o = prior + state.posterior.observer_counts[s]
        q_o, var_o = dirichlet_linear_moments(alpha_o, x)
        alpha_m = state_prior(prior) + state.mentor_counts[s]
        q_m, var_m = dirichlet_linear_moments(alpha_m, x)
        lower_o = jnp.max(q_o - self.confidence_z * jnp.sqrt(var_o))
        upper_m = q_m + self.confidence_z * jnp.sqrt(var_m)
        seen = jnp.sum(state.mentor_counts[s]) > 0
        return q_o, q_m, seen & (upper_m >= lower_o)

    def backup(self, state: ImplicitImitationState, knowledge: Knowledge):
        """The augmented backup `backup(values, s) -> V(s)` of the module docstring."""

        def backup(values, s):
            q_o, q_m, counts = self.terms(state, knowledge, values, s)
            return jnp.maximum(jnp.max(q_o), jnp.where(counts, q_m, -jnp.inf))

        return backup

    def act(
        self, key: jax.Array, state: ImplicitImitationState, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array:
        q_o, q_m, counts = self.terms(state, knowledge, state.sweep.values, s)
        mentor_wins = counts & (q_m > jnp.max(q_o))
        distance = jnp.sum(jnp.abs(state.observer_model[s] - state.mentor_model[s]), axis=-1)
        return epsilon_greedy(key, jnp.where(mentor_wins, -distance, q_o), self.epsilon)

    def update(
        self, key: jax.Array, state: ImplicitImitationState, knowledge: Knowledge, obs: Observation
    ) -> ImplicitImitationState:
        posterior, states, refresh = self.observer.observe(key, state.posterior, knowledge, obs)
        observer_row = self.observer.mean(posterior, knowledge, states)[0]
        observer_model = state.observer_model.at[obs.s].set(observer_row)
        check_single_mentor(obs, self.name)
        m, seen = obs.mentor_s, obs.mentor_valid  # [J], no mentor or one
        mentor_counts = state.mentor_counts.at[m, obs.mentor_slot].add(seen)
        mentor_prior = state_prior(self.observer.prior(knowledge, m))
        mentor_rows = dirichlet_mean(mentor_prior + mentor_counts[m])
        mentor_model = set_rows(state.mentor_model, m, seen, mentor_rows)
        states, refresh = jnp.concatenate([states, m]), jnp.concatenate([refresh, seen])
        state = ImplicitImitationState(
            posterior, mentor_counts, observer_model, mentor_model, state.sweep
        )
        backup = self.backup(state, knowledge)
        sweep = plan(
            self.planner, state.sweep, backup_rows(state), knowledge, states, refresh, backup
        )
        return state._replace(sweep=sweep)

    def internals(self, state: ImplicitImitationState) -> dict[str, jax.Array]:
        """`observer_counts [S, A, T]`, `mentor_counts [1, S, T]` and `values [S]`."""
        return {
            "observer_counts": state.posterior.observer_counts,
            "mentor_counts": state.mentor_counts[None],
            "values": state.sweep.values,
        }
