"""`ppl-imitation study`: the plan of tasks, and whole studies on real Dask clusters of
separate processes (an embedded LocalCluster, and a `dask scheduler` with `dask worker`s
started here), each checked bit for bit against a serial `reproduce` of the same agents."""

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import psutil
import pytest

from ppl_imitation.study import experiments, findings, results, study
from ppl_imitation.study.experiments import EXPERIMENTS, PAPER_EXPERIMENTS, SETTINGS
from tests.conftest import popen_interruptible

# A small study: two cheap agents of one experiment, testing preset (4 runs x 400 steps), in
# tasks of 2 runs (4 tasks).
SMALL = ["--experiments", "loop", "--agents", "Oracle", "EGBS", "--testing"]
TASKS = 4


def _command(*args):
    return [sys.executable, "-m", "ppl_imitation.study.cli", *args]


def _cli(*args, timeout=300):
    return subprocess.run(_command(*args), capture_output=True, text=True, timeout=timeout)


@pytest.fixture(autouse=True)
def _session_cache(monkeypatch):
    monkeypatch.setenv("PPL_IMITATION_CACHE", "")  # the test session's compile cache


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    """`reproduce loop --testing --agents Oracle EGBS`, the serial answer."""
    out = tmp_path_factory.mktemp("serial")
    env = os.environ | {"PPL_IMITATION_CACHE": ""}
    subprocess.run(
        _command("reproduce", "loop", "--testing", "--agents", "Oracle", "EGBS")
        + ["--out", str(out), "--quiet"],
        check=True,
        capture_output=True,
        env=env,
        timeout=300,
    )
    return results.load(out / "loop" / "results.nc")


def _same_as_serial(folder, serial):
    ds = results.load(folder / "loop" / "results.nc")
    assert list(ds["agent"].values) == list(serial["agent"].values)
    for variable in ("reward", "windowed"):
        np.testing.assert_array_equal(ds[variable].values, serial[variable].values)


# The plan.


def test_the_paper_is_the_six_experiments_with_their_agents_and_presets():
    jobs = study.plan("paper")
    assert [j.id for j in jobs] == list(PAPER_EXPERIMENTS)
    for job in jobs:
        e = EXPERIMENTS[job.id]
        assert (job.agents, job.runs, job.steps) == (e.agents, e.default.runs, e.default.steps)
    beyond = {j.id for j in study.plan("beyond")}
    assert beyond == set(EXPERIMENTS) - set(PAPER_EXPERIMENTS)
    assert len(study.plan("all")) == len(study.plan("settings")) + len(beyond)


def test_settings_add_every_setting_on_its_experiments_with_its_agents():
    jobs = study.plan("settings", testing=True)
    expected = [(n, "") for n in PAPER_EXPERIMENTS] + [
        (n, s.name) for s in SETTINGS.values() for n in s.experiments
    ]
    assert [(j.experiment.name, j.experiment.setting) for j in jobs] == expected
    for job in jobs[len(PAPER_EXPERIMENTS) :]:
        assert job.agents == SETTINGS[job.experiment.setting].agents
        assert (job.runs, job.steps) == (4, 400)


def test_restrictions_leave_out_what_has_no_agent_and_check_names():
    jobs = study.plan("settings", setting_names=("redraw-1",), agent_names=("PSRL", "BE"))
    # redraw-1 runs PSRL and PSBI on flagworld and tutoring; BE is in every paper experiment
    assert [(j.id, j.agents) for j in jobs] == [(n, ("BE",)) for n in PAPER_EXPERIMENTS] + [
        ("flagworld@redraw-1", ("PSRL",)),
        ("tutoring@redraw-1", ("PSRL",)),
    ]
    for kwargs, message in [
        ({"work": "most"}, "work: unknown 'most'"),
        ({"experiment_names": ("atlantis",)}, "experiments: unknown atlantis"),
        ({"setting_names": ("epsilon-9",)}, "settings: unknown epsilon-9"),
        ({"agent_names": ("Nobody",)}, "agents: unknown Nobody"),
        ({"runs": 0}, "runs, steps"),
        ({"agent_names": ("PSRL",)}, "nothing to run: no experiment of 'paper' matches"),
        ({"work": "beyond", "experiment_names": ("loop",)}, "nothing to run"),
    ]:
        with pytest.raises(ValueError, match=message):
            study.plan(**kwargs)


