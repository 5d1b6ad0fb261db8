"""Every domain as a Gymnasium environment, optionally with the experiment's mentors beside it.

`import ppl_imitation` registers `ppl_imitation/<domain>-v0` for every name of
`domains.DOMAIN_NAMES`; `gymnasium.make(env_id, mentor=True, **domain_params)` builds a
`DomainEnv`. Observations are state indices (`Discrete(S)`), actions `Discrete(A)`, rewards
floats. The task is continuing (see `environment.py`): `terminated` is always False, and
episodes end only by a time limit (`gymnasium.make(..., max_episode_steps=N)`).

A run follows the harness's key schedule (`harness.py`): the run key splits into
`key_env, key_mentor, key_agent`, the learner's `i`-th step uses `uniform(key_env, [N])[i]`
and mentor `j` acts and steps on its own keys, as in the harness, so that
`reset(options={"run_key": key})` followed by the actions of `harness.rollout(key, ...)`
gives that rollout's states, rewards and mentor transitions exactly (docs/environments.md).
The draws are made for `FIRST_DRAWS` steps at reset and for twice as many whenever a run
gets past them: with `jax_threefry_partitionable` (the JAX default) element `i` of
`uniform(key, [n])` or `split(key, n)` does not depend on `n`.
"""

import functools
from collections.abc import Sequence
from typing import NamedTuple

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation import domains, environment, harness

# Steps of draws made at reset; a longer run redraws twice as many (one compile per size).
FIRST_DRAWS = 2**14


class Draws(NamedTuple):
    """The first `n` steps' draws of a run, as the harness makes them.

    Fields:
        u: [n] the learner's uniforms.
        mentor_key: [J, n] the mentors' action keys.
        mentor_u: [J, n] the mentors' uniforms.
    """

    u: jax.Array
    mentor_key: jax.Array
    mentor_u: jax.Array


@jax.jit
def _start(world: harness.World, run_key: jax.Array):
    """`key_env`, the mentors' `(key_init, key_act, key_env)` [J, 3] and their Oracle states
    [J, ...] (None without mentors) of the run `run_key`, split as in the harness."""
    key_env, key_mentor, _ = jax.random.split(run_key, 3)
    if world.mentors is None:
        return key_env, jax.random.split(key_mentor, (0, 3)), None
    mentors = world.mentors
    num_mentors = mentors.knowledge.start.shape[0]
    mentor_keys = jax.vmap(lambda key: jax.random.split(key, 3))(
        jax.random.split(key_mentor, num_mentors)
    )
    mentor_state = jax.vmap(lambda m, key: m.agent.init(key, m.knowledge))(
        mentors, mentor_keys[:, 0]
    )
    return key_env, mentor_keys, mentor_state


@functools.partial(jax.jit, static_argnums=2)
def _draws(key_env: jax.Array, mentor_keys: jax.Array, n: int) -> Draws:
    """The `Draws` of the first `n` steps (a prefix of any longer run's draws)."""
    dtype = jnp.result_type(float)
    return Draws(
        u=jax.random.uniform(key_env, (n,), dtype),
        mentor_key=jax.vmap(lambda key: jax.random.split(key, n))(mentor_keys[:, 1]),
        mentor_u=jax.vmap(lambda key: jax.random.uniform(key, (n,), dtype))(mentor_keys[:, 2]),
    )


@jax.jit
def _step(world: harness.World, draws: Draws, i, s, a, mentor_s, mentor_state):
    """Step `i` of a run: the learner's `(t, r, slot, valid)` and, with mentors, their
    `(mentor_t, mentor_slot, mentor_valid)` [J] as in the harness's `Observation`."""
    state = environment.EnvState(s)
    t, _, r, _, info = environment.transition(draws.u[i], state, a, world.environment)
    learner = (t, r, info["slot"], info["valid"])
    if world.mentors is None:
        return learner, ()

    def mentor_step(mentor: harness.Mentors, key, u, oracle_state, m_s):
        m_a = mentor.agent.act(key, oracle_state, mentor.knowledge, m_s)
        m_t, _, _, _, m_info = environment.transition(
            u, environment.EnvState(m_s), m_a, mentor.environment
        )
        return m_t, m_info["valid"]

    mentor_t, mentor_valid = jax.vmap(mentor_step)(
        world.mentors, draws.mentor_key[:, i], draws.mentor_u[:, i], mentor_state, mentor_s
    )
    knowledge = world.knowledge
    mentor_valid &= ~knowledge.reset[mentor_s]
    mentor_slot = jnp.argmax(knowledge.succ[mentor_s] == mentor_t[:, None], axis=-1)
    return learner, (mentor_t, mentor_slot.astype(jnp.int32), mentor_valid)


