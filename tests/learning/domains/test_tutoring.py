"""Tutoring (`domains/tutoring.py`): its sizes, discount and resets as docs/domains.md §2.6
states them, and the state numbering by concept levels."""

import numpy as np
import pytest

from ppl_imitation.learning.domains import dense_transitions, make_domain


def test_tutoring_sizes_discount_and_resets():
    domain = make_domain("tutoring")
    # S = 3^5 level tuples, A = 5 concepts to teach, T = 3^5 at the state of all middle levels.
    assert domain.probs.shape == (243, 5, 243)
    assert domain.gamma == 0.99
    assert np.flatnonzero(domain.reset).tolist() == [242]  # every concept at the top level


def test_teaching_a_concept_raises_its_digit():
    """From the start (all levels 0), teach(i) reaches the state `3^i` (concept i at level 1)
    with probability `learn` and stays otherwise; nothing can be forgotten yet."""
    domain = make_domain("tutoring", learn=0.7)
    dense = dense_transitions(domain)
    for i in range(5):
        reached = {int(s): float(dense[0, i, s]) for s in np.flatnonzero(dense[0, i])}
        assert reached == pytest.approx({0: 0.3, 3**i: 0.7})
