"""Bad input to the NumPyro oracle (`ppl_imitation.inference.model`): `log_density_enumerated`
and `run_nuts` raise `ValueError` naming the argument. The problems are those of
`tests/inference/test_model.py`.
"""

import jax
import numpy as np
import pytest

from ppl_imitation.inference import model
from tests.inference.test_model import _homogeneous, _random_rows


def _bad(problem, **changes):
    return {**problem, **changes}


BAD_INPUTS = [
    ("prior", dict(prior=-np.ones((2, 2, 3)))),
    ("prior", dict(prior=np.ones((2, 3)))),
    ("prior", dict(prior=np.array([[[1, 1, 1], [0, 0, 0]]] * 2, float))),
    ("prior", dict(prior=np.full((2, 2, 3), np.nan))),
    ("observer_counts", dict(observer_counts=np.ones((2, 2, 4)))),
    ("observer_counts", dict(observer_counts=-np.ones((2, 2, 3)))),
    ("observer_counts", dict(prior=np.array([[[1, 1, 0]] * 2] * 2, float))),
    ("mentor_counts", dict(mentor_counts=np.ones((2, 3)))),
    ("mentor_counts", dict(mentor_counts=np.ones((1, 3, 3)))),
    ("mentor_counts", dict(mentor_counts=np.full((1, 2, 3), np.inf))),
    ("action_prior", dict(action_prior=np.array([0.5, 0.6]))),
    ("action_prior", dict(action_prior=np.full(3, 1 / 3))),
    ("none_prior", dict(none_prior=np.ones(4))),
    ("none_prior", dict(none_prior=np.zeros(3))),
]


@pytest.mark.parametrize("name, changes", BAD_INPUTS)
def test_bad_input_raises(name, changes):
    problem = _bad(_homogeneous(), **changes)
    D = _random_rows(np.random.default_rng(0), np.ones((2, 2, 3)))
    D_none = D[None, :, 0] if "none_prior" in problem else None
    with pytest.raises(ValueError, match=name):
        model.log_density_enumerated(D, D_none=D_none, **problem)
    with pytest.raises(ValueError, match=name):
        model.run_nuts(jax.random.key(0), **problem, num_warmup=1, num_samples=1)


def test_bad_mentor_counts_no_candidate():
    """Mentor counts that no action with positive prior probability supports."""
    problem = _homogeneous()
    problem["prior"] = problem["prior"].copy()
    problem["prior"][0, :, 0] = 0
    problem["observer_counts"] = np.zeros((2, 2, 3))
    with pytest.raises(ValueError, match="mentor_counts"):
        model.run_nuts(jax.random.key(0), **problem, num_warmup=1, num_samples=1)


@pytest.mark.parametrize(
    "name, kwargs",
    [
        ("num_samples", dict(num_samples=0)),
        ("num_warmup", dict(num_warmup=2.5)),
        ("num_chains", dict(num_chains=0)),
        ("states", dict(states=np.array([0, 2]))),
        ("states", dict(states=np.array([1, 1]))),
        ("states", dict(states=np.array([0.0]))),
    ],
)
def test_bad_nuts_settings_raise(name, kwargs):
    settings = dict(num_warmup=1, num_samples=1) | kwargs
    with pytest.raises(ValueError, match=name):
        model.run_nuts(jax.random.key(0), **_homogeneous(), **settings)


@pytest.mark.parametrize(
    "name, changes",
    [
        ("D", dict(D=np.ones((2, 2, 3)))),
        ("D", dict(D=np.ones((2, 3)) / 3)),
        ("D_none", dict(none_prior=np.ones(3))),
        ("D_none", dict(D_none=np.ones((1, 2, 3)) / 3)),
        (
            "observer_transitions",
            dict(observer_transitions=(np.array([0]), np.array([2]), np.array([0]))),
        ),
        ("observer_transitions", dict(observer_transitions=(np.array([0]), np.array([0])))),
        ("mentor_transitions", dict(mentor_transitions=[(np.array([0, 1]), np.array([0]))])),
        ("mentor_transitions", dict(mentor_transitions=[(np.array([0.5]), np.array([0]))])),
        (
            "observer_counts",
            dict(
                observer_transitions=(np.array([0]), np.array([0]), np.array([0])),
                observer_counts=np.zeros((2, 2, 3)),
            ),
        ),
    ],
)
def test_bad_log_density_input_raises(name, changes):
    D = _random_rows(np.random.default_rng(0), np.ones((2, 2, 3)))
    kwargs = dict(D=D, prior=np.ones((2, 2, 3)), mentor_counts=np.zeros((1, 2, 3))) | changes
    if "transitions" in name or name == "observer_counts":
        kwargs.pop("mentor_counts")
    with pytest.raises(ValueError, match=name):
        model.log_density_enumerated(**kwargs)
