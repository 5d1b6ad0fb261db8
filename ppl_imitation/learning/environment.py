"""Every domain as a pure, jittable environment, in the style of gymnax.

    params = make_params(domain)                        # EnvParams, arrays only
    obs, state = reset(key, params)                     # the start state
    obs, state, reward, done, info = step(key, state, action, params)

`step` draws one uniform `u = uniform(key, [])` and calls `transition(u, state, action,
params)`, the deterministic inverse-CDF step that the harness (`harness.py`) calls with its
own draws made in bulk: `slot = Σ_j [cdf[s, a, j] <= u]`, `s' = succ[s, slot]`,
`r = reward[s, slot]`. The observation is the state index. Everything works under `jax.jit`
and `jax.vmap` (batch states, actions, keys or params).

The task is continuing (docs/domains.md): acting in a reset state moves to `start` as part of
the dynamics, so `done` is always False and `info["valid"]` is False for that step (a move
back to the start is not a transition of the domain's model). Episodes end only by a time
limit the caller imposes.

`step` and `transition` do not check their arguments (the harness runs `transition` in its
`lax.scan` at no extra cost): an action outside `[0, A)` indexes as JAX does, clamped (`5` on
FlagWorld's 4 actions steps as action 3) or counted from the end (`-1` as action 3).
`Environment` is the same environment as an object, gymnax's interface (`default_params`,
`num_actions`, `action_space`, `observation_space`, `reset`, `step`), whose `step` checks the
action and the state: eagerly it raises `ValueError`, under `jax.jit` it adds
`checkify.check`s, raised as `ValueError` by `raising` (`posterior.raising`):

    env = Environment("flagworld")
    step = raising(jax.jit(env.step))                   # ValueError for action 5 or -1
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import checkify

from ppl_imitation.inference.posterior import raising
from ppl_imitation.learning.domains import Domain, make_domain

__all__ = [
    "Discrete",
    "EnvParams",
    "EnvState",
    "Environment",
    "make_params",
    "raising",
    "reset",
    "step",
    "transition",
]


class EnvParams(NamedTuple):
    """The true dynamics of a domain, for stepping.

    Fields:
        succ: int32 [S, T], the state of each successor slot.
        cdf: [S, A, T] cumulative probabilities over slots, set to 2 from the last slot of
            positive probability on (so that a uniform draw never lands past it).
        reward: [S, T], the reward of each slot.
        reset: bool [S], the reset states.
        start: int32 [], the start state.
    """

    succ: jax.Array
    cdf: jax.Array
    reward: jax.Array
    reset: jax.Array
    start: jax.Array


class EnvState(NamedTuple):
    """Fields: s: int32 [], the current state."""

    s: jax.Array


def make_params(domain: Domain) -> EnvParams:
    """The `EnvParams` of a domain (float32 unless `JAX_ENABLE_X64=1`)."""
    cdf = np.cumsum(domain.probs, axis=-1)
    last = domain.probs.shape[-1] - 1 - np.argmax(domain.probs[..., ::-1] > 0, axis=-1)
    cdf[np.arange(cdf.shape[-1]) >= last[..., None]] = 2.0
    dtype = jnp.result_type(float)
    return EnvParams(
        succ=jnp.asarray(domain.succ, jnp.int32),
        cdf=jnp.asarray(cdf, dtype),
        reward=jnp.asarray(domain.reward, dtype),
        reset=jnp.asarray(domain.reset, bool),
        start=jnp.asarray(domain.start, jnp.int32),
    )


def reset(key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
    """The start of a run: `(obs, state)` at `params.start` (deterministic; `key` is unused)."""
    state = EnvState(s=params.start)
    return state.s, state


def transition(u: jax.Array, state: EnvState, action: jax.Array, params: EnvParams):
    """The step from `state` under `action` for the uniform draw `u` in [0, 1).

    Returns:
        `(obs, state, reward, done, info)`: obs int32 [] the successor, reward [], done
        bool [] (always False), info `{"slot": int32 [] the successor's slot in
        succ[s], "valid": bool [] False when s is a reset state}`.
    """
    s = state.s
    slot = jnp.sum(params.cdf[s, action] <= u).astype(jnp.int32)
    t = params.succ[s, slot]
    info = {"slot": slot, "valid": ~params.reset[s]}
    return t, EnvState(s=t), params.reward[s, slot], jnp.zeros((), bool), info


def step(key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams):
    """One step with a fresh draw `u = uniform(key, [])`: see `transition` for the returns.

    Unchecked, as `transition`: `Environment.step` is the checked step.
    """
    return transition(jax.random.uniform(key, (), params.cdf.dtype), state, action, params)


class Discrete(NamedTuple):
    """gymnax's discrete space `{0, ..., n - 1}`, sampled with a JAX key (so under `jax.jit`
    and `jax.vmap`, which `gymnasium.spaces.Discrete`'s NumPy generator is not).

    Fields: n: int, the number of elements.
    """

    n: int

    @property
    def shape(self) -> tuple[int, ...]:
        return ()

    @property
    def dtype(self):
        return jnp.int32

    def sample(self, key: jax.Array) -> jax.Array:
        """One element, int32 [], uniformly."""
        return jax.random.randint(key, (), 0, self.n, jnp.int32)

    def contains(self, x) -> jax.Array:
        """bool []: whether `x` is an integer in `[0, n)` (False for other dtypes)."""
        x = jnp.asarray(x)
        if not jnp.issubdtype(x.dtype, jnp.integer):
            return jnp.zeros((), bool)
        return (x >= 0) & (x < self.n)


def _check(name: str, x: jax.Array, n: int) -> None:
    """Check that `x` is a scalar integer in `[0, n)`: the dtype and shape now (`ValueError`),
    the value now when concrete (`ValueError`), else by `checkify.check` (for `raising`)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.integer) or x.shape != ():
        raise ValueError(f"step: {name} must be a scalar integer, got {x.dtype}{list(x.shape)}")
    message = f"step: {name} must be in [0, {n}), got {{}}"
    if isinstance(x, jax.core.Tracer):
        checkify.check((x >= 0) & (x < n), message, x)
    elif not 0 <= int(x) < n:
        raise ValueError(message.format(int(x)))


