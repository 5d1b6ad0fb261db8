"""The NUTS replicate study: is a large error of the oracle chance, a bias or a miscalibration?

    python -m validation.replicate_study [--out results/replicate_study] [--quick] [--seed 0]

A report's error of 5 MCSE says that NUTS and the closed form disagree, that the MCSE was
too small, or that a rare event happened. Three measurements tell them apart:

1. **The transform.** The log-Jacobian of the sparse stick-breaking transform the joint model
   samples in (`sparse_dirichlet.SparseStickBreakingTransform`) against `slogdet` of the
   Jacobian of the supported slots (`jax.jacfwd`, float64) on random support masks, and
   against NumPyro's `StickBreakingTransform` where every slot is supported.
2. **One row, no data.** NUTS on a single `Dir(1, ..., 1)` row with 3, 9 and 25 slots (the
   exact mean of a slot is `1/T`), `replicates` independent runs of 2 chains with the
   reports' draws (one vectorised call), in the project's model (`model.run_nuts` on a
   one-state problem without data) and in a plain `dist.Dirichlet` model, the control. Per
   slot count and quantity (mean and variance of slot 0): the bias of the estimates in
   standard errors of their replicate mean, the spread of the estimates over the mean
   reported MCSE (1 when the MCSE is right), the ESS over the draws, and the errors in MCSE
   units (`validation_metrics.mcse_errors`, the reports' yardstick).
3. **A report-like joint run.** The check at FlagWorld's BEBI history at t = 5,000 of
   `validate_on_history` (24 states, 4 chains of 1,000 draws), run `replicates` times
   independently (`validate_on_history.step_tail_errors`): the errors' sd, excess kurtosis,
   largest |z|, tail counts and fitted tail (`validation_metrics.fit_tail`).

Writes `report.json`, `rows.png` (the row errors' spread and bias per slot count, project
against control) and `joint_tail.png` (the joint run's tail against the normal's and the
fitted one) to `--out`.
"""

import time

import arviz as az
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
import numpyro
import numpyro.distributions as dist
from numpyro.distributions.transforms import StickBreakingTransform
from numpyro.infer import MCMC, NUTS

from ppl_imitation.inference import model
from ppl_imitation.inference import validation_metrics as metrics
from ppl_imitation.inference.sparse_dirichlet import SparseStickBreakingTransform
from ppl_imitation.study import validation_reports as reports
from validation import validate_on_history as voh
from validation.histories import make_history

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

SLOTS = (3, 9, 25)
NUTS_SETTINGS = dict(num_warmup=500, num_samples=1000)  # the reports' draws per chain
DEFAULT = dict(masks=300, row_replicates=200, joint_replicates=12, joint_case=voh.DEFAULT)
QUICK = dict(masks=30, row_replicates=10, joint_replicates=4, joint_case=voh.QUICK)


def jacobian_errors(key, num_masks, num_slots=6):
    """The largest |log-Jacobian − slogdet(jacfwd)| over `num_masks` random masks (float64),
    and |sparse − `StickBreakingTransform`| on full support."""
    worst, worst_full = 0.0, 0.0
    with jax.enable_x64(True):
        for key_m in jax.random.split(key, num_masks):
            key_mask, key_x = jax.random.split(key_m)
            mask = jax.random.bernoulli(key_mask, 0.6, (num_slots,))
            mask = mask.at[jax.random.randint(key_mask, (), 0, num_slots)].set(True)
            k = int(mask.sum())
            x = jax.random.normal(key_x, (num_slots - 1,), jnp.float64)
            transform = SparseStickBreakingTransform(mask)
            if k == 1:
                continue  # a point mass: no supported coordinate
            slots = np.flatnonzero(np.asarray(mask))[: k - 1]

            def supported(u, x=x, transform=transform, slots=slots, k=k):
                return transform(x.at[: k - 1].set(u))[slots]

            _, log_det = jnp.linalg.slogdet(jax.jacfwd(supported)(x[: k - 1]))
            auxiliary = jnp.sum(jax.scipy.stats.norm.logpdf(x[k - 1 :]))
            own = transform.log_abs_det_jacobian(x, None) - auxiliary
            worst = max(worst, float(jnp.abs(own - log_det)))
        full = jnp.ones(num_slots, bool)
        for key_x in jax.random.split(key, 20):
            x = jax.random.normal(key_x, (num_slots - 1,), jnp.float64)
            sparse, plain = SparseStickBreakingTransform(full), StickBreakingTransform()
            worst_full = max(
                worst_full,
                float(
                    jnp.abs(
                        sparse.log_abs_det_jacobian(x, None)
                        - plain.log_abs_det_jacobian(x, plain(x))
                    )
                ),
                float(jnp.abs(sparse(x) - plain(x)).max()),
            )
    return worst, worst_full


