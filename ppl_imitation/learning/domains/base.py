"""The `Domain` record shared by every domain, and the helpers that build it (docs/domains.md §2).

Conventions: `S` states, `A` actions, `T` successor slots. Slot `j` of state `s` stands for
state `succ[s, j]`. The slots of a row hold distinct states, sorted, followed by padding
slots (`succ[s, j] = s`, prior 0, probability 0) up to the domain's `T`. A prior entry of 0
marks an unsupported slot. Grid domains use `x` left to right and `y` top to bottom
(`y = 0` is the top row); actions N, E, S, W are `0, 1, 2, 3`.
"""

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np


class GridLayout(NamedTuple):
    """What a renderer needs to draw a grid domain.

    Fields:
        width, height: the grid size in cells.
        walls: bool [height, width], True on walls.
        cell: int32 [S, 2], the `(x, y)` cell of each state.
        flags: int32 [S], bit mask of the flags held in each state (0 without flags).
        marks: named cells, e.g. `{"S": (0, 0), "G": (6, 0), "F1": (0, 5)}`.
    """

    width: int
    height: int
    walls: np.ndarray
    cell: np.ndarray
    flags: np.ndarray
    marks: Mapping[str, tuple[int, int]]


class Domain(NamedTuple):
    """A tabular MDP with known reward and a locally uniform Dirichlet prior.

    Fields:
        name: the domain's id (`DOMAIN_NAMES`).
        succ: int32 [S, T], the state of each successor slot.
        probs: float64 [S, A, T], the true dynamics over slots (rows sum to 1).
        reward: float64 [S, T], the known reward `r(s, succ[s, j])`.
        prior: float64 [S, A, T], the locally uniform Dirichlet prior at unit strength: 1
            on every supported slot, 0 on an unsupported one. It is the structure every
            learner is told; how strongly a learner believes it is the learner's own
            (its `prior_strength` setting scales it, docs/agents.md §3).
        reset: bool [S]. Acting in a reset state moves to `start` with probability 1 for
            every action, with the reward of the start slot. Its prior row is a point mass
            on the start slot, since resets are known to the agent.
        start: the start state.
        gamma: the discount.
        grid: the layout of a grid domain, None otherwise.
    """

    name: str
    succ: np.ndarray
    probs: np.ndarray
    reward: np.ndarray
    prior: np.ndarray
    reset: np.ndarray
    start: int
    gamma: float
    grid: GridLayout | None


def check_open_unit(name: str, value: float) -> float:
    """Return `value` as a float, or raise ValueError naming `name` unless 0 < value < 1."""
    if not 0.0 < value < 1.0:
        raise ValueError(f"{name} must lie in (0, 1), got {value!r}")
    return float(value)


def check_probability(name: str, value: float, *, upper: float = 1.0) -> float:
    """Return `value` as a float, or raise ValueError naming `name` unless 0 <= value <= upper."""
    if not 0.0 <= value <= upper:
        raise ValueError(f"{name} must lie in [0, {upper:g}], got {value!r}")
    return float(value)


def slot_domain(
    name: str,
    support: Sequence[Sequence[int]],
    dense_probs: np.ndarray,
    dense_reward: np.ndarray,
    reset: np.ndarray,
    start: int,
    gamma: float,
    grid: GridLayout | None = None,
) -> Domain:
    """Build a `Domain` from dense dynamics and the prior support of each state.

    Reset rows are overwritten here: every action moves to `start` with probability 1 and
    the prior is a point mass on the start slot, so `support` and `dense_probs` of a reset
    state are ignored.

    Args:
        support: for each state, the states its prior supports (any order, no repeats).
        dense_probs: float [S, A, S] true dynamics of the non-reset states.
        dense_reward: float [S, S] the reward `r(s, t)`.
        reset: bool [S] the reset states.
    """
    gamma = check_open_unit("gamma", gamma)
    reset = np.asarray(reset, dtype=bool)
    num_states, num_actions, _ = dense_probs.shape
    rows = [[start] if reset[s] else sorted(support[s]) for s in range(num_states)]
    num_slots = max(len(row) for row in rows)
    succ = np.repeat(np.arange(num_states, dtype=np.int32)[:, None], num_slots, axis=1)
    supported = np.zeros((num_states, num_slots), dtype=bool)
    for state, row in enumerate(rows):
        succ[state, : len(row)] = row
        supported[state, : len(row)] = True
    s = np.arange(num_states)[:, None, None]
    a = np.arange(num_actions)[None, :, None]
    probs = np.where(supported[:, None, :], dense_probs[s, a, succ[:, None, :]], 0.0)
    probs[reset] = np.where(supported[reset][:, None, :], 1.0, 0.0)
    missing = dense_probs[~reset].sum(axis=-1) - probs[~reset].sum(axis=-1)
    if np.abs(missing).max(initial=0.0) > 1e-12:
        raise ValueError(f"{name}: a true successor lies outside the prior support")
    reward = np.where(supported, dense_reward[s[:, :, 0], succ], 0.0)
    prior = np.where(supported[:, None, :], 1.0, 0.0) * np.ones((1, num_actions, 1))
    return Domain(name, succ, probs, reward, prior, reset, int(start), gamma, grid)  # field order


def dense_domain(
    name: str, dense_probs: np.ndarray, dense_reward: np.ndarray, gamma: float
) -> Domain:
    """A `slot_domain` whose prior supports every state at every state, with no reset
    states and the start at state 0 (Chain, Loop)."""
    num_states = dense_probs.shape[0]
    no_reset = np.zeros(num_states, dtype=bool)
    return slot_domain(
        name, [range(num_states)] * num_states, dense_probs, dense_reward, no_reset, 0, gamma
    )


def dense_transitions(domain: Domain) -> np.ndarray:
    """The true dynamics as a dense float64 [S, A, S] array (for checks only)."""
    num_states, num_actions, _ = domain.probs.shape
    dense = np.zeros((num_states, num_actions, num_states))
    s = np.arange(num_states)[:, None, None]
    a = np.arange(num_actions)[None, :, None]
    np.add.at(dense, (s, a, domain.succ[:, None, :]), domain.probs)
    return dense


def check_mentor(learner: Domain, mentor: Domain) -> None:
    """Raise `ValueError` unless `mentor` can be watched from `learner`: the same states, and
    every successor the mentor can reach from a state where its transitions count (not a
    reset state of either domain) a successor slot of the learner's row there."""
    if mentor.succ.shape[0] != learner.succ.shape[0]:
        raise ValueError(f"mentor domain {mentor.name!r} does not share the learner's states")
    reachable = (mentor.probs.max(axis=1) > 0) & ~(mentor.reset | learner.reset)[:, None]
    in_row = (mentor.succ[:, :, None] == learner.succ[:, None, :]).any(axis=-1)  # [S, T_m]
    missing = np.argwhere(reachable & ~in_row)
    if len(missing):
        s, j = missing[0]
        raise ValueError(
            f"mentor domain {mentor.name!r}: its successor {mentor.succ[s, j]} of state {s} is "
            f"not a successor slot of the learner's domain {learner.name!r} there"
        )
