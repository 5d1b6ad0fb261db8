"""Domains (docs/domains.md §2) against the loop-built reference, the slot conventions and the
stated figures."""

import numpy as np
import pytest
import reference as ref

from ppl_imitation.domains import (
    DOMAIN_NAMES,
    dense_transitions,
    make_domain,
    mentor_domain,
    render,
)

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


def test_chain_reward_is_a_function_of_the_transition():
    domain = make_domain("chain")
    dense = np.zeros((5, 5))
    dense[np.arange(5)[:, None], domain.succ] = domain.reward
    expected = np.zeros((5, 5))
    expected[:, 0] = 2.0  # back to 0
    expected[4, 4] = 10.0  # forward at 4
    np.testing.assert_array_equal(dense, expected)


def test_moved_goal_shares_the_mentor_state_indexing():
    assert mentor_domain("flagworld-moved-goal") == "flagworld"
    assert all(mentor_domain(name) == name for name in DOMAIN_NAMES if "moved" not in name)
    learner, mentor = make_domain("flagworld-moved-goal"), make_domain("flagworld")
    np.testing.assert_array_equal(learner.grid.cell, mentor.grid.cell)
    np.testing.assert_array_equal(learner.grid.flags, mentor.grid.flags)
    assert learner.grid.marks["G"] == (3, 5) and mentor.grid.marks["G"] == (6, 0)
    ordinary = ~learner.reset & ~mentor.reset
    np.testing.assert_array_equal(learner.succ[ordinary], mentor.succ[ordinary])
    np.testing.assert_array_equal(learner.probs[ordinary], mentor.probs[ordinary])


def test_render_draws_the_map():
    domain = make_domain("flagworld")
    lines = render(domain).splitlines()
    assert [line.split() for line in lines] == [
        ["S", "#", "F2", ".", "#", ".", "G"],
        [".", "#", ".", ".", "#", ".", "."],
        [".", ".", ".", ".", ".", ".", "."],
        ["#", "#", ".", ".", ".", "#", "#"],
        [".", ".", ".", ".", ".", ".", "F3"],
        ["F1", ".", ".", ".", ".", ".", "#"],
    ]
    values = np.arange(domain.succ.shape[0], dtype=float)
    policy = np.full(domain.succ.shape[0], 2)
    shown = render(domain, values, {"M": (3, 2)}, policy=policy, flags=1)
    assert shown.splitlines()[0].split()[0] == f"Sv{33:.2f}"  # state 1·C + 0
    assert f"Mv{33 + 13:.2f}" in shown  # (3, 2) is free cell 13


def test_render_rejects_non_grid_domains():
    with pytest.raises(ValueError, match="not a grid domain"):
        render(make_domain("tutoring"))


@pytest.mark.parametrize(
    ("name", "params", "message"),
    [
        ("maze", {}, "unknown domain 'maze'; valid choices: loop, chain, flagworld"),
        ("loop", {"slip": 0.1}, "unknown parameter 'slip'.*valid choices: gamma, prior_strength"),
        ("loop", {"prior_strength": 0.0}, "prior_strength must be > 0"),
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
