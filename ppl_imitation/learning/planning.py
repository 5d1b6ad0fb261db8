"""Planners over the successor-slot form: value iteration, Bellman sweeps, prioritized sweeping.

Conventions: `probs [S, A, T]` dynamics over slots, `reward [S, T]` the reward
`r(s, succ[s, j])`, `succ [S, T]` the state of each slot, `values [S]`. The JAX functions are
pure and jittable and compute in the dtype of their inputs (float32 unless
`JAX_ENABLE_X64=1`). `predecessors`, `expected_rewards` and `average_reward_per_step` are NumPy,
run once per domain or in checks. Greedy ties go to the lowest action index (`argmax`).
"""

import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ppl_imitation.learning.domains.base import Domain, dense_transitions


def q_values(probs, reward, succ, values, gamma) -> jax.Array:
    """Q [S, A]: `Q[s, a] = Σ_j probs[s, a, j] (reward[s, j] + γ values[succ[s, j]])`."""
    return jnp.einsum("sat,st->sa", probs, reward + gamma * values[succ])


def state_q_values(probs, reward, succ, values, gamma, s) -> jax.Array:
    """Q [A] of the single state `s` (the row `s` of `q_values`)."""
    probs, reward, succ = jnp.asarray(probs), jnp.asarray(reward), jnp.asarray(succ)
    return probs[s] @ (reward[s] + gamma * values[succ[s]])


def greedy_backup(probs, reward, succ, gamma) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """The standard backup `backup(values, s) = max_a Q(s, a)`, for `prioritized_sweeping`."""

    def backup(values, s):
        return jnp.max(state_q_values(probs, reward, succ, values, gamma, s))

    return backup


def bellman_sweep(probs, reward, succ, values, gamma) -> jax.Array:
    """One synchronous Bellman optimality sweep: V' [S] = max_a Q(s, a)."""
    return jnp.max(q_values(probs, reward, succ, values, gamma), axis=-1)


def bellman_sweeps(probs, reward, succ, values, gamma, num_sweeps: int) -> jax.Array:
    """`values [S]` after `num_sweeps` (static) synchronous Bellman sweeps (`bellman_sweep`)."""

    def body(_, values):
        return bellman_sweep(probs, reward, succ, values, gamma)

    return lax.fori_loop(0, num_sweeps, body, values)


def value_iteration(
    probs, reward, succ, gamma, *, tol: float = 1e-6, max_iters: int = 100_000
) -> tuple[jax.Array, jax.Array]:
    """Synchronous value iteration from V = 0.

    Stops when `max_s |V'(s) − V(s)| <= tol · max(1, max_s |V'(s)|)` (relative, so that it
    terminates in float32 whatever the scale of the values) or after `max_iters` sweeps.

    Returns:
        V [S] and Q [S, A] of the last sweep.
    """
    probs, reward = jnp.asarray(probs), jnp.asarray(reward)
    values = jnp.zeros(probs.shape[0], dtype=jnp.result_type(probs, reward))

    def cond(carry):
        _, delta, scale, i = carry
        return (delta > tol * scale) & (i < max_iters)

    def body(carry):
        values, _, _, i = carry
        new = bellman_sweep(probs, reward, succ, values, gamma)
        delta = jnp.max(jnp.abs(new - values))
        return new, delta, jnp.maximum(1.0, jnp.max(jnp.abs(new))), i + 1

    inf = jnp.asarray(jnp.inf, values.dtype)
    init = (values, inf, jnp.ones((), values.dtype), 0)
    values, _, _, _ = lax.while_loop(cond, body, init)
    return values, q_values(probs, reward, succ, values, gamma)


class Predecessors(NamedTuple):
    """Who can move into each state, built once per domain by `predecessors`.

    Fields:
        state: int32 [S, K], predecessor `p` of `s` (padding: 0, with `valid` False).
        slot: int32 [S, K], the slot `j` of `p` with `succ[p, j] == s`.
        valid: bool [S, K].
    """

    state: np.ndarray
    slot: np.ndarray
    valid: np.ndarray


