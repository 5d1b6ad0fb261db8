"""Experiment results: an `xarray.Dataset` with dims (agent, run, step), netCDF I/O, summary.

Variables (each with `long_name`, `units` and `description` attributes):
  reward    [agent, run, step]  reward collected at each step of each run.
  windowed  [agent, run, step]  total reward over the last `window` steps (the learning curve
                                of docs/protocol.md).
Coordinates: `run` holds the global run indices (a run slice holds a part of them).
Attributes: experiment, domain, seed, window, the JSON configuration (every agent's full
resolved settings) and the provenance (`provenance`: package versions, git commit, command
line, UTC time).
"""

import csv
import datetime
import functools
import importlib.metadata
import io
import json
import shlex
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

WINDOW = 200


def windowed(rewards: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Total reward over the last `window` steps at every step (fewer at the start).

    Args:
        rewards: [..., steps].
    Returns:
        float64 [..., steps]; entry `i` sums `rewards[..., max(0, i - window + 1) : i + 1]`
        (xarray's rolling sum over the step axis).
    """
    curve = xr.DataArray(np.asarray(rewards, np.float64))
    return curve.rolling({curve.dims[-1]: window}, min_periods=1).sum().values


Z95 = 1.959963984540054
PACKAGES = ("ppl-imitation", "jax", "jaxlib", "numpyro", "numpy", "xarray", "arviz")
# netCDF encoding of every data variable: zlib with the shuffle filter.
ENCODING = {"zlib": True, "complevel": 4, "shuffle": True}


@functools.cache
def package_versions() -> dict[str, str]:
    """Installed versions of the packages that determine the numbers (read once)."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


@functools.cache
def git_commit() -> str:
    """The git commit of the package's source (`+ local changes` when the work tree differs),
    or `unknown` outside a git checkout; read once, so that every part of a run records the
    code it started with."""
    folder = Path(__file__).resolve().parents[1]  # the package, all three wings

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(folder), *args],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=no", "--", ".")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return commit + (" + local changes" if changed else "")


def provenance() -> dict[str, str]:
    """Attributes that say how a result was made: versions (JSON), commit, command, created."""
    return {
        "versions": json.dumps(package_versions(), sort_keys=True),
        "commit": git_commit(),
        "command": shlex.join(["ppl-imitation", *sys.argv[1:]]),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def _describe(ds: xr.Dataset, window: int) -> xr.Dataset:
    """`ds` with the attributes that describe its variables and coordinates."""
    ds["reward"].attrs = {
        "long_name": "reward per step",
        "units": "reward",
        "description": "reward the learner collected at each step of each run",
    }
    ds["windowed"].attrs = {
        "long_name": f"reward over the last {window} steps",
        "units": "reward",
        "description": (
            f"at step i, the total reward of steps max(0, i - {window - 1}) to i "
            f"(fewer than {window} steps before step {window - 1}); docs/protocol.md"
        ),
    }
    ds["agent"].attrs = {"long_name": "agent label (a registry agent or a variant)"}
    ds["run"].attrs = {"long_name": "run index (global; paired seeds across agents)"}
    ds["step"].attrs = {"long_name": "step index", "units": "steps"}
    return ds


def make_dataset(
    rewards: dict[str, np.ndarray],
    *,
    experiment: str,
    domain: str,
    seed: int,
    config: dict,
    runs: np.ndarray | range | None = None,
) -> xr.Dataset:
    """Bundle per-agent rewards `[runs, steps]` with their configuration and provenance.

    `runs`: the global run indices of the rows (default `0 .. runs - 1`).
    """
    agents = list(rewards)
    reward = np.stack([np.asarray(rewards[a], dtype=np.float32) for a in agents])
    num_runs, steps = reward.shape[1:]
    runs = np.arange(num_runs) if runs is None else np.asarray(runs)
    if runs.shape != (num_runs,):
        raise ValueError(f"runs: expected {num_runs} run indices, got shape {runs.shape}")
    coords = {"agent": agents, "run": runs, "step": np.arange(steps)}
    dims = ("agent", "run", "step")
    ds = xr.Dataset(
        {
            "reward": (dims, reward),
            "windowed": (dims, windowed(reward, WINDOW).astype(np.float32)),
        },
        coords=coords,
        attrs=dataset_attrs(experiment=experiment, domain=domain, seed=seed, config=config),
    )
    return _describe(ds, WINDOW)


def dataset_attrs(*, experiment: str, domain: str, seed: int, config: dict) -> dict:
    """The attributes of a results dataset made now (`make_dataset`)."""
    return {
        "experiment": experiment,
        "domain": domain,
        "seed": seed,
        "window": WINDOW,
        "config": json.dumps(config, sort_keys=True),
        **provenance(),
    }


def save(ds: xr.Dataset, path: str | Path) -> None:
    """Write `ds` to netCDF at `path` (h5netcdf, compressed)."""
    ds.to_netcdf(path, engine="h5netcdf", encoding={v: ENCODING for v in ds.data_vars})


REQUIRED_ATTRS = ("experiment", "domain", "seed", "window", "config", "versions")


def load(path: str | Path) -> xr.Dataset:
    """The results in netCDF file `path`, loaded into memory.

    Raises ValueError (one line naming the file) when it is missing, not netCDF, truncated or
    not results of `ppl-imitation`."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"results: no file {str(path)!r}")
    try:
        ds = xr.load_dataset(path, engine="h5netcdf")
    except Exception as error:  # noqa: BLE001 (what a damaged file raises depends on h5py)
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ValueError(
            f"results: {str(path)!r} is not a readable netCDF file ({reason})"
        ) from None
    missing = [
        f"variable {v} [agent, run, step]"
        for v in ("reward", "windowed")
        if v not in ds or ds[v].dims != ("agent", "run", "step")
    ] + [f"attribute {a}" for a in REQUIRED_ATTRS if a not in ds.attrs]
    if missing:
        raise ValueError(
            f"results: {str(path)!r} is not a results file of ppl-imitation "
            f"(no {', '.join(missing)})"
        )
    return ds


MERGED_CONFIG_KEYS = ("agents", "registry_agents")  # per-agent dicts
MATCHING_ATTRS = ("experiment", "domain", "seed", "window", "versions", "commit")


def plain_attr(value):
    """An attribute as plain Python (numpy scalars as int, float, str), for messages."""
    return value.item() if isinstance(value, np.generic) else value


def format_ranges(indices: np.ndarray) -> str:
    """Sorted integers as ranges, e.g. `0-3, 7`."""
    spans = []
    for i in np.asarray(indices, int):
        if spans and i == spans[-1][1] + 1:
            spans[-1][1] = i
        else:
            spans.append([i, i])
    return ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in spans)


def merge(datasets: list[xr.Dataset], *, whole: bool = True) -> xr.Dataset:
    """One dataset from results of one experiment, seed and steps that hold different agents
    or different runs of an agent (a long experiment run one agent per process, or in run
    slices): each agent's runs are joined in run order, agents in order of first appearance,
    the per-agent configuration is joined.

    Paired seeds make this the dataset one run with all agents and runs would give. With
    `whole`, every agent must have all the configuration's runs; without, the same runs (one
    run slice). Raises ValueError naming what differs, and runs that overlap or are missing."""
    if len(datasets) < 2:
        raise ValueError(f"datasets: expected at least two to merge, got {len(datasets)}")
    first = datasets[0]
    config = json.loads(first.attrs["config"])
    for ds in datasets[1:]:
        for what in MATCHING_ATTRS:
            mine, theirs = plain_attr(first.attrs.get(what)), plain_attr(ds.attrs.get(what))
            if mine != theirs:
                raise ValueError(f"datasets: {what} differs ({mine!r} vs {theirs!r})")
        if ds.sizes["step"] != first.sizes["step"]:
            raise ValueError(
                f"datasets: number of steps differs ({first.sizes['step']} vs {ds.sizes['step']})"
            )
        other = json.loads(ds.attrs["config"])
        for key in sorted(set(config) | set(other)):
            mine, theirs = config.get(key), other.get(key)
            if key in MERGED_CONFIG_KEYS:
                mine, theirs = mine or {}, theirs or {}
                for agent in sorted(set(mine) & set(theirs)):
                    if mine[agent] != theirs[agent]:
                        raise ValueError(
                            f"datasets: config {key!r} of {agent} differs "
                            f"({mine[agent]!r} vs {theirs[agent]!r})"
                        )
                config[key] = mine | theirs
            elif mine != theirs:
                raise ValueError(f"datasets: config {key!r} differs ({mine!r} vs {theirs!r})")
    pieces: dict[str, list[xr.Dataset]] = {}
    for ds in datasets:
        for agent in ds["agent"].values:
            pieces.setdefault(str(agent), []).append(ds.sel(agent=[agent]))
    all_runs = np.concatenate([ds["run"].values for ds in datasets])
    total = int(config.get("runs", all_runs.max() + 1))
    joined, expected = [], np.arange(total) if whole else None
    for agent, parts in pieces.items():
        runs, counts = np.unique(
            np.concatenate([p["run"].values for p in parts]), return_counts=True
        )
        if (counts > 1).any():
            raise ValueError(
                f"datasets: runs {format_ranges(runs[counts > 1])} of {agent} appear in more than "
                "one dataset"
            )
        expected = runs if expected is None else expected
        outside, missing = np.setdiff1d(runs, expected), np.setdiff1d(expected, runs)
        if len(outside) or len(missing):
            problem = (
                f"extra: {format_ranges(outside)}"
                if len(outside)
                else f"missing: {format_ranges(missing)}"
            )
            raise ValueError(
                f"datasets: runs of {agent} do not make runs {format_ranges(expected)} ({problem})"
            )
        whole = parts[0] if len(parts) == 1 else xr.concat(parts, "run", combine_attrs="override")
        joined.append(whole.sortby("run"))
    merged = xr.concat(joined, dim="agent", combine_attrs="override")
    merged.attrs["config"] = json.dumps(config, sort_keys=True)
    merged.attrs.update({k: v for k, v in provenance().items() if k in ("command", "created")})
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

    final_mean, final_ci: mean and 95% half-width over runs of the reward in the last window
      (the half-width is NaN with one run).
    auc: mean over runs of the total reward over the whole horizon.
    steps_to_90: first step at which the mean curve reaches 90% of the Oracle's final
      window mean (None if never, or if the Oracle was not run).
    has_reference: whether the Oracle was run (else `steps_to_90` cannot be told).
    """

    agent: str
    final_mean: float
    final_ci: float
    auc: float
    steps_to_90: int | None
    has_reference: bool


def summarize(ds: xr.Dataset, reference: str = "Oracle") -> list[SummaryRow]:
    """The summary table of docs/protocol.md for every agent in `ds`."""
    final = ds["windowed"].isel(step=-1)
    runs = ds.sizes["run"]
    has_reference = reference in ds["agent"].values
    target = 0.9 * float(final.sel(agent=reference).mean()) if has_reference else None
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
                has_reference=has_reference,
            )
        )
    return rows