def _dirichlet_row(num_slots):
    numpyro.sample("D", dist.Dirichlet(jnp.ones(num_slots)))


def row_draws(key, num_slots, num_replicates, control):
    """Slot 0's draws `[R, 2, N]` of one `Dir(1, ..., 1)` row: `num_replicates` independent
    runs of 2 chains, the project's model (`control=False`) or a plain `dist.Dirichlet`."""
    C = 2 * num_replicates
    if control:
        mcmc = MCMC(
            NUTS(_dirichlet_row),
            num_chains=C,
            chain_method="vectorized",
            progress_bar=False,
            **NUTS_SETTINGS,
        )
        mcmc.run(key, num_slots)
        D = np.asarray(mcmc.get_samples(group_by_chain=True)["D"])  # [C, N, T]
    else:
        prior = np.ones((1, 1, num_slots))
        zeros = np.zeros((1, 1, num_slots))
        no_mentor = np.zeros((0, 1, num_slots))
        result = model.run_nuts(key, prior, zeros, no_mentor, num_chains=C, **NUTS_SETTINGS)
        D = result.D[:, :, 0, 0]  # [C, N, T]
    return np.asarray(D[..., 0], np.float64).reshape(num_replicates, 2, -1)


def row_summary(slot0, num_slots):
    """Per quantity (mean, var of slot 0): the bias in standard errors of the replicate mean,
    the spread of the estimates over the mean reported MCSE, the ESS over the draws, and the
    errors in MCSE units (the reports' yardstick, exact moments)."""
    T = num_slots
    mean, var = 1 / T, (T - 1) / (T**2 * (T + 1))
    prior = np.ones((1, 1, T))
    zeros = np.zeros((1, 1, T))
    moments = metrics.summand_moments(prior, zeros, zeros[0], np.ones((1, 1)))
    out = {}
    for q, exact, sd, skew in [
        ("mean", mean, moments.mean_sd[0, 0, 0], moments.mean_skewness[0, 0, 0]),
        ("var", var, moments.var_sd[0, 0, 0], moments.var_skewness[0, 0, 0]),
    ]:
        draws = slot0[..., None]  # [R, 2, N, 1]
        z = np.array(
            [
                metrics.mcse_errors(
                    d, np.array([exact]), q, sd=np.array([sd]), skewness=np.array([skew])
                )[0]
                for d in draws
            ]
        )
        summand = slot0 if q == "mean" else (slot0 - mean) ** 2
        estimate = summand.mean((1, 2))
        ess = np.array([float(az.ess(s, method="mean")) for s in summand])
        mcse = sd / np.sqrt(ess)
        R = len(estimate)
        out[q] = dict(
            bias_se=float((estimate.mean() - exact) / (estimate.std(ddof=1) / np.sqrt(R))),
            spread_over_mcse=float(estimate.std(ddof=1) / mcse.mean()),
            ess_over_draws=float(ess.mean() / slot0[0].size),
            z_sd=float(z.std()),
            z_max_abs=float(np.abs(z).max()),
        )
    return out


