"""The whole study in one command (`ppl-imitation study`): every experiment of a named set of
work, split into independent tasks (experiment x agent x runs) that a Dask cluster runs, then
merged into each experiment's outputs, the findings and the sensitivity table.

The cluster is an embedded one (one worker process per core, or per GPU, one JAX process each)
or a running one (`scheduler=ADDRESS`; docs/study.md shows how to start one by hand or with
dask-jobqueue). A task runs on a worker and returns its rewards; the command writes them as
that task's part (`parts/<experiment>/<agent>.runs-A-B.nc`, atomically, recording every option
that can change them, the commit and the package versions). A part already there is checked
and kept, so a rerun continues where an interrupted one stopped; a part made otherwise stops
the study with one line. Runs are paired and a run depends on its key alone
(`harness.run_many`), so the merged results are the bits of one serial `reproduce`, whatever
the tasks, the workers and the order they finish in; a task whose worker died is run again
elsewhere by the scheduler.
"""

import contextlib
import functools
import importlib.util
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np
import tqdm
import xarray as xr

from ppl_imitation.learning import agents, domains
from ppl_imitation.study import experiments, findings, results, sensitivity
from ppl_imitation.study.experiments import (
    EXPERIMENTS,
    PAPER_EXPERIMENTS,
    SETTINGS,
    Experiment,
    ResolvedAgent,
)
from ppl_imitation.study.outputs import (
    folder_lock,
    one_line,
    output_writers,
    prepare_folder,
    write_files,
)
from ppl_imitation.study.parts import (
    ARTEFACT_OUTPUTS,
    PARTS,
    Artefact,
    artefact_writers,
    artefacts,
    check_part,
    check_records,
    part_attrs,
    part_dataset,
    save_part,
)
from ppl_imitation.study.reproduce import (
    Interrupted,
    Progress,
    check_agents,
    experiment_config,
    experiment_id,
    run_keeping,
)

WORK = ("paper", "settings", "beyond", "all")  # the named sets of work, `plan`'s `work`
LOOPBACK = "127.0.0.1"  # where an embedded cluster listens
CUDA_PLUGINS = ("jax_cuda12_plugin", "jax_cuda13_plugin")  # a CUDA build of jaxlib
CONNECT_TIMEOUT_S = 10  # how long to wait for a scheduler, and for its first worker
RETRIES = 2  # reruns of a task that raised on its worker (a lost worker is rescheduled anyway)


class Job(NamedTuple):
    """One experiment (maybe under a setting) of a study: its agents, each resolved once, on
    `runs` x `steps`."""

    experiment: Experiment
    resolved: tuple[ResolvedAgent, ...]
    runs: int
    steps: int

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(agent.label for agent in self.resolved)

    @property
    def id(self) -> str:
        return experiment_id(self.experiment)


class Task(NamedTuple):
    """Agent `agent` of job `job` on runs `start .. stop - 1`: what one worker computes."""

    job: Job
    agent: str
    start: int
    stop: int

    @property
    def resolved(self) -> ResolvedAgent:
        return next(agent for agent in self.job.resolved if agent.label == self.agent)

    @property
    def part(self) -> str:
        """The part's path under the study's `parts` folder."""
        return f"{self.job.id}/{self.agent}.runs-{self.start}-{self.stop - 1}.nc"


def _check_names(kind: str, given: tuple[str, ...] | None, valid) -> None:
    unknown = [n for n in given or () if n not in valid]
    if unknown:
        raise ValueError(
            f"{kind}: unknown {', '.join(unknown)}; expected some of {', '.join(valid)}"
        )