def _reach(row: SummaryRow) -> str:
    if not row.has_reference:
        return "n/a (no Oracle)"
    return "never" if row.steps_to_90 is None else str(row.steps_to_90)


def format_summary(rows: list[SummaryRow], window: int = WINDOW) -> str:
    """A plain-text table of `summarize` rows (`± n/a` for one run, `n/a (no Oracle)` where
    the step to 90% cannot be told)."""
    width = max([10, *(len(r.agent) for r in rows)])  # variant labels can be long
    header = (
        f"{'agent':<{width}} {f'last-{window} mean ± 95% CI':>26} {'total reward':>13} "
        f"{'step to 90% Oracle':>19}"
    )
    lines = [header, "-" * len(header)]
    for r in rows:
        ci = "   n/a" if np.isnan(r.final_ci) else f"{r.final_ci:6.2f}"
        lines.append(
            f"{r.agent:<{width}} {f'{r.final_mean:9.2f} ± {ci}':>26} {r.auc:13.1f} {_reach(r):>19}"
        )
    return "\n".join(lines)


SUMMARY_COLUMNS = (
    "experiment",
    "runs",
    "steps",
    "agent",
    "final_mean",
    "final_ci95",
    "total_reward",
    "step_to_90_oracle",
)


def format_csv(datasets: list[xr.Dataset]) -> str:
    """The summary of each dataset as CSV, one row per experiment and agent (`SUMMARY_COLUMNS`).

    `final_ci95` is empty with one run; `step_to_90_oracle` is a step, `never`, or empty when
    the Oracle was not run."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(SUMMARY_COLUMNS)
    for ds in datasets:
        for r in summarize(ds):
            reach = "" if not r.has_reference else _reach(r)
            ci = "" if np.isnan(r.final_ci) else repr(r.final_ci)
            writer.writerow(
                (
                    ds.attrs["experiment"],
                    ds.sizes["run"],
                    ds.sizes["step"],
                    r.agent,
                    repr(r.final_mean),
                    ci,
                    repr(r.auc),
                    reach,
                )
            )
    return text.getvalue()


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
