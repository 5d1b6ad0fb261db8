"""`ppl_imitation.inference.sparse_dirichlet`, as NumPyro distributions are tested.

The support constraint, `log_prob` against scipy's Dirichlet on the supported slots, the
stick-breaking bijection (round trip, `log_abs_det_jacobian` against `jax.jacobian`, the
dense `StickBreakingTransform` at full support, `biject_to` of the support), and a
goodness-of-fit test of `sample`: the sample moments against the exact Dirichlet moments
within `MAX_SE` standard errors (fixed seed).
"""

import jax
import jax.numpy as jnp
import numpy as np
import numpyro.distributions as dist
import pytest
from numpyro.distributions.transforms import StickBreakingTransform, biject_to
from scipy.stats import dirichlet

from ppl_imitation.inference.sparse_dirichlet import (
    SparseDirichlet,
    SparseSimplex,
    SparseStickBreakingTransform,
)

MAX_SE = 4.0  # tolerance of the moment checks, in standard errors
MASK = np.array([[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [0, 0, 1, 0, 0], [0, 1, 1, 0, 0]], bool)


def _random_rows(rng, concentration):
    """Dirichlet draws over the supported slots (`concentration > 0`), zeros elsewhere."""
    gamma = rng.gamma(np.where(concentration > 0, concentration, 1.0))
    gamma = np.where(concentration > 0, gamma, 0.0)
    return gamma / gamma.sum(-1, keepdims=True)


def _log_dirichlet(x, concentration):
    """`scipy.stats.dirichlet.logpdf` on the supported slots (0 for one slot)."""
    support = concentration > 0
    return dirichlet.logpdf(x[support], concentration[support]) if support.sum() > 1 else 0.0


# ---------------------------------------------------------------- support


def test_support_is_the_sparse_simplex():
    rng = np.random.default_rng(0)
    concentration = np.where(MASK, rng.uniform(0.5, 3.0, MASK.shape), 0.0)
    d = SparseDirichlet(jnp.asarray(concentration))
    assert isinstance(d.support, SparseSimplex) and d.support.event_dim == 1
    assert d.batch_shape == (4,) and d.event_shape == (5,)
    inside = _random_rows(rng, concentration)
    assert np.all(d.support(jnp.asarray(inside)))
    off_support = inside + np.where(MASK, 0.0, 0.1) * 0.5
    off_support /= off_support.sum(-1, keepdims=True)
    assert not np.any(np.asarray(d.support(jnp.asarray(off_support)))[MASK.sum(-1) < 5])
    not_summing = inside * 1.1
    assert not np.any(d.support(jnp.asarray(not_summing)))
    assert not np.any(d.support(jnp.asarray(-inside)))
    feasible = d.support.feasible_like(jnp.zeros(MASK.shape))
    assert np.all(d.support(feasible))


def test_needs_an_event_axis():
    with pytest.raises(ValueError, match="concentration"):
        SparseDirichlet(jnp.asarray(1.0))


# ---------------------------------------------------------------- log_prob


def test_log_prob_is_the_dirichlet_of_the_supported_slots():
    rng = np.random.default_rng(3)
    concentration = np.where(MASK, rng.uniform(0.5, 3.0, MASK.shape), 0.0)
    value = _random_rows(rng, concentration)
    log_prob = SparseDirichlet(jnp.asarray(concentration)).log_prob(jnp.asarray(value))
    for r in range(len(MASK)):
        expected = _log_dirichlet(value[r], concentration[r])
        np.testing.assert_allclose(log_prob[r], expected, rtol=1e-5)
    dense = dist.Dirichlet(jnp.asarray(concentration[0])).log_prob(jnp.asarray(value[0]))
    np.testing.assert_allclose(log_prob[0], dense, rtol=1e-5)
    assert log_prob[2] == 0  # one supported slot: a point mass


# ---------------------------------------------------------------- the bijection


def test_stick_breaking_reduces_to_stick_breaking():
    x = jax.random.normal(jax.random.key(0), (4,))
    transform = SparseStickBreakingTransform(jnp.ones(5, bool))
    dense = StickBreakingTransform()
    np.testing.assert_allclose(transform(x), dense(x), rtol=1e-6)
    np.testing.assert_allclose(
        transform.log_abs_det_jacobian(x, None), dense.log_abs_det_jacobian(x, dense(x)), rtol=1e-5
    )


def test_stick_breaking_is_a_bijection_on_the_support():
    x = jax.random.normal(jax.random.key(1), (4, 4))
    transform = SparseStickBreakingTransform(jnp.asarray(MASK))
    y = transform(x)
    np.testing.assert_allclose(y.sum(-1), 1.0, rtol=1e-6)
    assert np.all(np.asarray(y)[~MASK] == 0)
    assert np.all(transform.codomain(y))
    # The first k - 1 coordinates come back; the auxiliary ones come back as 0.
    size = MASK.sum(-1, keepdims=True)
    active = np.arange(4) < size - 1
    np.testing.assert_allclose(transform.inv(y), np.where(active, x, 0.0), atol=1e-5)
    # And the other way round: y -> x -> y.
    np.testing.assert_allclose(transform(transform.inv(y)), y, atol=1e-6)
    assert transform.forward_shape((4, 4)) == (4, 5) and transform.inverse_shape((4, 5)) == (4, 4)


def test_biject_to_the_support_is_the_stick_breaking():
    d = SparseDirichlet(jnp.asarray(np.where(MASK, 1.5, 0.0)))
    transform = biject_to(d.support)
    assert isinstance(transform, SparseStickBreakingTransform)
    y = transform(jax.random.normal(jax.random.key(5), (4, 4)))
    assert np.all(d.support(y))


@pytest.mark.parametrize("row", [0, 1, 3])
def test_stick_breaking_log_det(row):
    x = jax.random.normal(jax.random.key(2), (4, 4))
    transform = SparseStickBreakingTransform(jnp.asarray(MASK))
    k = int(MASK[row].sum())
    slots = np.flatnonzero(MASK[row])[: k - 1]

    def supported(u):
        return transform(x.at[row, : k - 1].set(u))[row][slots]

    jacobian = jax.jacobian(supported)(x[row, : k - 1])
    auxiliary = jnp.sum(jax.scipy.stats.norm.logpdf(x[row, k - 1 :]))
    log_det = transform.log_abs_det_jacobian(x, None)[row] - auxiliary
    np.testing.assert_allclose(log_det, jnp.linalg.slogdet(jacobian)[1], rtol=1e-4)


# ---------------------------------------------------------------- sample


def test_sample_moments_match_the_dirichlet():
    """Goodness of fit of `sample`: means and variances of every supported entry against the
    exact Dirichlet moments, within `MAX_SE` standard errors (from the exact fourth moments)."""
    rng = np.random.default_rng(6)
    concentration = np.where(MASK, rng.uniform(0.3, 3.0, MASK.shape), 0.0)
    d = SparseDirichlet(jnp.asarray(concentration))
    num = 20_000
    draws = np.asarray(d.sample(jax.random.key(4), (num,)), np.float64)
    assert draws.shape == (num,) + MASK.shape
    assert np.all(draws[:, ~MASK] == 0) and np.all(draws[:, MASK] > 0)
    np.testing.assert_allclose(draws.sum(-1), 1.0, rtol=1e-5)
    # Exact raw moments of a Dirichlet entry (a Beta(a, a0 - a)): E D^r = Π_{i<r} (a+i)/(a0+i).
    a = concentration
    a0 = a.sum(-1, keepdims=True)
    raw = np.cumprod([(a + i) / (a0 + i) for i in range(4)], axis=0)  # E D, E D², E D³, E D⁴
    mean, var = raw[0], raw[1] - raw[0] ** 2
    np.testing.assert_allclose(np.asarray(d.mean), mean, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(d.variance), var, rtol=1e-5)
    varying = MASK & (MASK.sum(-1, keepdims=True) > 1)
    se_mean = np.sqrt(var / num)
    assert np.all(np.abs(draws.mean(0) - mean)[varying] <= MAX_SE * se_mean[varying])
    # The sample variance's standard error from the fourth central moment.
    central4 = raw[3] - 4 * raw[2] * mean + 6 * raw[1] * mean**2 - 3 * mean**4
    se_var = np.sqrt(np.maximum(central4 - var**2, 0) / num)
    assert np.all(np.abs(draws.var(0) - var)[varying] <= MAX_SE * se_var[varying] + 1e-9)
    # Independent draws: the lag-1 correlation of one entry is within its standard error.
    x = draws[:, 0, 0] - mean[0, 0]
    assert abs(np.mean(x[1:] * x[:-1]) / var[0, 0]) < MAX_SE / np.sqrt(num)