def plan(
    work: str = "paper",
    *,
    experiment_names: tuple[str, ...] | None = None,
    setting_names: tuple[str, ...] | None = None,
    agent_names: tuple[str, ...] | None = None,
    testing: bool = False,
    runs: int | None = None,
    steps: int | None = None,
) -> list[Job]:
    """The jobs of `work` (`WORK`): `paper`, the defaults of the paper's experiments;
    `settings`, those, every setting of the sensitivity table (`experiments.SETTINGS`) on its
    experiments and the defaults of any other experiment a setting is run on; `beyond`, the
    defaults of the other experiments; `all`, everything. Restricted to `experiment_names`,
    `setting_names` and `agent_names` when given (an experiment or setting left without
    agents is left out); sizes from the `testing` preset or the default one, or `runs` and
    `steps`. ValueError naming a bad name, or when nothing is left."""
    if work not in WORK:
        raise ValueError(f"work: unknown {work!r}; expected one of {', '.join(WORK)}")
    _check_names("experiments", experiment_names, EXPERIMENTS)
    _check_names("settings", setting_names, SETTINGS)
    variants = [v for e in EXPERIMENTS.values() for v in e.variants]
    _check_names("agents", agent_names, list(dict.fromkeys(agents.AGENT_NAMES + tuple(variants))))
    if runs is not None and runs < 1 or steps is not None and steps < 1:
        raise ValueError(f"runs, steps: expected positive integers, got {runs}, {steps}")
    settings = [s for s in SETTINGS.values() if s.name in (setting_names or SETTINGS)]
    judged = list(
        dict.fromkeys([*PAPER_EXPERIMENTS, *(n for s in settings for n in s.experiments)])
    )
    wanted = {
        "paper": PAPER_EXPERIMENTS,
        "settings": judged,  # a setting's cells are judged against its experiment's defaults
        "beyond": [n for n in EXPERIMENTS if n not in PAPER_EXPERIMENTS],
        "all": list(EXPERIMENTS),
    }[work]
    chosen = [
        e for n, e in EXPERIMENTS.items() if n in wanted and n in (experiment_names or wanted)
    ]
    if work in ("settings", "all"):
        chosen += [
            experiments.under_setting(EXPERIMENTS[n], s.name)
            for s in settings
            for n in s.experiments
            if n in (experiment_names or EXPERIMENTS)
        ]
    jobs = []
    for experiment in chosen:
        preset = experiment.testing if testing else experiment.default
        names = tuple(a for a in experiment.agents if not agent_names or a in agent_names)
        if names:
            check_agents(names, experiment)
            resolved = tuple(experiments.resolve(experiment, n) for n in names)
            jobs.append(Job(experiment, resolved, runs or preset.runs, steps or preset.steps))
    if not jobs:
        raise ValueError(
            f"study: nothing to run: no experiment of {work!r} matches the experiments, "
            "settings and agents asked for"
        )
    return jobs


def tasks(jobs: list[Job], runs_per_task: int | None = None) -> list[Task]:
    """Every agent of every job on contiguous run slices of `runs_per_task` runs (default:
    all of a job's runs, one task per agent, so that each program is compiled once)."""
    if runs_per_task is not None and runs_per_task < 1:
        raise ValueError(f"runs-per-task: expected a positive integer, got {runs_per_task}")
    out = []
    for job in jobs:
        size = runs_per_task or job.runs
        for agent in job.agents:
            out += [
                Task(job, agent, start, min(start + size, job.runs))
                for start in range(0, job.runs, size)
            ]
    return out


def run_task(task: Task, seed: int) -> tuple[np.ndarray, dict[Artefact, dict]]:
    """On a worker: the rewards `[stop - start, steps]` of `task` and, on a slice that starts
    at run 0, the records of its agent's artefacts (`reproduce.run_keeping`)."""
    from ppl_imitation.study import runtime  # the worker's JAX set up as the command's

    runtime.enable_compile_cache()
    return run_keeping(
        task.resolved,
        experiments.evaluation_key(seed),
        _artefacts(task),
        runs=task.job.runs,
        steps=task.job.steps,
        selected=range(task.start, task.stop),
        shard=False,
        progress=Progress(quiet=True),
    )


def identity() -> dict:
    """What a worker must share with the command: the package's commit and versions."""
    return {"commit": results.git_commit(), "versions": results.package_versions()}


