"""Slow, obviously-correct NumPy reference of the domains and the planners (tests only).

Domains are rebuilt from their description in docs/domains.md by plain loops, in dense form:
`probs [S, A, S]`, `reward [S, S]` (`r(s, t)`), `support [S, S]` (the prior's support; a reset
state supports only the start), with the package's state numbering (documented in each domain
module). Planners work on the slot form (`probs [S, A, T]`, `reward [S, T]`, `succ [S, T]`) with
explicit loops, in float64.
"""

import itertools
from typing import NamedTuple

import numpy as np

N, E, S, W = range(4)
STEP = {N: (0, -1), E: (1, 0), S: (0, 1), W: (-1, 0)}
PERPENDICULAR = {N: (E, W), S: (E, W), E: (N, S), W: (N, S)}


class DenseDomain(NamedTuple):
    """A domain in dense form, built by loops."""

    probs: np.ndarray  # [S, A, S]
    reward: np.ndarray  # [S, S]
    support: np.ndarray  # bool [S, S]
    reset: np.ndarray  # bool [S]
    start: int


# ---------------------------------------------------------------- domains


def loop() -> DenseDomain:
    """Loop: 0 -a-> 1 -> 2 -> 3 -> 4 -> 0 (reward 1); 0 -b-> 5 -b-> 6 -b-> 7 -b-> 8 -> 0 (2)."""
    probs = np.zeros((9, 2, 9))
    reward = np.zeros((9, 9))
    probs[0, 0, 1] = probs[0, 1, 5] = 1.0
    for s in (1, 2, 3):
        probs[s, :, s + 1] = 1.0
    probs[4, :, 0] = 1.0
    reward[4, 0] = 1.0
    for s in (5, 6, 7):
        probs[s, 1, s + 1] = 1.0
        probs[s, 0, 0] = 1.0
    probs[8, :, 0] = 1.0
    reward[8, 0] = 2.0
    return DenseDomain(probs, reward, np.ones((9, 9), dtype=bool), np.zeros(9, dtype=bool), 0)


def chain(slip=0.2) -> DenseDomain:
    """Chain: a forward (at 4: stay, reward 10), b back to 0 (reward 2); slip swaps them."""
    probs = np.zeros((5, 2, 5))
    reward = np.zeros((5, 5))
    for s in range(5):
        forward = min(s + 1, 4)
        for a, other in ((0, 1), (1, 0)):
            for effect, p in ((a, 1 - slip), (other, slip)):
                t = forward if effect == 0 else 0
                probs[s, a, t] += p
        reward[s, 0] = 2.0
    reward[4, 4] = 10.0
    return DenseDomain(probs, reward, np.ones((5, 5), dtype=bool), np.zeros(5, dtype=bool), 0)


FLAGWORLD_MAP = """
S # F . # . G
. # . . # . .
. . . . . . .
# # . . . # #
. . . . . . F
F . . . . . #
"""


def _grid_domain(
    rows, goal, flags, slip, south_only_in_first_column, reward_of, diagonal=False
) -> DenseDomain:
    """Grid dynamics by loops: state = flag set · C + free cell (cells numbered row by row).

    `diagonal`: four more actions NE, SE, SW, NW (`4 + d` moves by directions `d` and
    `d + 1 mod 4` at once, into a free cell, else stays; it slips to either part w.p. slip).
    """
    height, width = len(rows), len(rows[0])
    cells = [(x, y) for y in range(height) for x in range(width) if rows[y][x] != "#"]
    num_cells, num_subsets = len(cells), 2 ** len(flags)
    num_states = num_cells * num_subsets
    probs = np.zeros((num_states, 8 if diagonal else 4, num_states))
    reward = np.zeros((num_states, num_states))
    support = np.zeros((num_states, num_states), dtype=bool)
    reset = np.zeros(num_states, dtype=bool)

    def state(cell, held):
        for i, flag in enumerate(flags):
            if cell == flag:
                held |= 1 << i
        return held * num_cells + cells.index(cell)

    def move(cell, direction):
        x, y = cell
        dx, dy = STEP[direction]
        if direction == S and south_only_in_first_column and x != 0:
            return cell
        target = (x + dx, y + dy)
        if target not in cells:  # wall or off the grid
            return cell
        return target

    for held in range(num_subsets):
        for cell in cells:
            s = held * num_cells + cells.index(cell)
            if cell == goal:
                reset[s] = True
                probs[s, :, 0] = 1.0
                reward[s, 0] = reward_of(held)
                support[s, 0] = True
                continue
            for a in range(4):
                probs[s, a, state(move(cell, a), held)] += 1 - 2 * slip
                for b in PERPENDICULAR[a]:
                    probs[s, a, state(move(cell, b), held)] += slip
            for d in range(4 if diagonal else 0):
                (dx1, dy1), (dx2, dy2) = STEP[d], STEP[(d + 1) % 4]
                target = (cell[0] + dx1 + dx2, cell[1] + dy1 + dy2)
                target = target if target in cells else cell
                probs[s, 4 + d, state(target, held)] += 1 - 2 * slip
                for b in (d, (d + 1) % 4):
                    probs[s, 4 + d, state(move(cell, b), held)] += slip
            for other in cells:
                if abs(other[0] - cell[0]) <= 1 and abs(other[1] - cell[1]) <= 1:
                    support[s, state(other, held)] = True
    return DenseDomain(probs, reward, support, reset, 0)


def flagworld(goal=(6, 0), slip=0.05, diagonal=False) -> DenseDomain:
    """FlagWorld from the map of docs/domains.md §2.4; the goal pays the number of flags held."""
    rows = [line.split() for line in FLAGWORLD_MAP.strip().splitlines()]
    flags = ((0, 5), (2, 0), (6, 4))
    reward_of = lambda held: bin(held).count("1")  # noqa: E731
    return _grid_domain(rows, goal, flags, slip, False, reward_of, diagonal)


