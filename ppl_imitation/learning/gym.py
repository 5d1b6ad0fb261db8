"""Every domain as a Gymnasium environment, optionally with the experiment's mentors beside it.

`import ppl_imitation` registers `ppl_imitation/<domain>-v0` for every name of
`domains.DOMAIN_NAMES`; `gymnasium.make(env_id, mentor=True, **domain_params)` builds a
`DomainEnv`. Observations are state indices (`Discrete(S)`), actions `Discrete(A)`, rewards
floats. The task is continuing (see `environment.py`): `terminated` is always False, and
episodes end only by a time limit (`gymnasium.make(..., max_episode_steps=N)`).

The environment is NumPy only: it steps the domain's arrays (`Domain.succ`, `probs`, `reward`,
`reset`, `start`) by the inverse CDF of one uniform per step, as `environment.transition`
does, and each mentor, an Oracle (greedy on the true Q values, ties broken uniformly, as
`agents.Oracle`), the same way in its own domain. The draws come from the environment's NumPy
generator (`reset(seed=...)`). Nothing of JAX is imported or run, so the environment may be
forked: `gymnasium.make_vec(..., vectorization_mode="async")` works with the default start
method.

A replay (`reset(options={"run_key": key})`) follows the harness's key schedule instead
(`harness.py`): its draws are made with JAX, for `FIRST_DRAWS` steps at reset and for twice as
many whenever the run gets past them (with `jax_threefry_partitionable`, the JAX default,
element `i` of `uniform(key, [n])` or `split(key, n)` does not depend on `n`), so that with
the actions of `harness.rollout(key, ...)` it gives that rollout's states, rewards and mentor
transitions exactly (docs/environments.md).
"""

import functools
from collections.abc import Sequence
from typing import NamedTuple

import gymnasium
import numpy as np

from ppl_imitation.learning import domains

# Steps of draws a replay makes at reset; a longer run redraws twice as many (one compile per
# size).
FIRST_DRAWS = 2**14

# `agents.base.TIE_RTOL` (not imported from there: that imports JAX): the Oracle ties the
# actions whose Q value is within `TIE_RTOL · |max|` of the largest.
TIE_RTOL = 1e-5

# The mentors' value iteration stops when no value moves by more than this, relative.
_VALUE_TOL = 1e-10


class _Dynamics(NamedTuple):
    """A domain's true dynamics, for stepping with NumPy.

    Fields:
        domain: the `Domain`.
        cdf: float64 [S, A, T], the cumulative probabilities over slots.
        last: [S, A], the last slot of positive probability.
    """

    domain: domains.Domain
    cdf: np.ndarray
    last: np.ndarray

    @classmethod
    def of(cls, domain: domains.Domain) -> "_Dynamics":
        last = domain.probs.shape[-1] - 1 - np.argmax(domain.probs[..., ::-1] > 0, axis=-1)
        return cls(domain, np.cumsum(domain.probs, axis=-1), last)

    def step(self, s: int, a: int, u: np.floating) -> tuple[int, int]:
        """`(slot, successor)` from `s` under `a` for the uniform `u` in [0, 1): the inverse
        CDF (`Σ_j [cdf[s, a, j] <= u]`, in `u`'s precision), never past the last slot of
        positive probability."""
        slot = min(np.count_nonzero(self.cdf[s, a].astype(u.dtype) <= u), self.last[s, a])
        return int(slot), int(self.domain.succ[s, slot])


class _Mentor(NamedTuple):
    """Fields: dynamics, the `_Dynamics` of its domain; greedy, bool [S, A], the actions the
    Oracle draws from uniformly in each state (`oracle_actions`)."""

    dynamics: _Dynamics
    greedy: np.ndarray


def oracle_actions(domain: domains.Domain) -> np.ndarray:
    """The Oracle's (`agents.Oracle`) choice in each state, bool [S, A]: the actions whose true
    Q value is within `TIE_RTOL · |max|` of the largest, from float64 value iteration."""
    values = np.zeros(domain.succ.shape[0])
    while True:
        target = domain.reward + domain.gamma * values[domain.succ]  # [S, T]
        q = np.einsum("sat,st->sa", domain.probs, target)
        previous, values = values, q.max(axis=1)
        if np.abs(values - previous).max() <= _VALUE_TOL * max(1.0, np.abs(values).max()):
            best = q.max(axis=1, keepdims=True)
            return q >= best - TIE_RTOL * np.abs(best)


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


@functools.cache
def _replay_draws():
    """The jitted `(world, run_key, n) -> (u [n], mentor_t [n, J])` of a harness run: the
    learner's uniforms and the mentors' successors, split as in the harness (imports JAX)."""
    import jax
    import jax.numpy as jnp

    from ppl_imitation.learning import world as worlds

    def draws(world: worlds.World, run_key: jax.Array, n: int):
        u, key_mentor, _ = worlds.split_run_key(world, run_key, n)
        mentor_state, mentor_draws = worlds.start_mentors(world, key_mentor, n)
        if mentor_state is None:
            return u, jnp.zeros((n, 0), jnp.int32)

        def step(mentor_s, step_draws):
            mentor_t = worlds.step_mentors(world, step_draws, mentor_state, mentor_s)[0]
            return mentor_t, mentor_t

        return u, jax.lax.scan(step, world.mentors.knowledge.start, mentor_draws)[1]

    return jax.jit(draws, static_argnums=2)