class Study(NamedTuple):
    """The jobs, tasks and seed of a study, and where its parts go."""

    jobs: list[Job]
    tasks: list[Task]
    seed: int
    parts: Path

    def expected(self, task: Task) -> dict:
        job = task.job
        config = experiment_config(
            job.experiment, list(job.resolved), runs=job.runs, steps=job.steps, shard=False
        )
        return part_attrs(task.job.experiment, task.agent, config, self.seed)

    def done(self) -> list[Task]:
        """The tasks whose parts are there, each checked (`parts.check_part`) and with the
        records of its artefacts."""
        found = []
        for task in self.tasks:
            path = self.parts / task.part
            if path.is_file():
                check_part(path, self.expected(task), range(task.start, task.stop))
                check_records(path, _artefacts(task))
                found.append(task)
        return found

    def save(self, task: Task, rewards: np.ndarray, records: dict[Artefact, dict]) -> None:
        """Write `task`'s part and its artefacts' `records` atomically (`parts.save_part`)."""
        prepare_folder(self.parts / task.job.id)
        runs = range(task.start, task.stop)
        part = part_dataset(self.expected(task), task.agent, rewards, runs)
        save_part(self.parts / task.part, part, records)


@functools.cache
def _domain_size(name: str) -> int:
    return domains.make_domain(name).probs.size


def _cost(task: Task) -> int:
    """A rough measure of `task`'s compute (runs x steps x the size of the domain's dynamics
    `[S, A, T]`): the study starts the largest tasks first, so that a long one (Tutoring's
    BEBI) does not start last and finish alone."""
    return (task.stop - task.start) * task.job.steps * _domain_size(task.job.experiment.domain)


def _artefacts(task: Task) -> tuple[Artefact, ...]:
    """The artefacts of `task`'s agent, on the slice that starts at run 0 (their run)."""
    return artefacts(task.resolved) if task.start == 0 else ()


def local_gpus() -> list[str]:
    """This machine's NVIDIA GPUs, as `CUDA_VISIBLE_DEVICES` names: those that variable lists
    when it is set, else one per `/dev/nvidiaN`; none without a CUDA build of jaxlib (the
    `cuda` extra). Found without starting JAX's GPU backend in this process, which would
    take the GPUs' memory from the workers."""
    if not any(importlib.util.find_spec(plugin) for plugin in CUDA_PLUGINS):
        return []
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:  # "" or "-1": none
        names = [name.strip() for name in visible.split(",")]
        return [name for name in names if name and not name.startswith("-")]
    devices = [path.name.removeprefix("nvidia") for path in Path("/dev").glob("nvidia*")]
    return sorted((name for name in devices if name.isdigit()), key=int)


def worker_specs(workers: int | None, gpus: list[str]) -> dict[int, dict]:
    """The embedded cluster's workers (`SpecCluster`'s `workers`), one thread each: on a
    machine with `gpus`, one per GPU (`workers`: that many, worker `i` on GPU `i mod G`),
    each seeing its GPU alone; without, `workers` (default one per core) on the CPU. Workers
    that share a GPU do not preallocate its memory."""
    from dask.distributed import Nanny

    count = workers or len(gpus) or os.cpu_count() or 1
    shared = bool(gpus) and count > len(gpus)
    specs = {}
    for i in range(count):
        env = (
            {"JAX_PLATFORMS": "cpu"} if not gpus else {"CUDA_VISIBLE_DEVICES": gpus[i % len(gpus)]}
        )
        if shared:
            env["XLA_PYTHON_CLIENT_PREALLOCATE"] = "false"
        options = {"nthreads": 1, "env": env, "host": LOOPBACK, "silence_logs": logging.ERROR}
        specs[i] = {"cls": Nanny, "options": options}
    return specs


def local_cluster(workers: int | None, gpus: list[str]):
    """The embedded cluster (a `SpecCluster` on the loopback interface) of
    `worker_specs(workers, gpus)`, its dashboard on a free port."""
    from dask.distributed import Scheduler, SpecCluster

    return SpecCluster(
        workers=worker_specs(workers, gpus),
        scheduler={"cls": Scheduler, "options": {"host": LOOPBACK, "dashboard_address": ":0"}},
        silence_logs=logging.ERROR,
    )


