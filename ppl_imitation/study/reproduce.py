"""Running an experiment of the registry (`ppl-imitation reproduce`): its agents on paired
seeds, checked before any compute and each saved as it finishes, then its outputs.

Reruns are safe (docs/protocol.md): the names, the memory, the folder (held by this run alone,
`outputs.folder_lock`) and the parts to resume are checked first; each agent's results are
saved as it finishes (`parts/<agent>.nc`, the format `merge` reads, recording every option
that can change them), so an interrupted run continues with `resume=True`; the outputs are
written all or none (`ppl_imitation.study.outputs`); parts of agents not in this run are kept
(`parts.Parts`). Each artefact of an agent (`parts.ARTEFACTS`; for a ⊥-enabled agent the ⊥
map, `none_map`) is drawn from the final record of its first run (`agent.internals`), kept
beside its part (`parts/<agent>.none.npz`): nothing is rerun.
"""

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import NamedTuple

import jax
import numpy as np
import tqdm
import xarray as xr

from ppl_imitation.learning import agents, harness
from ppl_imitation.study import results
from ppl_imitation.study.experiments import (
    Experiment,
    ResolvedAgent,
    evaluation_key,
    get_setting,
    mentor_domains,
    registry_agent,
    resolve,
)
from ppl_imitation.study.outputs import folder_lock, output_writers, write_files
from ppl_imitation.study.parts import (
    ARTEFACT_OUTPUTS,
    PARTS,
    Artefact,
    Parts,
    artefact_writers,
    artefacts,
    part_attrs,
)


