"""Experiment results: an `xarray.Dataset` with dims (agent, run, step), netCDF I/O, summary.

Variables:
  reward    [agent, run, step]  reward collected at each step of each run.
  windowed  [agent, run, step]  total reward over the last `window` steps (SPEC 4's curve).
Attributes: experiment, domain, seed, window, the JSON configuration and package versions.
"""

import importlib.metadata
import json
from typing import NamedTuple

import numpy as np
import xarray as xr

from ppl_imitation.harness import windowed

WINDOW = 200
Z95 = 1.959963984540054
PACKAGES = ("ppl-imitation", "jax", "jaxlib", "numpyro", "numpy", "xarray", "arviz")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages that determine the numbers."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def make_dataset(
    rewards: dict[str, np.ndarray], *, experiment: str, domain: str, seed: int, config: dict
) -> xr.Dataset:
    """Bundle per-agent rewards `[runs, steps]` with their configuration."""
    agents = list(rewards)
    reward = np.stack([np.asarray(rewards[a], dtype=np.float32) for a in agents])
    runs, steps = reward.shape[1:]
    coords = {"agent": agents, "run": np.arange(runs), "step": np.arange(steps)}
    dims = ("agent", "run", "step")
    return xr.Dataset(
        {
            "reward": (dims, reward),
            "windowed": (dims, windowed(reward).astype(np.float32)),
        },
        coords=coords,
        attrs={
            "experiment": experiment,
            "domain": domain,
            "seed": seed,
            "window": WINDOW,
            "config": json.dumps(config, sort_keys=True),
            "versions": json.dumps(package_versions(), sort_keys=True),
        },
    )


MERGED_CONFIG_KEYS = ("agents", "registry_agents", "learner_params")  # per-agent dicts


def merge(datasets: list[xr.Dataset]) -> xr.Dataset:
    """One dataset from results of the same experiment, seed, runs and steps that hold
    different agents (e.g. a long experiment run one agent per process): rewards are
    concatenated along `agent` in the given order, the per-agent configuration is joined.

    Paired seeds make this the dataset one run with all agents would give. Raises
    ValueError naming what differs."""
    if len(datasets) < 2:
        raise ValueError(f"datasets: expected at least two to merge, got {len(datasets)}")
    first = datasets[0]
    config = json.loads(first.attrs["config"])
    seen = list(first["agent"].values)
    for ds in datasets[1:]:
        for what in ("experiment", "domain", "seed", "window", "versions"):
            if ds.attrs[what] != first.attrs[what]:
                raise ValueError(
                    f"datasets: {what} differs ({first.attrs[what]!r} vs {ds.attrs[what]!r})"
                )
        for dim in ("run", "step"):
            if ds.sizes[dim] != first.sizes[dim]:
                raise ValueError(
                    f"datasets: number of {dim}s differs ({first.sizes[dim]} vs {ds.sizes[dim]})"
                )
        twice = sorted(set(seen) & set(ds["agent"].values))
        if twice:
            raise ValueError(f"datasets: agents {twice} appear in more than one dataset")
        seen += list(ds["agent"].values)
        other = json.loads(ds.attrs["config"])
        for key in set(config) | set(other):
            if key in MERGED_CONFIG_KEYS:
                config[key] = config.get(key, {}) | other.get(key, {})
            elif config.get(key) != other.get(key):
                raise ValueError(
                    f"datasets: config {key!r} differs ({config.get(key)!r} vs {other.get(key)!r})"
                )
    merged = xr.concat(datasets, dim="agent", combine_attrs="override")
    merged.attrs["config"] = json.dumps(config, sort_keys=True)
    return merged


def select(ds: xr.Dataset, agents: list[str]) -> xr.Dataset:
    """`ds` with only `agents`, in that order, and their per-agent configuration."""
    present = [str(a) for a in ds["agent"].values]
    missing = [a for a in agents if a not in present]
    if missing:
        raise ValueError(f"agents: {missing} not in the results; they hold {present}")
    config = json.loads(ds.attrs["config"])
    for key in MERGED_CONFIG_KEYS:
        if key in config:
            config[key] = {a: config[key][a] for a in agents if a in config[key]}
    selected = ds.sel(agent=list(agents))
    selected.attrs["config"] = json.dumps(config, sort_keys=True)
    return selected


class SummaryRow(NamedTuple):
    """One agent's line of the summary table.

    final_mean, final_ci: mean and 95% half-width over runs of the reward in the last window.
    auc: mean over runs of the total reward over the whole horizon.
    steps_to_90: first step at which the mean curve reaches 90% of the Oracle's final
      window mean (None if never, or if no Oracle was run).
    """

    agent: str
    final_mean: float
    final_ci: float
    auc: float
    steps_to_90: int | None


def summarize(ds: xr.Dataset, reference: str = "Oracle") -> list[SummaryRow]:
    """The summary table of SPEC 4 for every agent in `ds`."""
    final = ds["windowed"].isel(step=-1)
    runs = ds.sizes["run"]
    target = None
    if reference in ds["agent"].values:
        target = 0.9 * float(final.sel(agent=reference).mean())
    rows = []
    for agent in ds["agent"].values:
        per_run = final.sel(agent=agent).values
        sem = per_run.std(ddof=1) / np.sqrt(runs) if runs > 1 else float("nan")
        curve = ds["windowed"].sel(agent=agent).mean("run").values
        reached = np.flatnonzero(curve >= target) if target is not None and target > 0 else []
        rows.append(
            SummaryRow(
                agent=str(agent),
                final_mean=float(per_run.mean()),
                final_ci=float(Z95 * sem),
                auc=float(ds["reward"].sel(agent=agent).sum("step").mean()),
                steps_to_90=int(reached[0]) if len(reached) else None,
            )
        )
    return rows


def format_summary(rows: list[SummaryRow], window: int = WINDOW) -> str:
    """A plain-text table of `summarize` rows."""
    width = max([10, *(len(r.agent) for r in rows)])  # variant labels can be long
    header = (
        f"{'agent':<{width}} {f'last-{window} mean ± 95% CI':>26} {'total reward':>13} "
        f"{'step to 90% Oracle':>19}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        reach = "never" if r.steps_to_90 is None else str(r.steps_to_90)
        lines.append(
            f"{r.agent:<{width}} {f'{r.final_mean:9.2f} ± {r.final_ci:6.2f}':>26} "
            f"{r.auc:13.1f} {reach:>19}"
        )
    return "\n".join(lines)


def format_combined(datasets: list[xr.Dataset], window: int = WINDOW) -> str:
    """One plain-text table over several experiments (e.g. the ablations): `summarize` of
    each, with its experiment and size as the first columns."""
    rows = [
        (f"{ds.attrs['experiment']} ({ds.sizes['run']}x{ds.sizes['step']})", r)
        for ds in datasets
        for r in summarize(ds)
    ]
    first = max([10, *(len(e) for e, _ in rows)])
    table = format_summary([r for _, r in rows], window).splitlines()
    lines = [f"{'experiment':<{first}} {table[0]}", "-" * (first + 1 + len(table[1]))]
    lines += [f"{e:<{first}} {line}" for (e, _), line in zip(rows, table[2:], strict=True)]
    return "\n".join(lines)