@contextlib.contextmanager
def connect(scheduler: str | None, workers: int | None, progress: Progress) -> Iterator:
    """A Dask client: of the cluster at `scheduler`, or of an embedded cluster of
    `local_cluster(workers, local_gpus())`, closed at the end. Every worker is checked to
    run this package at the same commit and versions. ValueError (one line) for an address
    that cannot be reached, a cluster with no worker, or a worker that differs."""
    from dask.distributed import Client

    logging.getLogger("distributed").setLevel(logging.ERROR)
    with contextlib.ExitStack() as stack:
        if scheduler:
            try:
                client = stack.enter_context(Client(scheduler, timeout=CONNECT_TIMEOUT_S))
            except (OSError, TimeoutError, ValueError, TypeError) as error:
                reason = one_line(error)
                raise ValueError(f"scheduler: cannot reach {scheduler!r} ({reason})") from None
        else:
            cluster = stack.enter_context(local_cluster(workers, local_gpus()))
            client = stack.enter_context(Client(cluster))
        try:
            client.wait_for_workers(1, timeout=CONNECT_TIMEOUT_S)
        except TimeoutError:
            raise ValueError(
                f"scheduler: no worker joined {client.scheduler.address} in "
                f"{CONNECT_TIMEOUT_S} s; start some (`dask worker ADDRESS`)"
            ) from None
        mine = identity()
        try:
            theirs = client.run(identity)
        except Exception as error:  # noqa: BLE001 (what a worker without the package raises)
            reason = one_line(error)
            raise ValueError(
                f"scheduler: a worker cannot run ppl_imitation ({reason}); install this "
                "package (the same commit) where the workers run"
            ) from None
        for address, identity_ in theirs.items():
            for what in ("commit", "versions"):
                if identity_[what] != mine[what]:
                    raise ValueError(
                        f"scheduler: worker {address} has {what} {identity_[what]!r}, this "
                        f"command {mine[what]!r}; install the same on every worker"
                    )
        services = client.scheduler_info().get("services", {})
        link = client.dashboard_link if "dashboard" in services else None
        progress.line(
            f"Dask: {len(theirs)} workers at {client.scheduler.address}"
            + (f"; dashboard {link}" if link else "")
        )
        yield client


def compute(
    study: Study,
    todo: list[Task],
    *,
    scheduler: str | None,
    workers: int | None,
    progress: Progress,
) -> None:
    """Run `todo` on the cluster and save each part as it arrives; one bar for them all (a
    line per task when stdout is not a terminal); on a stop request (Ctrl-C), cancel the
    rest and raise `Interrupted` saying what was kept."""
    from dask.distributed import KilledWorker

    kept = len(study.tasks) - len(todo)

    def keeping(kept: int) -> None:  # what Ctrl-C says, kept current
        progress.on_interrupt = (
            f"interrupted; kept the parts of {kept} of {len(study.tasks)} tasks in "
            f"{study.parts}; rerun the same command to continue"
        )

    keeping(kept)
    with connect(scheduler, workers, progress) as client:
        futures = {
            client.submit(
                run_task, task, study.seed, pure=False, retries=RETRIES, priority=-i
            ): task
            for i, task in enumerate(sorted(todo, key=_cost, reverse=True))
        }
        pending = set(futures)
        start = time.monotonic()
        with tqdm.tqdm(
            total=len(study.tasks),
            initial=kept,
            desc="study",
            unit="task",
            disable=not progress.interactive,
        ) as bar:
            try:
                while pending:
                    done = {future for future in pending if future.done()}
                    pending -= done
                    for future in done:
                        task = futures[future]
                        try:
                            outcome = future.result()
                        except KilledWorker:
                            raise ValueError(
                                f"task {task.part}: its worker died each time it ran it (out "
                                "of memory?); give the workers more memory or the tasks fewer "
                                "runs (--runs-per-task)"
                            ) from None
                        study.save(task, *outcome)
                        bar.update()
                        kept += 1
                        keeping(kept)
                        if not progress.interactive:
                            progress.line(
                                f"  {kept}/{len(study.tasks)} {task.job.id} {task.agent} runs "
                                f"{task.start}-{task.stop - 1}, {time.monotonic() - start:.0f} s"
                            )
                    progress.check()
                    time.sleep(0 if done else 0.1)
            except KeyboardInterrupt:
                client.cancel(list(pending))
                raise Interrupted(progress.on_interrupt) from None


