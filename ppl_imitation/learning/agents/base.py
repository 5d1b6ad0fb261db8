"""The agent interface and the pieces the agents share (docs/agents.md §3).

An agent is a frozen dataclass registered as a pytree: structural settings (names, loop
sizes) are static metadata, numeric settings (ε, a threshold) and arrays (the Oracle's
dynamics) are leaves, so one compiled run serves every ε and every domain of the same shape.
The settings have no defaults here: their one home is the registry (`agents.AGENTS`).
It has three pure methods, each taking its key first:

    init(key, knowledge) -> state                  # a NamedTuple
    act(key, state, knowledge, s_t) -> a_t         # int32 scalar
    update(key, state, knowledge, obs) -> state    # after the step's transitions
    internals(state) -> dict[str, array]           # the public record of the state

`internals` is what an agent shows of itself (counts, weights, values): the harness hands it
out on request (`harness.run_many`'s `on_chunk`), so that nothing outside an agent reads its
state's fields.

Planners are small pytrees too, with one protocol (`Planner`): `planner(sweep, probs,
knowledge, s, backup) -> sweep` plans in the model `probs [S, A, T]` after a transition from
`s` (`FullSweep`, `PrioritizedSweep`), and `planner.queue(...)` takes note of a change of the
model at another state (an imitator's model also changes at the mentor's state). `plan` does
both for a step; an agent with `M` sampled MDPs vmaps it over them.

The harness (`harness.py`) writes one run of one agent; `jax.vmap` batches runs. Arrays over
successors use the slot form of `domains/base.py`: slot `j` of `s` is state `succ[s, j]`.
Shapes: `S` states, `A` actions, `T` slots, `K` predecessors, `J` mentors.
"""

import dataclasses
from collections.abc import Callable
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation.inference.posterior import supported_entries
from ppl_imitation.learning import planning
from ppl_imitation.learning.domains import Domain

# `backup(values [S], s) -> V(s)`, the new value of one state (see `planning.prioritized_sweeping`).
Backup = Callable[[jax.Array, jax.Array], jax.Array]

# Scores within this relative distance of the best count as tied (broken at random), so that
# float rounding (about 1e-6 relative in float32 values) does not decide mathematical ties.
TIE_RTOL = 1e-5


class Knowledge(NamedTuple):
    """What every learner is given about its domain (jnp arrays).

    Fields:
        succ: int32 [S, T], the state of each successor slot.
        reward: [S, T], the known reward `r(s, succ[s, j])`.
        prior: [S, A, T], the Dirichlet prior (0 = unsupported slot).
        reset: bool [S], the reset states (their dynamics are known; never counted).
        start: int32 [], the start state.
        gamma: [], the discount.
        preds: `planning.Predecessors` of `succ`, int32/bool [S, K].
        support: int32 [E], the flat indices of the supported entries of `prior`
            (`posterior.supported_entries`), where whole MDPs are drawn; None in the
            mentors' `Knowledge` (`world.make_world`), which draws none.
    """

    succ: jax.Array
    reward: jax.Array
    prior: jax.Array
    reset: jax.Array
    start: jax.Array
    gamma: jax.Array
    preds: planning.Predecessors
    support: jax.Array | None


def make_knowledge(domain: Domain) -> Knowledge:
    """The `Knowledge` of a domain: everything but its true dynamics."""
    dtype = jnp.result_type(float)
    return Knowledge(
        succ=jnp.asarray(domain.succ, jnp.int32),
        reward=jnp.asarray(domain.reward, dtype),
        prior=jnp.asarray(domain.prior, dtype),
        reset=jnp.asarray(domain.reset, bool),
        start=jnp.asarray(domain.start, jnp.int32),
        gamma=jnp.asarray(domain.gamma, dtype),
        preds=planning.Predecessors(*map(jnp.asarray, planning.predecessors(domain.succ))),
        support=jnp.asarray(supported_entries(domain.prior)),
    )


class Observation(NamedTuple):
    """One harness step as the learner sees it, in the learner's slot form.

    Fields:
        s: int32 [], the state acted in (`s_t`).
        a: int32 [], the action taken (`a_t`).
        t: int32 [], the successor reached (`s_{t+1}`).
        slot: int32 [], its slot: `succ[s, slot] == t`.
        observer_valid: bool [], False when `s` is a reset state (an episode boundary is
            not a transition: not counted).
        mentor_s, mentor_t, mentor_slot: int32 [J], each mentor's transition, with
            `succ[mentor_s, mentor_slot] == mentor_t` in the learner's `succ`.
        mentor_valid: bool [J], False when `mentor_s` is a reset state of the mentor's or
            of the learner's domain (no information about the learner's model).
        step: int32 [], the index of the step in the run (0 first; the same in every run,
            so that a schedule on it is a real branch when runs are vmapped).
    """

    s: jax.Array
    a: jax.Array
    t: jax.Array
    slot: jax.Array
    observer_valid: jax.Array
    mentor_s: jax.Array
    mentor_t: jax.Array
    mentor_slot: jax.Array
    mentor_valid: jax.Array
    step: jax.Array


