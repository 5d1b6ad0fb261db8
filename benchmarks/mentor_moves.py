"""How many mentor moves out of one state the agents see: per paper experiment, the most
moves out of any one state in one run of the full horizon, over 50 simulated runs of the
mentor (the Oracle of its own domain, greedy ties split evenly; reset steps not counted),
and the median over the runs of each run's largest count. NumPy, seconds.

    .venv/bin/python -m benchmarks.mentor_moves
"""

import numpy as np

from ppl_imitation.learning import planning
from ppl_imitation.learning.agents.base import epsilon_greedy_probabilities
from ppl_imitation.learning.domains import make_domain
from ppl_imitation.study import experiments

PAPER = ("loop", "chain", "flagworld", "flagworld-moved-goal", "tutoring", "nosouth")


def most_moves(name: str, runs: int = 50, seed: int = 0) -> np.ndarray:
    """The largest number of moves out of one state in each of `runs` runs `[runs]`."""
    experiment = experiments.EXPERIMENTS[name]
    domain = make_domain(experiments.mentor_domains(experiment)[0])
    _, q = planning.value_iteration(
        domain.probs, domain.reward, domain.succ, domain.gamma, tol=1e-7
    )
    policy = epsilon_greedy_probabilities(np.asarray(q), 0.0)
    rng = np.random.default_rng(seed)
    s = np.full(runs, domain.start)
    counts = np.zeros((runs, domain.succ.shape[0]), int)
    last_action, last_slot = policy.shape[1] - 1, domain.succ.shape[1] - 1
    for _ in range(experiment.default.steps):
        a = (rng.random((runs, 1)) > policy[s].cumsum(-1)).sum(-1).clip(max=last_action)
        j = (rng.random((runs, 1)) > domain.probs[s, a].cumsum(-1)).sum(-1).clip(max=last_slot)
        counts[np.arange(runs), s] += ~domain.reset[s]
        s = domain.succ[s, j]
    return counts.max(axis=1)


def main() -> None:
    for name in PAPER:
        largest = most_moves(name)
        steps = experiments.EXPERIMENTS[name].default.steps
        print(
            f"{name:21s} at most {largest.max():4d} mentor moves out of one state in a run of "
            f"{steps} steps (median of the runs' largest: {np.median(largest):.0f})"
        )


if __name__ == "__main__":
    main()
