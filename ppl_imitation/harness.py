"""The experiment harness: one learning run is a pure function of a key; runs are vmapped.

A run of `num_steps` steps of an agent in the learner domain, beside `J` mentors (Oracles
for their own domains, each in its own copy, one step per learner step from step 0). At
step `i`, with the learner in `s_i` and mentor `j` in `m_i^j`:

1. the agent picks `a_i = act(key_act_i, state, knowledge, s_i)`;
2. the environment draws slot `j_i` from `probs[s_i, a_i]` by the inverse CDF of a uniform
   `u_i`: `s_{i+1} = succ[s_i, j_i]`, `r_i = reward[s_i, j_i]` (`environment.transition`);
3. each mentor acts greedily and steps the same way in its own domain;
4. the agent sees `Observation` (its transition unless `s_i` is a reset state, the mentors'
   unless they left a reset state of their domain or of the learner's) and updates with
   `update(key_update_i, state, knowledge, obs)`.

Keys: the run key splits into `key_env, key_mentor, key_agent`, so that runs of different
agents with the same key see the same environment draws and the same mentor trajectories
(paired seeds). The learner's draws are `u = uniform(key_env, [N])`. `key_agent` splits into
`key_init, key_act, key_update`, and `key_act`, `key_update` into one key per step.
`key_mentor` splits into one key per mentor, each into `key_init, key_act, key_env`, used
the same way. The draws are made before the scan, in bulk.
"""

import functools
from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation.agents import (
    Agent,
    Knowledge,
    Observation,
    Oracle,
    make_agent,
    make_knowledge,
)
from ppl_imitation.domains import Domain
from ppl_imitation.environment import EnvParams, EnvState, make_params, transition


class Mentors(NamedTuple):
    """The `J` mentors of a run, stacked on a leading axis [J, ...]."""

    agent: Oracle
    environment: EnvParams
    knowledge: Knowledge


class World(NamedTuple):
    """Everything a run needs besides the agent (arrays only, so it is a jit argument)."""

    environment: EnvParams
    knowledge: Knowledge
    mentors: Mentors | None


class Carry(NamedTuple):
    """The scan carry of a run.

    Fields:
        s: int32 [] the learner's state.
        agent_state: the agent's state.
        mentor_s: int32 [J] the mentors' states.
        mentor_state: the mentors' Oracle states [J, ...] (None without mentors).
    """

    s: jax.Array
    agent_state: tuple
    mentor_s: jax.Array
    mentor_state: tuple | None


class Trajectory(NamedTuple):
    """What a run records, on a leading step axis [N, ...].

    Fields:
        obs: the `Observation` of each step.
        r: [N] the learner's reward at each step.
    """

    obs: Observation
    r: jax.Array


def make_world(learner: Domain, mentor: Domain | Sequence[Domain] | None) -> World:
    """The `World` of a learner domain and its mentors' domains (same state indexing).

    `mentor` is one domain, a sequence of `J` domains of equal shapes, or None (`J = 0`).
    """
    mentor_domains = [mentor] if isinstance(mentor, Domain) else list(mentor or [])
    for m in mentor_domains:
        if m.succ.shape[0] != learner.succ.shape[0]:
            raise ValueError(f"mentor domain {m.name!r} does not share the learner's states")
    mentors = None
    if mentor_domains:
        per_mentor = [
            Mentors(
                agent=make_agent("Oracle", m),
                environment=make_params(m),
                knowledge=make_knowledge(m),
            )
            for m in mentor_domains
        ]
        mentors = jax.tree.map(lambda *xs: jnp.stack(xs), *per_mentor)
    return World(make_params(learner), make_knowledge(learner), mentors)


