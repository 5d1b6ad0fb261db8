"""The `ppl-imitation` command line: list, reproduce, study, tune, use-epsilons, merge,
summarize, findings, sensitivity, render.

Every failure a user can cause (bad names or values, paths that cannot be read or written,
damaged result files, a run that will not fit in memory) prints one line
(`ppl-imitation: error: ...`) and exits with status 2. Ctrl-C stops within a second or two
(the work runs in a worker thread that checks for a stop between chunks), prints one line
saying what was kept, and exits with status 130 (killing the processes it started, such as a
study's local Dask workers); SIGTERM (what batch schedulers send) does the same with status
143.
"""

import argparse
import contextlib
import json
import os
import sys
import threading
from pathlib import Path

from ppl_imitation import __version__
from ppl_imitation.learning.agents import EPSILON_GREEDY_AGENTS
from ppl_imitation.study import experiments
from ppl_imitation.study.experiments import EXPERIMENTS, get_experiment, resolve, tuned_epsilons

GRACE_S = 1.5  # how long Ctrl-C waits for the worker to stop cleanly before leaving


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _run_slice(text: str):
    from ppl_imitation.study.reproduce import parse_run_slice

    try:
        return parse_run_slice(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("run-slice: ")) from None


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"ppl-imitation: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="ppl-imitation",
        description="Bayesian imitation in RL (Price & Boutilier 2003): experiments. "
        "See docs/protocol.md for runs, seeds, tuning and outputs.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    sub.add_parser("list", help="experiments, agents and their settings")

    rep = sub.add_parser("reproduce", help="run an experiment; write netCDF, PNG and summaries")
    rep.add_argument("experiment", help="experiment id (see `ppl-imitation list`)")
    rep.add_argument("--runs", type=_positive, help="independent runs per agent (default 50)")
    rep.add_argument("--steps", type=_positive, help="steps per run (default: the horizon)")
    rep.add_argument(
        "--agents", nargs="+", help="agents to run (default: the experiment's; any of `list`)"
    )
    rep.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    rep.add_argument(
        "--out", type=Path, default=Path("results"), help="output folder (default results)"
    )
    rep.add_argument("--testing", action="store_true", help="use the tiny testing preset")
    rep.add_argument(
        "--setting",
        help="run the agents a reconstructed choice changes, made otherwise (see `list`), "
        "into OUT/EXPERIMENT@SETTING",
    )
    rep.add_argument(
        "--run-slice",
        type=_run_slice,
        metavar="I/N",
        help="run only the I-th of N contiguous slices of the runs (1-based), into "
        "OUT/EXPERIMENT-slice-I-of-N; `merge` joins the slices",
    )
    rep.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run: keep the agents it finished (OUT/.../parts)",
    )

    stu = sub.add_parser(
        "study",
        help="the whole study in one command: every experiment of WORK as tasks on a Dask "
        "cluster, then each experiment's outputs, the findings and the sensitivity table",
    )
    stu.add_argument(
        "work",
        nargs="?",
        default="paper",
        choices=("paper", "settings", "beyond", "all"),
        help="paper: the paper's six experiments (default); settings: those and every setting "
        "of the sensitivity table; beyond: the other experiments; all: everything",
    )
    stu.add_argument("--experiments", nargs="+", help="only these experiments (see `list`)")
    stu.add_argument("--settings", nargs="+", help="only these settings (see `list`)")
    stu.add_argument("--agents", nargs="+", help="only these agents (and variants)")
    stu.add_argument("--runs", type=_positive, help="runs per agent (default 50)")
    stu.add_argument("--steps", type=_positive, help="steps per run (default: each horizon)")
    stu.add_argument("--testing", action="store_true", help="use the tiny testing presets")
    stu.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    stu.add_argument(
        "--out", type=Path, default=Path("results"), help="output folder (default results)"
    )
    stu.add_argument(
        "--runs-per-task",
        type=_positive,
        metavar="K",
        help="runs per task (default: all of an agent's runs, so each worker compiles an "
        "agent once; smaller spreads one agent over more workers)",
    )
    where = stu.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=_positive,
        help="worker processes of the embedded local cluster (default: one per core)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="use the running Dask cluster at ADDRESS (tcp://host:8786) instead; docs/study.md",
    )

    tune = sub.add_parser(
        "tune",
        help="tune ε of the ε-greedy agents (docs/protocol.md); writes a file, changes nothing",
    )
    tune.add_argument("experiment", help="experiment id (see `ppl-imitation list`)")
    tune.add_argument("--runs", type=_positive, default=10, help="tuning runs (default 10)")
    tune.add_argument("--steps", type=_positive, help="steps per run (default: the horizon)")
    tune.add_argument("--agents", nargs="+", help="agents to tune (default: the ε-greedy ones)")
    tune.add_argument(
        "--seed",
        type=int,
        default=0,
        help="base seed (default 0); tuning runs use their own keys, disjoint from reproduce's",
    )
    tune.add_argument(
        "--grid",
        type=float,
        nargs="+",
        default=experiments.EPSILON_GRID,
        help="ε values to choose from (default the protocol's: "
        + " ".join(f"{e:g}" for e in experiments.EPSILON_GRID)
        + ")",
    )
    tune.add_argument("--testing", action="store_true", help="the tiny testing preset")
    tune.add_argument(
        "--out",
        type=Path,
        default=Path("results"),
        help="output folder: writes OUT/EXPERIMENT/tuned_epsilons.json (default results)",
    )

    use = sub.add_parser(
        "use-epsilons",
        help="copy the ε of a `tune` output into the shipped table "
        "ppl_imitation/study/tuned_epsilons.json (what `reproduce` uses)",
    )
    use.add_argument("file", type=Path, help="tuned_epsilons.json written by `tune`")
    use.add_argument(
        "--setting", help="copy into the table of this setting (epsilon-from-0) instead"
    )
    use.add_argument(
        "--force",
        action="store_true",
        help="adopt a tuning of the testing preset (`tune --testing`) too",
    )

    for command in (rep, tune):
        command.add_argument(
            "--no-shard", action="store_true", help="run on one device (no sharding of runs)"
        )
    merge = _reading_results(
        sub,
        "merge",
        "join results.nc of one experiment run agent by agent or in run slices; write all outputs",
    )
    merge.add_argument(
        "--out", type=Path, default=Path("results"), help="output folder (default results)"
    )
    merge.add_argument(
        "--agents", nargs="+", help="agents to keep, in this order (default: all, experiment order)"
    )
    for command in (rep, stu, tune, merge):
        command.add_argument(
            "--quiet", action="store_true", help="no progress lines, bars or tables"
        )

    summ = _reading_results(sub, "summarize", "one summary table over several results.nc")
    summ.add_argument("--csv", action="store_true", help="print CSV (as summary.csv) instead")

    find = _reading_results(
        sub,
        "findings",
        "the paper's findings against results.nc files: verdicts, and each verdict after Holm's "
        "correction over all the files' findings; CSV",
    )
    find.add_argument(
        "--csv", type=Path, metavar="PATH", help="also write the verdicts as CSV to PATH"
    )

    sens = _reading_results(
        sub,
        "sensitivity",
        "the findings under the defaults and under each setting (reproduce --setting)",
        "results.nc of the defaults and of settings",
    )
    sens.add_argument(
        "--csv", type=Path, metavar="PATH", help="also write the table as CSV to PATH"
    )

    ren = sub.add_parser("render", help="print a text map of a grid domain")
    ren.add_argument("domain", help="a grid domain (see `ppl-imitation list`)")
    return parser