class Progress:
    """How a run reports: lines (one per agent as it ends, also one as it starts on a
    terminal; the table), a progress bar with rate and ETA while an agent runs on a terminal,
    or, when stdout is not one (a log file, a batch job), a line at most every `every_s`
    seconds with the steps done and the time left (at the rate after the first chunk, which
    includes the compile time); none of these when `quiet`; and a stop
    request (`stop`, set from another thread) honoured between chunks of a run."""

    def __init__(
        self,
        *,
        quiet: bool = False,
        stop: threading.Event | None = None,
        every_s: float = 60.0,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.quiet = quiet
        self.stop = stop or threading.Event()
        self.interactive = not quiet and sys.stdout.isatty()
        self.every_s = every_s
        self.clock = clock
        self.on_interrupt = "interrupted"  # what Ctrl-C now keeps, and how to continue

    def line(self, text: str) -> None:
        if not self.quiet:
            print(text, flush=True)

    def check(self) -> None:
        """Raise KeyboardInterrupt when a stop was requested."""
        if self.stop.is_set():
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def bar(self, label: str, steps: int) -> Iterator[Callable[[int, Callable], None]]:
        """A bar over `steps` steps; yields the `on_chunk(steps_done, internals)` callback
        of `harness.run_many`."""
        with tqdm.tqdm(
            total=steps,
            desc=label,
            unit="step",
            disable=not self.interactive,
            leave=False,
            mininterval=0,  # chunks come about once a second
        ) as bar:
            start = last = self.clock()
            first = None  # (time, steps done) at the end of the first chunk

            def on_chunk(done: int, internals: Callable | None = None) -> None:
                nonlocal last, first
                bar.update(done - bar.n)
                now = self.clock()
                first = first or (now, done)
                if not (self.quiet or self.interactive) and now - last >= self.every_s:
                    last = now
                    text = f"  {label}: {done}/{steps} steps, {now - start:.0f} s"
                    if done > first[1]:
                        left = (steps - done) * (now - first[0]) / (done - first[1])
                        text += f", about {left:.0f} s left"
                    self.line(text)
                self.check()

            yield on_chunk


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C; the message says what was kept and how to continue."""


def check_agents(names: tuple[str, ...], experiment: Experiment | None = None) -> None:
    """ValueError naming the valid agents (and the experiment's variants) if any of `names`
    is unknown or given twice."""
    valid = agents.AGENT_NAMES + tuple(experiment.variants if experiment else ())
    unknown = [n for n in names if n not in valid]
    if unknown:
        raise ValueError(
            f"agents: unknown {', '.join(unknown)}; expected some of {', '.join(valid)}"
        )
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"agents: {', '.join(twice)} given more than once")
    if experiment and experiment.setting:
        changes = get_setting(experiment.setting).changes
        same = [n for n in names if registry_agent(experiment, n) not in changes]
        if same:
            raise ValueError(
                f"agents: setting {experiment.setting!r} does not change {', '.join(same)} "
                "(their results are those of the defaults); it changes " + ", ".join(changes)
            )


class RunSlice(NamedTuple):
    """The `index`-th (1-based) of `count` contiguous slices of an experiment's runs."""

    index: int
    count: int

    def runs(self, num_runs: int) -> range:
        """The global run indices of this slice of `num_runs` runs (ValueError if empty)."""
        if self.count > num_runs:
            raise ValueError(f"run-slice: {self.count} slices of {num_runs} runs leave some empty")
        return range((self.index - 1) * num_runs // self.count, self.index * num_runs // self.count)


def parse_run_slice(text: str) -> RunSlice:
    """`I/N` (1 <= I <= N) as a RunSlice; ValueError otherwise."""
    index, _, count = text.partition("/")
    if not (index.isdigit() and count.isdigit() and 1 <= int(index) <= int(count)):
        raise ValueError(f"run-slice: expected I/N with 1 <= I <= N (e.g. 3/8), got {text!r}")
    return RunSlice(int(index), int(count))


def output_folder(out: Path, experiment: str, run_slice: RunSlice | None = None) -> Path:
    """`out/<experiment>`, or `out/<experiment>-slice-I-of-N` for a run slice (`experiment`
    is `experiment_id`)."""
    if run_slice is None:
        return Path(out) / experiment
    return Path(out) / f"{experiment}-slice-{run_slice.index}-of-{run_slice.count}"


def experiment_id(experiment: Experiment) -> str:
    """`name`, or `name@setting` under a `Setting` (its output folder's name)."""
    return f"{experiment.name}@{experiment.setting}" if experiment.setting else experiment.name


def available_bytes() -> tuple[int, int]:
    """Free memory `(device, host)` in bytes: the first device's limit less what is in use
    (the host's available memory on a CPU), and the host's `MemAvailable`."""
    try:
        with open("/proc/meminfo") as meminfo:
            fields = dict(line.split(":", 1) for line in meminfo)
        host = int(fields["MemAvailable"].split()[0]) * 1024
    except (OSError, KeyError, ValueError):
        host = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    device = jax.local_devices()[0]
    stats = device.memory_stats() if device.platform != "cpu" else None
    if stats and "bytes_limit" in stats:
        return stats["bytes_limit"] - stats.get("bytes_in_use", 0), host
    return host, host


def check_memory(resolved: list[ResolvedAgent], runs: range, steps: int, *, num_runs: int) -> None:
    """ValueError with the estimate when a run of any agent, or the results of all of them,
    will not fit in memory; computed before anything is allocated."""
    device_free, host_free = available_bytes()
    results_bytes = len(resolved) * len(runs) * steps * 16  # reward, windowed; float64 transient
    for spec in resolved:
        name = spec.label
        agent, learner, mentor = spec.build()
        need = harness.estimate_bytes(agent, learner, mentor, num_runs=len(runs), num_steps=steps)
        if device_free == host_free:
            need += results_bytes
        if need > device_free:
            raise ValueError(
                f"runs: {len(runs)} runs x {steps} steps of {name} need about "
                f"{need / 2**30:.1f} GiB, more than the {device_free / 2**30:.1f} GiB free; "
                f"run fewer (--runs, or --run-slice I/N of {num_runs} runs)"
            )
    if results_bytes > host_free:
        raise ValueError(
            f"runs: the results of {len(resolved)} agents need about {results_bytes / 2**30:.1f} "
            f"GiB, more than the {host_free / 2**30:.1f} GiB free; run fewer runs or agents"
        )


def run_agent(
    resolved: ResolvedAgent,
    key: jax.Array,
    *,
    runs: int,
    steps: int,
    selected: range | None = None,
    shard: bool = True,
    progress: Progress | None = None,
    label: str = "",
    on_end: Callable[[dict[str, np.ndarray]], None] | None = None,
) -> np.ndarray:
    """Rewards `[len(selected), steps]` of the resolved agent on runs `selected` (default all
    `runs`) keyed `run_keys(key, runs)`. `on_end(internals)`: given the agent's record after
    the last step (`agent.internals`, arrays `[len(selected), ...]`)."""
    progress = progress or Progress()
    selected = range(runs) if selected is None else selected
    name = resolved.label
    agent, learner, mentor = resolved.build()
    shown = ", ".join(f"{k}={v}" for k, v in resolved.given.items())
    what = f"{label}{name} {len(selected)} runs x {steps} steps" + (f" ({shown})" if shown else "")
    if progress.interactive:
        progress.line(what)
    start = time.perf_counter()
    with progress.bar(f"{label}{name}", steps) as on_bar:

        def on_chunk(done: int, internals: Callable[[], dict]) -> None:
            on_bar(done)
            if on_end is not None and done == steps:
                on_end(internals())

        rewards = harness.run_many(
            key,
            agent,
            learner,
            mentor,
            num_runs=runs,
            num_steps=steps,
            runs=selected,
            shard=shard,
            on_chunk=on_chunk,
        )
    progress.line(f"{what} in {time.perf_counter() - start:.1f} s")
    return rewards


def compile_in_background(
    resolved: list[ResolvedAgent],
    key: jax.Array,
    *,
    runs: int,
    steps: int,
    selected: range,
    shard: bool,
) -> dict[str, threading.Event]:
    """Compile the agents' runs (`harness.compile_ahead`) in order, on one daemon thread per
    core, while the first ones run: one Event per agent, set when its compile has ended (its
    run must wait for it, or it would compile the same programs again). A compile that fails
    is left to the agent's run, which compiles again and reports the error."""
    if not resolved:
        return {}
    ended = {spec.label: threading.Event() for spec in resolved}
    queue = iter(list(resolved))
    lock = threading.Lock()

    def compile_next() -> None:
        while True:
            with lock:
                spec = next(queue, None)
            if spec is None:
                return
            try:
                agent, learner, mentor = spec.build()
                harness.compile_ahead(
                    key, agent, learner, mentor, num_runs=runs, num_steps=steps, runs=selected,
                    shard=shard,
                )  # fmt: skip
            except Exception:  # the agent's own run compiles again and reports it
                pass
            finally:
                ended[spec.label].set()

    for _ in range(min(len(resolved), os.cpu_count() or 1)):
        threading.Thread(target=compile_next, name="ppl-imitation-compile", daemon=True).start()
    return ended


def run_agents(
    experiment: Experiment,
    key: jax.Array,
    *,
    runs: int,
    steps: int,
    agent_names: tuple[str, ...],
    overrides: dict[str, dict] | None = None,
    progress: Progress | None = None,
) -> dict[str, np.ndarray]:
    """Rewards `[runs, steps]` per agent; every agent gets the same run keys (paired seeds)."""
    check_agents(agent_names, experiment)
    if runs < 1 or steps < 1:
        raise ValueError(f"runs, steps: expected positive integers, got {runs}, {steps}")
    return {
        name: run_agent(
            resolve(experiment, name, (overrides or {}).get(name)),
            key,
            runs=runs,
            steps=steps,
            progress=progress,
            label=f"[{i}/{len(agent_names)}] ",
        )
        for i, name in enumerate(agent_names, 1)
    }


def experiment_config(
    experiment: Experiment,
    resolved: list[ResolvedAgent],
    *,
    runs: int,
    steps: int,
    shard: bool = True,
) -> dict:
    """The configuration a results file records: sizes, domains, the setting, whether the runs
    were sharded over the devices (`shard`) and, per agent, its full resolved settings and
    registry name."""
    return {
        "experiment": experiment.name,
        "domain": experiment.domain,
        "mentor_domains": list(mentor_domains(experiment)),
        "setting": experiment.setting,
        "domain_params": dict(experiment.domain_params),
        "runs": runs,
        "steps": steps,
        "shard": shard,
        "agents": {spec.label: spec.settings for spec in resolved},
        "registry_agents": {spec.label: spec.agent for spec in resolved},
    }


def run_keeping(
    resolved: ResolvedAgent, key: jax.Array, keep: tuple[Artefact, ...], **options
) -> tuple[np.ndarray, dict[Artefact, dict[str, np.ndarray]]]:
    """The rewards of `run_agent(resolved, key, **options)` and the record of each artefact
    of `keep`, taken at the end of the run."""
    final = {}
    rewards = run_agent(resolved, key, on_end=final.update if keep else None, **options)
    return rewards, {artefact: artefact.record(final) for artefact in keep}


def _run_or_keep(
    parts: Parts, kept: dict[str, xr.Dataset], key: jax.Array, progress: Progress, **sizes
) -> list[xr.Dataset]:
    """The part of each agent of `parts` in turn: `kept`, or run on `sizes` (`runs`, `steps`,
    `selected`, `shard`; compiled ahead, `compile_in_background`) and saved as it finishes.
    On Ctrl-C, raises `Interrupted` saying what was kept."""
    names = list(parts.resolved)
    todo = [parts.resolved[name] for name in names if name not in kept]
    compiled = compile_in_background(todo, key, **sizes)
    finished = []
    for i, name in enumerate(names, 1):
        label = f"[{i}/{len(names)}] "
        done = [str(ds["agent"].values[0]) for ds in finished]
        progress.on_interrupt = (
            f"interrupted during {name}; "
            + (f"kept {', '.join(done)} in {parts.folder}; " if done else "nothing was finished; ")
            + "rerun the same command with --resume to continue"
        )
        if name in kept:
            progress.line(f"{label}{name}: kept from {parts.path(name)}")
            finished.append(kept[name])
            continue
        resolved = parts.resolved[name]
        try:
            while name in compiled and not compiled[name].wait(0.1):  # Ctrl-C between
                pass
            outcome = run_keeping(
                resolved, key, artefacts(resolved), progress=progress, label=label, **sizes
            )
        except KeyboardInterrupt:
            raise Interrupted(progress.on_interrupt) from None
        finished.append(parts.save(name, *outcome))
    return finished


def reproduce(
    experiment: Experiment,
    *,
    runs: int,
    steps: int,
    agent_names: tuple[str, ...],
    seed: int,
    out: Path,
    run_slice: RunSlice | None = None,
    resume: bool = False,
    shard: bool = True,
    progress: Progress | None = None,
) -> dict[str, Path]:
    """Run the agents on runs `run_slice` (default all `runs`), then write `results.nc`,
    `curves.png`, `summary.txt`, `summary.csv` (and the outputs of the agents' artefacts,
    `ARTEFACTS`: `none_map_<agent>.png` for ⊥ agents) under `output_folder(out, ...)`.

    Everything is checked before any compute (names, memory, the folder, parts to resume);
    the folder is held by this run alone (`outputs.folder_lock`) until it ends. Each agent's
    results are saved in `parts/` as it finishes (`Parts`); with `resume`, agents found there
    are not run again. Parts of agents not in this run are kept (and named). On Ctrl-C,
    raises `Interrupted` saying what was kept."""
    progress = progress or Progress()
    check_agents(agent_names, experiment)
    selected = (run_slice or RunSlice(1, 1)).runs(runs)
    resolved = {name: resolve(experiment, name) for name in agent_names}
    check_memory(list(resolved.values()), selected, steps, num_runs=runs)
    with folder_lock(output_folder(out, experiment_id(experiment), run_slice)) as folder:
        config = experiment_config(
            experiment, list(resolved.values()), runs=runs, steps=steps, shard=shard
        )
        expected = {name: part_attrs(experiment, name, config, seed) for name in agent_names}
        parts = Parts(folder / PARTS, resolved, expected, selected)
        kept = parts.load(resume)
        sizes = {"runs": runs, "steps": steps, "selected": selected, "shard": shard}
        finished = _run_or_keep(parts, kept, evaluation_key(seed), progress, **sizes)
        progress.on_interrupt = (
            f"interrupted while writing the outputs; the previous ones in {folder} are intact "
            f"and the finished agents are kept in {parts.folder}; rerun with --resume to write "
            "them"
        )
        merged = results.merge(finished, whole=False) if len(finished) > 1 else finished[0]
        writers = output_writers(merged, progress=progress)
        for name, spec in resolved.items():
            writers |= artefact_writers(spec, parts.path(name), run=selected[0], steps=steps)
        try:
            paths = write_files(folder, writers, progress=progress, replaces=ARTEFACT_OUTPUTS)
        except KeyboardInterrupt:
            raise Interrupted(progress.on_interrupt) from None
        progress.on_interrupt = "interrupted after the outputs were written"
        unused = parts.remove()
        if unused:
            progress.line(f"kept {', '.join(unused)} in {parts.folder} (agents not in this run)")
        return paths
