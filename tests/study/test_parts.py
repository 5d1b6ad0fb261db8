"""Tests of `ppl_imitation.study.parts`: the artefact hook (the checks of the parts and resuming
are tested through runs in `tests/study/test_reproduce.py` and `tests/study/test_study.py`, the
⊥ map, the one artefact, in `tests/study/test_none_map.py` and `tests/study/test_cli.py`)."""

import numpy as np
import pytest

from ppl_imitation.learning import harness
from ppl_imitation.study import parts, reproduce
from ppl_imitation.study.experiments import EXPERIMENTS


def test_an_artefact_keeps_its_record_beside_the_part_and_writes_its_output(monkeypatch, tmp_path):
    """An entry of `ARTEFACTS` is all an extra per-agent output needs: `reproduce` keeps what
    it records of the run's end beside the part of each agent it applies to, writes its
    output from that file (nothing rerun) and removes it with the parts."""

    def run_many(key, agent, learner, mentor, *, num_runs, num_steps, runs, on_chunk, **_):
        on_chunk(num_steps, lambda: {"run": np.asarray(runs)[:, None] + 0.5})
        return np.zeros((len(runs), num_steps), np.float32)

    def writer(resolved, record, *, run, steps):
        with np.load(record) as arrays:
            kept = arrays["run"].tolist()
        return lambda path: path.write_text(f"{resolved.label} run {run}, {steps} steps: {kept}")

    runs = parts.Artefact(
        ".runs.npz",
        lambda resolved: resolved.label == "Oracle",
        lambda internals: {"run": internals["run"][0]},
        writer,
        "runs_{}.txt",
    )
    monkeypatch.setattr(harness, "run_many", run_many)
    monkeypatch.setattr(harness, "compile_ahead", lambda *args, **kwargs: None)
    monkeypatch.setattr(parts, "ARTEFACTS", (*parts.ARTEFACTS, runs))
    paths = reproduce.reproduce(
        EXPERIMENTS["chain"],
        runs=4,
        steps=10,
        agent_names=("Oracle", "EGPS"),
        seed=0,
        out=tmp_path,
        run_slice=reproduce.RunSlice(2, 2),
        progress=reproduce.Progress(quiet=True),
    )
    folder = tmp_path / "chain-slice-2-of-2"
    assert (folder / "runs_Oracle.txt").read_text() == "Oracle run 2, 10 steps: [2.5]"
    assert [name for name in paths if name.startswith("runs_")] == ["runs_Oracle.txt"]
    assert not (folder / parts.PARTS).exists()


def test_a_part_without_its_artefacts_record_is_refused_with_one_line(tmp_path):
    """Resume keeps a part only with the records its outputs are drawn from."""
    part = tmp_path / "BEBI-none.nc"
    part.write_bytes(b"")
    parts.check_records(part, ())  # no artefact: nothing needed
    parts.NONE_MAP.path(part).write_bytes(b"")
    parts.check_records(part, (parts.NONE_MAP,))
    parts.NONE_MAP.path(part).unlink()
    with pytest.raises(ValueError, match=r"^resume: .*BEBI-none\.nc' has no .* beside it") as err:
        parts.check_records(part, (parts.NONE_MAP,))
    assert "\n" not in str(err.value)