def _merged(study: Study, job: Job) -> xr.Dataset:
    parts = [results.load(study.parts / t.part) for t in study.tasks if t.job == job]
    merged = results.merge(parts) if len(parts) > 1 else parts[0]
    return results.select(merged, list(job.agents))


def write_outputs(study: Study, folder: Path, progress: Progress) -> dict[str, Path]:
    """Each job's outputs in `folder/<experiment>` (as `reproduce` writes them), then
    `findings.md` and `findings.csv` over the paper experiments' defaults and, when settings
    were run, `sensitivity.md` and `sensitivity.csv`, in `folder`."""
    paths, merged = {}, {}
    for job in study.jobs:
        ds = merged[job.id] = _merged(study, job)
        writers = output_writers(ds, progress=Progress(quiet=True))
        for task in study.tasks:
            if task.job == job and task.start == 0:
                part = study.parts / task.part
                writers |= artefact_writers(task.resolved, part, run=0, steps=job.steps)
        out = prepare_folder(folder / job.id)
        written = write_files(out, writers, progress=progress, replaces=ARTEFACT_OUTPUTS)
        paths |= {f"{job.id}/{name}": path for name, path in written.items()}
    defaults = [ds for ds in merged.values() if not sensitivity.setting_of(ds)]
    verdicts = findings.evaluate_table(defaults)
    tables = {}
    if verdicts:
        tables["findings"] = (
            findings.format_table(verdicts),
            [v._asdict() for v in verdicts],
            findings.FINDINGS_COLUMNS,
        )
    if len(defaults) < len(merged):
        names, rows = sensitivity.sensitivity(list(merged.values()))
        tables["sensitivity"] = (
            sensitivity.format_sensitivity(names, rows),
            sensitivity.sensitivity_records(names, rows),
            sensitivity.SENSITIVITY_COLUMNS,
        )
    for name, (table, records, columns) in tables.items():
        written = write_files(
            folder,
            {
                f"{name}.md": lambda path, table=table: path.write_text(table + "\n"),
                f"{name}.csv": lambda path, r=records, c=columns: path.write_text(
                    findings.csv_text(r, c)
                ),
            },
            progress=progress,
        )
        paths |= written
    return paths


def study(
    jobs: list[Job],
    *,
    out: Path,
    seed: int = 0,
    runs_per_task: int | None = None,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: Progress | None = None,
) -> dict[str, Path]:
    """Run `jobs` as tasks (`tasks`) on a Dask cluster (`connect`) into folder `out`, held by
    this study alone (`outputs.folder_lock`): the parts in `out/parts`, kept from an earlier
    run when made the same way, then every output (`write_outputs`). Returns the paths
    written. ValueError (one line) for bad input or a part made otherwise, before any
    compute; `Interrupted` on Ctrl-C."""
    progress = progress or Progress()
    if workers is not None and workers < 1:
        raise ValueError(f"workers: expected a positive integer, got {workers}")
    if scheduler and workers:
        raise ValueError("workers: the cluster at --scheduler has its own; give one of the two")
    with folder_lock(out) as folder:
        work = Study(jobs, tasks(jobs, runs_per_task), seed, folder / PARTS)
        done = {t.part for t in work.done()}
        todo = [t for t in work.tasks if t.part not in done]
        progress.line(
            f"study: {len(jobs)} experiments, {len(work.tasks)} tasks"
            + (f", {len(done)} kept from {work.parts}" if done else "")
        )
        if todo:
            compute(work, todo, scheduler=scheduler, workers=workers, progress=progress)
        progress.on_interrupt = (
            f"interrupted while writing the outputs; every part is kept in {work.parts}; rerun "
            "the same command to write them"
        )
        return write_outputs(work, folder, progress)
