"""Tests of `ppl_imitation.study.none_map`: where the ⊥ weight goes, drawn from the record a run
keeps (the output file itself is checked in `tests/study/test_cli.py`)."""

import numpy as np

from ppl_imitation.learning import domains, harness
from ppl_imitation.study import cli, gridplot
from ppl_imitation.study.experiments import EXPERIMENTS


def test_the_none_map_is_the_first_runs_final_record_with_no_rerun(monkeypatch, tmp_path):
    """The map draws run 0's `internals` after its last step as `run_many` computed it in
    the batch of runs: nothing is rerun."""
    monkeypatch.setenv("PPL_IMITATION_CACHE", "")
    seen = {}
    run_many = harness.run_many

    def recording_run_many(*args, on_chunk, **kwargs):
        def spy(done, internals):
            seen["record"] = internals()  # the last call's: after the last chunk
            on_chunk(done, internals)

        return run_many(*args, on_chunk=spy, **kwargs)

    def no_rollout(*args, **kwargs):
        raise AssertionError("the map must not rerun a run")

    drawn = []
    monkeypatch.setattr(harness, "run_many", recording_run_many)
    monkeypatch.setattr(harness, "rollout", no_rollout)
    monkeypatch.setattr(
        gridplot,
        "plot_cell_map",
        lambda learner, values, path, **kw: drawn.append(values) or path.write_bytes(b"png"),
    )
    args = [
        "reproduce",
        "flagworld-diagonal",
        "--testing",
        "--agents",
        "BEBI-none",
        "--out",
        str(tmp_path),
        "--quiet",
    ]
    assert cli.main(args) == 0
    experiment = EXPERIMENTS["flagworld-diagonal"]
    learner = domains.make_domain(experiment.domain)  # BEBI-none has no domain parameters
    record = seen["record"]
    visits = record["mentor_counts"][0].sum((0, -1))
    expected = gridplot.cell_map(learner, record["weights"][0][:, -1], visits)
    np.testing.assert_array_equal(drawn[-1], expected)