def predecessors(succ: np.ndarray) -> Predecessors:
    """The predecessor table of a successor table `succ [S, T]` (NumPy).

    Each pair `(p, s)` appears once, with the first slot `j` of `p` holding `s`, so the
    padding slots of `p` (which repeat `p` after its real slots) are skipped. `K` is the
    largest number of predecessors of a state.
    """
    succ = np.asarray(succ)
    lists: list[list[tuple[int, int]]] = [[] for _ in range(succ.shape[0])]
    for p, row in enumerate(succ):
        _, first = np.unique(row, return_index=True)
        for j in first:
            lists[row[j]].append((p, int(j)))
    num_preds = max(len(pairs) for pairs in lists)
    state = np.zeros((len(lists), num_preds), dtype=np.int32)
    slot = np.zeros((len(lists), num_preds), dtype=np.int32)
    valid = np.zeros((len(lists), num_preds), dtype=bool)
    for s, pairs in enumerate(lists):
        for k, (p, j) in enumerate(pairs):
            state[s, k], slot[s, k], valid[s, k] = p, j, True
    return Predecessors(state=state, slot=slot, valid=valid)


class SweepState(NamedTuple):
    """The carry of prioritized sweeping.

    Fields:
        values: [S] the value estimate.
        priority: [S] the queue (0 = not queued).
    """

    values: jax.Array
    priority: jax.Array


def _reach(probs, p, j) -> jax.Array:
    """`max_r probs[p, r, j]` over the rows of `probs` (an `[S, R, T]` array, or a tuple of
    such blocks whose rows together are the rows), read at `p, j` only."""
    blocks = probs if isinstance(probs, tuple) else (probs,)
    return functools.reduce(jnp.maximum, [jnp.max(b[p, :, j], axis=-1) for b in blocks])


def _backup_and_push(backup, probs, preds, state: SweepState, s, active=True) -> SweepState:
    """Back up `s`, dequeue it, and queue each predecessor p with `max_r probs[p, r, j] |ΔV(s)|`.

    Where `active` is False nothing changes (written into the scatters, so that no copy of
    the whole state is selected).
    """
    new_value = backup(state.values, s)
    delta = jnp.where(active, jnp.abs(new_value - state.values[s]), 0.0)
    p, j = preds.state[s], preds.slot[s]
    push = jnp.where(preds.valid[s], _reach(probs, p, j) * delta, 0.0)
    dequeued = jnp.where(active, 0.0, state.priority[s])
    # Priorities are >= 0, so an inactive push of 0 leaves them as they are.
    priority = state.priority.at[s].set(dequeued).at[p].max(push.astype(state.priority.dtype))
    values = state.values.at[s].set(jnp.where(active, new_value, state.values[s]))
    return SweepState(values=values, priority=priority)


_SAME_WIDTH_INT = {2: jnp.int16, 4: jnp.int32, 8: jnp.int64}  # by itemsize, for bitcasts


def highest_priority(priority: jax.Array) -> jax.Array:
    """The index of the largest entry of `priority [S]` (entries >= 0), the lowest among
    ties: `jnp.argmax(priority)` for such queues, computed as two plain reductions.

    XLA on CPU lowers `argmax` to a reduction over (value, index) pairs that is several
    times slower than a `max`; priorities are non-negative floats, whose bit patterns read
    as signed integers are ordered as the values, so the max runs over integers, and the
    index is the smallest position holding it.
    """
    bits = lax.bitcast_convert_type(priority, _SAME_WIDTH_INT[priority.dtype.itemsize])
    top = jnp.max(bits)
    positions = lax.iota(jnp.int32, priority.shape[0])
    return jnp.min(jnp.where(bits == top, positions, priority.shape[0]))


