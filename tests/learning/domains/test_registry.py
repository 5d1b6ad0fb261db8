"""The registry of the domains (`domains/__init__.py`): names, parameters and their checks."""

import numpy as np
import pytest

from ppl_imitation.learning.domains import (
    DOMAIN_NAMES,
    dense_transitions,
    make_domain,
    mentor_domain,
)
from tests import reference as ref


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("maze", {}, f"unknown domain 'maze'; valid choices: {', '.join(DOMAIN_NAMES)}$"),
        ("loop", {"slip": 0.1}, "unknown parameter 'slip'.*valid choices: gamma$"),
        ("loop", {"prior_strength": 2.0}, "unknown parameter 'prior_strength'"),
        ("chain", {"gamma": 1.0}, r"gamma must lie in \(0, 1\)"),
        ("tutoring", {"gamma": 0.0}, r"gamma must lie in \(0, 1\)"),
        ("chain", {"slip": 1.5}, r"slip must lie in \[0, 1\]"),
        ("nosouth", {"slip": 0.6}, r"slip must lie in \[0, 0.5\]"),
        ("nosouth", {"size": 1}, "size must be an integer >= 2"),
        ("flagworld", {"goal": (1, 0)}, r"goal must be a free cell .*\(0, 1\)"),
        ("tutoring", {"learn": -0.1}, "learn must lie in"),
        ("tutoring", {"forget": (0.1, 2.0)}, "forget must lie in"),
        ("tutoring", {"num_concepts": 0}, "num_concepts must be an integer >= 1"),
    ],
)
def test_bad_input_names_the_argument(name, params, message):
    with pytest.raises(ValueError, match=message):
        make_domain(name, **params)
    if name not in DOMAIN_NAMES:
        with pytest.raises(ValueError, match="unknown domain"):
            mentor_domain(name)


def test_parameters_change_the_domain():
    domain = make_domain("tutoring", num_concepts=3, forget=(0.2, 0.1, 0.05))
    assert domain.probs.shape == (4**3, 3, 3**3)
    expected = ref.tutoring(num_concepts=3, forget=(0.2, 0.1, 0.05))
    np.testing.assert_allclose(dense_transitions(domain), expected.probs, atol=1e-12)
    small = make_domain("nosouth", size=4, slip=0.1)
    np.testing.assert_allclose(dense_transitions(small), ref.nosouth(4, 0.1).probs, atol=1e-12)
