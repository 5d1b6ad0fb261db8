"""Runs of an experiment (`reproduce.py`, writing through `outputs.py`; through the command
line) a user can trust: every failure a user can cause is one line and exit 2 with the previous
outputs intact; Ctrl-C keeps the finished agents and `--resume` completes to the outputs of an
uninterrupted run; run slices merge to one run; progress output."""

import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from ppl_imitation.study import cli, outputs, plots, reproduce, results
from tests.conftest import popen_interruptible

NAMES = ("Oracle", "EGPS", "BEBI")


def _command(*args):
    return [sys.executable, "-m", "ppl_imitation", *map(str, args)]


def _cli(*args):
    return subprocess.run(_command(*args), capture_output=True, text=True, timeout=600)


def _checksums(folder: Path) -> dict[str, str]:
    """sha256 of every file under `folder` (relative paths), temporary files included."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(Path(folder).rglob("*"))
        if p.is_file()
    }


def _previous_outputs(folder: Path) -> dict[str, str]:
    """Files standing for a previous run's outputs in `folder`; returns their checksums."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("results.nc", "curves.png", "summary.txt", "summary.csv"):
        (folder / name).write_bytes(f"previous {name}".encode())
    return _checksums(folder)


def _rewards_and_config(path: Path, agents=NAMES):
    ds = results.select(results.load(path), list(agents))
    return ds["reward"].values, ds["run"].values, json.loads(ds.attrs["config"])


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    """One uninterrupted `reproduce chain --testing` of NAMES (stdout is not a terminal)."""
    out = tmp_path_factory.mktemp("uninterrupted")
    result = _cli("reproduce", "chain", "--testing", "--agents", *NAMES, "--out", out)
    assert result.returncode == 0, result.stderr
    return out / "chain", result


def test_without_a_terminal_each_agent_prints_one_line(uninterrupted):
    folder, result = uninterrupted
    lines = result.stdout.splitlines()
    for i, name in enumerate(NAMES, 1):
        assert sum(line.startswith(f"[{i}/3] {name} ") for line in lines) == 1
    assert "\r" not in result.stdout + result.stderr  # no bar
    assert not (folder / reproduce.PARTS).exists()  # parts go once the outputs are written
    assert sorted(p.name for p in folder.iterdir()) == [
        "curves.png",
        "results.nc",
        "summary.csv",
        "summary.txt",
    ]


def test_sigint_keeps_finished_agents_and_resume_completes_the_same_outputs(
    tmp_path, uninterrupted
):
    folder = tmp_path / "chain"
    before = _previous_outputs(folder)
    # No compile cache, so that the agents after Oracle are still compiling when the signal
    # comes (with a warm cache the whole testing preset can end before it).
    process = popen_interruptible(
        _command("reproduce", "chain", "--testing", "--agents", *NAMES, "--out", tmp_path),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(os.environ, PPL_IMITATION_CACHE=""),
    )
    part = folder / reproduce.PARTS / "Oracle.nc"
    deadline = time.monotonic() + 300
    while not part.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert part.exists(), process.communicate()
    sent = time.monotonic()
    process.send_signal(signal.SIGINT)
    _, err = process.communicate(timeout=60)
    assert time.monotonic() - sent < 5.0
    assert process.returncode == 130
    assert "Traceback" not in err
    message = err.strip().splitlines()[-1]
    assert "kept Oracle" in message and "--resume" in message
    now = _checksums(folder)
    assert {k: v for k, v in now.items() if not k.startswith(reproduce.PARTS)} == before
    assert not any(outputs.TEMP_PREFIX in k for k in now)

    result = _cli("reproduce", "chain", "--testing", "--agents", *NAMES, "--out", tmp_path)
    assert result.returncode == 2 and "--resume" in result.stderr  # parts are not overwritten
    result = _cli(
        "reproduce", "chain", "--testing", "--agents", *NAMES, "--out", tmp_path, "--resume"
    )
    assert result.returncode == 0, result.stderr
    assert "[1/3] Oracle: kept from" in result.stdout
    got, want = (
        _rewards_and_config(folder / "results.nc"),
        _rewards_and_config(uninterrupted[0] / "results.nc"),
    )
    np.testing.assert_array_equal(got[0], want[0])
    assert got[2] == want[2]
    for name in ("summary.txt", "summary.csv"):
        assert (folder / name).read_text() == (uninterrupted[0] / name).read_text()
    assert not (folder / reproduce.PARTS).exists()


