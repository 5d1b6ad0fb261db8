"""ε tuning of the ε-greedy agents (docs/protocol.md): choosing each agent's ε from the grid
(`tune`, what `ppl-imitation tune` calls) and copying a choice into the shipped table that runs
read (`install_tuned_epsilons`, what `ppl-imitation use-epsilons` calls)."""

import functools
import json
from pathlib import Path

from ppl_imitation.learning.agents import EPSILON_GREEDY_AGENTS
from ppl_imitation.study import experiments
from ppl_imitation.study.experiments import (
    EPSILON_GRID,
    EXPERIMENTS,
    Experiment,
    registry_agent,
    resolve,
    tuning_key,
)
from ppl_imitation.study.outputs import write_files
from ppl_imitation.study.reproduce import Progress, check_agents, run_agent

TUNING_RUNS = 10


def tune(
    experiment: Experiment,
    *,
    runs: int = TUNING_RUNS,
    steps: int,
    agent_names: tuple[str, ...] | None = None,
    seed: int,
    grid: tuple[float, ...] = EPSILON_GRID,
    shard: bool = True,
    progress: Progress | None = None,
) -> dict[str, float]:
    """Pick each ε-greedy agent's ε from `grid` (default that of docs/protocol.md) by mean
    reward per step over the horizon; returns `{agent: ε}`. Changes no file (`tuning_record`,
    `install_tuned_epsilons`).

    Uses `tuning_key(seed)`, disjoint from the evaluation seeds. `agent_names` default to the
    experiment's ε-greedy agents; ValueError for an agent without ε."""
    progress = progress or Progress()
    agent_names = tune_agents(experiment, agent_names)
    grid = check_grid(grid)
    key = tuning_key(seed)
    run = functools.partial(  # every agent and ε on the same runs
        run_agent, key=key, runs=runs, steps=steps, shard=shard, progress=progress
    )
    chosen = {}
    for name in agent_names:
        scores = {e: float(run(resolve(experiment, name, {"epsilon": e})).mean()) for e in grid}
        chosen[name] = max(scores, key=scores.get)
        progress.line(
            f"{name}: ε = {chosen[name]} (mean reward per step "
            + ", ".join(f"{e}: {s:.4f}" for e, s in scores.items())
            + ")"
        )
    return chosen


def check_grid(grid) -> tuple[float, ...]:
    """`grid` as sorted floats; ValueError unless it is one or more distinct ε in [0, 1]."""
    values = sorted(float(e) for e in grid)
    if not values or len(set(values)) < len(values) or not 0.0 <= values[0] <= values[-1] <= 1.0:
        raise ValueError(f"grid: expected distinct ε values in [0, 1], got {list(grid)}")
    return tuple(values)


def tune_agents(experiment: Experiment, agent_names: tuple[str, ...] | None) -> tuple[str, ...]:
    """The agents `tune` tunes: `agent_names`, default the experiment's ε-greedy ones;
    ValueError for an unknown agent or one without ε."""
    greedy = [
        n for n in experiment.agents if registry_agent(experiment, n) in EPSILON_GREEDY_AGENTS
    ]
    agent_names = tuple(greedy if agent_names is None else agent_names)
    check_agents(agent_names, experiment)
    no_epsilon = [
        n for n in agent_names if registry_agent(experiment, n) not in EPSILON_GREEDY_AGENTS
    ]
    if no_epsilon or not agent_names:
        raise ValueError(
            f"agents: {', '.join(no_epsilon) or 'none given'} has no ε to tune; "
            f"tune takes the ε-greedy agents ({', '.join(EPSILON_GREEDY_AGENTS)})"
        )
    return agent_names


def tuning_record(
    experiment: Experiment,
    chosen: dict[str, float],
    *,
    runs: int,
    steps: int,
    seed: int,
    grid: tuple[float, ...] = EPSILON_GRID,
    testing: bool = False,
) -> dict:
    """`tune`'s result in the format of the shipped table (`tuned_epsilons.json`): the
    chosen ε and the command that reproduces each; and whether it was tuned with the testing
    preset (`testing`, which `install_tuned_epsilons` refuses unless forced)."""
    grid = check_grid(grid)
    shown = "" if grid == EPSILON_GRID else " --grid " + " ".join(f"{e:g}" for e in grid)
    return {
        "testing": testing,
        "epsilons": {experiment.name: dict(chosen)},
        "commands": {
            experiment.name: {
                name: f"ppl-imitation tune {experiment.name} --agents {name} --runs {runs} "
                f"--steps {steps} --seed {seed}{shown}"
                for name in chosen
            }
        },
    }


def install_tuned_epsilons(
    record_path: Path,
    table: Path | None = None,
    grid: tuple[float, ...] = EPSILON_GRID,
    *,
    force: bool = False,
) -> dict:
    """Copy the ε of a `tune` output file into the table `table` (default the shipped
    `experiments.TUNED_EPSILONS_PATH`; the entries of the file replace those of the table,
    the others are kept); every ε must be one of `grid`. Returns the record. ValueError when
    the file is not a `tune` output, or is a tuning of the testing preset (`tune --testing`)
    and not `force`."""
    record_path = Path(record_path)
    table = Path(table or experiments.TUNED_EPSILONS_PATH)
    try:
        record = json.loads(record_path.read_text())
        entries = [
            (experiment, name, float(epsilon), record["commands"][experiment][name])
            for experiment, chosen in record["epsilons"].items()
            for name, epsilon in chosen.items()
        ]
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
        raise ValueError(
            f"epsilons: {str(record_path)!r} is not an output of `ppl-imitation tune` ({error})"
        ) from None
    for experiment, name, epsilon, _ in entries:
        if (
            experiment not in EXPERIMENTS
            or epsilon not in grid
            or (registry_agent(EXPERIMENTS[experiment], name) not in EPSILON_GREEDY_AGENTS)
        ):
            raise ValueError(
                f"epsilons: {str(record_path)!r} has an unknown entry {experiment}/{name}={epsilon}"
            )
    if record.get("testing") and not force:
        raise ValueError(
            f"epsilons: {str(record_path)!r} is a tuning of the testing preset (`tune --testing`: "
            "too few runs and steps to choose ε); tune without --testing, or adopt it with --force"
        )
    stored = json.loads(table.read_text()) if table.exists() else {}
    stored = {"epsilons": {}, "commands": {}} | stored
    for experiment, name, epsilon, command in entries:
        stored["epsilons"].setdefault(experiment, {})[name] = epsilon
        stored["commands"].setdefault(experiment, {})[name] = command
    text = json.dumps(stored, indent=2, sort_keys=True) + "\n"
    write_files(table.parent, {table.name: lambda path: path.write_text(text)})
    return record
