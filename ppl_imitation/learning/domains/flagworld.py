"""FlagWorld (Dearden, Friedman & Andre 1999), and its moved-goal variant (docs/domains.md §2).

The map (x = 0..6 left to right, y = 0..5 top to bottom) is `MAP`: start S (0, 0), flags
F1 (0, 5), F2 (2, 0), F3 (6, 4) (bits 0, 1, 2), walls `#`. State `s = f · C + c` for free
cell `c` (numbered row by row, `C = 33`) and flag set `f` (bit mask), so `S = 264` and the
start (S, no flags) is state 0. Entering a flag cell sets its bit. In the goal cell every
action gives reward = number of flags held and resets to the start. The prior of `(c, f)`
supports `(c', f | bit(c'))` for the free cells `c'` of the 3×3 block around `c` (`T = 9`).
With `reward_on_arrival` (a reconstructed choice made otherwise, for the sensitivity table)
the move into the goal gives that reward and lands on the start at once: a goal state is
never entered, and every lap is one step shorter.

`flagworld` has the goal G1 = (6, 0); `flagworld-moved-goal` the learner's goal G2
(reconstructed: (3, 5)), where G1 is an ordinary cell. Both share the state indexing, so
the mentor's transitions in `flagworld` are transitions between the learner's states.
`flagworld-diagonal` (beyond the paper, docs/model.md §1.3) is G1's FlagWorld for an agent that can
also move diagonally (`A = 8`): a heterogeneous mentor, whose diagonal moves no N/E/S/W
learner can make. Its slots and prior are `flagworld`'s (the diagonal neighbours are in
the 3×3 block already).
"""

import numpy as np

from ppl_imitation.learning.domains.base import (
    Domain,
    GridLayout,
    check_probability,
    slot_domain,
)
from ppl_imitation.learning.domains.grid import (
    block_neighbours,
    cell_moves,
    diagonal_dynamics,
    free_cells,
    slip_dynamics,
)

MAP = [
    "S#F.#.G",
    ".#..#..",
    ".......",
    "##...##",
    "......F",
    "F.....#",
]
START = (0, 0)
GOAL = (6, 0)  # G1
MOVED_GOAL = (3, 5)  # G2 (reconstructed)
FLAGS = ((0, 5), (2, 0), (6, 4))  # F1, F2, F3


def make_flagworld(
    *,
    goal: tuple[int, int] = GOAL,
    slip: float = 0.05,
    gamma: float = 0.99,
    reward_on_arrival: bool = False,
) -> Domain:
    """FlagWorld: S = 264, A = 4, T = 9.

    Args:
        goal: the goal cell `(x, y)`, a free cell other than the start and the flags.
        slip: probability of each perpendicular move.
        reward_on_arrival: reward the move into the goal, which lands on the start (default:
            reward the action taken in the goal, which resets).
    """
    return _flagworld("flagworld", goal, slip, gamma, reward_on_arrival)


def make_flagworld_moved_goal(
    *,
    goal: tuple[int, int] = MOVED_GOAL,
    slip: float = 0.05,
    gamma: float = 0.99,
    reward_on_arrival: bool = False,
) -> Domain:
    """FlagWorld with the learner's goal moved to G2 (the mentor acts in `flagworld`)."""
    return _flagworld("flagworld-moved-goal", goal, slip, gamma, reward_on_arrival)


def make_flagworld_diagonal(
    *,
    goal: tuple[int, int] = GOAL,
    slip: float = 0.05,
    gamma: float = 0.99,
) -> Domain:
    """FlagWorld with eight actions, N, E, S, W, NE, SE, SW, NW (`grid.diagonal_dynamics`)."""
    return _flagworld("flagworld-diagonal", goal, slip, gamma, diagonal=True)


def _flagworld(name, goal, slip, gamma, reward_on_arrival=False, diagonal=False) -> Domain:
    """FlagWorld on `MAP` with its goal at `goal`, named `name` (`diagonal`: A = 8)."""
    walls = np.array([[ch == "#" for ch in row] for row in MAP])
    cells = free_cells(walls)
    cell_of = {(int(x), int(y)): c for c, (x, y) in enumerate(cells)}
    goal = tuple(int(v) for v in goal)
    if goal not in cell_of or goal == START or goal in FLAGS:
        valid = sorted(set(cell_of) - {START, *FLAGS})
        raise ValueError(f"goal must be a free cell other than the start and flags: {valid}")
    slip = check_probability("slip", slip, upper=0.5)

    num_cells, num_subsets = len(cells), 2 ** len(FLAGS)
    bit = np.zeros(num_cells, dtype=np.int64)  # [C] the flag bit set by entering each cell
    for i, flag in enumerate(FLAGS):
        bit[cell_of[flag]] = 1 << i
    f, c = np.divmod(np.arange(num_subsets * num_cells), num_cells)  # [S] flags, cell
    reached_flags = f[:, None] | bit[None, :]  # [S, C] flags after entering each cell
    state_after = reached_flags * num_cells + np.arange(num_cells)[None, :]  # [S, C]
    start = cell_of[START]  # (S, no flags)
    if reward_on_arrival:
        state_after[:, cell_of[goal]] = start

    cell_dynamics = slip_dynamics(cell_moves(walls), slip)  # [C, A, C]
    if diagonal:
        cell_dynamics = np.concatenate([cell_dynamics, diagonal_dynamics(walls, slip)], axis=1)
    num_states, num_actions = len(f), cell_dynamics.shape[1]
    dense_probs = np.zeros((num_states, num_actions, num_states))
    s = np.arange(num_states)[:, None, None]
    a = np.arange(num_actions)[None, :, None]
    np.add.at(dense_probs, (s, a, state_after[:, None, :]), cell_dynamics[c])

    reset = c == cell_of[goal]
    held = np.array([bin(flags).count("1") for flags in f], dtype=np.float64)  # [S]
    dense_reward = np.zeros((num_states, num_states))
    if reward_on_arrival:  # the move into the goal: the only way to the start holding flags
        dense_reward[~reset, start] = held[~reset]
    else:
        dense_reward[reset, start] = held[reset]
    neighbours = block_neighbours(walls)
    support = [state_after[state, neighbours[c[state]]] for state in range(num_states)]

    marks = {"S": START, "G": goal} | {f"F{i + 1}": flag for i, flag in enumerate(FLAGS)}
    grid = GridLayout(
        width=walls.shape[1],
        height=walls.shape[0],
        walls=walls,
        cell=cells[c].astype(np.int32),
        flags=f.astype(np.int32),
        marks=marks,
    )
    return slot_domain(name, support, dense_probs, dense_reward, reset, start, gamma, grid)