def test_run_slices_merge_to_one_run(tmp_path, uninterrupted):
    names = ("Oracle", "BEBI")
    for i in (1, 2):
        result = _cli(
            "reproduce", "chain", "--testing", "--agents", *names, "--run-slice", f"{i}/2",
            "--out", tmp_path / "slices",
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
    first, second = (tmp_path / "slices" / f"chain-slice-{i}-of-2" / "results.nc" for i in (1, 2))
    assert list(results.load(first)["run"].values) == [0, 1]  # global run indices
    assert list(results.load(second)["run"].values) == [2, 3]
    result = _cli("merge", second, first, "--out", tmp_path / "merged")
    assert result.returncode == 0, result.stderr
    got = _rewards_and_config(tmp_path / "merged" / "chain" / "results.nc", names)
    want = _rewards_and_config(uninterrupted[0] / "results.nc", names)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2] == want[2]
    result = _cli("merge", first, first, second, "--out", tmp_path / "twice")
    assert result.returncode == 2 and "more than one dataset" in result.stderr
    assert not (tmp_path / "twice").exists()


def _toy(path: Path, agent: str = "Oracle", **attrs) -> Path:
    ds = results.make_dataset(
        {agent: np.ones((4, 300))}, experiment="chain", domain="chain", seed=0,
        config={"runs": 4},
    )  # fmt: skip
    ds.attrs.update(attrs)
    results.save(ds, path)
    return path


@pytest.fixture
def files(tmp_path):
    """Paths a user may pass: results of another seed, damaged and foreign files."""
    good = _toy(tmp_path / "good.nc")
    data = good.read_bytes()
    (tmp_path / "truncated.nc").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty.nc").write_bytes(b"")
    (tmp_path / "text.nc").write_text("not netCDF\n")
    xr.Dataset({"x": ("y", np.arange(3))}).to_netcdf(tmp_path / "foreign.nc", engine="h5netcdf")
    _toy(tmp_path / "seed1.nc", seed=1)
    _toy(tmp_path / "other_agent.nc", "BE")
    (tmp_path / "a_file").write_text("a file\n")
    return tmp_path


REPRODUCE = ["reproduce", "chain", "--testing"]


@pytest.mark.parametrize(
    "args, match",
    [
        (REPRODUCE + ["--out", "{a_file}"], "out: cannot write"),
        (REPRODUCE + ["--out", "/proc/x"], "out: cannot write"),
        (["reproduce", "chain", "--runs", "100000000"], "GiB"),
        (REPRODUCE + ["--run-slice", "5/5"], "run-slice"),
        (REPRODUCE + ["--run-slice", "0/3"], "run-slice"),
        (REPRODUCE + ["--run-slice", "4/3"], "run-slice"),
        (REPRODUCE + ["--run-slice", "x"], "run-slice"),
        (REPRODUCE + ["--runs", "2.5"], "positive integer, got '2.5'"),
        (REPRODUCE + ["--agents", "Oracle", "Oracle"], "more than once"),
        (REPRODUCE + ["--agents", "Nobody"], "unknown Nobody"),
        (["reproduce", "nowhere"], "unknown name 'nowhere'"),
        (REPRODUCE + ["--agents", "Oracle", "--resume"], "{parts}"),  # a damaged part
        (["tune", "chain", "--testing", "--agents", "BE"], "BE has no ε"),
        (["render", "loop"], "cannot render 'loop'"),
        (["summarize", "{truncated}"], "truncated"),
        (["summarize", "{empty}"], "not a readable netCDF"),
        (["summarize", "{text}"], "not a readable netCDF"),
        (["summarize", "{foreign}"], "not a results file"),
        (["summarize", "{missing}"], "no file"),
        (["merge", "{good}", "{truncated}"], "truncated"),
        (["merge", "{good}", "{foreign}"], "not a results file"),
        (["merge", "{good}", "{seed1}"], "seed differs (0 vs 1)"),
        (["merge", "{good}"], "at least two"),
        (["merge", "{good}", "{good}"], "more than one dataset"),
        (["merge", "{good}", "{other_agent}", "--out", "{a_file}"], "out: cannot write"),
    ],
)
def test_each_user_failure_is_one_line_exit_2_and_writes_nothing(args, match, files, capsys):
    out = files / "out"
    parts = out / "chain" / reproduce.PARTS
    _previous_outputs(out / "chain")
    if "--resume" in args:
        parts.mkdir()
        (parts / "Oracle.nc").write_bytes(b"damaged")
    before = _checksums(files)
    names = {p.stem: str(p) for p in files.iterdir()} | {"missing": str(files / "missing.nc")}
    names["parts"] = str(parts / "Oracle.nc")
    args = [a.format(**names) for a in args]
    if "--out" not in args and args[0] in ("reproduce", "tune", "merge"):
        args += ["--out", str(out)]
    assert cli.main(args) == 2
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ppl-imitation: error:"), captured.err
    assert match.format(**names) in err[0]
    assert "np." not in err[0]
    assert _checksums(files) == before


