"""Tutoring: a simulated student with forgetting (docs/domains.md §2; reconstructed).

`N` concepts (default 5), each at a memory level `k ∈ {0, .., L−1}` (default L = 3); state
`s = Σ_n k_n L^n`, so `S = L^N = 243` and the start (all 0) is state 0. Action `teach(i)`
(`a = i`): concept i goes up one level w.p. `learn` (stays at the top level); every other
concept j with `k_j > 0` independently drops one level w.p. `forget[k_j − 1]`. In the state
with every concept at the top level, every action gives reward 1 and resets to the start.
The prior of `s` supports every state whose concepts are each within ±1 of those of `s`
(`T = 3^N` at the state with every concept at a middle level).
"""

import numpy as np

from ppl_imitation.learning.domains.base import Domain, check_probability, slot_domain


def make_tutoring(
    *,
    num_concepts: int = 5,
    learn: float = 0.8,
    forget: tuple[float, ...] = (0.10, 0.05),
    gamma: float = 0.99,
) -> Domain:
    """Tutoring: S = 243, A = 5, T = 243 (defaults).

    Args:
        num_concepts: N, also the number of actions.
        learn: probability that the taught concept goes up one level.
        forget: drop probability of an untaught concept at each level 1..L−1 (so L =
            len(forget) + 1).
    """
    if not (isinstance(num_concepts, int) and num_concepts >= 1):
        raise ValueError(f"num_concepts must be an integer >= 1, got {num_concepts!r}")
    learn = check_probability("learn", learn)
    if len(forget) < 1:
        raise ValueError(f"forget must hold at least one probability, got {forget!r}")
    forget = np.array([check_probability("forget", p) for p in forget])
    num_levels = len(forget) + 1
    num_states = num_levels**num_concepts
    levels = np.array(np.unravel_index(np.arange(num_states), (num_levels,) * num_concepts))
    levels = levels[::-1].T  # [S, N], concept n is digit n (least significant first)

    # per-concept next-level distributions [S, A, N, L]
    k = levels[:, None, :]  # [S, 1, N]
    taught = (np.arange(num_concepts)[:, None] == np.arange(num_concepts)[None, :])[None]
    up = np.where(taught & (k < num_levels - 1), learn, 0.0)
    down = np.where(~taught & (k > 0), np.concatenate([[0.0], forget])[k], 0.0)
    level = np.arange(num_levels)
    concept_probs = (
        up[..., None] * (level == k[..., None] + 1)
        + down[..., None] * (level == k[..., None] - 1)
        + (1 - up - down)[..., None] * (level == k[..., None])
    )
    n = np.arange(num_concepts)
    dense_probs = np.prod(concept_probs[:, :, n, levels[:, n]], axis=-1)  # [S, A, S]

    near = (np.abs(levels[:, None, :] - levels[None, :, :]) <= 1).all(axis=-1)  # [S, S]
    reset = (levels == num_levels - 1).all(axis=-1)
    dense_reward = np.zeros((num_states, num_states))
    dense_reward[reset, 0] = 1.0
    return slot_domain(
        "tutoring",
        support=[np.flatnonzero(row) for row in near],
        dense_probs=dense_probs,
        dense_reward=dense_reward,
        reset=reset,
        start=0,
        gamma=gamma,
    )
