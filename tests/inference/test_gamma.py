"""Tests of `ppl_imitation.inference.gamma`, the Gamma draws in log space, against scipy's
distributions. Rerun in float64 by
`tests/inference/test_posterior.py::test_module_passes_in_float64`.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.stats
from scipy.special import digamma, polygamma

from ppl_imitation.inference import gamma


@pytest.mark.parametrize("alpha", [0.05, 0.6, 1.0, 2.5, 40.0])
def test_gamma_draws_follow_the_gamma_distribution(alpha):
    # log G for G ~ Gamma(alpha) is scipy's loggamma(alpha): mean digamma(alpha), variance
    # trigamma(alpha). alpha < 1 goes through the boost, whose uniform is the accepted one.
    log_g = np.asarray(gamma.log_gamma(jax.random.key(5), jnp.full(20_000, alpha)), float)
    assert scipy.stats.kstest(log_g, scipy.stats.loggamma(alpha).cdf).pvalue > 1e-3
    mean, var = digamma(alpha), polygamma(1, alpha)
    assert abs(log_g.mean() - mean) < 4 * np.sqrt(var / len(log_g))
    se_var = np.sqrt(max(np.mean((log_g - mean) ** 4) - var**2, 0) / len(log_g))
    assert abs(log_g.var() - var) < 4 * se_var
