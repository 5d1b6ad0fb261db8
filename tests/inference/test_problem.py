"""One posterior problem, checked in one place (`ppl_imitation.inference.problem`): the public
argument
forms (one mentor without the mentor axis, or `J` with it) and their way back, the shape
checks and the value checks, each naming its argument (and where a value fails), the same
value conditions under NumPy and `jax.numpy`, and no value check of traced arrays.

Every expected shape, message and index is written out by hand for a problem of 2 states,
2 actions and 3 slots: action 0 of state 0 supports slots 0 and 1, action 1 slots 0 and 2;
state 1 supports all three.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ppl_imitation.inference.problem import SUM_TOL, CheckedProblem, value_conditions

PRIOR = np.array([[[1.0, 1.0, 0.0], [1.0, 0.0, 1.0]], [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]]])
OBSERVER = np.zeros((2, 2, 3))
OBSERVER[0, 0, 1] = 2.0
MENTOR = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])  # one mentor [S, T]: slot 0, then 1


def _problem(**changes):
    """The problem's public arguments, with `changes`."""
    return {"prior": PRIOR, "observer_counts": OBSERVER, "mentor_counts": MENTOR} | changes


def test_one_mentor_gains_the_mentor_axis_and_gets_its_own_form_back():
    one = CheckedProblem.from_arrays(**_problem())
    assert one.mentor_counts.shape == (1, 2, 3) and not one.mentor_axis
    assert (one.num_mentors, one.num_choices) == (1, 2)
    np.testing.assert_array_equal(one.alpha, PRIOR + OBSERVER)
    for got, given in zip(one.arguments(), (PRIOR, OBSERVER, MENTOR), strict=True):
        assert got.shape == given.shape
        np.testing.assert_array_equal(got, given)
    two = CheckedProblem.from_arrays(**_problem(mentor_counts=np.stack([MENTOR, 2 * MENTOR])))
    assert two.mentor_axis and two.num_mentors == 2
    assert two.arguments()[2].shape == (2, 2, 3)
    # The rank decides the form unless told: [1, S, T] is one mentor with the axis.
    alone = CheckedProblem.from_arrays(**_problem(mentor_counts=MENTOR[None]))
    assert alone.mentor_axis and alone.arguments()[2].shape == (2, 3)
    with pytest.raises(ValueError, match=r"^mentor_counts: expected shape \(2, 3\), got"):
        CheckedProblem.from_arrays(**_problem(mentor_counts=MENTOR[None]), mentor_axis=False)
    # Integer counts take the float dtype of the run.
    counts = CheckedProblem.from_arrays(**_problem(observer_counts=OBSERVER.astype(int)))
    assert counts.observer_counts.dtype == jnp.result_type(float)
    with_none = CheckedProblem.from_arrays(**_problem(none_prior=np.ones((2, 3))))
    assert with_none.num_choices == 3


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"prior": PRIOR[0, 0]}, r"prior: expected shape \[..., A, T\], got \(3,\)"),
        (
            {"observer_counts": OBSERVER[:, :1]},
            r"observer_counts: expected the shape of prior \(2, 2, 3\), got \(2, 1, 3\)",
        ),
        ({"mentor_counts": MENTOR[:, :2]}, r"mentor_counts: expected shape \(2, 3\), got \(2, 2\)"),
        (
            {"mentor_counts": np.zeros((2, 3, 3))},
            r"mentor_counts: expected shape \[J, 2, 3\], got \(2, 3, 3\)",
        ),
        ({"none_prior": np.ones(3)}, r"none_prior: expected shape \(2, 3\), got \(3,\)"),
        (
            {"action_prior": np.ones(3) / 3},
            r"action_prior: expected a shape that broadcasts to \(2, 2\), got \(3,\)",
        ),
    ],
)
def test_shapes_are_checked_naming_the_argument(changes, message):
    with pytest.raises(ValueError, match=f"^{message}$"):
        CheckedProblem.from_arrays(**_problem(**changes))


def test_the_action_prior_is_broadcast_and_completed():
    given = CheckedProblem.from_arrays(**_problem(action_prior=[0.25, 0.75]))
    assert given.action_prior.shape == (1, 2, 2)  # [J, S, A]
    np.testing.assert_allclose(given.action_prior, np.broadcast_to([0.25, 0.75], (1, 2, 2)))
    assert CheckedProblem.from_arrays(**_problem()).action_prior is None
    two = np.stack([MENTOR, MENTOR])
    uniform = CheckedProblem.from_arrays(
        **_problem(mentor_counts=two, none_prior=np.ones((2, 3))), complete_action_prior=True
    )
    np.testing.assert_allclose(uniform.action_prior, np.full((2, 2, 3), 1 / 3))  # A' = A + 1


def _message(**changes):
    with pytest.raises(ValueError) as error:
        CheckedProblem.from_arrays(**_problem(**changes)).check()
    return str(error.value)