def _reading_results(
    sub, name: str, help: str, results_help: str = "results.nc files of reproduce"
) -> argparse.ArgumentParser:
    """The subcommand `name`, whose positional arguments are results.nc files."""
    command = sub.add_parser(name, help=help)
    command.add_argument("results", nargs="+", type=Path, help=results_help)
    return command


def _grid_domains() -> list[str]:
    """The domains that `render` can draw (the grid ones)."""
    from ppl_imitation.learning import domains

    return [n for n in domains.DOMAIN_NAMES if domains.make_domain(n).grid is not None]


def _epsilon_of(experiment, agent: str) -> str:
    try:
        return str(resolve(experiment, agent).settings["epsilon"])
    except ValueError:  # no tuned ε
        return "not tuned"


def _list(args: argparse.Namespace, progress) -> None:
    """Experiments, agents, ε and settings, in columns as wide as their longest entry."""
    from ppl_imitation.learning import agents

    width = max(map(len, [*EXPERIMENTS, *experiments.SETTINGS]))  # the first column
    domain_width = max(len(e.domain) for e in EXPERIMENTS.values())
    print("experiments (ppl-imitation reproduce NAME):")
    for e in EXPERIMENTS.values():
        print(
            f"  {e.name:<{width}}  domain {e.domain:<{domain_width}}  default {e.default.runs} "
            f"runs x {e.default.steps} steps; testing {e.testing.runs} x {e.testing.steps}"
        )
        print(f"  {'':<{width}}  paper: {e.finding}")
    print("agents:")
    agent_width = max(map(len, agents.AGENT_NAMES))
    for name in agents.AGENT_NAMES:
        print(f"  {name:<{agent_width}}  {agents.describe_agent(name)}")
    tuned = tuned_epsilons()
    print("ε of the ε-greedy agents (tuned by `ppl-imitation tune`):")
    for e in EXPERIMENTS.values():
        shown = [f"{n}={_epsilon_of(e, n)}" for n in e.agents if n in EPSILON_GREEDY_AGENTS]
        status = "(tuned)" if e.name in tuned else "(not tuned)"
        print(f"  {e.name:<{width}}  " + ", ".join(shown) + (" " if shown else "") + status)
    print("settings (ppl-imitation reproduce EXPERIMENT --setting NAME; the sensitivity table):")
    for setting in experiments.SETTINGS.values():
        print(f"  {setting.name:<{width}}  {setting.choice}")
        print(
            f"  {'':<{width}}  agents {', '.join(setting.agents)} on "
            + ", ".join(setting.experiments)
        )
    print("grid domains (ppl-imitation render NAME): " + ", ".join(_grid_domains()))


