"""The lockstep check's own rules: which decisions are close calls, and where a JAX run and
its NumPy reference may part."""

import numpy as np
import pytest

from ppl_imitation.learning.agents.base import TIE_RTOL
from tests import reference_agents
from tests.learning.agents.lockstep import MIN_AGREED_STEPS, agreed_steps

BEST = 1.5
THRESHOLD = BEST - TIE_RTOL * BEST  # scores at or above it tie with the best


@pytest.mark.parametrize(
    "second, tied, close_call",
    [
        (THRESHOLD, True, True),  # on the threshold
        (THRESHOLD - 0.5 * reference_agents.CLOSE_CALL_RTOL * BEST, False, True),
        (THRESHOLD + 0.5 * reference_agents.CLOSE_CALL_RTOL * BEST, True, True),
        (THRESHOLD - 2 * reference_agents.CLOSE_CALL_RTOL * BEST, False, False),
        (BEST - 0.5 * TIE_RTOL * BEST, True, False),  # well inside the tie
        (BEST, True, False),  # an exact tie: both precisions tie it
        (1.0, False, False),
    ],
)
def test_a_close_call_is_a_score_near_the_tie_threshold(second, tied, close_call):
    scores = np.array([BEST, second, 0.0])
    noise = np.array([0.1, 0.9, 0.5])  # the second action wins any tie it is in
    decision = reference_agents.argmax_among_ties(scores, noise)
    assert decision == (1 if tied else 0, close_call)


def test_equal_scores_are_no_close_call():  # ε-greedy's exploratory step: every action ties
    decision = reference_agents.argmax_among_ties(np.zeros(4), np.array([0.3, 0.1, 0.8, 0.2]))
    assert decision == (2, False)


def _run(actions, close_calls=()) -> reference_agents.ReferenceRun:
    n = len(actions)
    close_call = np.zeros(n, dtype=bool)
    close_call[list(close_calls)] = True
    zeros = np.zeros(n, dtype=int)
    return reference_agents.ReferenceRun(
        s=zeros, a=np.asarray(actions), close_call=close_call, slot=zeros, r=zeros,
        mentor_s=zeros[:, None], agent=None,
    )  # fmt: skip


def test_runs_that_never_part_agree_on_every_step():
    actions = np.arange(300) % 4
    assert agreed_steps(actions, _run(actions)) == 300


def test_runs_may_part_at_a_late_close_call_only():
    actions = np.arange(300) % 4
    step = MIN_AGREED_STEPS + 10
    parted = actions.copy()
    parted[step:] = (parted[step:] + 1) % 4  # they part there, and stay apart
    assert agreed_steps(parted, _run(actions, close_calls=[step])) == step
    with pytest.raises(AssertionError, match=f"step {step}, not at a close call"):
        agreed_steps(parted, _run(actions, close_calls=[step - 1, step + 1]))
    early = actions.copy()
    early[MIN_AGREED_STEPS - 1] += 1
    with pytest.raises(AssertionError, match="too soon"):
        agreed_steps(early, _run(actions, close_calls=[MIN_AGREED_STEPS - 1]))