def plot_rows(rows, path):
    """Spread over MCSE and bias (SE) per slot count, project and control."""
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 3.8))
    for n, q in enumerate(("mean", "var")):
        for m, label in enumerate(("project", "control")):
            style = dict(color=f"C{n}", marker="os"[m], ls="-:"[m], label=f"{q}, {label}")
            left.plot(SLOTS, [rows[label][T][q]["spread_over_mcse"] for T in SLOTS], **style)
            right.plot(SLOTS, [rows[label][T][q]["bias_se"] for T in SLOTS], **style)
    for ax in (left, right):
        ax.set_xscale("log")
        ax.set_xticks(SLOTS, [str(T) for T in SLOTS])
        ax.minorticks_off()
    left.axhline(1, color="k", lw=0.6)
    left.set(
        xlabel="slots T",
        ylabel="sd of estimates / mean MCSE",
        title="Is the MCSE right? (1: yes)",
    )
    right.axhspan(-2, 2, color="0.9")
    right.set(
        xlabel="slots T",
        ylabel="bias / SE of the replicate mean",
        title="Is NUTS biased? (within ±2: no sign)",
    )
    right.legend(fontsize=8)
    fig.suptitle("NUTS on one Dir(1, ..., 1) row without data, independent replicates", fontsize=10)
    fig.tight_layout()
    reports.save_figure(fig, path)


def main(args):
    """The report, from its parsed command line (`reports.report_arguments`)."""
    sizes = QUICK if args.quick else DEFAULT
    start = time.perf_counter()
    key_jac, key_rows, key_history, key_joint = jax.random.split(jax.random.key(args.seed), 4)

    print(f"1. The transform's log-Jacobian on {sizes['masks']} random masks (float64)", flush=True)
    jacobian, full = jacobian_errors(key_jac, sizes["masks"])
    print(
        f"   largest |log-Jacobian - slogdet(jacfwd)| {jacobian:.1e}; against NumPyro's "
        f"stick-breaking on full support {full:.1e}",
        flush=True,
    )

    R = sizes["row_replicates"]
    print(f"2. One row without data: {R} NUTS replicates per slot count, project and control")
    rows = {"project": {}, "control": {}}
    for T, key_t in zip(SLOTS, jax.random.split(key_rows, len(SLOTS)), strict=True):
        for label, key_l in zip(rows, jax.random.split(key_t), strict=True):
            t0 = time.perf_counter()
            rows[label][T] = row_summary(row_draws(key_l, T, R, label == "control"), T)
            s = rows[label][T]
            print(
                f"   T={T:2d} {label}: "
                + "; ".join(
                    f"{q} bias {v['bias_se']:+.2f} SE, spread/MCSE {v['spread_over_mcse']:.2f}, "
                    f"ESS/draws {v['ess_over_draws']:.2f}, max |z| {v['z_max_abs']:.2f}"
                    for q, v in s.items()
                )
                + f" ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
    plot_rows(rows, args.out / "rows.png")

    settings = sizes["joint_case"]._replace(nuts_replicates=sizes["joint_replicates"])
    case = settings.cases[0]
    print(
        f"3. The joint: {case.label} t={max(case.steps)}, {settings.nuts_replicates} NUTS "
        "replicates",
        flush=True,
    )
    history = make_history(key_history, case)
    z = voh.step_tail_errors(key_joint, history, settings, settings.nuts_replicates)
    tail = metrics.fit_tail(z)
    joint = metrics.tail_record(z, tail)
    print(
        f"   {joint['num_errors']} errors: sd {joint['sd']:.3f}, excess kurtosis "
        f"{joint['excess_kurtosis']:+.3f}, max |z| {joint['max_abs']:.2f}; |z| > 4: "
        f"{joint['tails'][2]['below'] + joint['tails'][2]['above']} "
        f"(normal {joint['tails'][2]['normal']:.2f}); GPD shape {tail.shape:+.3f}",
        flush=True,
    )
    reports.plot_tail(z, tail, args.out / "joint_tail.png", f"{case.label} t={max(case.steps)}")

    seconds = time.perf_counter() - start
    report = dict(
        config=reports.report_config(
            args,
            sizes={k: v for k, v in sizes.items() if k != "joint_case"},
            nuts=NUTS_SETTINGS,
            slots=list(SLOTS),
            joint_case=case.label,
            joint_step=max(case.steps),
        ),
        jacobian=dict(max_error=jacobian, full_support_max_error=full),
        rows={label: {str(T): v for T, v in by_t.items()} for label, by_t in rows.items()},
        joint=joint,
        figures=["rows.png", "joint_tail.png"],
        seconds=seconds,
    )
    return reports.finish_report(args.out, report, "Replicate study done")


if __name__ == "__main__":
    reports.run_report(
        main, reports.report_arguments(__doc__, "results/replicate_study", "the small version")
    )