def test_values_are_checked_naming_the_argument_and_the_first_index_that_fails():
    assert CheckedProblem.from_arrays(**_problem()).check() is None
    negative = PRIOR.copy()
    negative[1, 0, 2] = -1.0
    assert _message(prior=negative) == (
        "prior: expected finite, non-negative entries (first at index (1, 0, 2))"
    )
    empty = PRIOR.copy()
    empty[1, 1] = 0.0
    assert _message(prior=empty) == "prior: a row has no supported slot (first at index (1, 1))"
    off = OBSERVER.copy()
    off[0, 1, 1] = 1.0  # action 1 of state 0 does not support slot 1
    assert _message(observer_counts=off) == (
        "observer_counts: counts on a slot the prior does not support (first at index (0, 1, 1))"
    )
    nan = MENTOR.copy()
    nan[1, 2] = np.nan
    assert _message(mentor_counts=nan) == (
        "mentor_counts: expected finite, non-negative entries (first at index (0, 1, 2))"
    )
    assert _message(action_prior=[0.5, 0.6]) == (
        "action_prior: expected it to sum to 1 over the last axis (first at index (0, 0))"
    )
    # The mentor reached slot 2 of state 0, which only action 1 supports; a prior that gives
    # action 1 no chance leaves no candidate (reported in the caller's form: no mentor axis).
    reached = MENTOR.copy()
    reached[0, 2] = 1.0
    assert CheckedProblem.from_arrays(**_problem(mentor_counts=reached)).check() is None
    impossible = "mentor_counts: no candidate action with positive prior probability supports"
    assert _message(mentor_counts=reached, action_prior=[1.0, 0.0]).startswith(impossible)
    assert _message(mentor_counts=reached, action_prior=[1.0, 0.0]).endswith("index (0,))")
    assert _message(mentor_counts=reached[None], action_prior=[1.0, 0.0]).endswith("index (0, 0))")
    # ⊥ supports every slot here, so with it the same counts are possible again.
    none = CheckedProblem.from_arrays(
        **_problem(mentor_counts=reached, action_prior=[0.5, 0.0, 0.5], none_prior=np.ones((2, 3)))
    )
    assert none.check() is None


def test_weights_are_checked_in_shape_and_value():
    problem = CheckedProblem.from_arrays(**_problem())
    weights = np.array([[0.5, 0.5], [0.25, 0.75]])  # [S, A]
    problem.check(problem.as_weights(weights))
    with pytest.raises(ValueError, match=r"^weights: expected shape \(2,\) \+ \(2 or 3,\) x 1 "):
        problem.as_weights(weights[:, None])
    with pytest.raises(ValueError, match=r"sum to 1 over the action axes \(first at index \(1,\)"):
        problem.check(np.array([[0.5, 0.5], [0.25, 0.5]]))
    reached = MENTOR.copy()
    reached[0, 2] = 1.0  # only action 1 supports what the mentor did at state 0
    seen = CheckedProblem.from_arrays(**_problem(mentor_counts=reached))
    with pytest.raises(ValueError, match=r"^weights: positive weight .* index \(0, 0\)\)$"):
        seen.check(weights)
    seen.check(np.array([[0.0, 1.0], [0.25, 0.75]]))
    nobody = CheckedProblem.from_arrays(**_problem(mentor_counts=np.zeros((0, 2, 3))))
    assert nobody.num_mentors == 0 and nobody.as_weights(np.ones(2)).shape == (2,)
    with pytest.raises(ValueError, match=r"^weights: expected shape \(2,\) \(no mentor: no"):
        nobody.as_weights(weights)


def test_the_value_conditions_are_the_same_under_numpy_and_jax():
    """Every condition's mask, eagerly (NumPy) and traced (`jax.numpy`), on a problem that fails
    several at once; two of them against the masks written out here."""
    prior = PRIOR.copy()
    prior[1, 1, 0] = np.inf
    observer = OBSERVER.copy()
    observer[0, 1, 1] = 3.0
    problem = CheckedProblem.from_arrays(
        **_problem(prior=prior, observer_counts=observer, action_prior=[0.5, 0.7])
    )
    weights = np.full((2, 2), 0.5)
    numpy = CheckedProblem(*(None if x is None else np.asarray(x) for x in problem[:5]), False)
    eager = list(value_conditions(numpy, weights=weights, xp=np))
    traced = jax.jit(
        lambda prior, observer, action, w: [
            mask
            for *_, mask in value_conditions(
                CheckedProblem.from_arrays(
                    **_problem(prior=prior, observer_counts=observer, action_prior=action)
                ),
                weights=w,
            )
        ]
    )(prior, observer, np.array([0.5, 0.7]), weights)
    assert len(eager) == len(traced)
    for (name, what, mask), jax_mask in zip(eager, traced, strict=True):
        np.testing.assert_array_equal(mask, jax_mask, err_msg=f"{name}: {what}")
    masks = {(name, what): mask for name, what, mask in eager}
    finite = masks["prior", "expected finite, non-negative entries"]
    np.testing.assert_array_equal(finite, np.isinf(prior))
    unsupported = masks["observer_counts", "counts on a slot the prior does not support"]
    expected = np.zeros((2, 2, 3), bool)
    expected[0, 1, 1] = True
    np.testing.assert_array_equal(unsupported, expected)
    off = masks["action_prior", "expected it to sum to 1 over the last axis"]
    np.testing.assert_array_equal(off, np.full((1, 2), abs(1.2 - 1) > SUM_TOL))


def test_no_value_is_checked_while_tracing():
    negative = -np.ones((2, 2, 3))

    def total(prior):
        CheckedProblem.from_arrays(**_problem(prior=prior)).check()
        return prior.sum()

    assert float(jax.jit(total)(negative)) == -12.0
    with pytest.raises(ValueError, match="^prior: expected finite"):
        total(negative)
