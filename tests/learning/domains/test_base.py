"""The `Domain` record's conventions (`domains/base.py`, docs/domains.md §2), on every domain
of the registry (`DOMAIN_NAMES`): shapes and discount, slot layout, prior support, reset
rows, all against the domain's loop-built reference (`tests/reference.py`'s `DOMAINS`).

Each check takes the domain alone and reads what it expects from the domain's reference, so
a new domain is checked here without a line of this file; what is particular to one domain
(its documented sizes, discount and resets) is in its own test file (`test_<module>.py`).
"""

import numpy as np
import pytest

from ppl_imitation.learning.domains import DOMAIN_NAMES, dense_transitions, make_domain
from tests import reference as ref


@pytest.fixture(scope="module", params=DOMAIN_NAMES)
def domain(request):
    return make_domain(request.param)


def test_shapes_and_discount(domain):
    """`[S, A, T]` with `S` and `A` those of the reference and `T` its widest prior row; the
    discount in (0, 1), and the one asked for."""
    expected = ref.DOMAINS[domain.name]()
    num_states, num_actions, _ = expected.probs.shape
    shape = (num_states, num_actions, int(expected.support.sum(axis=1).max()))
    assert domain.probs.shape == shape
    assert domain.succ.shape == domain.reward.shape == shape[::2]
    assert domain.prior.shape == domain.probs.shape
    assert domain.succ.dtype == np.int32
    assert domain.start == 0
    assert 0.0 < domain.gamma < 1.0
    assert make_domain(domain.name, gamma=0.5).gamma == 0.5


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


def test_reset_states_and_rewards(domain):
    """As many reset states as the reference, each paying the reference's reward of its step
    to the start; a grid domain's reset states are its goal cell's."""
    expected = ref.DOMAINS[domain.name]()
    assert domain.reset.sum() == expected.reset.sum()
    resets = np.flatnonzero(domain.reset)
    np.testing.assert_array_equal(domain.reward[resets, 0], expected.reward[resets, domain.start])
    if domain.grid is not None:
        goal = domain.grid.marks["G"]
        np.testing.assert_array_equal(domain.reset, (domain.grid.cell == goal).all(axis=1))
