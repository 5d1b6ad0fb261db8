"""Posterior validation report: the closed form (SPEC 1.2-1.4) against the NumPyro oracle (1.5).

    python -m validation.validate_posterior [--out results/validation] [--quick] [--seed 0]

Writes to `--out`:

* `report.json`: per random problem the max error of the NUTS estimates against the closed
  form in Monte Carlo standard errors (means and variances of `D` and `D_⊥`, `π_m`
  frequencies, joint frequencies of two mentors), the ArviZ diagnostics (R-hat, bulk ESS,
  divergences), the simulation-based calibration (SBC) summary and the sampled-vs-exact
  mentor-weight errors (Eq. 5 against Eq. 4).
* `oracle_errors.png`: the error table in MCSE units.
* `sbc_ecdf_pit.png`: ECDF-PIT differences with 95% simultaneous bands: the closed form
  (`sample_dynamics`, exact weights) on many simulated datasets, NUTS on fewer.
* `sampled_weights.png`: the error of the paper's sampled weights as `K` grows, per mentor
  count level, and the bias of `log L̂` in log space, which grows with the counts.

SBC with NUTS is vectorised over datasets: the posterior factorises over states, so `N`
single-state datasets are one `N`-state problem and one NUTS run.
"""

import argparse
import json
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
from arviz_stats.ecdf_utils import ecdf_pit
from scipy.special import logsumexp
from scipy.stats import norm

from ppl_imitation import model, posterior

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

KINDS = ("homogeneous", "none", "two_mentors", "two_mentors_none", "sparse")
SAMPLE_SIZES = (1, 3, 10, 30, 100, 1000, 10_000)  # K in Eq. 5
COUNT_LEVELS = (1, 10, 100, 1000)  # mentor transitions at the state
MAX_MCSE = 4.0


class Settings(NamedTuple):
    """Sizes of the report."""

    kinds: tuple[str, ...]  # one random NUTS problem per kind
    nuts: dict  # num_warmup, num_samples (2 chains, vectorised)
    sbc_closed_form: int  # SBC datasets for the closed form
    sbc_nuts: int  # SBC datasets for NUTS (one run; also an oracle problem)
    sbc_posterior_draws: int  # posterior draws per dataset for the ranks
    weight_replicates: int  # problems per mentor count level
    sample_sizes: tuple[int, ...]  # K of Eq. 5


DEFAULT = Settings(
    kinds=KINDS,
    nuts=dict(num_warmup=500, num_samples=1000),
    sbc_closed_form=1000,
    sbc_nuts=50,
    sbc_posterior_draws=99,
    weight_replicates=200,
    sample_sizes=SAMPLE_SIZES,
)
QUICK = Settings(  # < 1 minute of CPU, for the tests: NUTS only on the SBC datasets
    kinds=(),
    nuts=dict(num_warmup=150, num_samples=200),
    sbc_closed_form=100,
    sbc_nuts=20,
    sbc_posterior_draws=99,
    weight_replicates=10,
    sample_sizes=(1, 10, 10_000),
)


# ---------------------------------------------------------------------------------------------
# Random problems
# ---------------------------------------------------------------------------------------------


