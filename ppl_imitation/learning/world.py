"""The world a run steps in: the learner's environment and the mentors, who act and step on
their own, one step per learner step (below both `harness` and `gym`, which replays a run).

Keys (as the harness uses them, see its docstring): a run key splits into `key_env,
key_mentor, key_agent` (`split_run_key`); `key_mentor` into one key per mentor, each into
`key_init, key_act, key_env`.
"""

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp

from ppl_imitation.learning.agents import Knowledge, Oracle, make_agent, make_knowledge
from ppl_imitation.learning.domains import Domain, check_mentor
from ppl_imitation.learning.environment import EnvParams, EnvState, make_params, transition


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


def make_world(learner: Domain, mentor: Domain | Sequence[Domain] | None) -> World:
    """The `World` of a learner domain and its mentors' domains (same state indexing).

    `mentor` is one domain, a sequence of `J` domains of equal shapes, or None (`J = 0`).
    """
    mentor_domains = [mentor] if isinstance(mentor, Domain) else list(mentor or [])
    for m in mentor_domains:
        check_mentor(learner, m)
    mentors = None
    if mentor_domains:
        per_mentor = [
            Mentors(
                agent=make_agent("Oracle", m),
                environment=make_params(m),
                # The Oracle draws no MDP; the mentors' supports may differ (no stacking).
                knowledge=make_knowledge(m)._replace(support=None),
            )
            for m in mentor_domains
        ]
        mentors = jax.tree.map(lambda *xs: jnp.stack(xs), *per_mentor)
    return World(make_params(learner), make_knowledge(learner), mentors)


def split_run_key(world: World, key: jax.Array, num_steps: int):
    """A run key's three parts: the learner's environment uniforms `u` [N] (drawn from
    `key_env`), `key_mentor` and `key_agent` (paired seeds: every agent of a run key sees the
    same `u` and the same mentors)."""
    key_env, key_mentor, key_agent = jax.random.split(key, 3)
    u = jax.random.uniform(key_env, (num_steps,), world.knowledge.reward.dtype)
    return u, key_mentor, key_agent


def start_mentors(world: World, key_mentor: jax.Array, num_steps: int):
    """The mentors' part of a run's start: their Oracle states [J, ...] and their draws
    `(key_act [N, J], u [N, J])` from the run's `key_mentor` (see the module docstring);
    `(None, None)` without mentors."""
    mentors = world.mentors
    if mentors is None:
        return None, None

    def mentor_setup(mentor: Mentors, key: jax.Array):
        key_init, key_act, key_env = jax.random.split(key, 3)
        state = mentor.agent.init(key_init, mentor.knowledge)
        u = jax.random.uniform(key_env, (num_steps,), mentor.knowledge.reward.dtype)
        return state, jax.random.split(key_act, num_steps), u

    num_mentors = mentors.knowledge.start.shape[0]
    mentor_state, mentor_act_keys, mentor_u = jax.vmap(mentor_setup, out_axes=(0, 1, 1))(
        mentors, jax.random.split(key_mentor, num_mentors)
    )
    return mentor_state, (mentor_act_keys, mentor_u)


def step_mentors(world: World, draws: tuple | None, mentor_state, mentor_s: jax.Array):
    """One step of the mentors, as the learner sees it: `(mentor_t, mentor_slot,
    mentor_valid)` [J] of `Observation`, from the step's draws `(key_act [J], u [J])`
    (None without mentors) and the mentors' Oracle states and states `mentor_s [J]`."""
    knowledge = world.knowledge
    mentor_t, mentor_valid = mentor_s, jnp.zeros(mentor_s.shape, bool)
    if draws is not None:

        def mentor_step(mentor: Mentors, key: jax.Array, u: jax.Array, state, s: jax.Array):
            a = mentor.agent.act(key, state, mentor.knowledge, s)
            t = transition(u, EnvState(s), a, mentor.environment)[0]
            return t, ~mentor.knowledge.reset[s]

        mentor_t, mentor_valid = jax.vmap(mentor_step)(
            world.mentors, *draws, mentor_state, mentor_s
        )
        mentor_valid &= ~knowledge.reset[mentor_s]
    mentor_slot = jnp.argmax(knowledge.succ[mentor_s] == mentor_t[:, None], axis=-1)
    return mentor_t, mentor_slot.astype(jnp.int32), mentor_valid