class Agent(Protocol):
    """The interface every agent of docs/agents.md §3 implements (see the module docstring)."""

    name: str

    def init(self, key: jax.Array, knowledge: Knowledge) -> NamedTuple: ...

    def act(
        self, key: jax.Array, state: NamedTuple, knowledge: Knowledge, s: jax.Array
    ) -> jax.Array: ...

    def update(
        self, key: jax.Array, state: NamedTuple, knowledge: Knowledge, obs: Observation
    ) -> NamedTuple: ...

    def internals(self, state: NamedTuple) -> dict[str, jax.Array]: ...


def static(default=dataclasses.MISSING):
    """A dataclass field that is static pytree metadata (part of the compiled program)."""
    return dataclasses.field(default=default, metadata={"static": True})


def _argmax_among_ties(scores: jax.Array, noise: jax.Array, tie_all: jax.Array) -> jax.Array:
    best = jnp.max(scores)
    tied = tie_all | (scores >= best - TIE_RTOL * jnp.abs(best))
    return jnp.argmax(jnp.where(tied, noise, -1.0)).astype(jnp.int32)


def random_argmax(key: jax.Array, scores: jax.Array) -> jax.Array:
    """An index of the largest of `scores [A]`, ties broken uniformly at random.

    Scores within `TIE_RTOL · |max|` of the largest tie. Draws `noise = uniform(key, [A])`
    and returns the tied action with the largest noise.
    """
    return _argmax_among_ties(scores, jax.random.uniform(key, scores.shape), False)


def epsilon_greedy(key: jax.Array, q_s: jax.Array, epsilon: jax.Array) -> jax.Array:
    """With probability ε a uniform action, else a greedy one of `q_s [A]` (random ties).

    Draws `u = uniform(key, [A + 1])` (one draw, cheaper to compile than a split): explores
    when `u[0] < ε`, then picks as `random_argmax` with noise `u[1:]`, every action tying
    when exploring.
    """
    u = jax.random.uniform(key, (q_s.shape[0] + 1,))
    return _argmax_among_ties(q_s, u[1:], u[0] < epsilon)


def epsilon_greedy_probabilities(q: np.ndarray, epsilon: float) -> np.ndarray:
    """The probabilities `[S, A]` with which `epsilon_greedy` picks each action of every
    state from `q [S, A]` (NumPy): `ε / A` each, plus `(1 − ε)` shared by the greedy ties
    (`TIE_RTOL`)."""
    q = np.asarray(q, np.float64)
    best = q.max(axis=-1, keepdims=True)
    tied = q >= best - TIE_RTOL * np.abs(best)
    return epsilon / q.shape[-1] + (1.0 - epsilon) * tied / tied.sum(axis=-1, keepdims=True)


def dirichlet_mean(alpha: jax.Array) -> jax.Array:
    """The mean of `Dir(alpha)` over the trailing slot axis: `alpha / Σ_j alpha_j`."""
    return alpha / jnp.sum(alpha, axis=-1, keepdims=True)