def _mentor_names(domain: str, mentor: bool | str | Sequence[str]) -> tuple[str, ...]:
    """The mentors' domain names of `DomainEnv`'s `mentor` argument."""
    if mentor is True:
        return (domains.mentor_domain(domain),)
    if mentor is False:
        return ()
    if isinstance(mentor, str):
        return (mentor,)
    if isinstance(mentor, Sequence) and all(isinstance(name, str) for name in mentor):
        return tuple(mentor)
    raise ValueError(
        f"mentor: expected True, False, a domain name or a sequence of them, got {mentor!r}"
    )


class DomainEnv(gymnasium.Env):
    """A domain of docs/domains.md as a continuing Gymnasium environment.

    Args:
        domain: a name of `domains.DOMAIN_NAMES`.
        mentor: False (no mentor), True (one Oracle in `domains.mentor_domain(domain)`, the
            experiments' mentor), or the mentors' domain names (one Oracle each, default
            parameters, as in the experiments).
        **params: the learner domain's parameters (`domains.make_domain`).

    With mentors, `info` of each step holds each mentor's transition of that step, as the
    harness's `Observation` does, arrays [J]: `mentor_s`, `mentor_t`, `mentor_slot` (the
    slot of `mentor_t` in the learner's `succ[mentor_s]`) and `mentor_valid` (False when
    `mentor_s` is a reset state of the mentor's or the learner's domain). Every step's
    `info` also holds the learner's `slot` and `valid` (False when leaving a reset state).
    """

    metadata = {"render_modes": []}

    def __init__(self, domain: str, mentor: bool | str | Sequence[str] = False, **params):
        self.domain = domains.make_domain(domain, **params)
        self.mentor_domains = tuple(
            domains.make_domain(name) for name in _mentor_names(domain, mentor)
        )
        self._world = harness.make_world(self.domain, self.mentor_domains)
        num_states, num_actions, _ = self.domain.probs.shape
        self.observation_space = gymnasium.spaces.Discrete(num_states)
        self.action_space = gymnasium.spaces.Discrete(num_actions)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a run at the domain's start state, with mentors at theirs.

        The run key is `options["run_key"]` (a `jax.random.key`) when given, else drawn
        from the environment's generator (seeded by `seed`).
        """
        super().reset(seed=seed)
        options = dict(options or {})
        run_key = options.pop("run_key", None)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)}; valid: ['run_key']")
        if run_key is None:
            run_key = jax.random.key(int(self.np_random.integers(2**32)))
        if not (
            isinstance(run_key, jax.Array)
            and jax.dtypes.issubdtype(run_key.dtype, jax.dtypes.prng_key)
            and run_key.shape == ()
        ):
            raise ValueError(f"reset: run_key must be one jax.random.key, got {run_key!r}")
        self._key_env, self._mentor_keys, self._mentor_state = _start(self._world, run_key)
        self._draws = _draws(self._key_env, self._mentor_keys, FIRST_DRAWS)
        self._i = 0
        self._s = self.domain.start
        self._mentor_s = (
            np.asarray(self._world.mentors.knowledge.start) if self.mentor_domains else None
        )
        return self._s, {}

    def step(self, action):
        """One step of the learner and of each mentor: `(obs, reward, False, False, info)`."""
        if not self.action_space.contains(action):
            raise ValueError(f"step: action must be in {self.action_space}, got {action!r}")
        if self._i == self._draws.u.shape[0]:
            self._draws = _draws(self._key_env, self._mentor_keys, 2 * self._i)
        learner, mentors = jax.device_get(
            _step(
                self._world,
                self._draws,
                self._i,
                np.int32(self._s),
                np.int32(action),
                self._mentor_s,
                self._mentor_state,
            )
        )
        t, r, slot, valid = learner
        info = {"slot": int(slot), "valid": bool(valid)}
        if mentors:
            mentor_t, mentor_slot, mentor_valid = mentors
            info |= {
                "mentor_s": self._mentor_s.copy(),
                "mentor_t": mentor_t,
                "mentor_slot": mentor_slot,
                "mentor_valid": mentor_valid,
            }
            self._mentor_s = mentor_t
        self._i += 1
        self._s = int(t)
        return self._s, float(r), False, False, info
