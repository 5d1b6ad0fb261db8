"""The histories of the oracle-on-history report (`validation/validate_on_history.py`): one run
of an imitation agent of the experiment registry per `Case`, its counts at the steps
compared, and the weights the agent held there.

The histories are checked: the counts from the trajectory's observations equal the agent's
counts in the final carry, and a replay of the agent's posterior updates over the
observations (the harness's and `BayesianExploration`'s key splits) reproduces its final
weights to float rounding (`replay_tolerance`: the replay is another compiled program, and
XLA may round the Dirichlet draws' float operations differently there, by an ulp or so, an
error that a state's log-likelihood multiplies by its mentor count); the replay gives the
agent's weights at the earlier steps. Replaying
with `mentor_likelihood="exact"` checks that the agent's exact path is the closed form.
"""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation.learning import harness
from ppl_imitation.learning.agents import make_knowledge
from ppl_imitation.study.experiments import EXPERIMENTS, resolve

# Float32 ulps of a weight in [0, 1] that the replay may be off by, per mentor transition
# seen at the state (`replay_tolerance`).
REPLAY_ULPS = 8


def replay_tolerance(mentor_counts: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """How far each of the agent's joint `weights [S, A', ..., A']` (one axis per mentor) a
    replay may be off by: `REPLAY_ULPS · ε · (1 + n)`, for a state's `n` mentor transitions,
    all mentors' (`mentor_counts [J, S, T]`).

    A state's weights are a softmax of log-likelihoods `Σ_t n_t log θ_t` over Eq. 5's draws
    of θ: rounding each `log θ_t` differently by about ε (times its magnitude, a few) moves
    the log-likelihood by about `ε n` and a softmax weight by at most half that, so a few ε
    per transition bound it, and 8 ε where nothing was seen (the prior's draws alone).
    No-South's BEBI at 3,000 steps (seed 0): 1.49e-6 (12.5 ε) at a state of 29 transitions.
    """
    seen = np.asarray(mentor_counts).sum(axis=(0, -1))  # [S]
    tolerance = REPLAY_ULPS * np.finfo(np.float32).eps * (1 + seen)
    return tolerance.reshape(seen.shape + (1,) * (np.ndim(weights) - 1))


class Case(NamedTuple):
    """One history: agent `agent` of registry experiment `experiment` (its settings, learner
    and mentors), compared at `steps` (the run is `max(steps)` long)."""

    experiment: str
    agent: str
    steps: tuple[int, ...]

    @property
    def label(self) -> str:
        return f"{self.experiment} {self.agent}"


class History(NamedTuple):
    """One BEBI run and what the agent held at the steps compared.

    Fields:
      case: the `Case`.
      domain: the learner's `Domain`.
      none_prior: `[S, T]` the ⊥ prior the agent used (`max_a n^{s,a}`), or None.
      steps: int `[P]` the steps `t` (transitions counted: the first `t`).
      observer_counts: `[P, S, A, T]` from the trajectory.
      mentor_counts: `[P, J, S, T]` from the trajectory (the `J` mentors the agent models).
      agent_weights: `[P, S, A']` the agent's `w` after `t` steps (its Eq. 5 estimates), or
        the joint `[P, S, A', A']` for `J = 2` (exact); `A' = A + 1` with ⊥.
      exact_path_weights: the same replay with `mentor_likelihood="exact"`.
      total_reward: the learner's reward over the run.
    """

    case: Case
    domain: object
    none_prior: np.ndarray | None
    steps: np.ndarray
    observer_counts: np.ndarray
    mentor_counts: np.ndarray
    agent_weights: np.ndarray
    exact_path_weights: np.ndarray
    total_reward: float


def history_counts(obs, num_steps, shape):
    """Counts of the first `num_steps` transitions of a trajectory's `Observation` [N, ...].

    Returns:
      `observer_counts [S, A, T]`, `mentor_counts [J, S, T]` (invalid transitions, i.e.
      from reset states, are not counted).
    """
    S, A, T = shape
    o = jax.tree.map(lambda x: np.asarray(x)[:num_steps], obs)
    observer = np.zeros((S, A, T))
    valid = o.observer_valid
    np.add.at(observer, (o.s[valid], o.a[valid], o.slot[valid]), 1.0)
    num_mentors = o.mentor_s.shape[1]
    mentor = np.zeros((num_mentors, S, T))
    for j in range(num_mentors):
        valid = o.mentor_valid[:, j]
        np.add.at(mentor[j], (o.mentor_s[valid, j], o.mentor_slot[valid, j]), 1.0)
    return observer, mentor


@jax.jit
def _replay(key, dynamics, knowledge, obs, steps):
    """The agent's `PosteriorState` after each of `steps [P]`, and after the last observation.

    Keys as the harness (run key -> `key_agent` -> `key_update` -> one per step) and
    `BayesianExploration.update` (step key -> `key_posterior` first).
    """
    num_steps = obs.s.shape[0]
    _, _, key_agent = jax.random.split(key, 3)
    _, _, key_update = jax.random.split(key_agent, 3)

    def step(carry, xs):
        state, snapshots = carry
        i, key_i, obs_i = xs
        key_posterior, _, _ = jax.random.split(key_i, 3)
        state, _, _ = dynamics.observe(key_posterior, state, knowledge, obs_i)
        take = steps == i + 1
        snapshots = jax.tree.map(
            lambda snap, x: jnp.where(take.reshape((-1,) + (1,) * x.ndim), x, snap),
            snapshots,
            state,
        )
        return (state, snapshots), None

    init = dynamics.init(knowledge)
    snapshots = jax.tree.map(lambda x: jnp.zeros(steps.shape + x.shape, x.dtype), init)
    # One key per step, split from key_update as the harness splits it (run_keys' split).
    xs = (jnp.arange(num_steps), harness.run_keys(key_update, num_steps), obs)
    (final, snapshots), _ = jax.lax.scan(step, (init, snapshots), xs)
    return final, snapshots


def make_history(key, case):
    """One run of `case`'s agent for `max(case.steps)` steps (its experiment's settings),
    checked, and its counts at `case.steps`.

    Raises:
      RuntimeError: when the trajectory's counts or the replayed weights disagree with the
        agent's final state.
    """
    experiment = EXPERIMENTS[case.experiment]
    agent, domain, mentors = resolve(experiment, case.agent).build()
    dynamics = agent.posterior
    if dynamics.num_mentors == 0:
        raise ValueError(f"case: {case.label} is not an imitation agent")
    steps, num_steps, J = case.steps, max(case.steps), dynamics.num_mentors
    carry, trajectory = harness.rollout(key, agent, domain, mentors, num_steps)
    final = jax.tree.map(np.asarray, agent.internals(carry.agent_state))
    counts = [history_counts(trajectory.obs, t, domain.prior.shape) for t in steps]
    observer_counts = np.stack([c[0] for c in counts])
    mentor_counts = np.stack([c[1][:J] for c in counts])  # the mentors the agent models
    last = history_counts(trajectory.obs, num_steps, domain.prior.shape)
    if not (
        np.array_equal(last[0], final["observer_counts"])
        and np.array_equal(last[1][:J], final["mentor_counts"])
    ):
        raise RuntimeError(f"{case.label}: trajectory counts differ from the agent's counts")

    knowledge = make_knowledge(domain)
    steps_array = jnp.asarray(steps)
    replayed, snapshots = _replay(key, dynamics, knowledge, trajectory.obs, steps_array)
    replayed = dynamics.internals(jax.tree.map(np.asarray, replayed))
    if not (
        np.array_equal(replayed["observer_counts"], final["observer_counts"])
        and np.array_equal(replayed["mentor_counts"], final["mentor_counts"])
        and np.allclose(
            replayed["weights"],
            final["weights"],
            rtol=0,
            atol=replay_tolerance(final["mentor_counts"], final["weights"]),
        )
        and np.array_equal(np.asarray(snapshots.observer_counts), observer_counts)
    ):
        raise RuntimeError(f"{case.label}: the replay does not reproduce the agent's posterior")
    exact_path = dataclasses.replace(dynamics, mentor_likelihood="exact")
    _, exact_snapshots = _replay(key, exact_path, knowledge, trajectory.obs, steps_array)
    return History(
        case=case,
        domain=domain,
        none_prior=np.asarray(domain.prior.max(1)) if dynamics.none_of_the_above else None,
        steps=np.asarray(steps),
        observer_counts=observer_counts,
        mentor_counts=mentor_counts,
        agent_weights=np.asarray(snapshots.weights, np.float64),
        exact_path_weights=np.asarray(exact_snapshots.weights, np.float64),
        total_reward=float(np.sum(trajectory.r)),
    )
