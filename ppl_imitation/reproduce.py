"""Run an experiment of the registry: all agents on paired seeds, results, figure, summary.

`reproduce` is what `ppl-imitation reproduce` calls; `tune` is `ppl-imitation tune`.
"""

import json
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np
import xarray as xr

from ppl_imitation import agents, domains, harness, plots, results
from ppl_imitation.experiments import (
    EPSILON_GREEDY_AGENTS,
    EPSILON_GRID,
    TUNED_EPSILONS_PATH,
    Experiment,
    agent_settings,
    evaluation_key,
    learner_params,
    mentor_domains,
    registry_agent,
    tuned_epsilons,
    tuning_key,
)

TUNING_RUNS = 10


def check_agents(names: tuple[str, ...], experiment: Experiment | None = None) -> None:
    """ValueError naming the valid agents (and the experiment's variants) if any of `names`
    is unknown."""
    valid = agents.AGENT_NAMES + tuple(experiment.variants if experiment else ())
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(
            f"agents: unknown {', '.join(unknown)}; expected some of {', '.join(valid)}"
        )


def build(experiment: Experiment, name: str, settings: dict):
    """The experiment's agent `name` (a registry agent or a variant) with `settings`, its
    learner domain (with the variant's parameters) and the mentors' domains."""
    learner = domains.make_domain(experiment.domain, **learner_params(experiment, name))
    mentor = [domains.make_domain(m) for m in mentor_domains(experiment)]
    agent = agents.make_agent(registry_agent(experiment, name), learner, **settings)
    return agent, learner, mentor


def run_agents(
    experiment: Experiment,
    key: jax.Array,
    *,
    runs: int,
    steps: int,
    agent_names: tuple[str, ...],
    overrides: dict[str, dict] | None = None,
    progress: Callable[[str], None] = print,
) -> dict[str, np.ndarray]:
    """Rewards `[runs, steps]` per agent; every agent gets the same run keys (paired seeds)."""
    check_agents(agent_names, experiment)
    if runs < 1 or steps < 1:
        raise ValueError(f"runs, steps: expected positive integers, got {runs}, {steps}")
    rewards = {}
    for i, name in enumerate(agent_names, 1):
        settings = agent_settings(experiment, name) | (overrides or {}).get(name, {})
        agent, learner, mentor = build(experiment, name, settings)
        start = time.perf_counter()
        rewards[name] = harness.run_many(
            key, agent, learner, mentor, num_runs=runs, num_steps=steps
        )
        elapsed = time.perf_counter() - start
        shown = ", ".join(f"{k}={v}" for k, v in settings.items())
        progress(
            f"[{i}/{len(agent_names)}] {name:<6} {runs} runs x {steps} steps in {elapsed:6.1f} s"
            + (f" ({shown})" if shown else "")
        )
    return rewards


def reproduce(
    experiment: Experiment,
    *,
    runs: int,
    steps: int,
    agent_names: tuple[str, ...],
    seed: int,
    out: Path,
    progress: Callable[[str], None] = print,
) -> dict[str, Path]:
    """Run, then write `results.nc`, `curves.png` and `summary.txt` under `out/<experiment>`."""
    rewards = run_agents(
        experiment,
        evaluation_key(seed),
        runs=runs,
        steps=steps,
        agent_names=agent_names,
        progress=progress,
    )
    config = {
        "experiment": experiment.name,
        "domain": experiment.domain,
        "mentor_domains": list(mentor_domains(experiment)),
        "runs": runs,
        "steps": steps,
        "agents": {name: agent_settings(experiment, name) for name in agent_names},
        "registry_agents": {name: registry_agent(experiment, name) for name in agent_names},
        "learner_params": {name: learner_params(experiment, name) for name in agent_names},
    }
    ds = results.make_dataset(
        rewards, experiment=experiment.name, domain=experiment.domain, seed=seed, config=config
    )
    paths = write_results(ds, out, progress=progress)
    for name in agent_names:
        if agent_settings(experiment, name).get("none_of_the_above"):
            paths[f"none map {name}"] = paths["results"].parent / f"none_map_{name}.png"
            run_key = jax.random.split(evaluation_key(seed), runs)[0]  # run 0 of `rewards`
            none_weight_map(
                experiment, name, run_key=run_key, steps=steps, path=paths[f"none map {name}"]
            )
    return paths


