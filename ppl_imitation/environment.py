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
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ppl_imitation.domains import Domain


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
    """One step with a fresh draw `u = uniform(key, [])`: see `transition` for the returns."""
    return transition(jax.random.uniform(key, (), params.cdf.dtype), state, action, params)
