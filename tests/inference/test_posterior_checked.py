"""Tests of `posterior.checked` and `posterior.raising`: value checks under jit and vmap.

Without them a jitted posterior function checks only shapes and answers bad values silently;
through them the same value conditions raise the eager `ValueError`, with its message.
"""

import functools

import jax
import numpy as np
import pytest

from ppl_imitation.inference import posterior, testing

P = posterior
PROBLEM = testing.random_problem(0, "none", sizes=(2, 3, 4))  # one mentor, with ⊥
WEIGHTS = testing.exact_weights(PROBLEM)  # [2, 4]
JOINT_PROBLEM = testing.random_problem(1, "mentors")
DRAWS = functools.partial(P.sample_dynamics, jax.random.key(0), num_samples=3)


def call(function, **changes):
    """`function`'s arguments for PROBLEM, with `changes` (name: (index, value))."""
    arguments = {
        "prior": PROBLEM.prior,
        "observer_counts": PROBLEM.observer_counts,
        "mentor_counts": PROBLEM.mentor_counts[0],
    }
    if function is P.mentor_action_posterior:
        arguments["none_prior"] = PROBLEM.none_prior
        arguments["action_prior"] = np.full(4, 0.25)
    else:
        arguments["weights"] = WEIGHTS
    for name, (index, value) in changes.items():
        arguments[name] = np.array(arguments[name], float)
        arguments[name][index] = value
    return arguments


# (function, changes, the argument the message names); functools.partial keeps `key` and the
# static `num_samples` of sample_dynamics out of the traced arguments.
BAD = [
    (P.mentor_action_posterior, {"mentor_counts": ((1, 2), np.nan)}, "mentor_counts"),
    (P.mentor_action_posterior, {"mentor_counts": ((0, 1), -3.0)}, "mentor_counts"),
    (P.mentor_action_posterior, {"observer_counts": ((1, 0, 3), np.nan)}, "observer_counts"),
    (P.mentor_action_posterior, {"observer_counts": ((0, 2, 1), -1.0)}, "observer_counts"),
    (P.mentor_action_posterior, {"prior": ((0, 1, 0), -0.5)}, "prior"),
    (P.mentor_action_posterior, {"none_prior": ((1, 0), np.inf)}, "none_prior"),
    (P.mentor_action_posterior, {"action_prior": ((0,), 1.25)}, "action_prior"),
    (P.mentor_action_posterior, {"prior": ((1, 2), 0.0)}, "prior"),  # a row with no support
    (P.posterior_moments, {"weights": ((1,), 2 * WEIGHTS[1])}, "weights"),  # sum to 2
    (P.posterior_moments, {"weights": ((0, 1), np.nan)}, "weights"),
    (P.posterior_moments, {"mentor_counts": ((0, 0), -1.0)}, "mentor_counts"),
    (DRAWS, {"weights": ((0,), WEIGHTS[0] / 2)}, "weights"),
    (DRAWS, {"observer_counts": ((1, 1, 1), np.nan)}, "observer_counts"),
    (DRAWS, {"mentor_counts": ((1, 3), -2.0)}, "mentor_counts"),
]


def function_of(entry):
    return entry.func if isinstance(entry, functools.partial) else entry


def checked_of(entry):
    """`checked(f)`, with the partial's arguments of `entry` kept."""
    if isinstance(entry, functools.partial):
        return functools.partial(P.checked(entry.func), *entry.args, **entry.keywords)
    return P.checked(entry)


def checked_jit(entry, *, vmap=False):
    """`raising(jit(checked(f)))`, or with `vmap` inside the jit.

    checkify cannot vmap a while loop (sample_dynamics' Gamma draws loop), so
    sample_dynamics is batched by its leading batch axes instead of `vmap`.
    """
    inner = checked_of(entry)
    vmap = vmap and function_of(entry) is not P.sample_dynamics
    return P.raising(jax.jit(jax.vmap(inner) if vmap else inner))


def eager_message(function, arguments) -> str:
    """The eager `ValueError`'s message of `function(**arguments)`, after checking that
    `raising(jit(checked(function)))` raises it too."""
    with pytest.raises(ValueError) as eager:
        function(**arguments)
    with pytest.raises(ValueError) as jitted:
        checked_jit(function)(**arguments)
    assert str(jitted.value) == str(eager.value)
    return str(eager.value)