def nosouth(size=8, slip=0.05) -> DenseDomain:
    """No-South: open grid, south only in column 0, goal bottom right pays 1."""
    rows = [["."] * size for _ in range(size)]
    return _grid_domain(rows, (size - 1, size - 1), (), slip, True, lambda held: 1.0)


def tutoring(num_concepts=5, learn=0.8, forget=(0.10, 0.05)) -> DenseDomain:
    """Tutoring: teach(i) raises concept i w.p. `learn`; others at k > 0 drop w.p. forget[k-1]."""
    top = len(forget)
    levels = list(itertools.product(range(top + 1), repeat=num_concepts))

    def index(ks):
        return sum(k * (top + 1) ** n for n, k in enumerate(ks))

    num_states = len(levels)
    probs = np.zeros((num_states, num_concepts, num_states))
    reward = np.zeros((num_states, num_states))
    support = np.zeros((num_states, num_states), dtype=bool)
    reset = np.zeros(num_states, dtype=bool)
    for ks in levels:
        s = index(ks)
        if all(k == top for k in ks):
            reset[s] = True
            probs[s, :, 0] = 1.0
            reward[s, 0] = 1.0
            support[s, 0] = True
            continue
        for i in range(num_concepts):
            outcomes = []  # per concept: [(new level, probability)]
            for n, k in enumerate(ks):
                if n == i:
                    outcomes.append([(k + 1, learn), (k, 1 - learn)] if k < top else [(k, 1.0)])
                elif k > 0:
                    outcomes.append([(k - 1, forget[k - 1]), (k, 1 - forget[k - 1])])
                else:
                    outcomes.append([(k, 1.0)])
            for combination in itertools.product(*outcomes):
                new = tuple(level for level, _ in combination)
                probs[s, i, index(new)] += np.prod([p for _, p in combination])
        for other in levels:
            if all(abs(k - j) <= 1 for k, j in zip(ks, other, strict=True)):
                support[s, index(other)] = True
    return DenseDomain(probs, reward, support, reset, 0)


DOMAINS = {
    "loop": loop,
    "chain": chain,
    "flagworld": flagworld,
    "flagworld-moved-goal": lambda: flagworld(goal=(3, 5)),
    "flagworld-diagonal": lambda: flagworld(diagonal=True),
    "tutoring": tutoring,
    "nosouth": nosouth,
}


# ---------------------------------------------------------------- planners


def q_values(probs, reward, succ, values, gamma):
    """Q [S, A] by loops: Σ_j probs[s, a, j] (reward[s, j] + γ values[succ[s, j]])."""
    num_states, num_actions, num_slots = probs.shape
    q = np.zeros((num_states, num_actions))
    for s in range(num_states):
        for a in range(num_actions):
            for j in range(num_slots):
                q[s, a] += probs[s, a, j] * (reward[s, j] + gamma * values[succ[s, j]])
    return q


def bellman_sweep(probs, reward, succ, values, gamma):
    """One synchronous sweep V' [S] = max_a Q(s, a)."""
    return q_values(probs, reward, succ, values, gamma).max(axis=1)


def greedy_backup(probs, reward, succ, gamma):
    """backup(values, s) = max_a Σ_j probs[s, a, j] (reward[s, j] + γ values[succ[s, j]])."""

    def backup(values, s):
        return max(
            sum(
                probs[s, a, j] * (reward[s, j] + gamma * values[succ[s, j]])
                for j in range(probs.shape[2])
            )
            for a in range(probs.shape[1])
        )

    return backup


def prioritized_sweeping(backup, probs, succ, values, priority, s, num_backups, threshold):
    """Prioritized sweeping by loops; returns (values, priority, queued backups done)."""
    values = np.array(values, dtype=np.float64)
    priority = np.array(priority, dtype=np.float64)

    def back_up(s):
        new = backup(values, s)
        delta = abs(new - values[s])
        values[s] = new
        priority[s] = 0.0
        into_s = succ == s  # [S, T]: the slots that lead to s
        to_s = (probs * into_s[:, None, :]).sum(axis=2).max(axis=1)  # [S], most likely action
        predecessors = into_s.any(axis=1)
        priority[predecessors] = np.maximum(priority[predecessors], to_s[predecessors] * delta)

    back_up(s)
    done = 0
    for _ in range(num_backups):
        top = int(np.argmax(priority))
        if priority[top] <= threshold:
            break
        back_up(top)
        done += 1
    return values, priority, done


def policy_values(probs, reward, policy, gamma):
    """V_π [S] of a deterministic policy, dense form: solve (I − γ P_π) V = r_π."""
    num_states = probs.shape[0]
    chain_probs = probs[np.arange(num_states), policy]  # [S, S]
    expected_reward = (chain_probs * reward).sum(axis=1)
    return np.linalg.solve(np.eye(num_states) - gamma * chain_probs, expected_reward)


def policy_iteration(probs, reward, gamma):
    """Exact optimal (V [S], policy [S]) of a dense MDP by policy iteration."""
    num_states, num_actions, _ = probs.shape
    policy = np.zeros(num_states, dtype=int)
    while True:
        values = policy_values(probs, reward, policy, gamma)
        q = (probs * (reward[:, None, :] + gamma * values)).sum(axis=2)
        improved = np.where(
            q.max(axis=1) > q[np.arange(num_states), policy] + 1e-12, q.argmax(axis=1), policy
        )
        if np.array_equal(improved, policy):
            return values, policy
        policy = improved