class Environment:
    """A domain as a gymnax-style environment: methods over the module's functions.

    Args:
        domain: a `Domain`, or a name of `domains.DOMAIN_NAMES`.
        **domain_params: with a name, the domain's parameters (`domains.make_domain`).

    `params` of every method defaults to `default_params`, `make_params(domain)`. `step`
    checks that `action` is an integer in `[0, num_actions)` and `state.s` one in `[0, S)`:
    on concrete arguments it raises `ValueError`; traced (`jax.jit`, `jax.vmap`, `lax.scan`)
    it adds `checkify.check`s, so wrap the outermost function in `raising` (or
    `checkify.checkify`), as with `posterior.checked`; without it JAX refuses to stage the
    checks. `done` is always False (a continuing task), so there is no automatic reset.

    >>> env = Environment("flagworld")
    >>> env.num_actions, env.observation_space(env.default_params).n
    (4, 264)
    >>> obs, state = env.reset(jax.random.key(0))
    >>> step = raising(jax.jit(env.step))
    >>> obs, state, reward, done, info = step(jax.random.key(1), state, 1)
    >>> step(jax.random.key(1), state, 5)
    Traceback (most recent call last):
    ValueError: step: action must be in [0, 4), got 5
    """

    def __init__(self, domain: Domain | str, **domain_params):
        if isinstance(domain, str):
            domain = make_domain(domain, **domain_params)
        elif domain_params:
            raise ValueError(f"domain_params: only with a domain name, got {domain_params}")
        self.domain = domain
        self._default_params = make_params(domain)

    def __repr__(self) -> str:
        return f"Environment({self.domain.name!r})"

    @property
    def name(self) -> str:
        """The domain's name."""
        return self.domain.name

    @property
    def default_params(self) -> EnvParams:
        """The domain's true dynamics, `make_params(domain)`."""
        return self._default_params

    @property
    def num_actions(self) -> int:
        """A, the number of actions."""
        return self.domain.probs.shape[1]

    def action_space(self, params: EnvParams | None = None) -> Discrete:
        """`Discrete(A)`."""
        return Discrete((self.default_params if params is None else params).cdf.shape[1])

    def observation_space(self, params: EnvParams | None = None) -> Discrete:
        """`Discrete(S)`: observations are state indices."""
        return Discrete((self.default_params if params is None else params).succ.shape[0])

    def reset(self, key: jax.Array, params: EnvParams | None = None):
        """`(obs, state)` at the start state: the module's `reset`."""
        return reset(key, self.default_params if params is None else params)

    def step(self, key: jax.Array, state: EnvState, action, params: EnvParams | None = None):
        """The module's `step`, with the checks of the class docstring."""
        params = self.default_params if params is None else params
        _check("action", action, params.cdf.shape[1])
        _check("state.s", state.s, params.succ.shape[0])
        return step(key, state, action, params)
