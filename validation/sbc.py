"""Simulation-based calibration of the posterior (Talts et al. 2018), for the posterior
validation report (`validation/validate_posterior.py`).

Datasets are drawn from the prior of a one-state problem (`simulate_datasets`: `A = 3`,
`T = 4`, a flat prior, `⊥` on, a uniform prior on the mentor's action); a calibrated
posterior's randomised PIT values of the true parameters (`randomised_pit`) are uniform.
`sbc_closed_form` checks the closed form (`posterior.sample_dynamics` with the exact
weights), `nuts_pit` a NUTS run over the datasets (one vectorised run: the posterior
factorises over states); `sbc_summary` is ArviZ's uniformity test (`pot_c`) at the report's
family-wise level, `plot_sbc` its ECDF-PIT difference plot.
"""

import arviz_plots as azp
import matplotlib
import numpy as np
import xarray as xr
from arviz_stats.ecdf_utils import ecdf_pit

from ppl_imitation.inference import posterior
from ppl_imitation.study import validation_reports as reports

matplotlib.use("Agg")

SBC_ACTIONS, SBC_SLOTS = 3, 4
SBC_OBSERVER_STEPS, SBC_MENTOR_STEPS = 4, 6  # per (dataset, action) and per dataset
SBC_QUANTITIES = ("D[0, 0]", "D[1, 2]", "D[2, 3]", "π_m")


def simulate_datasets(rng, num_datasets):
    """SBC datasets: one state each, `A = 3`, `T = 4`, flat prior, `⊥` on, uniform `P(π_m)`.

    Returns:
      `(problem, truth)`: `run_nuts` keyword arguments with `S = num_datasets`, and the
      drawn parameters `D [N, A, T]`, `mentor_action [N]`.
    """
    N, A, T = num_datasets, SBC_ACTIONS, SBC_SLOTS
    prior = np.ones((N, A, T))
    D = rng.dirichlet(np.ones(T), (N, A))
    D_none = rng.dirichlet(np.ones(T), N)
    mentor_action = rng.integers(0, A + 1, N)  # uniform over the A actions and ⊥
    rows = np.concatenate([D, D_none[:, None]], 1)[np.arange(N), mentor_action]
    observer = np.stack([rng.multinomial(SBC_OBSERVER_STEPS, D[n]) for n in range(N)])
    mentor = np.stack([rng.multinomial(SBC_MENTOR_STEPS, rows[n]) for n in range(N)])
    problem = dict(
        prior=prior,
        observer_counts=observer.astype(float),
        mentor_counts=mentor[None].astype(float),
        none_prior=np.ones((N, T)),
    )
    return problem, dict(D=D, mentor_action=mentor_action)


def _quantities(D, mentor_action):
    """The SBC quantities: `[..., N]` each from `D [..., N, A, T]`, `mentor_action [..., N]`."""
    return np.stack([D[..., 0, 0], D[..., 1, 2], D[..., 2, 3], mentor_action], -1)


def randomised_pit(rng, draws, truth):
    """PIT from posterior draws, ties broken at random: uniform on (0, 1) when calibrated.

    Args:
      rng: `numpy.random.Generator`.
      draws: `[L, ...]` posterior draws.
      truth: `[...]` the true values.

    Returns:
      `[...]` `(rank + V) / (L + 1)` with `rank` uniform over the tied positions, `V ~ U(0, 1)`.
    """
    below = np.sum(draws < truth, 0)
    ties = np.sum(draws == truth, 0)
    rank = below + rng.integers(0, ties + 1)
    return (rank + rng.uniform(size=np.shape(truth))) / (draws.shape[0] + 1)


def sbc_closed_form(key, rng, num_datasets, num_draws):
    """PIT values `[N, Q]` of the closed-form posterior (`sample_dynamics`, exact weights)."""
    problem, truth = simulate_datasets(rng, num_datasets)
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = posterior.mentor_action_posterior(*args, none_prior=problem["none_prior"])
    D = np.asarray(posterior.sample_dynamics(key, *args, weights, num_samples=num_draws))
    truth_q = _quantities(truth["D"], truth["mentor_action"])
    pit = randomised_pit(rng, _quantities(D, np.zeros(D.shape[:2])), truth_q)
    # π_m: exactly, from the weights: u = W(< a) + V w(a).
    weights = np.asarray(weights, np.float64)
    a = truth["mentor_action"]
    below = np.cumsum(weights, -1)[np.arange(num_datasets), a] - weights[np.arange(num_datasets), a]
    pit[:, -1] = below + rng.uniform(size=num_datasets) * weights[np.arange(num_datasets), a]
    return pit