def test_existing_parts_without_resume_are_refused(tmp_path, capsys):
    parts = tmp_path / "chain" / reproduce.PARTS
    parts.mkdir(parents=True)
    _toy(parts / "Oracle.nc")
    before = _checksums(tmp_path)
    assert cli.main(REPRODUCE + ["--agents", "Oracle", "--out", str(tmp_path)]) == 2
    assert "--resume" in capsys.readouterr().err
    assert _checksums(tmp_path) == before


def test_a_stop_request_ends_a_run_between_chunks_and_the_bar_shows_rate():
    progress = reproduce.Progress()
    progress.interactive = True  # as on a terminal
    with progress.bar("BE", 100) as on_chunk:
        on_chunk(40)
        progress.stop.set()
        with pytest.raises(KeyboardInterrupt):
            on_chunk(80)


def test_the_bar_shows_steps_rate_and_eta(capsys):
    progress = reproduce.Progress()
    progress.interactive = True
    with progress.bar("BEBI", 100) as on_chunk:
        for done in (25, 50, 100):
            on_chunk(done)
    err = capsys.readouterr().err
    assert "BEBI" in err and "100/100" in err and "step/s" in err and "<" in err  # ETA


def test_without_a_terminal_a_line_reports_the_steps_at_most_every_interval(capsys):
    # The bar starts at 0 s; the first chunk of 100 steps ends at 60 s (it compiles), each of
    # the 99 others takes 1 s (chunk j ends at 60 + j s).
    times = iter([0.0] + [60.0 + j for j in range(100)])
    progress = reproduce.Progress(every_s=60, clock=lambda: next(times))
    progress.interactive = False  # stdout is a file
    with progress.bar("BEBI", 10_000) as on_chunk:
        for done in range(100, 10_001, 100):
            on_chunk(done)
    lines = capsys.readouterr().out.splitlines()
    # At 60 s no rate is known yet; at 120 s (chunk 60: 6100 steps) 39 chunks of 1 s are left;
    # no line between, nor at the end (159 s).
    assert lines == [
        "  BEBI: 100/10000 steps, 60 s",
        "  BEBI: 6100/10000 steps, 120 s, about 39 s left",
    ]