def prioritized_sweeping(
    backup: Callable[[jax.Array, jax.Array], jax.Array],
    probs,
    preds: Predecessors,
    sweep_state: SweepState,
    s,
    *,
    num_backups: int,
    threshold: float,
) -> tuple[SweepState, jax.Array]:
    """Prioritized sweeping (Moore & Atkeson 1993) after a real transition from `s`.

    Backs up `s`, queues its predecessors, then `num_backups` times: pops the state of
    highest priority (lowest index among ties) and backs it up if its priority exceeds
    `threshold` (otherwise a no-op). A backed-up state's priority is reset to 0 before its
    predecessors are queued (a self-loop can queue it again); queuing keeps the larger
    priority.

    Args:
        backup: `backup(values, s) -> scalar`, the new value of `s` (e.g. `greedy_backup`).
        probs: [S, R, T] the rows through which `backup` reads each state's successors (the
            model's actions for `greedy_backup`), used for the priorities; or a tuple of
            such blocks, so that rows kept apart need not be joined into one array.
        preds: the predecessor table of the domain's `succ`.
        sweep_state: values [S] and priority [S].
        s: the state just left.
        num_backups: the budget of queued backups (static).
        threshold: the smallest priority that is backed up.

    Returns:
        The new `SweepState` and the number of queued backups done (0..num_backups), not
        counting the backup of `s`.
    """
    probs = tuple(map(jnp.asarray, probs)) if isinstance(probs, tuple) else jnp.asarray(probs)
    preds = Predecessors(*(jnp.asarray(x) for x in preds))
    sweep_state = _backup_and_push(backup, probs, preds, sweep_state, s)

    def body(_, carry):
        state, num_done = carry
        top = highest_priority(state.priority)
        active = state.priority[top] > threshold
        state = _backup_and_push(backup, probs, preds, state, top, active)
        return state, num_done + active.astype(jnp.int32)

    return lax.fori_loop(0, num_backups, body, (sweep_state, jnp.zeros((), jnp.int32)))


def _policy_chain(domain: Domain, policy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The chain `[S, S]` and expected reward per step `[S]` of `policy`: actions `[S]`, or
    action probabilities `[S, A]` (rows summing to 1)."""
    policy = np.asarray(policy)
    num_states, num_actions, _ = domain.probs.shape
    if policy.ndim == 1:
        policy = np.eye(num_actions)[policy]
    if policy.shape != (num_states, num_actions) or not np.allclose(policy.sum(-1), 1.0):
        raise ValueError(
            f"policy: expected actions [{num_states}] or probabilities [{num_states}, "
            f"{num_actions}] with rows summing to 1, got shape {policy.shape}"
        )
    chain = np.einsum("sa,sat->st", policy, dense_transitions(domain))
    reward = np.einsum("sa,sat,st->s", policy, domain.probs, domain.reward)
    return chain, reward


def expected_rewards(domain: Domain, policy: np.ndarray, steps: int) -> np.ndarray:
    """Exact expected reward at each of the first `steps` steps `[steps]` of `policy`
    (`_policy_chain`'s forms) from `domain.start` (NumPy, float64): the start's occupancy
    pushed through the policy's chain, step by step."""
    chain, reward = _policy_chain(domain, policy)
    occupancy = np.eye(chain.shape[0])[domain.start]
    out = np.empty(steps)
    for t in range(steps):
        out[t] = occupancy @ reward
        occupancy = occupancy @ chain
    return out


def average_reward_per_step(domain: Domain, policy: np.ndarray) -> float:
    """Exact long-run reward per step of a policy from `domain.start` (NumPy): actions `[S]`,
    or action probabilities `[S, A]`.

    Uses the stationary distribution of the policy's chain on the states reachable from the
    start; raises ValueError if that chain has more than one recurrent class.
    """
    chain, reward = _policy_chain(domain, policy)
    num_states = chain.shape[0]
    reachable = np.zeros(num_states, dtype=bool)
    reachable[domain.start] = True
    frontier = reachable.copy()
    while frontier.any():
        frontier = (chain[frontier].sum(axis=0) > 0) & ~reachable
        reachable |= frontier
    sub = chain[np.ix_(reachable, reachable)]
    n = sub.shape[0]
    system = np.vstack([sub.T - np.eye(n), np.ones((1, n))])
    if np.linalg.matrix_rank(system) < n:
        raise ValueError("the policy's chain from the start has several recurrent classes")
    rhs = np.zeros(n + 1)
    rhs[-1] = 1.0
    stationary = np.linalg.lstsq(system, rhs, rcond=None)[0]
    return float(stationary @ reward[reachable])