def ids(cases):
    return [f"{function_of(f).__name__}-{name}-{i}" for i, (f, _, name) in enumerate(cases)]


@pytest.mark.parametrize("function, changes, name", BAD, ids=ids(BAD))
def test_bad_values_raise_under_jit_with_the_eager_message(function, changes, name):
    arguments = call(function_of(function), **changes)
    with pytest.raises(ValueError, match=f"^{name}:") as eager:
        function(**arguments)
    with pytest.raises(ValueError) as jitted:
        checked_jit(function)(**arguments)
    assert str(jitted.value) == str(eager.value)


@pytest.mark.parametrize("function, changes, name", BAD[::3], ids=ids(BAD[::3]))
def test_bad_values_raise_under_jit_and_vmap(function, changes, name):
    # A batch of three problems, the middle one bad: the message is the eager one of that
    # problem alone (its index within the mapped slice), or of the batch for sample_dynamics.
    good, bad = call(function_of(function)), call(function_of(function), **changes)
    batch = {k: np.stack([good[k], bad[k], good[k]]) for k in good}
    with pytest.raises(ValueError) as eager:
        function(**(batch if function_of(function) is P.sample_dynamics else bad))
    with pytest.raises(ValueError) as mapped:
        checked_jit(function, vmap=True)(**batch)
    assert str(mapped.value) == str(eager.value)


def test_unchecked_jit_answers_bad_values_silently():
    # Why the checked path exists: weights summing to 2 give means summing to 2.
    arguments = call(P.posterior_moments, weights=((slice(None),), 2 * WEIGHTS))
    mean, _ = jax.jit(P.posterior_moments)(**arguments)
    assert not np.allclose(np.sum(mean, -1), 1.0)
    with pytest.raises(ValueError, match="^weights: expected them to sum to 1"):
        checked_jit(P.posterior_moments)(**arguments)


@pytest.mark.parametrize("function", [P.mentor_action_posterior, P.posterior_moments, DRAWS])
def test_good_values_give_the_unchecked_answer(function):
    arguments = call(function_of(function))
    batch = {k: np.stack([v, v]) for k, v in arguments.items()}
    expected = jax.jit(function)(**arguments)
    batched = function if function_of(function) is P.sample_dynamics else jax.vmap(function)
    answers = [
        (checked_jit(function)(**arguments), expected),
        (checked_jit(function, vmap=True)(**batch), jax.jit(batched)(**batch)),
        (checked_of(function)(**arguments), expected),  # concrete arguments: checked(f) is f
    ]
    for got, want in answers:
        for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_allclose(g, w, rtol=1e-6, atol=1e-7)


def test_joint_weights_are_checked_with_a_mentor_axis():
    problem = JOINT_PROBLEM
    mentor_counts = problem.mentor_counts.copy()
    mentor_counts[1, 0, 0] = np.nan
    arguments = {
        "prior": problem.prior,
        "observer_counts": problem.observer_counts,
        "mentor_counts": mentor_counts,
        "none_prior": problem.none_prior,
    }
    message = eager_message(P.joint_mentor_posterior, arguments)
    assert message.startswith("mentor_counts: expected finite, non-negative entries")
    good = dict(arguments, mentor_counts=problem.mentor_counts)
    np.testing.assert_allclose(
        checked_jit(P.joint_mentor_posterior)(**good),
        jax.jit(P.joint_mentor_posterior)(**good),
    )


def test_impossible_mentor_counts_raise_under_jit():
    # Mentor counts on a slot no candidate supports (here: no ⊥, and a slot of state 1 that
    # no action's prior supports).
    prior = PROBLEM.prior.copy()
    prior[1, :, 2] = 0.0
    observer_counts = np.where(prior > 0, PROBLEM.observer_counts, 0.0)
    mentor_counts = PROBLEM.mentor_counts[0].copy()
    mentor_counts[1, 2] = 4.0
    arguments = dict(prior=prior, observer_counts=observer_counts, mentor_counts=mentor_counts)
    message = eager_message(P.mentor_action_posterior, arguments)
    assert message.startswith("mentor_counts: no candidate action")


def test_misuse_is_refused():
    with pytest.raises(ValueError, match="^function: expected one of mentor_action_posterior"):
        P.checked(np.sum)
    # checkify's own refusal, when nothing functionalises the checks.
    with pytest.raises(ValueError, match="checkify"):
        jax.jit(P.checked(P.posterior_moments))(**call(P.posterior_moments))