def _rollout(key: jax.Array, agent: Agent, world: World, num_steps: int):
    """One run (pure; see the module docstring). Returns the final carry and a Trajectory."""
    knowledge, mentors = world.knowledge, world.mentors
    key_env, key_mentor, key_agent = jax.random.split(key, 3)
    u = jax.random.uniform(key_env, (num_steps,), knowledge.reward.dtype)
    key_init, key_act, key_update = jax.random.split(key_agent, 3)
    carry = Carry(
        s=knowledge.start,
        agent_state=agent.init(key_init, knowledge),
        mentor_s=jnp.zeros((0,), jnp.int32),
        mentor_state=None,
    )
    mentor_xs = None
    if mentors is not None:

        def mentor_setup(mentor: Mentors, key: jax.Array):
            key_init, key_act, key_env = jax.random.split(key, 3)
            state = mentor.agent.init(key_init, mentor.knowledge)
            u = jax.random.uniform(key_env, (num_steps,), mentor.knowledge.reward.dtype)
            return state, jax.random.split(key_act, num_steps), u

        num_mentors = mentors.knowledge.start.shape[0]
        mentor_state, mentor_act_keys, mentor_u = jax.vmap(mentor_setup, out_axes=(0, 1, 1))(
            mentors, jax.random.split(key_mentor, num_mentors)
        )
        carry = carry._replace(mentor_s=mentors.knowledge.start, mentor_state=mentor_state)
        mentor_xs = (mentor_act_keys, mentor_u)

    def mentor_step(mentor: Mentors, key: jax.Array, u: jax.Array, state, s: jax.Array):
        a = mentor.agent.act(key, state, mentor.knowledge, s)
        t = transition(u, EnvState(s), a, mentor.environment)[0]
        return t, ~mentor.knowledge.reset[s]

    def step(carry: Carry, xs):
        key_act, key_update, u_i, mentor_xs_i = xs
        s = carry.s
        a = agent.act(key_act, carry.agent_state, knowledge, s)
        t, _, r, _, info = transition(u_i, EnvState(s), a, world.environment)
        slot = info["slot"]
        mentor_t, mentor_valid = carry.mentor_s, jnp.zeros(carry.mentor_s.shape, bool)
        if mentor_xs_i is not None:
            mentor_t, mentor_valid = jax.vmap(mentor_step)(
                mentors, *mentor_xs_i, carry.mentor_state, carry.mentor_s
            )
            mentor_valid &= ~knowledge.reset[carry.mentor_s]
        mentor_slot = jnp.argmax(knowledge.succ[carry.mentor_s] == mentor_t[:, None], axis=-1)
        obs = Observation(
            s=s,
            a=a,
            t=t,
            slot=slot,
            observer_valid=~knowledge.reset[s],
            mentor_s=carry.mentor_s,
            mentor_t=mentor_t,
            mentor_slot=mentor_slot.astype(jnp.int32),
            mentor_valid=mentor_valid,
        )
        agent_state = agent.update(key_update, carry.agent_state, knowledge, obs)
        carry = carry._replace(s=t, agent_state=agent_state, mentor_s=mentor_t)
        return carry, Trajectory(obs=obs, r=r)

    xs = (jax.random.split(key_act, num_steps), jax.random.split(key_update, num_steps), u)
    return jax.lax.scan(step, carry, (*xs, mentor_xs))


@functools.partial(jax.jit, static_argnames="num_steps")
def _rollout_jit(key, agent, world, num_steps):
    return _rollout(key, agent, world, num_steps)


@functools.partial(jax.jit, static_argnames="num_steps")
def _rewards_many(run_keys, agent, world, num_steps):
    return jax.vmap(lambda key: _rollout(key, agent, world, num_steps)[1].r)(run_keys)


def rollout(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    num_steps: int,
) -> tuple[Carry, Trajectory]:
    """One run, with everything it saw: the final `Carry` and the `Trajectory` [N, ...]."""
    return _rollout_jit(key, agent, make_world(learner, mentor), num_steps=num_steps)


def run(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    num_steps: int,
) -> jax.Array:
    """The learner's reward at each step of one run, [num_steps]."""
    return rollout(key, agent, learner, mentor, num_steps)[1].r


def run_many(
    key: jax.Array,
    agent: Agent,
    learner: Domain,
    mentor: Domain | Sequence[Domain] | None,
    *,
    num_runs: int,
    num_steps: int,
) -> np.ndarray:
    """Rewards [num_runs, num_steps] of independent runs, run `i` keyed `split(key, num_runs)[i]`.

    Agents given the same `key` are compared on paired seeds. The compiled program is cached
    per agent structure, domain shapes, `num_runs` and `num_steps` (not per ε or domain values).
    """
    if num_runs < 1 or num_steps < 1:
        raise ValueError(
            f"num_runs, num_steps: expected positive integers, got {num_runs}, {num_steps}"
        )
    run_keys = jax.random.split(key, num_runs)
    world = make_world(learner, mentor)
    return np.asarray(_rewards_many(run_keys, agent, world, num_steps=num_steps))


def windowed(rewards: np.ndarray, window: int = 200) -> np.ndarray:
    """Total reward over the last `window` steps at every step (fewer at the start).

    Args:
        rewards: [..., steps].
    Returns:
        float64 [..., steps]; entry `i` sums `rewards[..., max(0, i - window + 1) : i + 1]`.
    """
    cumulative = np.cumsum(np.asarray(rewards, np.float64), axis=-1)
    lagged = np.zeros_like(cumulative)
    lagged[..., window:] = cumulative[..., :-window]
    return cumulative - lagged
