"""The validation reports' figures and plumbing: the tail and error-table figures, the
reports' command line, running one as a command, and their writers (a temporary file,
renamed). The statistics the reports judge by are `validation_metrics`.

Used by `validation/validate_posterior.py`, `validation/validate_on_history.py`,
`validation/replicate_study.py` and their notebooks.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import norm

from ppl_imitation.inference.validation_metrics import MAX_MCSE, report_verdict, threshold

__all__ = [
    "finish_report",
    "finite",
    "oracle_verdicts",
    "plot_errors",
    "plot_tail",
    "quantity_order",
    "report_arguments",
    "report_config",
    "run_report",
    "save_figure",
    "verdict_line",
    "write_report",
]


def oracle_verdicts(records, tail):
    """The verdict fields every oracle report carries: its largest error over all runs (in
    MCSE), whether every run is within its threshold, and the report's own family-wise verdict
    (`validation_metrics.report_verdict`)."""
    return dict(
        max_error_mcse=max(r["max_error"] for r in records),
        all_within_threshold=all(r["within_threshold"] for r in records),
        report_verdict=report_verdict(records, tail),
    )


def report_config(args, **fields):
    """A report's `config`: its command line's seed and size (`report_arguments`), `fields`,
    whether JAX ran in float64, and the package versions."""
    import jax.numpy as jnp

    from ppl_imitation.study import results

    return dict(
        seed=args.seed,
        quick=args.quick,
        **fields,
        float64=bool(jnp.result_type(float) == jnp.float64),
        versions=results.package_versions(),
    )


def verdict_line(report, runs):
    """The one line an oracle report ends with: its largest error over `runs` (e.g. "12 NUTS
    runs"), whether every run is within its threshold, and the family-wise verdict."""
    verdict = report["report_verdict"]
    return (
        f"Max error {report['max_error_mcse']:.2f} MCSE over {runs} (all within threshold: "
        f"{report['all_within_threshold']}; over all {verdict['num_entries']} entries: "
        f"threshold {verdict['threshold']:.2f}, p-value {verdict['p_value']:.3g})"
    )


def plot_tail(errors, tail, path, title):
    """The tail frequency `P(|z| > c)` of pooled NUTS replicate errors against the normal's and
    the fitted tail's, log scale, with the thresholds of runs of 100 to 10,000 entries."""
    import matplotlib.pyplot as plt  # the reports choose the backend

    z = np.sort(np.abs(np.asarray(errors, np.float64)))
    grid = np.linspace(0, max(6.0, z[-1] + 0.5), 241)
    fig, ax = plt.subplots(figsize=(6.6, 4.2))
    ax.step(grid, 1 - np.searchsorted(z, grid, side="right") / z.size, where="post",
            label="NUTS replicates")  # fmt: skip
    ax.plot(grid, 2 * norm.sf(grid), "k-", lw=0.8, label="normal")
    above = grid[grid >= tail.cut]
    ax.plot(above, tail.sf(above), "C3--", lw=1,
            label=f"fitted tail (GPD over {tail.cut:g}: shape {tail.shape:+.2f})")  # fmt: skip
    for n, y in ((100, 0.3), (1000, 0.03), (10_000, 0.003)):
        ax.axvline(threshold(n, tail), color="0.6", lw=0.6, ls=":")
        ax.text(threshold(n, tail), y, f" n = {n:,}", fontsize=7, color="0.4")
    ax.set(yscale="log", xlabel="c (MCSE)", ylabel="P(|z| > c)", ylim=(1e-7, 1))
    ax.set_title(
        f"{title}\n{z.size:,} errors of independent NUTS replicates "
        "(dotted: the threshold of a run of n entries)",
        fontsize=9,
    )
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


def plot_errors(records, path):
    """The error table: problems x quantities, in MCSE units (red: over the threshold)."""
    quantities = sorted({q for r in records for q in r["errors"]}, key=quantity_order)
    table = np.array([[r["errors"].get(q, np.nan) for q in quantities] for r in records])
    labels = [
        f"{r['kind']} S={r['sizes']['S']} A={r['sizes']['A']} T={r['sizes']['T']} "
        f"J={r['sizes']['J']} (R-hat {r['diagnostics']['max_rhat']:.3f}, "
        f"ESS {r['diagnostics']['min_ess_bulk']:.0f}, thr {r['threshold']:.1f})"
        for r in records
    ]
    import matplotlib.pyplot as plt  # the reports choose the backend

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
    save_figure(fig, path)


def quantity_order(q):
    """The order of the quantities in the records and the error table."""
    order = ["mean", "var", "freq", "joint_freq", "mean_none", "var_none"]
    return order.index(q) if q in order else len(order)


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


def report_arguments(doc, default_out, quick_help, argv=None):
    """A report's command line, `--out`, `--quick`, `--seed` (`doc`: the report's docstring,
    whose first line describes it)."""
    parser = argparse.ArgumentParser(description=doc.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(default_out))
    parser.add_argument("--quick", action="store_true", help=quick_help)
    parser.add_argument("--seed", type=int, default=0)
    return parser.parse_args(argv)


def save_figure(fig, path, dpi=120, **kwargs):
    """`fig` saved to `path` (PNG) by `outputs.write_files`, then closed: through a temporary
    file beside it, renamed, so an earlier figure is replaced whole or not at all. `dpi` and
    `kwargs` go to `savefig`."""
    import matplotlib.pyplot as plt

    from ppl_imitation.study import outputs  # xarray and the plots: for the reports only

    path = Path(path)
    try:
        outputs.write_files(
            path.parent,
            {path.name: lambda temp: fig.savefig(temp, format="png", dpi=dpi, **kwargs)},
        )
    finally:
        plt.close(fig)


def run_report(main, args):
    """Run a report's `main(args)` (`args` from `report_arguments`) with its `--out` folder
    made and locked (`outputs.folder_lock`), as a command: a failure a user can cause (an
    `--out` that cannot be written or that another command holds, ValueError, OSError) is one
    line and exit 2; Ctrl-C (SIGTERM) is one line saying what was kept and exit 130 (143)."""
    from ppl_imitation.study import outputs

    name = Path(sys.argv[0]).stem if sys.argv and sys.argv[0] else "report"
    try:
        with outputs.sigterm_as_interrupt(), outputs.folder_lock(args.out):
            main(args)
    except KeyboardInterrupt as interrupt:
        print(
            "\ninterrupted: no report.json written (an earlier one is kept whole); the figures "
            "written before the interrupt are this run's",
            file=sys.stderr,
        )
        raise SystemExit(outputs.exit_status(interrupt)) from None
    except (ValueError, OSError) as error:
        message = outputs.one_line(error)
        print(f"{name}: error: {message}", file=sys.stderr)
        raise SystemExit(2) from None


def write_report(out, report):
    """`out/report.json`: `report` as strict JSON (`finite`), written by `outputs.write_files`
    (a temporary file beside it, renamed), so an earlier report is replaced whole or not at
    all."""
    from ppl_imitation.study import outputs

    text = json.dumps(finite(report), indent=2, allow_nan=False)
    outputs.write_files(Path(out), {"report.json": lambda path: path.write_text(text)})


def finish_report(out, report, summary):
    """`write_report(out, report)`, then `summary` (the report's last line, e.g. from
    `verdict_line`) printed with the folder and the report's seconds; returns `report`."""
    write_report(out, report)
    print(f"{summary}; report in {out} ({report['seconds']:.0f} s)", flush=True)
    return report
