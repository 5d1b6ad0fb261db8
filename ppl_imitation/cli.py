"""The `ppl-imitation` command line: list, reproduce, tune, merge, summarize, render.

Bad names or values print one line (`ppl-imitation: error: ...`) and exit with status 2.
"""

import argparse
import os
import sys
from pathlib import Path

from ppl_imitation.experiments import (
    DEFAULT_EPSILON,
    EPSILON_GREEDY_AGENTS,
    EXPERIMENTS,
    agent_settings,
    get_experiment,
    tuned_epsilons,
)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"ppl-imitation: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ppl-imitation",
        description="Bayesian imitation in RL (Price & Boutilier 2003): experiments.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="experiments, agents and their settings")

    rep = sub.add_parser("reproduce", help="run an experiment; write netCDF, PNG and summary")
    rep.add_argument("experiment", help="experiment id (see `ppl-imitation list`)")
    rep.add_argument("--runs", type=_positive, help="independent runs per agent (default 50)")
    rep.add_argument("--steps", type=_positive, help="steps per run (default: the horizon)")
    rep.add_argument(
        "--agents", nargs="+", help="agents to run (default: the experiment's; any of `list`)"
    )
    rep.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    rep.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    rep.add_argument("--testing", action="store_true", help="use the tiny testing preset")

    tune = sub.add_parser("tune", help="tune ε of the ε-greedy agents (SPEC 4)")
    tune.add_argument("experiment")
    tune.add_argument("--runs", type=_positive, default=10, help="tuning runs (default 10)")
    tune.add_argument("--steps", type=_positive, help="steps per run (default: the horizon)")
    tune.add_argument("--agents", nargs="+", help="agents to tune (default: the ε-greedy ones)")
    tune.add_argument("--seed", type=int, default=0)
    tune.add_argument("--testing", action="store_true", help="tiny preset; nothing written")

    merge = sub.add_parser(
        "merge", help="join results.nc of one experiment run agent by agent; write all outputs"
    )
    merge.add_argument("results", nargs="+", type=Path, help="results.nc files of reproduce")
    merge.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    merge.add_argument(
        "--agents", nargs="+", help="agents to keep, in this order (default: all, experiment order)"
    )

    summ = sub.add_parser("summarize", help="one summary table over several results.nc")
    summ.add_argument("results", nargs="+", type=Path, help="results.nc files of reproduce")

    find = sub.add_parser(
        "findings", help="the paper's findings against results.nc files: verdicts, CSV"
    )
    find.add_argument("results", nargs="+", type=Path, help="results.nc files of reproduce")
    find.add_argument("--csv", type=Path, default=Path("results/findings.csv"), help="CSV to write")

    ren = sub.add_parser("render", help="print a text map of a grid domain")
    ren.add_argument("domain")
    return parser


def _list() -> None:
    from ppl_imitation import agents, domains

    print("experiments (ppl-imitation reproduce NAME):")
    for e in EXPERIMENTS.values():
        print(
            f"  {e.name:<22} domain {e.domain:<22} default {e.default.runs} runs x "
            f"{e.default.steps} steps; testing {e.testing.runs} x {e.testing.steps}"
        )
        print(f"  {'':<22} paper: {e.finding}")
    print("agents:")
    for name in agents.AGENT_NAMES:
        print(f"  {name:<8} {agents.describe_agent(name)}")
    tuned = tuned_epsilons()
    print(f"ε of the ε-greedy agents (tuned by `ppl-imitation tune`; else {DEFAULT_EPSILON}):")
    for e in EXPERIMENTS.values():
        shown = {n: agent_settings(e, n)["epsilon"] for n in e.agents if n in EPSILON_GREEDY_AGENTS}
        status = "tuned" if e.name in tuned else "default, not tuned"
        print(f"  {e.name:<22} " + ", ".join(f"{n}={v}" for n, v in shown.items()) + f" ({status})")
    print("domains (ppl-imitation render NAME): " + ", ".join(domains.DOMAIN_NAMES))


def _run(args: argparse.Namespace) -> None:
    from ppl_imitation import domains, reproduce

    if args.command == "list":
        _list()
    elif args.command == "render":
        print(domains.render(domains.make_domain(args.domain)))
    elif args.command == "findings":
        import xarray as xr

        from ppl_imitation import findings

        verdicts = []
        for path in args.results:
            if not path.is_file():
                raise ValueError(f"results: no file {str(path)!r}")
            try:
                ds = xr.load_dataset(path, engine="h5netcdf")
            except OSError as error:
                raise ValueError(f"results: cannot read {str(path)!r} ({error})") from None
            if "experiment" not in ds.attrs or "reward" not in ds:
                raise ValueError(f"results: {str(path)!r} is not a results.nc of reproduce")
            verdicts += findings.evaluate_all(ds)
        if not verdicts:
            raise ValueError("results: no paper findings for these experiments")
        print(findings.format_table(verdicts))
        findings.write_csv(verdicts, args.csv)
        print(f"csv: {args.csv}")
    elif args.command in ("merge", "summarize"):
        import xarray as xr

        from ppl_imitation import results

        for path in args.results:
            if not path.is_file():
                raise ValueError(f"results: no file {str(path)!r}")
        datasets = [xr.load_dataset(path, engine="h5netcdf") for path in args.results]
        if args.command == "summarize":
            print(results.format_combined(datasets))
        else:
            merged = results.merge(datasets)
            present = [str(a) for a in merged["agent"].values]
            if args.agents:
                order = args.agents
            else:  # the experiment's agents in its order, then the others as given
                known = EXPERIMENTS[merged.attrs["experiment"]].agents
                order = [a for a in known if a in present] + [a for a in present if a not in known]
            paths = reproduce.write_results(results.select(merged, order), args.out)
            for what, path in paths.items():
                print(f"{what}: {path}")
    else:
        experiment = get_experiment(args.experiment)
        preset = experiment.testing if args.testing else experiment.default
        steps = args.steps or preset.steps
        if args.command == "reproduce":
            agent_names = tuple(args.agents or experiment.agents)
            reproduce.check_agents(agent_names, experiment)
            runs = args.runs or preset.runs
            print(f"{experiment.name}: {len(agent_names)} agents, {runs} runs x {steps} steps")
            paths = reproduce.reproduce(
                experiment,
                runs=runs,
                steps=steps,
                agent_names=agent_names,
                seed=args.seed,
                out=args.out,
            )
            for what, path in paths.items():
                print(f"{what}: {path}")
        else:
            agent_names = tuple(args.agents or experiment.agents)
            reproduce.check_agents(agent_names, experiment)
            runs = preset.runs if args.testing else args.runs
            reproduce.tune(
                experiment,
                runs=runs,
                steps=steps,
                agent_names=agent_names,
                seed=args.seed,
                write=not args.testing,
            )


def _enable_compile_cache() -> None:
    """Keep compiled runs on disk so that a second `reproduce` skips most compile time.

    The folder is `$PPL_IMITATION_CACHE` (default `~/.cache/ppl_imitation/jax`); set it to
    an empty string to disable the cache.
    """
    import jax

    folder = os.environ.get("PPL_IMITATION_CACHE", "~/.cache/ppl_imitation/jax")
    if folder:
        jax.config.update("jax_compilation_cache_dir", os.path.expanduser(folder))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def main(argv: list[str] | None = None) -> int:
    """Entry point of `ppl-imitation`; returns the exit status."""
    parser = _parser()
    args = parser.parse_args(argv)
    _enable_compile_cache()
    try:
        _run(args)
    except ValueError as error:
        print(f"ppl-imitation: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