class _Replay:
    """The draws of the harness run `run_key` (a `jax.random.key`), made with JAX.

    Fields: u [n], the learner's uniforms; mentor_t [n, J], the mentors' successors.
    """

    def __init__(self, learner: domains.Domain, mentors: Sequence[domains.Domain], run_key):
        import jax

        from ppl_imitation.learning import world

        if not (
            isinstance(run_key, jax.Array)
            and jax.dtypes.issubdtype(run_key.dtype, jax.dtypes.prng_key)
            and run_key.shape == ()
        ):
            raise ValueError(f"reset: run_key must be one jax.random.key, got {run_key!r}")
        self._world = world.make_world(learner, mentors)
        self._run_key = run_key
        self._draw(FIRST_DRAWS)

    def _draw(self, n: int) -> None:
        self.u, self.mentor_t = map(np.asarray, _replay_draws()(self._world, self._run_key, n))

    def __getitem__(self, i: int) -> tuple[np.floating, np.ndarray]:
        """Step `i`'s `(u, mentor_t [J])`."""
        if i == len(self.u):
            self._draw(2 * i)
        return self.u[i], self.mentor_t[i].copy()


class DomainEnv(gymnasium.Env):
    """A domain of docs/domains.md as a continuing Gymnasium environment (NumPy only).

    Args:
        domain: a name of `domains.DOMAIN_NAMES`.
        mentor: False (no mentor), True (one Oracle in `domains.mentor_domain(domain)`, the
            experiments' mentor), or the mentors' domain names (one Oracle each, default
            parameters, as in the experiments).
        **params: the learner domain's parameters (`domains.make_domain`).

    With mentors, `info` of `reset` holds `mentor_s`, the mentors' start states [J], and
    `info` of each step each mentor's transition of that step, as the harness's
    `Observation` does, arrays [J]: `mentor_s`, `mentor_t`, `mentor_slot` (the slot of
    `mentor_t` in the learner's `succ[mentor_s]`) and `mentor_valid` (False when `mentor_s`
    is a reset state of the mentor's or the learner's domain). Every step's `info` also holds
    the learner's `slot` and `valid` (False when leaving a reset state).
    """

    metadata = {"render_modes": []}

    def __init__(self, domain: str, mentor: bool | str | Sequence[str] = False, **params):
        self.domain = domains.make_domain(domain, **params)
        self.mentor_domains = tuple(
            domains.make_domain(name) for name in _mentor_names(domain, mentor)
        )
        for m in self.mentor_domains:
            domains.check_mentor(self.domain, m)
        self._learner = _Dynamics.of(self.domain)
        self._mentors = tuple(
            _Mentor(_Dynamics.of(m), oracle_actions(m)) for m in self.mentor_domains
        )
        self._mentor_reset = np.array([m.reset for m in self.mentor_domains])  # [J, S]
        num_states, num_actions, _ = self.domain.probs.shape
        self.observation_space = gymnasium.spaces.Discrete(num_states)
        self.action_space = gymnasium.spaces.Discrete(num_actions)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start a run at the domain's start state, with mentors at theirs.

        The draws come from the environment's generator (seeded by `seed`), or replay the
        harness run `options["run_key"]` (a `jax.random.key`) when given.
        """
        super().reset(seed=seed)
        options = dict(options or {})
        run_key = options.pop("run_key", None)
        if options:
            raise ValueError(f"reset: unknown options {sorted(options)}; valid: ['run_key']")
        self._replay = (
            None if run_key is None else _Replay(self.domain, self.mentor_domains, run_key)
        )
        self._i = 0
        self._s = self.domain.start
        self._mentor_s = np.array([m.start for m in self.mentor_domains], np.int32)
        return self._s, ({"mentor_s": self._mentor_s.copy()} if self._mentors else {})

    def _mentor_step(self, mentor: _Mentor, s: int) -> int:
        """The successor of one Oracle step from `s`, drawn from the generator."""
        a = self.np_random.choice(np.flatnonzero(mentor.greedy[s]))
        return mentor.dynamics.step(s, a, np.float64(self.np_random.random()))[1]

    def step(self, action):
        """One step of the learner and of each mentor: `(obs, reward, False, False, info)`."""
        if not self.action_space.contains(action):
            raise ValueError(f"step: action must be in {self.action_space}, got {action!r}")
        s, mentor_s = self._s, self._mentor_s
        if self._replay is None:
            u = np.float64(self.np_random.random())
            mentor_t = np.array(
                [self._mentor_step(m, m_s) for m, m_s in zip(self._mentors, mentor_s, strict=True)],
                np.int32,
            )
        else:
            u, mentor_t = self._replay[self._i]
        slot, self._s = self._learner.step(s, int(action), u)
        info = {"slot": slot, "valid": not self.domain.reset[s]}
        if self._mentors:
            mentor_reset = self._mentor_reset[np.arange(len(mentor_s)), mentor_s]
            row = self.domain.succ[mentor_s]  # [J, T] the learner's slots at mentor_s
            info |= {
                "mentor_s": mentor_s,
                "mentor_t": mentor_t,
                "mentor_slot": np.argmax(row == mentor_t[:, None], axis=-1).astype(np.int32),
                "mentor_valid": ~(mentor_reset | self.domain.reset[mentor_s]),
            }
            self._mentor_s = mentor_t
        self._i += 1
        return self._s, float(self.domain.reward[s, slot]), False, False, info