class Planner(Protocol):
    """What every planner implements (`FullSweep`, `PrioritizedSweep`).

    `backup(values, s) -> V(s)` is the backup to plan with (`plan` passes the greedy backup
    of `probs` unless the agent has its own, like EGNBI's augmented one).
    """

    def __call__(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Plan in the model `probs [S, A, T]` after a real transition from `s`."""
        ...

    def queue(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Take note that the model changed at `s`, another state than the one just left."""
        ...


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FullSweep:
    """Planner: one synchronous Bellman sweep of every state per step (EGBS)."""

    def __call__(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Every state backed up once from the same values; `s` and `sweep.priority` unused."""
        states = jnp.arange(knowledge.succ.shape[0])
        values = jax.vmap(backup, in_axes=(None, 0))(sweep.values, states)
        return sweep._replace(values=values)

    def queue(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Nothing to do: the sweep after the step backs up every state."""
        return sweep


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PrioritizedSweep:
    """Planner: prioritized sweeping from the state just left (Moore & Atkeson 1993).

    The priorities of predecessors come from `probs [S, R, T]`: every row through which the
    backup reads a state's successors. When `V(t)` changes by `Δ`, each predecessor `p` is
    queued with `max_r probs[p, r, j] |Δ|` (`j` the slot of `t` at `p`). For the greedy
    backup the rows are the model's actions (`R = A`); a backup that reads more rows needs
    them all here, possibly as a tuple of blocks (EGNBI: the observer's actions and the
    mentor's row).

    Fields:
        num_backups: queued backups per step after the backup of `s`.
        threshold: smallest priority backed up.
    """

    num_backups: int = static()
    threshold: float

    def __call__(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Back up `s`, then `num_backups` states from the queue (`planning`)."""
        return self._sweep(sweep, probs, knowledge, s, backup, self.num_backups)

    def queue(
        self, sweep: planning.SweepState, probs, knowledge: Knowledge, s, backup: Backup
    ) -> planning.SweepState:
        """Back up `s` and queue its predecessors, with no queued backups."""
        return self._sweep(sweep, probs, knowledge, s, backup, 0)

    def _sweep(self, sweep, probs, knowledge, s, backup, num_backups):
        sweep, _ = planning.prioritized_sweeping(
            backup,
            probs,
            knowledge.preds,
            sweep,
            s,
            num_backups=num_backups,
            threshold=self.threshold,
        )
        return sweep


def plan(
    planner: Planner,
    sweep: planning.SweepState,
    probs: jax.Array,
    knowledge: Knowledge,
    states: jax.Array,
    refresh: jax.Array,
    backup: Backup | None = None,
) -> planning.SweepState:
    """Plan after a step whose transitions changed the model `probs` at `states`.

    Args:
        states: int32 [C], the observer's state first, then the mentor's (`C <= 2`).
        refresh: bool [C], where the model changed (`refresh[0]` is not read: the planner
            always plans from the observer's state).
        backup: the agent's backup (default: greedy in `probs`, `planning.greedy_backup`).

    Each mentor state that changed is noted first (`Planner.queue`); then the planner plans
    from `states[0]` as usual.
    """
    if backup is None:
        backup = planning.greedy_backup(probs, knowledge.reward, knowledge.succ, knowledge.gamma)
    for c in range(1, states.shape[0]):
        queued = planner.queue(sweep, probs, knowledge, states[c], backup)
        sweep = select(refresh[c], queued, sweep)
    return planner(sweep, probs, knowledge, states[0], backup)


def every(period, step: jax.Array, update: Callable, state):
    """`update(state)` after every `period`-th step (`step` counts from 0), else `state`.

    `step` (`Observation.step`) is the same in every run, so this stays a real branch when
    runs are vmapped.
    """
    return jax.lax.cond((step + 1) % period == 0, update, lambda state: state, state)


def select(pred: jax.Array, on_true, on_false):
    """`on_true` where the scalar `pred` holds, else `on_false`, leaf by leaf (two pytrees)."""
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), on_true, on_false)


def set_rows(model: jax.Array, states: jax.Array, refresh: jax.Array, rows: jax.Array):
    """`model [S, ...]` with `model[states[c]] = rows[c]` where `refresh[c]`, in order of `c`.

    In order, so that when two entries name one state the later one wins.
    """
    for c in range(states.shape[0]):
        model = model.at[states[c]].set(jnp.where(refresh[c], rows[c], model[states[c]]))
    return model


def check_single_mentor(obs: Observation, who: str) -> None:
    """ValueError unless `obs` holds at most one mentor (`J <= 1`).

    Implicit imitation (EGNBI) models one mentor (docs/model.md §1.2); the Bayesian imitators model
    several through `DynamicsPosterior.num_mentors` (docs/model.md §1.4).
    """
    num_mentors = obs.mentor_s.shape[0]
    if num_mentors > 1:
        raise ValueError(
            f"{who} models one mentor (docs/model.md §1.2), got {num_mentors} mentors; several "
            "mentors (docs/model.md §1.4) are implemented for the Bayesian imitators only"
        )


def initial_sweep(knowledge: Knowledge, probs: jax.Array) -> planning.SweepState:
    """Values 0 (docs/agents.md §3), each state queued with the change its first backup would make.

    The priority of `s` is `|max_a Q(s, a)|` at `V = 0` in the model `probs [S, A, T]`, so
    the states where the known reward pays are queued from the start (**reconstructed**:
    Moore & Atkeson's queue starts empty because their rewards are learned; with an empty
    queue and `V = 0`, a known reward that the agent has not yet collected never enters
    its values, e.g. at a goal only the mentor has reached).
    """
    zeros = jnp.zeros(knowledge.succ.shape[0], knowledge.reward.dtype)
    q = planning.q_values(probs, knowledge.reward, knowledge.succ, zeros, knowledge.gamma)
    return planning.SweepState(values=zeros, priority=jnp.abs(jnp.max(q, axis=-1)))
