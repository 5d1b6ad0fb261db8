"""The `Domain` record's conventions (`domains/base.py`, docs/domains.md §2), on every domain:
shapes and discount, slot layout, prior support, reset rows, the loop-built reference."""

import numpy as np
import pytest

from ppl_imitation.domains import DOMAIN_NAMES, dense_transitions, make_domain
from tests import reference as ref

# (S, A, T) of each domain; T is the largest prior support.
SHAPES = {
    "loop": (9, 2, 9),
    "chain": (5, 2, 5),
    "flagworld": (264, 4, 9),
    "flagworld-moved-goal": (264, 4, 9),
    "flagworld-diagonal": (264, 8, 9),
    "tutoring": (243, 5, 243),
    "nosouth": (64, 4, 9),
}
GAMMAS = {"loop": 0.95, "chain": 0.95}  # 0.99 otherwise


@pytest.fixture(scope="module", params=DOMAIN_NAMES)
def domain(request):
    return make_domain(request.param)


def test_shapes_and_discount(domain):
    assert domain.probs.shape == SHAPES[domain.name]
    assert domain.succ.shape == domain.reward.shape == SHAPES[domain.name][::2]
    assert domain.prior.shape == domain.probs.shape
    assert domain.succ.dtype == np.int32
    assert domain.start == 0
    assert domain.gamma == GAMMAS.get(domain.name, 0.99)


def test_dense_rows_sum_to_one(domain):
    np.testing.assert_allclose(dense_transitions(domain).sum(axis=-1), 1.0, atol=1e-12)


def test_matches_loop_reference(domain):
    expected = ref.DOMAINS[domain.name]()
    np.testing.assert_allclose(dense_transitions(domain), expected.probs, atol=1e-12)
    s = np.arange(domain.succ.shape[0])[:, None]
    supported = domain.prior[:, 0, :] > 0
    np.testing.assert_array_equal(
        domain.reward, np.where(supported, expected.reward[s, domain.succ], 0.0)
    )
    support = np.zeros_like(expected.support)
    np.logical_or.at(support, (np.broadcast_to(s, supported.shape), domain.succ), supported)
    np.testing.assert_array_equal(support, expected.support)
    np.testing.assert_array_equal(domain.reset, expected.reset)
    assert domain.start == expected.start


def test_true_successors_inside_prior_support(domain):
    assert np.all(domain.prior[domain.probs > 0] > 0)


def test_prior_is_locally_uniform(domain):
    assert set(np.unique(domain.prior)) <= {0.0, 1.0}
    # the same support for every action of a state
    np.testing.assert_array_equal(
        domain.prior, np.broadcast_to(domain.prior[:, :1], domain.prior.shape)
    )
    strong = make_domain(domain.name, prior_strength=2.5).prior
    np.testing.assert_array_equal(strong, 2.5 * domain.prior)


def test_slot_layout(domain):
    supported = domain.prior[:, 0, :] > 0
    num_supported = supported.sum(axis=1)
    # real slots first, then padding slots holding s itself with prior and probability 0
    np.testing.assert_array_equal(supported, np.arange(supported.shape[1]) < num_supported[:, None])
    s = np.broadcast_to(np.arange(domain.succ.shape[0])[:, None], domain.succ.shape)
    np.testing.assert_array_equal(domain.succ[~supported], s[~supported])
    assert np.all(domain.probs.transpose(0, 2, 1)[~supported] == 0)
    for row, n in zip(domain.succ, num_supported, strict=True):
        assert len(set(row[:n])) == n


def test_reset_rows_are_known_point_masses(domain):
    start_slot = domain.succ[domain.reset] == domain.start  # [R, T]
    assert np.all(start_slot.sum(axis=1) == 1)
    probs = domain.probs[domain.reset]
    np.testing.assert_array_equal(probs, np.broadcast_to(start_slot[:, None, :], probs.shape))
    np.testing.assert_array_equal(domain.prior[domain.reset], probs)


NUM_RESETS = {
    "loop": 0,
    "chain": 0,
    "flagworld": 8,
    "flagworld-moved-goal": 8,
    "flagworld-diagonal": 8,
    "tutoring": 1,
}


def test_reset_states_and_rewards(domain):
    assert domain.reset.sum() == NUM_RESETS.get(domain.name, 1)
    if domain.grid is not None:
        goal = domain.grid.marks["G"]
        np.testing.assert_array_equal(domain.reset, (domain.grid.cell == goal).all(axis=1))
    if domain.name.startswith("flagworld"):  # the goal pays the number of flags held
        paid = domain.reward[domain.reset, 0]
        held = [bin(f).count("1") for f in domain.grid.flags[domain.reset]]
        np.testing.assert_array_equal(paid, held)