def random_problem(rng, kind):
    """A random problem of `kind`: `D`, `π_m` drawn from the prior, counts simulated from them.

    Args:
      rng: `numpy.random.Generator`.
      kind: one of `KINDS`.

    Returns:
      dict of `run_nuts` keyword arguments (`prior [S, A, T]`, `observer_counts [S, A, T]`,
      `mentor_counts [J, S, T]`, optional `none_prior [S, T]`, `action_prior [A']`).
    """
    S, A, T = int(rng.integers(3, 7)), int(rng.integers(2, 4)), int(rng.integers(3, 6))
    J = 2 if kind.startswith("two_mentors") else 1
    with_none = kind.endswith("none")
    support = np.ones((S, A, T), bool)
    if kind.startswith("sparse"):
        for s in range(S):  # shared by the actions, as in the locally uniform priors
            size = int(rng.integers(1, T + 1))
            support[s] = np.isin(np.arange(T), rng.choice(T, size, replace=False))
        s, a = int(rng.integers(S)), int(rng.integers(A))  # one row narrower still
        if support[s, a].sum() > 1:
            support[s, a, rng.choice(np.flatnonzero(support[s, a]))] = False
    prior = np.where(support, rng.uniform(0.5, 2.0, (S, 1, 1)), 0.0)
    problem = dict(prior=prior)
    num_choices = A + with_none
    action_prior = rng.dirichlet(np.full(num_choices, 3.0))
    problem["action_prior"] = action_prior
    rows = _dirichlet(rng, prior)  # [S, A, T]
    if with_none:
        problem["none_prior"] = np.ones((S, T))
        rows = np.concatenate([rows[None].repeat(J, 0), _dirichlet(rng, np.ones((J, S, 1, T)))], 2)
    else:
        rows = rows[None].repeat(J, 0)  # [J, S, A', T]
    observer = np.zeros((S, A, T))
    for s, a in np.ndindex(S, A):
        observer[s, a] = rng.multinomial(rng.integers(0, 7), rows[0, s, a])
    mentor = np.zeros((J, S, T))
    for j, s in np.ndindex(J, S):
        action = rng.choice(num_choices, p=action_prior)
        mentor[j, s] = rng.multinomial(rng.integers(0, 9), rows[j, s, action])
    problem.update(observer_counts=observer, mentor_counts=mentor)
    return problem