def test_tasks_cover_every_run_of_every_agent_once():
    jobs = study.plan("paper", experiment_names=("loop", "chain"), runs=7)
    for size, per_agent in [(None, 1), (3, 3), (7, 1), (10, 1)]:
        tasks = study.tasks(jobs, size)
        assert len(tasks) == per_agent * sum(len(j.agents) for j in jobs)
        for job in jobs:
            for agent in job.agents:
                mine = [range(t.start, t.stop) for t in tasks if t.job == job and t.agent == agent]
                assert [r for span in mine for r in span] == list(range(7))
    assert len({t.part for t in study.tasks(jobs, 3)}) == len(study.tasks(jobs, 3))
    with pytest.raises(ValueError, match="runs-per-task"):
        study.tasks(jobs, 0)


# Whole studies on real clusters.


def test_a_local_cluster_study_equals_serial_reproduce_and_writes_the_findings(tmp_path, serial):
    result = _cli("study", *SMALL, "--runs-per-task", "2", "--workers", "2", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    assert "Dask: 2 workers" in result.stdout
    assert [line for line in result.stdout.splitlines() if f"/{TASKS} loop" in line]
    _same_as_serial(tmp_path, serial)
    parts = sorted(p.name for p in (tmp_path / "parts" / "loop").iterdir())
    assert parts == [f"{a}.runs-{i}-{i + 1}.nc" for a in ("EGBS", "Oracle") for i in (0, 2)]
    verdicts = findings.holm(findings.evaluate_all(serial))
    assert (tmp_path / "findings.md").read_text() == findings.format_table(verdicts) + "\n"
    rows = (tmp_path / "findings.csv").read_text().splitlines()
    assert rows[0] == ",".join(findings.FINDINGS_COLUMNS) and len(rows) == 1 + len(verdicts)
    # a rerun keeps every part and computes nothing (no cluster is started)
    again = _cli("study", *SMALL, "--runs-per-task", "2", "--out", str(tmp_path))
    assert again.returncode == 0, again.stderr
    assert f"{TASKS} tasks, {TASKS} kept" in again.stdout and "Dask" not in again.stdout
    _same_as_serial(tmp_path, serial)


def test_a_study_on_a_dask_scheduler_and_workers_started_by_hand(tmp_path, serial):
    file = tmp_path / "scheduler.json"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    started = [
        subprocess.Popen(
            dask
            + ["--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(file)]
            + ["--no-dashboard"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        while not file.exists():
            assert started[0].poll() is None
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written whole
        address = json.loads(file.read_text())["address"]
        for _ in range(2):
            started.append(
                subprocess.Popen(
                    [sys.executable, "-m", "distributed.cli.dask_worker", address]
                    + ["--nthreads", "1", "--no-dashboard", "--local-directory", str(tmp_path)],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        out = tmp_path / "out"
        result = _cli(
            "study", *SMALL, "--runs-per-task", "1", "--scheduler", address, "--out", str(out)
        )
        assert result.returncode == 0, result.stderr
        assert f"workers at {address}" in result.stdout
        _same_as_serial(out, serial)
    finally:
        for process in started:
            process.kill()
            process.wait()


def _workers(process):
    """The Dask worker processes of a study's embedded cluster."""
    return [
        p
        for p in psutil.Process(process.pid).children(recursive=True)
        if "resource_tracker" not in " ".join(p.cmdline())
    ]


def _start(args, tmp_path):
    return popen_interruptible(
        _command("study", *args, "--out", str(tmp_path)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_a_task(process):
    """Read the study's lines until its first task has finished."""
    for line in process.stdout:
        if line.startswith("  1/"):
            return
    pytest.fail(process.stderr.read())


def _gone(workers):
    """The workers end within 5 s of the command (it kills them as it exits; a killed process
    with much memory takes a moment to go)."""
    _, alive = psutil.wait_procs(workers, timeout=5)
    running = []
    for worker in alive:
        with contextlib.suppress(psutil.NoSuchProcess):  # gone since
            if worker.status() != psutil.STATUS_ZOMBIE:
                running.append(worker)
    assert not running, running


def _paused_after_a_task(process):
    """The study's workers, stopped (SIGSTOP) once its first task has finished: no other
    task can finish, so a signal sent now lands mid-study however slow this test is."""
    _wait_for_a_task(process)
    workers = _workers(process)
    for worker in workers:
        worker.suspend()
    return workers


def test_a_worker_killed_mid_study_has_its_task_rerun_and_the_results_are_the_same(
    tmp_path, serial
):
    process = _start([*SMALL, "--runs-per-task", "1", "--workers", "2"], tmp_path)
    try:
        _wait_for_a_task(process)
        workers = _workers(process)
        assert len(workers) == 2
        workers[0].kill()
        out, err = process.communicate(timeout=300)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert out.count(f"/{2 * TASKS} loop") == 2 * TASKS - 1  # every other task, once
    _same_as_serial(tmp_path, serial)


def test_ctrl_c_stops_within_2_s_keeps_the_parts_and_a_rerun_resumes(tmp_path, serial):
    process = _start([*SMALL, "--runs-per-task", "1", "--workers", "1"], tmp_path)
    try:
        workers = _paused_after_a_task(process)
        process.send_signal(signal.SIGINT)
        start = time.monotonic()
        out, err = process.communicate(timeout=30)
        took = time.monotonic() - start
    finally:
        process.kill()
    assert process.returncode == 130 and took < 2, (took, err)
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: interrupted; kept the parts of")
    _gone(workers)
    kept = len(list((tmp_path / "parts" / "loop").glob("*.nc")))
    assert 1 <= kept < 2 * TASKS and f"of {kept} of {2 * TASKS} tasks" in err[0]
    again = _cli("study", *SMALL, "--runs-per-task", "1", "--workers", "1", "--out", str(tmp_path))
    assert again.returncode == 0, again.stderr
    assert f"{kept} kept from" in again.stdout
    computed = [line for line in again.stdout.splitlines() if f"/{2 * TASKS} loop" in line]
    assert len(computed) == 2 * TASKS - kept
    _same_as_serial(tmp_path, serial)


def test_sigterm_stops_a_study_with_one_line_and_exit_143(tmp_path):
    # What a batch scheduler sends: handled as Ctrl-C is, with its own status.
    process = _start([*SMALL, "--runs-per-task", "1", "--workers", "1"], tmp_path)
    try:
        workers = _paused_after_a_task(process)
        process.send_signal(signal.SIGTERM)
        out, err = process.communicate(timeout=30)
    finally:
        process.kill()
    assert process.returncode == 143, err
    err = err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: interrupted; kept the parts of")
    _gone(workers)


def test_on_a_gpu_machine_each_worker_sees_its_own_gpu():
    # No GPU here: the specs for two named GPUs, then real worker processes started from
    # them, each asked what it sees.
    from dask.distributed import Client

    one_each = study.worker_specs(None, ["3", "5"])
    envs = [spec["options"]["env"] for spec in one_each.values()]
    assert all(spec["options"]["host"] == "127.0.0.1" for spec in one_each.values())
    assert envs == [{"CUDA_VISIBLE_DEVICES": "3"}, {"CUDA_VISIBLE_DEVICES": "5"}]
    assert all(spec["options"]["nthreads"] == 1 for spec in one_each.values())
    shared = [spec["options"]["env"] for spec in study.worker_specs(3, ["3", "5"]).values()]
    assert [env["CUDA_VISIBLE_DEVICES"] for env in shared] == ["3", "5", "3"]
    assert all(env["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false" for env in shared)
    cpu = study.worker_specs(2, [])
    assert [spec["options"]["env"] for spec in cpu.values()] == [{"JAX_PLATFORMS": "cpu"}] * 2
    with study.local_cluster(None, ["3", "5"]) as cluster, Client(cluster) as client:
        seen = client.run(os.getenv, "CUDA_VISIBLE_DEVICES")
    assert sorted(seen.values()) == ["3", "5"]


def test_without_a_cuda_jaxlib_no_gpu_is_used(monkeypatch):
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "0,1")
    assert study.local_gpus() == []  # this machine's jaxlib is the CPU build


@pytest.mark.parametrize(
    "address, message",
    [
        ("tcp://127.0.0.1:1", "scheduler: cannot reach 'tcp://127.0.0.1:1'"),
        ("nowhere://x", "scheduler: cannot reach 'nowhere://x'"),
    ],
)
def test_a_bad_scheduler_address_is_one_line_and_exit_2(address, message, tmp_path):
    result = _cli("study", *SMALL, "--scheduler", address, "--out", str(tmp_path))
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]
    assert result.stderr.startswith(f"ppl-imitation: error: {message}"), result.stderr


def test_a_second_study_on_one_folder_refuses_with_one_line(tmp_path):
    from ppl_imitation.study import outputs

    with outputs.folder_lock(tmp_path):  # this test's process holds it
        result = _cli("study", *SMALL, "--out", str(tmp_path))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"ppl-imitation: error: out: {str(tmp_path)!r} is in use by another ppl-imitation "
        f"command (pid {os.getpid()} on {os.uname().nodename}); wait for it to end, or write "
        "elsewhere (--out)"
    )


def test_parts_from_another_commit_are_one_line_and_exit_2(tmp_path, serial):
    job = study.plan("paper", experiment_names=("loop",), agent_names=("Oracle",), testing=True)
    (task,) = study.tasks(job)
    work = study.Study(job, [task], 0, tmp_path / "parts")
    work.save(task, serial["reward"].sel(agent="Oracle").values, {})
    path = tmp_path / "parts" / task.part
    ds = results.load(path)
    ds.attrs["commit"] = "0123abc"
    results.save(ds, path)
    args = ["--experiments", "loop", "--agents", "Oracle", "--testing"]
    result = _cli("study", *args, "--out", str(tmp_path))
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert f"resume: {str(path)!r} was made with commit='0123abc'" in result.stderr
    assert "Dask" not in result.stdout  # refused before any cluster started


def test_an_experiment_under_a_setting_keeps_its_name_in_the_parts():
    (job,) = study.plan(
        "settings", experiment_names=("loop",), setting_names=("epsilon-0.1",), testing=True
    )[1:]
    assert job.experiment == experiments.under_setting(EXPERIMENTS["loop"], "epsilon-0.1")
    assert study.tasks([job])[0].part == "loop@epsilon-0.1/EGBS.runs-0-3.nc"


@pytest.mark.parametrize("kind", ["SLURMCluster", "PBSCluster"])
def test_the_documented_batch_cluster_starts_single_threaded_workers_of_this_venv(kind):
    """docs/study.md's dask-jobqueue example (up to submitting jobs, which needs a queue):
    its job script starts one Dask worker of one thread after the documented prologue, on
    the cluster's scheduler."""
    text = (Path(__file__).parents[2] / "docs" / "study.md").read_text()
    example = text.split("```python\n")[1].split("```")[0]
    setup = example.split("cluster.scale")[0].replace("SLURMCluster", kind)
    namespace = {}
    exec(setup, namespace)
    cluster = namespace["cluster"]
    try:
        script = cluster.job_script()
        address = cluster.scheduler_address
    finally:
        cluster.close()
    assert "source /path/to/ppl_imitation/.venv/bin/activate" in script
    assert "distributed.cli.dask_worker" in script and "--nthreads 1" in script
    assert address in script


def test_the_largest_tasks_start_first(tmp_path):
    """One worker runs the tasks in the order they start: No-South's (64 x 4 x 9 dynamics)
    before Loop's (9 x 2 x 9), though Loop comes first in the plan."""
    args = ["--experiments", "loop", "nosouth", "--agents", "Oracle", "--testing"]
    result = _cli("study", *args, "--workers", "1", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    done = [line.split()[1] for line in result.stdout.splitlines() if line.startswith("  ")]
    assert done == ["nosouth", "loop"], result.stdout