def nuts_pit(rng, result, truth, num_draws):
    """PIT values `[N, Q]` of a NUTS run (`model.run_nuts`) over the `N` single-state
    datasets of `simulate_datasets` with true parameters `truth`: `num_draws` draws thinned
    evenly across both chains."""
    D = result.D.reshape((-1,) + result.D.shape[2:])  # both chains, one after the other
    mentor_action = result.mentor_action.reshape((-1,) + result.mentor_action.shape[2:])
    thin = np.linspace(0, len(D) - 1, num_draws).round().astype(int)  # across both chains
    draws = _quantities(D[thin], mentor_action[thin, 0])
    truth_q = _quantities(truth["D"], truth["mentor_action"])
    return randomised_pit(rng, draws, truth_q)


def sbc_subset(problem, num_datasets):
    """The first `num_datasets` of the SBC datasets `problem` (states are datasets)."""
    return {
        k: v[:, :num_datasets] if k == "mentor_counts" else v[:num_datasets]
        for k, v in problem.items()
    }


SBC_ALPHA = 0.05 / 8  # 5% family-wise over 4 quantities x 2 methods (Bonferroni)
SBC_NAMES = ("D_0_0", "D_1_2", "D_2_3", "pi_m")  # SBC_QUANTITIES as variable names
SBC_FIGURES = {"closed form": "sbc_closed_form.png", "NUTS": "sbc_nuts.png"}


def sbc_datatree(pit):
    """The PIT values `[N, Q]` as an ArviZ `DataTree` (group `prior_sbc`, one chain)."""
    data = {name: (("chain", "draw"), pit[None, :, q]) for q, name in enumerate(SBC_NAMES)}
    return xr.DataTree.from_dict({"prior_sbc": xr.Dataset(data)})


def sbc_summary(pit):
    """Per quantity: the p-value of ArviZ's PIT uniformity test (`pot_c`), calibrated when it
    is at least `SBC_ALPHA`, and the largest ECDF deviation from the uniform CDF."""
    data = sbc_datatree(pit)["prior_sbc"].to_dataset()
    p_values, _, _ = data.azstats.uniformity_test(dim=["chain", "draw"], method="pot_c")
    out = {}
    for q, (name, label) in enumerate(zip(SBC_NAMES, SBC_QUANTITIES, strict=True)):
        u = np.sort(pit[:, q])
        n = len(u)
        deviation = np.maximum(np.arange(1, n + 1) / n - u, u - np.arange(n) / n).max()
        p_value = float(p_values[name])
        out[label] = dict(
            p_value=p_value, calibrated=p_value >= SBC_ALPHA, max_ecdf_difference=float(deviation)
        )
    return out


def plot_sbc(pit, label, path):
    """ArviZ's ECDF-PIT difference plot (`plot_ecdf_pit`, its `pot_c` test: the p-value in
    each panel, the points that drive a departure flagged at `SBC_ALPHA`), one panel per
    quantity, with the simultaneous envelope at `1 - SBC_ALPHA` of `len(pit)` independent
    uniform PIT values (`arviz_stats.ecdf_utils.ecdf_pit`, 1,000 simulations; SBC's PIT
    values are independent, one per dataset): a curve that leaves it anywhere fails the
    report's family-wise 5% rule."""
    collection = azp.plot_ecdf_pit(
        sbc_datatree(pit), method="pot_c", envelope_prob=1 - SBC_ALPHA, backend="matplotlib"
    )
    x, _, lower, upper = ecdf_pit(
        np.linspace(0, 1, len(pit)), 1 - SBC_ALPHA, 1000, rng=np.random.default_rng(0)
    )
    figure = collection.viz["figure"].item()
    for axis in figure.axes:
        axis.fill_between(x, lower - x, upper - x, step="post", color="C0", alpha=0.15, lw=0)
    figure.suptitle(
        f"SBC, {label} ({len(pit)} datasets): ECDF-PIT difference, "
        f"{1 - SBC_ALPHA:.1%} simultaneous envelope",
        y=1.04,
    )
    reports.save_figure(figure, path, dpi=110, bbox_inches="tight")