def _dirichlet(rng, concentration):
    gamma = np.where(concentration > 0, rng.gamma(np.where(concentration > 0, concentration, 1)), 0)
    return gamma / gamma.sum(-1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# NUTS against the closed form
# ---------------------------------------------------------------------------------------------


def closed_form(problem):
    """The closed-form answers for `problem`: weights, moments, `⊥`-row moments.

    Returns:
      dict: `mean`, `var` `[S, A, T]`; `weights` `[J, S, A']` (marginal per mentor); `joint`
      `[S, A', A']` (two mentors only); `mean_none`, `var_none` `[J, S, T]` (with `⊥`).
    """
    prior, observer, mentor = (problem[k] for k in ("prior", "observer_counts", "mentor_counts"))
    none_prior, action_prior = problem.get("none_prior"), problem.get("action_prior")
    num_mentors = mentor.shape[0]
    out = {}
    if num_mentors == 1:
        weights = posterior.mentor_action_posterior(
            prior, observer, mentor[0], action_prior=action_prior, none_prior=none_prior
        )
        out["mean"], out["var"] = posterior.posterior_moments(prior, observer, mentor[0], weights)
        out["weights"] = np.asarray(weights)[None]
    else:
        joint = posterior.joint_mentor_posterior(
            prior, observer, mentor, action_prior=action_prior, none_prior=none_prior
        )
        out["mean"], out["var"] = posterior.posterior_moments(prior, observer, mentor, joint)
        out["weights"] = np.asarray(posterior.marginal_mentor_posteriors(joint, num_mentors))
        out["joint"] = np.asarray(joint)
    if none_prior is not None:
        # Mentor j's ⊥ row: Dir(n_⊥ + c_j) with probability w_j(⊥), else Dir(n_⊥) (a
        # one-action Eq. 3 mixture).
        means, variances = [], []
        for j in range(num_mentors):
            w_none = out["weights"][j, :, -1]
            m, v = posterior.posterior_moments(
                none_prior[:, None, :],
                np.zeros_like(none_prior[:, None, :]),
                mentor[j],
                np.stack([w_none, 1 - w_none], -1),
            )
            means.append(np.asarray(m)[:, 0])
            variances.append(np.asarray(v)[:, 0])
        out["mean_none"], out["var_none"] = np.stack(means), np.stack(variances)
    return {k: np.asarray(v) for k, v in out.items()}


def oracle_errors(result, exact):
    """Errors (MCSE units) of a `NutsResult` against `closed_form`, per quantity.

    Returns:
      `(max_errors, num_entries)`: dicts quantity -> max error, and -> number of entries
      compared (constant entries, e.g. point-mass rows, are left out).
    """
    chains = result.num_chains

    def by_chain(x):
        return x.reshape((chains, -1) + x.shape[1:])

    D = by_chain(result.D)
    varying = exact["var"] > 0
    errors = {
        "mean": model.mcse_errors(D, exact["mean"], "mean")[varying],
        "var": model.mcse_errors(D, exact["var"], "var")[varying],
    }
    actions = by_chain(result.mentor_action)  # [C, N, J, S]
    choices = np.arange(exact["weights"].shape[-1])
    errors["freq"] = model.mcse_errors(actions[..., None] == choices, exact["weights"], "freq")
    if "joint" in exact:
        pairs = (actions[:, :, 0, :, None, None] == choices[:, None]) & (
            actions[:, :, 1, :, None, None] == choices
        )
        errors["joint_freq"] = model.mcse_errors(pairs, exact["joint"], "freq")
    if "mean_none" in exact:
        D_none = by_chain(result.D_none)
        varying = exact["var_none"] > 0
        errors["mean_none"] = model.mcse_errors(D_none, exact["mean_none"], "mean")[varying]
        errors["var_none"] = model.mcse_errors(D_none, exact["var_none"], "var")[varying]
    maxima = {k: float(np.max(v)) for k, v in errors.items()}
    return maxima, {k: int(np.size(v)) for k, v in errors.items()}


def threshold(num_entries):
    """The error threshold for a problem: 4 MCSE, or the Bonferroni bound of a 5% family-wise
    test over `num_entries` errors when that is larger (the max of many |N(0, 1)| grows)."""
    return max(MAX_MCSE, float(norm.isf(0.05 / (2 * num_entries))))


def oracle_record(kind, problem, result, seconds):
    """The report's entry for one NUTS run, printed as a progress line."""
    errors, entries = oracle_errors(result, closed_form(problem))
    S, A, T = problem["prior"].shape
    J = problem["mentor_counts"].shape[0]
    record = dict(
        kind=kind,
        sizes=dict(S=S, A=A, T=T, J=J),
        errors=errors,
        num_entries=entries,
        max_error=max(errors.values()),
        threshold=threshold(sum(entries.values())),
        diagnostics=result.diagnostics._asdict(),
        seconds=seconds,
    )
    record["within_threshold"] = record["max_error"] < record["threshold"]
    d = result.diagnostics
    print(
        f"  {kind} S={S} A={A} T={T} J={J}: max error {record['max_error']:.2f} MCSE "
        f"(threshold {record['threshold']:.2f}; "
        + ", ".join(f"{k} {v:.2f}" for k, v in errors.items())
        + f"); R-hat {d.max_rhat:.3f}, bulk ESS {d.min_ess_bulk:.0f}, "
        f"{d.num_divergences} divergences; {seconds:.1f} s",
        flush=True,
    )
    return record


def run_oracle(key, rng, settings):
    """NUTS on random problems of every kind; returns one record per problem."""
    records = []
    jobs = settings.kinds
    for n, (kind, key_run) in enumerate(zip(jobs, jax.random.split(key, len(jobs)), strict=True)):
        problem = random_problem(rng, kind)
        print(f"[oracle {n + 1}/{len(jobs)}]", flush=True)
        start = time.perf_counter()
        result = model.run_nuts(key_run, **problem, num_chains=2, **settings.nuts)
        records.append(oracle_record(kind, problem, result, time.perf_counter() - start))
    return records


# ---------------------------------------------------------------------------------------------
# Simulation-based calibration
# ---------------------------------------------------------------------------------------------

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


def sbc_nuts(key, rng, num_datasets, num_draws, nuts_settings):
    """PIT values `[N, Q]` of NUTS (one run over `N` single-state datasets), and the run's
    oracle record (its draws against the closed form)."""
    problem, truth = simulate_datasets(rng, num_datasets)
    start = time.perf_counter()
    result = model.run_nuts(key, **problem, num_chains=2, **nuts_settings)
    record = oracle_record("sbc datasets", problem, result, time.perf_counter() - start)
    total = result.D.shape[0]
    thin = np.linspace(0, total - 1, num_draws).round().astype(int)  # across both chains
    draws = _quantities(result.D[thin], result.mentor_action[thin, 0])
    truth_q = _quantities(truth["D"], truth["mentor_action"])
    return randomised_pit(rng, draws, truth_q), record


def sbc_summary(pit, rng):
    """Per quantity: inside the 95% simultaneous ECDF band, and the largest ECDF deviation."""
    out = {}
    for q, name in enumerate(SBC_QUANTITIES):
        grid, ecdf, lower, upper = ecdf_pit(pit[:, q], 0.95, 1000, rng=rng)
        out[name] = dict(
            inside_band=bool(np.all((ecdf >= lower) & (ecdf <= upper))),
            max_ecdf_difference=float(np.max(np.abs(ecdf - grid))),
        )
    return out


# ---------------------------------------------------------------------------------------------
# Sampled (Eq. 5) against exact (Eq. 4) mentor weights
# ---------------------------------------------------------------------------------------------


def weight_problems(rng, num_problems, mentor_steps):
    """`num_problems` one-state problems (`A = 3`, `T = 4`, flat prior, 5 observer steps per
    action, `D` from the prior), the mentor taking action 0 for `mentor_steps` steps.

    Returns:
      `prior [N, A, T]`, `observer_counts [N, A, T]`, `mentor_counts [N, T]`.
    """
    A, T = 3, 4
    D = rng.dirichlet(np.ones(T), (num_problems, A))
    observer = np.stack([[rng.multinomial(5, row) for row in rows] for rows in D])
    mentor = np.stack([rng.multinomial(mentor_steps, rows[0]) for rows in D])
    return np.ones((num_problems, A, T)), observer.astype(float), mentor.astype(float)


def log_likelihood_sampled(rng, alpha, counts, num_samples):
    """Eq. 5 in log space, written here independently (NumPy, float64):
    `log (1/K) Σ_k Π_t θ_kt^{c_t}`, `θ_k ~ Dir(alpha)`.

    Args:
      rng: `numpy.random.Generator`.
      alpha: `[..., A, T]`, positive.
      counts: `[..., T]`.
      num_samples: `K`.

    Returns:
      `[..., A]` estimates of `log L`.
    """
    log_terms = []
    for _ in range(0, num_samples, 1000):  # chunks of at most 1000 models
        size = min(1000, num_samples - len(log_terms) * 1000)
        gamma = rng.standard_gamma(alpha, (size,) + np.shape(alpha))
        log_theta = np.log(gamma) - np.log(gamma.sum(-1, keepdims=True))
        log_terms.append(np.sum(counts[..., None, :] * log_theta, -1))
    return logsumexp(np.concatenate(log_terms), 0) - np.log(num_samples)


def weight_errors(key, rng, replicates, sample_sizes):
    """For each mentor count level and `K`: the mean total-variation error of the sampled
    weights (`posterior`, `method="sampled"`) and the mean bias of `log L̂` (log space).

    `replicates` problems per level; large `K` uses the first `max(10, 2e5 / K)` of them only
    (its errors are small and vary little), to bound the cost.

    Returns:
      `(tv_error, tv_error_independent, log_bias)`, each `[len(COUNT_LEVELS),
      len(sample_sizes)]`; `tv_error_independent` is the TV error of the weights from the
      independent estimator here (a check of `posterior`'s sampled method).
    """
    tv_error = np.zeros((len(COUNT_LEVELS), len(sample_sizes)))
    tv_error_independent = np.zeros_like(tv_error)
    log_bias = np.zeros_like(tv_error)
    for i, steps in enumerate(COUNT_LEVELS):
        prior, observer, mentor = weight_problems(rng, replicates, steps)
        exact = np.asarray(posterior.mentor_action_posterior(prior, observer, mentor), np.float64)
        alpha = prior + observer
        log_l = np.asarray(posterior.log_marginal_likelihood(alpha, mentor[:, None, :]))
        for k, K in enumerate(sample_sizes):
            key, key_w = jax.random.split(key)
            n = min(replicates, max(10, 200_000 // K))
            sampled = posterior.mentor_action_posterior(
                prior[:n], observer[:n], mentor[:n], method="sampled", key=key_w, num_samples=K
            )
            error = np.abs(np.asarray(sampled, np.float64) - exact[:n]).sum(-1)
            tv_error[i, k] = 0.5 * error.mean()
            log_l_hat = log_likelihood_sampled(rng, alpha[:n], mentor[:n], K)
            log_bias[i, k] = np.mean(log_l_hat - log_l[:n])
            independent = np.exp(log_l_hat - logsumexp(log_l_hat, -1, keepdims=True))
            tv_error_independent[i, k] = 0.5 * np.abs(independent - exact[:n]).sum(-1).mean()
        k10 = sample_sizes.index(10)
        print(
            f"[weights] {steps:5d} mentor steps: TV error at K=10 {tv_error[i, k10]:.3f}, "
            f"log L bias at K=10 {log_bias[i, k10]:.2f} nats",
            flush=True,
        )
    return tv_error, tv_error_independent, log_bias


# ---------------------------------------------------------------------------------------------
# Figures
# ---------------------------------------------------------------------------------------------


def plot_errors(records, path):
    """The error table: problems x quantities, in MCSE units (red: over the threshold)."""
    quantities = sorted({q for r in records for q in r["errors"]}, key=_quantity_order)
    table = np.array([[r["errors"].get(q, np.nan) for q in quantities] for r in records])
    labels = [
        f"{r['kind']} S={r['sizes']['S']} A={r['sizes']['A']} T={r['sizes']['T']} "
        f"J={r['sizes']['J']} (R-hat {r['diagnostics']['max_rhat']:.3f}, "
        f"ESS {r['diagnostics']['min_ess_bulk']:.0f}, thr {r['threshold']:.1f})"
        for r in records
    ]
    fig, ax = plt.subplots(figsize=(1.1 * len(quantities) + 5.5, 0.42 * len(records) + 1.8))
    image = ax.imshow(table, cmap="viridis", vmin=0, vmax=MAX_MCSE, aspect="auto")
    for (i, j), v in np.ndenumerate(table):
        if np.isfinite(v):
            over = v >= records[i]["threshold"]
            color = "red" if over else ("w" if v < 2.5 else "k")
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", color=color, fontsize=8)
    ax.set_xticks(range(len(quantities)), quantities, rotation=30, ha="right")
    ax.set_yticks(range(len(records)), labels, fontsize=8)
    fig.colorbar(image, ax=ax, label="max |NUTS − closed form| / MCSE")
    ax.set_title(
        "NumPyro oracle vs closed form: max error per problem and quantity\n"
        "in MCSE units (red: at or over the run's threshold)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _quantity_order(q):
    order = ["mean", "var", "freq", "joint_freq", "mean_none", "var_none"]
    return order.index(q) if q in order else len(order)


def plot_sbc(pits, path, rng):
    """ECDF − uniform CDF of the PIT values, with 95% simultaneous bands; a row per method."""
    fig, axes = plt.subplots(
        len(pits),
        len(SBC_QUANTITIES),
        figsize=(3.2 * len(SBC_QUANTITIES), 2.6 * len(pits)),
        squeeze=False,
        sharex=True,
    )
    for row, (label, pit) in enumerate(pits.items()):
        for q, name in enumerate(SBC_QUANTITIES):
            grid, ecdf, lower, upper = ecdf_pit(pit[:, q], 0.95, 1000, rng=rng)
            ax = axes[row, q]
            ax.fill_between(grid, lower - grid, upper - grid, step="post", alpha=0.3, color="C0")
            ax.step(grid, ecdf - grid, where="post", color="C3")
            ax.axhline(0, color="k", lw=0.5)
            ax.set_title(f"{label}: {name} (N={len(pit)})", fontsize=9)
            if q == 0:
                ax.set_ylabel("ECDF − u")
            if row == len(pits) - 1:
                ax.set_xlabel("PIT u")
    fig.suptitle("Simulation-based calibration: ECDF-PIT difference, 95% simultaneous band")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_weights(tv_error, tv_error_independent, log_bias, sample_sizes, path):
    """Sampled-weight error vs K per count level, and the log-space bias at K = 10."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    for i, steps in enumerate(COUNT_LEVELS):
        label = f"{steps} mentor step{'s' if steps > 1 else ''}"
        left.plot(sample_sizes, tv_error[i], "o-", color=f"C{i}", label=label)
        left.plot(sample_sizes, tv_error_independent[i], ":", color=f"C{i}", lw=1)
    left.axvline(10, color="k", lw=0.5, ls="--")
    left.set(xscale="log", yscale="log", xlabel="K (models sampled, Eq. 5)")
    left.set(ylabel="mean TV distance |ŵ − w|", title="Sampled vs exact mentor weights")
    left.plot([], [], "k:", lw=1, label="independent Eq. 5 (NumPy)")
    left.legend(fontsize=8)
    k10 = sample_sizes.index(10)
    for k, K in enumerate(sample_sizes):
        if K in (10, 100, 1000, 10_000):
            width = 2.5 if k == k10 else 1
            right.plot(COUNT_LEVELS, np.abs(log_bias[:, k]), "o-", label=f"K = {K}", lw=width)
    right.set(xscale="log", yscale="log", xlabel="mentor steps at the state")
    right.set(ylabel="|E[log L̂] − log L| (nats)", title="Bias of the Eq. 5 estimator in log space")
    right.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/validation"))
    parser.add_argument("--quick", action="store_true", help="the < 1 minute version")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    settings = QUICK if args.quick else DEFAULT
    args.out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    key_oracle, key_sbc, key_sbc_nuts, key_weights = jax.random.split(jax.random.key(args.seed), 4)
    rng = np.random.default_rng(args.seed)

    print(
        f"Oracle: NUTS on {len(settings.kinds)} random problems (and on the SBC datasets)",
        flush=True,
    )
    records = run_oracle(key_oracle, rng, settings)

    print(f"SBC: closed form on {settings.sbc_closed_form} datasets", flush=True)
    pits = {
        "closed form": sbc_closed_form(
            key_sbc, rng, settings.sbc_closed_form, settings.sbc_posterior_draws
        )
    }
    print(f"SBC: NUTS on {settings.sbc_nuts} datasets (one vectorised run)", flush=True)
    pits["NUTS"], sbc_record = sbc_nuts(
        key_sbc_nuts, rng, settings.sbc_nuts, settings.sbc_posterior_draws, settings.nuts
    )
    records.append(sbc_record)
    plot_errors(records, args.out / "oracle_errors.png")
    sbc = {
        label: dict(num_datasets=len(pit), quantities=sbc_summary(pit, rng))
        for label, pit in pits.items()
    }
    sbc["NUTS"]["diagnostics"] = sbc_record["diagnostics"]
    for label, summary in sbc.items():
        inside = [name for name, s in summary["quantities"].items() if s["inside_band"]]
        print(
            f"[sbc] {label}: inside the 95% band for {len(inside)}/{len(SBC_QUANTITIES)}",
            flush=True,
        )
    plot_sbc(pits, args.out / "sbc_ecdf_pit.png", rng)

    print("Sampled vs exact weights", flush=True)
    tv_error, tv_error_independent, log_bias = weight_errors(
        key_weights, rng, settings.weight_replicates, settings.sample_sizes
    )
    plot_weights(
        tv_error,
        tv_error_independent,
        log_bias,
        settings.sample_sizes,
        args.out / "sampled_weights.png",
    )

    seconds = time.perf_counter() - start
    report = dict(
        config=dict(
            seed=args.seed,
            quick=args.quick,
            nuts=dict(settings.nuts, num_chains=2),
            threshold_mcse=MAX_MCSE,
            float64=bool(jnp.result_type(float) == jnp.float64),
            versions=_versions(),
        ),
        oracle=records,
        max_error_mcse=max(r["max_error"] for r in records),
        all_within_threshold=all(r["within_threshold"] for r in records),
        sbc=sbc,
        sampled_weights=dict(
            sample_sizes=list(settings.sample_sizes),
            mentor_steps=list(COUNT_LEVELS),
            replicates=settings.weight_replicates,
            tv_error=tv_error.tolist(),
            tv_error_independent=tv_error_independent.tolist(),
            log_likelihood_bias=log_bias.tolist(),
        ),
        figures=["oracle_errors.png", "sbc_ecdf_pit.png", "sampled_weights.png"],
        seconds=seconds,
    )
    (args.out / "report.json").write_text(json.dumps(finite(report), indent=2, allow_nan=False))
    print(
        f"Max error {report['max_error_mcse']:.2f} MCSE over {len(records)} problems; "
        f"report in {args.out} ({seconds:.0f} s)",
        flush=True,
    )
    return report


def finite(x):
    """`x` with NaN and infinities replaced by None (strict JSON)."""
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite(v) for v in x]
    if isinstance(x, float | np.floating):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _versions():
    import arviz
    import numpyro

    return dict(jax=jax.__version__, numpyro=numpyro.__version__, arviz=arviz.__version__)


if __name__ == "__main__":
    main()
