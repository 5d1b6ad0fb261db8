"""Posterior validation report: the closed form against the NumPyro oracle (docs/model.md §1.2-1.5).

    python -m validation.validate_posterior [--out results/validation] [--quick] [--seed 0]

Writes to `--out`:

* `report.json`: per random problem the signed errors of the NUTS estimates against the
  closed form in Monte Carlo standard errors (means and variances of `D` and `D_⊥`, `π_m`
  frequencies, joint frequencies of two mentors; per quantity the largest |error|, the most
  negative and most positive ones, their mean), the ArviZ diagnostics (R-hat, bulk ESS,
  divergences) against the limits of `tests/inference/test_model.py`, the simulation-based
  calibration (SBC) summary, the yardstick's own calibration and the sampled-vs-exact
  mentor-weight errors (Eq. 5 against Eq. 4).
* `oracle_errors.png`: the error table in MCSE units.
* `sbc_closed_form.png`, `sbc_nuts.png`: ArviZ's ECDF-PIT difference plots with its PIT
  uniformity test (`pot_c`): the closed form (`sample_dynamics`, exact weights) on many
  simulated datasets, NUTS on fewer.
* `sampled_weights.png`: the error of the paper's sampled weights as `K` grows, per mentor
  count level, and the bias of `log L̂` in log space, which grows with the counts.
* `yardstick.png`: the tails of the errors of exact independent draws (no NUTS) in MCSE
  units against a normal's: the MCSE from the draws' sample sd, from the exact sd, and from
  the exact sd and skewness.
* `nuts_tail.png`: the tail `P(|z| > c)` of the errors of independent NUTS replicates (2
  chains each, the report's draws, on every random problem of the report and on 12 of the
  SBC datasets) against the normal's and the tail fitted to them
  (`validation_metrics.fit_tail`: a generalised Pareto distribution over 2 MCSE). That fit is
  the measured tail of the yardstick under NUTS: each NUTS run's threshold is the 5%
  Bonferroni bound over its compared entries under it (or under the normal where larger), at
  least 4 MCSE (`validation_metrics.threshold`), and `report_verdict` is the same test over
  all the report's entries.

Errors in MCSE units (`validation_metrics.mcse_errors`) use the exact standard deviations of
the closed form (`validation_metrics.summand_moments`): `sqrt(var)` for a mean, the sd of the
squared deviations (from the fourth central moments) for a variance, `sqrt(p (1 - p))` for a
frequency; the ESS is the draws'; and the exact skewness of the summand (third and sixth
central moments) maps the error to the normal scale. The draws' own sd of the squares would
do for large samples, but its ratio to the exact one has a heavy left tail for the
skewed squares of small Dirichlet entries, which makes the variances' errors heavy-tailed on
the negative side; with the exact sd alone, the skewness of a mean of skewed squares leaves
the positive tail heavy (the yardstick section shows both on exact draws).

SBC with NUTS is vectorised over datasets: the posterior factorises over states, so `N`
single-state datasets are one `N`-state problem and one NUTS run.
"""

import functools
import time
from typing import NamedTuple

import jax
import matplotlib
import numpy as np
from scipy.special import logsumexp
from scipy.stats import norm