def _render(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.learning import domains
    from ppl_imitation.study import gridplot

    grid = _grid_domains()
    if args.domain not in grid:
        raise ValueError(
            f"domain: cannot render {args.domain!r}; expected one of {', '.join(grid)}"
        )
    print(gridplot.render(domains.make_domain(args.domain)))


def _summarize(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import results

    datasets = [results.load(path) for path in args.results]
    print(results.format_csv(datasets) if args.csv else results.format_combined(datasets))


def _merge(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import outputs, results

    if len(args.results) < 2:
        raise ValueError(f"results: expected at least two files to merge, got {len(args.results)}")
    merged = results.merge([results.load(path) for path in args.results])
    present = [str(a) for a in merged["agent"].values]
    if args.agents:
        order = args.agents
    else:  # the experiment's agents in its order, then the others as given
        experiment = EXPERIMENTS.get(merged.attrs["experiment"])
        known = experiment.agents if experiment else ()
        order = [a for a in known if a in present] + [a for a in present if a not in known]
    paths = outputs.write_results(results.select(merged, order), args.out, progress=progress)
    for what, path in paths.items():
        print(f"{what}: {path}")


def _study(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import study

    jobs = study.plan(
        args.work,
        experiment_names=args.experiments and tuple(args.experiments),
        setting_names=args.settings and tuple(args.settings),
        agent_names=args.agents and tuple(args.agents),
        testing=args.testing,
        runs=args.runs,
        steps=args.steps,
    )
    paths = study.study(
        jobs,
        out=args.out,
        seed=args.seed,
        runs_per_task=args.runs_per_task,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=progress,
    )
    progress.line(f"wrote {len(paths)} files in {args.out}")


def _use_epsilons(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import tuning

    if args.setting:  # the table of a setting (`epsilon-from-0`), on its grid
        table = experiments.get_setting(args.setting).epsilons
        if table is None:
            raise ValueError(f"setting: {args.setting!r} has no table of tuned ε")
        grid = experiments.EPSILON_GRID_FROM_0
    else:
        table, grid = experiments.TUNED_EPSILONS_PATH, experiments.EPSILON_GRID
    record = tuning.install_tuned_epsilons(args.file, table, grid, force=args.force)
    if record.get("testing"):
        print(
            f"ppl-imitation: warning: {str(args.file)!r} is a tuning of the testing preset "
            "(`tune --testing`), adopted because of --force",
            file=sys.stderr,
        )
    print(f"{table}: now uses {record['epsilons']}")


def _csv_path(path: Path | None) -> Path | None:
    """`--csv PATH`, checked before any work: PATH is not a folder, and its folder exists (or
    is made) and can be written. ValueError naming PATH."""
    from ppl_imitation.study import outputs

    if path is not None:
        if path.is_dir():
            raise ValueError(f"csv: {str(path)!r} is a folder")
        try:
            outputs.prepare_folder(path.parent)
        except ValueError as error:
            raise ValueError(f"csv: {str(path)!r}: {str(error).removeprefix('out: ')}") from None
    return path


def _table(table: str, records: list[dict], columns: tuple[str, ...], csv_path) -> None:
    """Print `table`; with `--csv`, write `records` there as CSV (`outputs.write_files`)."""
    from ppl_imitation.study import findings, outputs

    print(table)
    if csv_path:
        text = findings.csv_text(records, columns)
        outputs.write_files(csv_path.parent, {csv_path.name: lambda path: path.write_text(text)})
        print(f"csv: {csv_path}")


def _findings(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import findings, results

    csv_path = _csv_path(args.csv)
    verdicts = findings.evaluate_table([results.load(path) for path in args.results])
    if not verdicts:
        raise ValueError("results: no paper findings for these experiments")
    records = [v._asdict() for v in verdicts]
    _table(findings.format_table(verdicts), records, findings.FINDINGS_COLUMNS, csv_path)


def _sensitivity(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import results, sensitivity

    csv_path = _csv_path(args.csv)
    names, rows = sensitivity.sensitivity([results.load(path) for path in args.results])
    if not rows:
        raise ValueError("results: none of the defaults' results of a paper experiment")
    records = sensitivity.sensitivity_records(names, rows)
    table = sensitivity.format_sensitivity(names, rows)
    _table(table, records, sensitivity.SENSITIVITY_COLUMNS, csv_path)


def _experiment_preset(args: argparse.Namespace):
    """The experiment `args` name (under `--setting`), its preset and the steps per run."""
    experiment = get_experiment(args.experiment)
    if getattr(args, "setting", None):
        experiment = experiments.under_setting(experiment, args.setting)
    preset = experiment.testing if args.testing else experiment.default
    return experiment, preset, args.steps or preset.steps


def _reproduce(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import reproduce

    experiment, preset, steps = _experiment_preset(args)
    agent_names = tuple(args.agents or experiment.agents)
    reproduce.check_agents(agent_names, experiment)
    runs = args.runs or preset.runs
    run_slice = args.run_slice
    progress.line(
        f"{reproduce.experiment_id(experiment)}: {len(agent_names)} agents, "
        f"{runs} runs x {steps} steps"
        + (f", runs slice {run_slice.index}/{run_slice.count}" if run_slice else "")
    )
    paths = reproduce.reproduce(
        experiment,
        runs=runs,
        steps=steps,
        agent_names=agent_names,
        out=args.out,
        run_slice=run_slice,
        resume=args.resume,
        **_running(args, progress),
    )
    for what, path in paths.items():
        print(f"{what}: {path}")


def _running(args: argparse.Namespace, progress) -> dict:
    """How `reproduce` and `tune` run their agents: `--seed`, `--no-shard` and progress."""
    return {"seed": args.seed, "shard": not args.no_shard, "progress": progress}


def _tune(args: argparse.Namespace, progress) -> None:
    from ppl_imitation.study import outputs, tuning

    experiment, preset, steps = _experiment_preset(args)
    runs = preset.runs if args.testing else args.runs
    agent_names = tuning.tune_agents(experiment, args.agents and tuple(args.agents))
    grid = tuning.check_grid(args.grid)  # every argument checked before the folder
    folder = outputs.prepare_folder(Path(args.out) / experiment.name)
    chosen = tuning.tune(
        experiment,
        runs=runs,
        steps=steps,
        agent_names=agent_names,
        grid=grid,
        **_running(args, progress),
    )
    record = tuning.tuning_record(
        experiment, chosen, runs=runs, steps=steps, seed=args.seed, grid=grid, testing=args.testing
    )
    text = json.dumps(record, indent=2, sort_keys=True) + "\n"
    paths = outputs.write_files(folder, {"tuned_epsilons.json": lambda path: path.write_text(text)})
    print(text, end="")
    print(
        f"written to {paths['tuned_epsilons.json']}; the shipped table is unchanged "
        f"(to use these values: ppl-imitation use-epsilons {paths['tuned_epsilons.json']})"
    )


COMMANDS = {  # one handler per command: `handler(args, progress)`
    "list": _list,
    "render": _render,
    "summarize": _summarize,
    "merge": _merge,
    "study": _study,
    "use-epsilons": _use_epsilons,
    "findings": _findings,
    "sensitivity": _sensitivity,
    "reproduce": _reproduce,
    "tune": _tune,
}


def _interruptible(work, progress) -> None:
    """Run `work()` in a worker thread. On Ctrl-C (or SIGTERM) ask it to stop
    (`progress.stop`), give it `GRACE_S` to end cleanly, print what was kept and leave at once
    with exit status 130 (143), killing the processes this one started: an XLA computation may
    still be in flight, and finalizing the interpreter under it can crash. Outputs are renamed
    into place under `COMMIT_LOCK`, so none is half-written."""
    import psutil

    from ppl_imitation.study import outputs, reproduce

    outcome, ended = {}, threading.Event()

    def target():
        try:
            work()
        except BaseException as error:  # noqa: BLE001 (re-raised in the main thread)
            outcome["error"] = error
        finally:
            ended.set()

    # An Event, not `Thread.join`: a join that Ctrl-C interrupts can mark a running thread as
    # stopped (CPython 3.12, bpo-45274), and the grace period would be skipped.
    threading.Thread(target=target, name="ppl-imitation", daemon=True).start()
    try:
        while not ended.wait(0.1):
            pass
    except KeyboardInterrupt as interrupt:
        progress.stop.set()
        try:
            ended.wait(GRACE_S)
        except KeyboardInterrupt:
            pass
        with outputs.COMMIT_LOCK:
            outputs.release_locks()  # the worker may never reach its own `finally`
            error = outcome.get("error")
            message = str(error) if isinstance(error, reproduce.Interrupted) else None
            print(f"\nppl-imitation: {message or progress.on_interrupt}", file=sys.stderr)
            for child in psutil.Process().children(recursive=True):
                with contextlib.suppress(psutil.Error):
                    child.kill()
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(outputs.exit_status(interrupt))
    if "error" in outcome:
        raise outcome["error"]


def main(argv: list[str] | None = None) -> int:
    """Entry point of `ppl-imitation`; returns the exit status."""
    parser = _parser()
    argv = sys.argv[1:] if argv is None else argv
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit:  # --help, --version, or a one-line usage error
        return exit.code
    import matplotlib

    matplotlib.use("Agg")  # figures are drawn in the worker thread, to files only
    from ppl_imitation.study import outputs, reproduce, runtime

    progress = reproduce.Progress(quiet=getattr(args, "quiet", False))
    try:
        with outputs.sigterm_as_interrupt():
            runtime.enable_compile_cache()
            runtime.use_every_core()
            _interruptible(lambda: COMMANDS[args.command](args, progress), progress)
    except KeyboardInterrupt as interrupt:
        message = str(interrupt) or progress.on_interrupt
        print(f"\nppl-imitation: {message}", file=sys.stderr)
        return outputs.exit_status(interrupt)
    except (ValueError, OSError) as error:
        message = outputs.one_line(error)
        print(f"ppl-imitation: error: {message}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