def write_results(
    ds: xr.Dataset, out: Path, progress: Callable[[str], None] = print
) -> dict[str, Path]:
    """Write `results.nc`, `curves.png` and `summary.txt` of `ds` under `out/<experiment>`."""
    folder = Path(out) / ds.attrs["experiment"]
    folder.mkdir(parents=True, exist_ok=True)
    paths = {
        "results": folder / "results.nc",
        "figure": folder / "curves.png",
        "summary": folder / "summary.txt",
    }
    ds.to_netcdf(paths["results"], engine="h5netcdf")
    plots.plot_learning_curves(ds, paths["figure"])
    table = results.format_summary(results.summarize(ds))
    paths["summary"].write_text(
        f"{ds.attrs['experiment']}: {ds.sizes['run']} runs x {ds.sizes['step']} steps, "
        f"seed {ds.attrs['seed']}\n{table}\n"
    )
    progress(table)
    return paths


def none_weight_map(
    experiment: Experiment, name: str, *, run_key: jax.Array, steps: int, path: Path
) -> np.ndarray:
    """Where the ⊥ weight goes (SPEC 1.3): the final `w_s(⊥)` of the run `run_key` of agent
    `name` (a ⊥-enabled imitator), averaged per cell over its states weighted by the
    mentor's visits, drawn on the map. Returns the `[height, width]` map."""
    agent, learner, mentor = build(experiment, name, agent_settings(experiment, name))
    if learner.grid is None:
        raise ValueError(f"experiment: {experiment.name!r} has no grid domain to draw on")
    carry, _ = harness.rollout(run_key, agent, learner, mentor, steps)
    posterior = carry.agent_state.posterior
    visits = np.asarray(posterior.mentor_counts).sum(-1)
    visits = visits if visits.ndim == 1 else visits.sum(0)
    none_weight = np.asarray(posterior.weights)[:, -1]
    values = plots.cell_map(learner, none_weight, visits)
    plots.plot_cell_map(
        learner,
        values,
        path,
        title=f"{experiment.name}, {name}: final P(mentor action = ⊥), run 0, {steps} steps "
        "(mean over each cell's states, weighted by mentor visits)",
        label="w(⊥)",
    )
    return values


def tune(
    experiment: Experiment,
    *,
    runs: int = TUNING_RUNS,
    steps: int,
    agent_names: tuple[str, ...],
    seed: int,
    write: bool = True,
    progress: Callable[[str], None] = print,
) -> dict[str, float]:
    """Pick each ε-greedy agent's ε from SPEC 4's grid by mean reward over the horizon.

    Uses `tuning_key(seed)`, disjoint from the evaluation seeds. When `write`, stores the
    result in `tuned_epsilons.json` with the command that produced it.
    """
    key = tuning_key(seed)
    chosen = {}
    for name in agent_names:
        if name not in EPSILON_GREEDY_AGENTS:
            continue
        scores = {}
        for epsilon in EPSILON_GRID:
            rewards = run_agents(
                experiment,
                key,
                runs=runs,
                steps=steps,
                agent_names=(name,),
                overrides={name: {"epsilon": epsilon}},
                progress=progress,
            )
            scores[epsilon] = float(rewards[name].mean())
        chosen[name] = max(scores, key=scores.get)
        progress(
            f"{name}: ε = {chosen[name]} (mean reward per step "
            + ", ".join(f"{e}: {s:.4f}" for e, s in scores.items())
            + ")"
        )
    if write:
        stored = {"epsilons": tuned_epsilons(), "commands": {}}
        if TUNED_EPSILONS_PATH.exists():
            stored["commands"] = json.loads(TUNED_EPSILONS_PATH.read_text())["commands"]
        stored["epsilons"].setdefault(experiment.name, {}).update(chosen)
        commands = stored["commands"].setdefault(experiment.name, {})
        for name in chosen:
            commands[name] = (
                f"ppl-imitation tune {experiment.name} --agents {name} --runs {runs} "
                f"--steps {steps} --seed {seed}"
            )
        TUNED_EPSILONS_PATH.write_text(json.dumps(stored, indent=2, sort_keys=True) + "\n")
    return chosen