from ppl_imitation.inference import model, posterior
from ppl_imitation.inference import validation_metrics as metrics
from ppl_imitation.study import validation_reports as reports
from validation.sbc import (
    SBC_ALPHA,
    SBC_FIGURES,
    SBC_QUANTITIES,
    SBC_SLOTS,
    nuts_pit,
    plot_sbc,
    sbc_closed_form,
    sbc_subset,
    sbc_summary,
    simulate_datasets,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

KINDS = ("homogeneous", "none", "two_mentors", "two_mentors_none", "sparse")
SAMPLE_SIZES = (1, 3, 10, 30, 100, 1000, 10_000)  # K in Eq. 5
COUNT_LEVELS = (1, 10, 100, 1000)  # mentor transitions at the state


class Settings(NamedTuple):
    """Sizes of the report."""

    kinds: tuple[str, ...]  # one random NUTS problem per kind
    nuts: dict  # num_warmup, num_samples (2 chains, vectorised)
    sbc_closed_form: int  # SBC datasets for the closed form
    sbc_nuts: int  # SBC datasets for NUTS (one run; also an oracle problem)
    sbc_posterior_draws: int  # posterior draws per dataset for the ranks
    weight_replicates: int  # problems per mentor count level
    sample_sizes: tuple[int, ...]  # K of Eq. 5
    yardstick_datasets: int  # single-state SBC-like datasets for the yardstick's calibration
    yardstick_replicates: int  # replicates of exact draws (the NUTS draws' size) per dataset
    nuts_replicates: int  # independent NUTS runs per oracle problem for the measured tail


DEFAULT = Settings(
    kinds=KINDS,
    nuts=dict(num_warmup=500, num_samples=1000),
    sbc_closed_form=1000,
    sbc_nuts=200,
    sbc_posterior_draws=99,
    weight_replicates=200,
    sample_sizes=SAMPLE_SIZES,
    yardstick_datasets=100,
    yardstick_replicates=200,
    nuts_replicates=20,
)
QUICK = Settings(  # about 2 minutes of CPU, for the tests: NUTS only on the SBC datasets
    kinds=(),
    nuts=dict(num_warmup=300, num_samples=1000),  # tests/inference/test_model.py's draws
    sbc_closed_form=100,
    sbc_nuts=12,
    sbc_posterior_draws=99,
    weight_replicates=10,
    sample_sizes=(1, 10, 10_000),
    yardstick_datasets=50,
    yardstick_replicates=40,
    nuts_replicates=3,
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


def oracle_errors(result, exact):
    """Signed errors (MCSE units) of a `NutsResult` against `closed_form`, per quantity.

    Returns:
      dict quantity -> 1-D signed errors over the compared entries (constant entries, e.g.
      point-mass rows, are left out).
    """
    errors = {q: e[mask] for q, (e, mask) in metrics.entry_errors(result, exact).items()}
    indicators, pairs = metrics.frequency_indicators(
        result.mentor_action, exact["weights"].shape[-1]
    )
    errors["freq"] = metrics.mcse_errors(indicators, exact["weights"], "freq").ravel()
    if pairs is not None:  # two mentors
        errors["joint_freq"] = metrics.mcse_errors(pairs, exact["joint"], "freq").ravel()
    return dict(sorted(errors.items(), key=lambda item: reports.quantity_order(item[0])))


def oracle_record(kind, problem, result, seconds, tail):
    """The report's entry for one NUTS run, printed as a progress line."""
    errors = oracle_errors(result, metrics.closed_form(problem))
    return metrics.nuts_record(kind, problem, result, errors, seconds, tail)


def run_oracle(key, problems, nuts_settings, tail):
    """NUTS on the random problems (`kind -> problem`); returns one record per problem."""
    records = []
    keys = jax.random.split(key, len(problems))
    for n, ((kind, problem), key_run) in enumerate(zip(problems.items(), keys, strict=True)):
        print(f"[oracle {n + 1}/{len(problems)}]", flush=True)
        start = time.perf_counter()
        result = model.run_nuts(key_run, **problem, num_chains=2, **nuts_settings)
        records.append(oracle_record(kind, problem, result, time.perf_counter() - start, tail))
    return records


def measure_tail(key, problems, sbc_problem, num_replicates, nuts_settings):
    """The yardstick under NUTS: the errors of `num_replicates` independent runs (2 chains,
    the report's draws) on each of the report's random problems (`kind -> problem`) and on
    the first `TAIL_SBC_DATASETS` of the SBC datasets `sbc_problem`, pooled over problems
    and quantities (`validation_metrics.replicate_errors`), and their tail.

    Returns:
      `(errors [E], tail, record)`: the `validation_metrics.Tail` fitted to them and the
      report's record (`validation_metrics.tail_record`, with the replicates and seconds).
    """
    problems = {**problems, "sbc datasets": sbc_subset(sbc_problem, TAIL_SBC_DATASETS)}

    def replicates():
        keys = jax.random.split(key, len(problems))
        for (label, problem), key_p in zip(problems.items(), keys, strict=True):
            exact = metrics.closed_form(problem)
            errors_of = functools.partial(oracle_errors, exact=exact)
            errors = metrics.replicate_errors(
                key_p, problem, errors_of, num_replicates, nuts_settings
            )
            yield label, np.concatenate(list(errors.values()))

    return metrics.measured_tail(replicates(), num_replicates)


# ---------------------------------------------------------------------------------------------
# Simulation-based calibration
# ---------------------------------------------------------------------------------------------

# The SBC datasets the replicates measure the tail on: the same kind of one-state problems
# as the SBC run, fewer (the replicates of 200 datasets would take most of the report).
TAIL_SBC_DATASETS = 12


def sbc_nuts(key, rng, datasets, num_draws, nuts_settings, tail):
    """PIT values `[N, Q]` of NUTS (one run over the `N` single-state datasets `(problem,
    truth)` of `simulate_datasets`), and the run's oracle record (its draws against the
    closed form)."""
    problem, truth = datasets
    start = time.perf_counter()
    result = model.run_nuts(key, **problem, num_chains=2, **nuts_settings)
    record = oracle_record("sbc datasets", problem, result, time.perf_counter() - start, tail)
    return nuts_pit(rng, result, truth, num_draws), record


# ---------------------------------------------------------------------------------------------
# The yardstick on independent draws from the exact posterior
# ---------------------------------------------------------------------------------------------

TAIL_CUTS = (2.0, 3.0, 4.0)
NORMAL_TAILS_FROM = 3.0  # the tails a threshold of 4 MCSE rests on


def yardstick_errors(key, problem, num_replicates, num_chains, num_samples):
    """Signed errors of exact, independent posterior draws (`sample_dynamics`, no NUTS) in
    MCSE units: the yardstick's own calibration, standard normal when it is right.

    Each replicate is `num_chains x num_samples` draws of `D` at every state of `problem`
    (one mentor), measured as the NUTS draws are, with three yardsticks: `"sample"` (the
    MCSE from the draws' sample sd), `"exact"` (from the exact sd) and `"exact+skew"` (the
    exact sd and skewness, the report's).

    Returns:
      dict `(quantity, yardstick)` -> 1-D errors (`quantity` `"mean"` or `"var"`).
    """
    args = (problem["prior"], problem["observer_counts"], problem["mentor_counts"][0])
    weights = posterior.mentor_action_posterior(*args, none_prior=problem.get("none_prior"))
    exact = metrics.closed_form(problem)
    scales = {
        "sample": lambda q: {},
        "exact": lambda q: dict(sd=exact[f"{q}_sd"]),
        "exact+skew": lambda q: dict(sd=exact[f"{q}_sd"], skewness=exact[f"{q}_skewness"]),
    }
    out = {(q, y): [] for q in ("mean", "var") for y in YARDSTICKS}
    for key_r in jax.random.split(key, num_replicates):
        D = posterior.sample_dynamics(key_r, *args, weights, num_samples=num_chains * num_samples)
        D = np.asarray(D, np.float64).reshape((num_chains, num_samples) + D.shape[1:])
        ess = {q: metrics.summand_ess(D, q) for q in ("mean", "var")}  # once per quantity
        for q, y in out:
            errors = metrics.mcse_errors(D, exact[q], q, ess=ess[q], **scales[y](q))
            out[q, y].append(errors[exact["varying"]])
    return {k: np.concatenate(v) for k, v in out.items()}


YARDSTICKS = ("sample", "exact", "exact+skew")


def tail_summary(errors, row_size):
    """Per `(quantity, yardstick)`: the fractions of errors below `-c` and above `c` for `c` in
    `TAIL_CUTS`, the normal's, and whether every count at `c >= NORMAL_TAILS_FROM` is within
    4 standard errors of the normal's. Errors of one row of `D` are dependent (its entries
    sum to 1): the count's variance is at most `row_size` times the binomial one, the bound
    used."""
    out = {}
    for (q, yardstick), z in errors.items():
        n, tails = z.size, []
        normal_tails = True
        for c in TAIL_CUTS:
            p = float(norm.sf(c))
            tolerance = 4 * np.sqrt(row_size * n * p * (1 - p))
            below, above = int(np.sum(z < -c)), int(np.sum(z > c))
            if c >= NORMAL_TAILS_FROM:
                normal_tails &= max(abs(below - n * p), abs(above - n * p)) <= tolerance
            tails.append(dict(cut=c, below=below / n, above=above / n, normal=p))
        out[f"{q}, {yardstick}"] = dict(
            num_errors=n, tails=tails, normal_tails=bool(normal_tails), mean=float(z.mean())
        )
    return out


def plot_yardstick(errors, path):
    """Tail frequencies `P(z < -c)` and `P(z > c)` of the yardstick errors against a normal."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    grid = np.linspace(0, 5, 101)
    for ax, q in zip(axes, ("mean", "var"), strict=True):
        for n, yardstick in enumerate(YARDSTICKS):
            z = np.sort(errors[q, yardstick])
            below = np.searchsorted(z, -grid) / z.size
            above = 1 - np.searchsorted(z, grid, side="right") / z.size
            ax.step(grid, below, where="post", color=f"C{n}", label=f"{yardstick}: P(z < −c)")
            ax.step(grid, above, ":", where="post", color=f"C{n}", label=f"{yardstick}: P(z > c)")
        ax.plot(grid, norm.sf(grid), "k-", lw=0.8, label="normal")
        ax.set(yscale="log", xlabel="c", ylim=(0.5 / z.size, 1), title=f"{q} of D")
    axes[0].set_ylabel("tail frequency")
    axes[1].legend(fontsize=7)
    fig.suptitle(
        f"The yardstick on exact independent draws ({errors['var', 'exact'].size} errors per "
        "line): MCSE from the sample sd, the exact sd, the exact sd and skewness",
        fontsize=10,
    )
    fig.tight_layout()
    reports.save_figure(fig, path)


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
    reports.save_figure(fig, path)


# ---------------------------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------------------------


def main(args):
    """The report, from its parsed command line (`reports.report_arguments`)."""
    settings = QUICK if args.quick else DEFAULT
    start = time.perf_counter()
    keys = jax.random.split(jax.random.key(args.seed), 6)
    key_oracle, key_sbc, key_sbc_nuts, key_weights, key_yardstick, key_tail = keys
    rng = np.random.default_rng(args.seed)
    problems = {kind: random_problem(rng, kind) for kind in settings.kinds}

    print(f"SBC: closed form on {settings.sbc_closed_form} datasets", flush=True)
    pits = {
        "closed form": sbc_closed_form(
            key_sbc, rng, settings.sbc_closed_form, settings.sbc_posterior_draws
        )
    }
    datasets = simulate_datasets(rng, settings.sbc_nuts)

    R = settings.nuts_replicates
    print(
        f"The yardstick under NUTS: {R} independent runs of 2 chains on each of the "
        f"{len(problems)} random problems and {TAIL_SBC_DATASETS} of the SBC datasets",
        flush=True,
    )
    tail_errors, tail, tails = measure_tail(key_tail, problems, datasets[0], R, settings.nuts)
    reports.plot_tail(
        tail_errors, tail, args.out / "nuts_tail.png", "The yardstick under NUTS (random problems)"
    )

    print(f"Oracle: NUTS on {len(problems)} random problems (and on the SBC datasets)", flush=True)
    records = run_oracle(key_oracle, problems, settings.nuts, tail)
    print(f"SBC: NUTS on {settings.sbc_nuts} datasets (one vectorised run)", flush=True)
    start_sbc = time.perf_counter()
    pits["NUTS"], sbc_record = sbc_nuts(
        key_sbc_nuts, rng, datasets, settings.sbc_posterior_draws, settings.nuts, tail
    )
    sbc_seconds = time.perf_counter() - start_sbc
    records.append(sbc_record)
    reports.plot_errors(records, args.out / "oracle_errors.png")
    sbc = {
        label: dict(num_datasets=len(pit), quantities=sbc_summary(pit))
        for label, pit in pits.items()
    }
    sbc["NUTS"]["diagnostics"] = sbc_record["diagnostics"]
    sbc["NUTS"]["seconds"] = sbc_seconds
    for label, summary in sbc.items():
        good = [name for name, s in summary["quantities"].items() if s["calibrated"]]
        print(
            f"[sbc] {label}: uniformity p-value >= {SBC_ALPHA:.4f} for "
            f"{len(good)}/{len(SBC_QUANTITIES)}",
            flush=True,
        )
    for label, pit in pits.items():
        plot_sbc(pit, label, args.out / SBC_FIGURES[label])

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

    n = settings.yardstick_datasets
    print(f"Yardstick: exact draws, {settings.yardstick_replicates} replicates x {n} datasets")
    problem, _ = simulate_datasets(rng, n)
    num_chains, num_samples = 2, settings.nuts["num_samples"]
    errors = yardstick_errors(
        key_yardstick, problem, settings.yardstick_replicates, num_chains, num_samples
    )
    yardstick = tail_summary(errors, SBC_SLOTS)
    for label, summary in yardstick.items():
        at_3 = {t["cut"]: t for t in summary["tails"]}[3.0]
        print(
            f"[yardstick] {label}: P(z < -3) {at_3['below']:.2e}, P(z > 3) {at_3['above']:.2e} "
            f"(normal {at_3['normal']:.2e}); normal tails: {summary['normal_tails']}",
            flush=True,
        )
    plot_yardstick(errors, args.out / "yardstick.png")

    seconds = time.perf_counter() - start
    report = dict(
        config=reports.report_config(
            args,
            nuts=dict(settings.nuts, num_chains=2),
            threshold_mcse=metrics.MAX_MCSE,
            nuts_replicates=R,
        ),
        oracle=records,
        **reports.oracle_verdicts(records, tail),
        all_diagnostics_within_limits=all(r["diagnostics_within_limits"] for r in records),
        nuts_tail=tails,
        sbc=sbc,
        yardstick=dict(
            num_datasets=n,
            replicates=settings.yardstick_replicates,
            draws=dict(num_chains=num_chains, num_samples=num_samples),
            errors=yardstick,
        ),
        sampled_weights=dict(
            sample_sizes=list(settings.sample_sizes),
            mentor_steps=list(COUNT_LEVELS),
            replicates=settings.weight_replicates,
            tv_error=tv_error.tolist(),
            tv_error_independent=tv_error_independent.tolist(),
            log_likelihood_bias=log_bias.tolist(),
        ),
        figures=[
            "oracle_errors.png",
            *SBC_FIGURES.values(),
            "sampled_weights.png",
            "yardstick.png",
            "nuts_tail.png",
        ],
        seconds=seconds,
    )
    summary = reports.verdict_line(report, f"{len(records)} problems")
    return reports.finish_report(args.out, report, summary)


if __name__ == "__main__":
    reports.run_report(
        main, reports.report_arguments(__doc__, "results/validation", "the < 1 minute version")
    )