def test_quiet_prints_no_progress(tmp_path, capsys):
    assert cli.main(REPRODUCE + ["--agents", "Oracle", "--out", str(tmp_path), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "[1/1]" not in out and "Oracle" not in out and "results.nc" in out


def test_version_and_usage():
    import importlib.metadata

    result = _cli("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"ppl-imitation {importlib.metadata.version('ppl-imitation')}"
    result = _cli()
    assert result.returncode == 2 and "usage: ppl-imitation" in result.stderr
    assert "reproduce" in result.stderr


@pytest.mark.parametrize(
    "args",
    [
        REPRODUCE + ["--agents", "Oracle", "EGPS"],
        ["tune", "chain", "--testing", "--agents", "EGPS"],
    ],
)
def test_no_shard_reaches_the_harness(args, tmp_path, no_compute):
    for flags, want in (([], True), (["--no-shard"], False)):
        no_compute.clear()
        assert cli.main(args + flags + ["--quiet", "--out", str(tmp_path / str(want))]) == 0
        assert no_compute and set(no_compute) == {want}


def _interrupted(out: Path, *agents: str, monkeypatch) -> Path:
    """The parts of `reproduce chain --testing --agents *agents` that failed writing its
    outputs (all agents finished); returns the parts folder."""

    def full_disk(ds, path):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    with monkeypatch.context() as patch:
        patch.setattr(plots, "plot_learning_curves", full_disk)
        assert cli.main(REPRODUCE + ["--agents", *agents, "--out", str(out), "--quiet"]) == 2
    parts = out / "chain" / reproduce.PARTS
    assert sorted(p.name for p in parts.iterdir()) == sorted(f"{a}.nc" for a in agents)
    return parts


def test_a_run_keeps_the_parts_of_agents_it_does_not_run(tmp_path, no_compute, monkeypatch, capsys):
    parts = _interrupted(tmp_path, "Oracle", "EGBS", "EGPS", "BE", monkeypatch=monkeypatch)
    unused = {name: _checksums(parts)[name] for name in ("EGBS.nc", "EGPS.nc")}
    capsys.readouterr()
    out = ["--out", str(tmp_path)]
    assert cli.main(REPRODUCE + ["--agents", "Oracle", "BE", "--resume"] + out) == 0
    printed = capsys.readouterr().out
    assert "[1/2] Oracle: kept from" in printed and "[2/2] BE: kept from" in printed
    assert f"kept EGBS.nc, EGPS.nc in {parts} (agents not in this run)" in printed.splitlines()
    assert _checksums(parts) == unused  # the used parts are gone, the others intact
    ds = results.load(tmp_path / "chain" / "results.nc")
    assert list(ds["agent"].values) == ["Oracle", "BE"]
    # A new run of other agents is not refused for them, and keeps them too.
    assert cli.main(REPRODUCE + ["--agents", "Oracle", "--quiet"] + out) == 0
    assert _checksums(parts) == unused


@pytest.mark.parametrize(
    "flags, was, now",
    [
        (["--no-shard"], "shard=True", "shard=False"),
        (["--seed", "3"], "seed=0", "seed=3"),
        (["--steps", "300"], "steps=400", "steps=300"),  # the testing preset's 400 steps
        (["--runs", "2"], "run indices='0-3' and runs=4", "run indices='0-1' and runs=2"),
    ],
)
def test_resume_names_the_option_that_differs(
    flags, was, now, tmp_path, no_compute, monkeypatch, capsys
):
    parts = _interrupted(tmp_path, "Oracle", "EGPS", monkeypatch=monkeypatch)
    capsys.readouterr()
    before = _checksums(tmp_path)
    args = REPRODUCE + ["--agents", "Oracle", "EGPS", "--out", str(tmp_path), "--resume"]
    assert cli.main(args + flags) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"ppl-imitation: error: resume: {str(parts / 'Oracle.nc')!r} was made with {was}, this "
        f"run has {now}; resume with the same options, or delete that file to recompute it"
    ]
    assert _checksums(tmp_path) == before


def test_resume_names_an_agent_setting_that_differs(tmp_path, no_compute, monkeypatch, capsys):
    from ppl_imitation.study import experiments

    parts = _interrupted(tmp_path, "EGPS", monkeypatch=monkeypatch)
    tuned = experiments.resolve(experiments.EXPERIMENTS["chain"], "EGPS").settings["epsilon"]
    assert tuned != 0.5
    shipped = reproduce.resolve
    monkeypatch.setattr(reproduce, "resolve", lambda e, name: shipped(e, name, {"epsilon": 0.5}))
    capsys.readouterr()
    assert cli.main(REPRODUCE + ["--agents", "EGPS", "--out", str(tmp_path), "--resume"]) == 2
    err = capsys.readouterr().err
    assert f"made with agents.EGPS.epsilon={tuned!r}, this run has agents.EGPS.epsilon=0.5;" in err
    assert (parts / "EGPS.nc").is_file()


def test_reproduce_setting_errors_are_one_line(tmp_path, capsys):
    out = tmp_path / "out"
    for argv, message in (
        (["loop", "--setting", "redraw-1"], "not on 'loop'"),
        (["loop", "--setting", "prior-0.1", "--agents", "Oracle", "BE"], "does not change Oracle"),
        (["loop", "--setting", "prior"], "unknown name 'prior'"),
    ):
        assert cli.main(["reproduce", *argv, "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0] and not out.exists()
