"""The validation reports' plumbing (`validation_reports`): writers that never leave half a
file, and a report run as a command (signals, unusable folders)."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ppl_imitation.study import outputs
from ppl_imitation.study import validation_reports as reports


def test_a_figure_or_report_interrupted_while_written_leaves_the_earlier_one_whole(
    tmp_path, monkeypatch
):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure_path, report_path = tmp_path / "errors.png", tmp_path / "report.json"
    figure_path.write_bytes(b"the earlier figure")
    report_path.write_text('{"earlier": true}')
    fig = plt.figure()

    def interrupted(path, **kwargs):  # half a file, then Ctrl-C
        Path(path).write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    fig.savefig = interrupted
    with pytest.raises(KeyboardInterrupt):
        reports.save_figure(fig, figure_path)
    assert figure_path.read_bytes() == b"the earlier figure"
    write_text = Path.write_text

    def half_then_interrupted(self, text, *args, **kwargs):
        write_text(self, text[: len(text) // 2], *args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "write_text", half_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        reports.write_report(tmp_path, {"new": 1})
    monkeypatch.undo()
    assert report_path.read_text() == '{"earlier": true}'
    fig = plt.figure()
    reports.save_figure(fig, figure_path)
    assert figure_path.read_bytes()[:4] == b"\x89PNG"
    plt.close("all")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_report_stopped_by_a_signal_says_what_was_kept_and_exits_128_plus_it(tmp_path, signum):
    # The real report process: SIGINT (SIGTERM, what a batch scheduler sends) while it
    # computes gives one line and exit status 130 (143), no traceback, the earlier report.json
    # untouched and the folder's lock gone.
    (tmp_path / "report.json").write_text('{"earlier": true}')
    command = [sys.executable, "-m", "validation.replicate_study", "--quick", "--out", tmp_path]
    process = subprocess.Popen(
        command, cwd=Path(__file__).parents[2], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    try:
        assert process.stdout.readline().startswith(b"1. ")  # its first step has begun
        time.sleep(1)
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=30)
    finally:
        if process.poll() is None:  # a failure above: leave no process and no open pipe
            process.kill()
            process.communicate()
    assert process.returncode == 128 + signum, stderr.decode()[-2000:]
    lines = stderr.decode().strip().splitlines()
    assert lines[-1].startswith("interrupted: no report.json written"), lines[-5:]
    assert "Traceback" not in stderr.decode()
    assert (tmp_path / "report.json").read_text() == '{"earlier": true}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.json"]


def _report_error(out):
    """A report's run into `out` that must fail before computing: (exit status, stderr)."""
    command = [sys.executable, "-m", "validation.replicate_study", "--quick", "--out", str(out)]
    run = subprocess.run(
        command, cwd=Path(__file__).parents[2], capture_output=True, text=True, timeout=120
    )
    return run.returncode, run.stderr


def test_a_report_into_a_folder_it_cannot_use_is_one_line_and_exit_2(tmp_path):
    # An --out under a file, and a folder another command holds (its lock names a live
    # process: this one): one line naming the folder, exit 2, nothing computed.
    (tmp_path / "a-file").write_text("")
    status, stderr = _report_error(tmp_path / "a-file" / "out")
    assert status == 2 and stderr.strip().splitlines() == [
        f"replicate_study: error: out: cannot write in {str(tmp_path / 'a-file' / 'out')!r} "
        "(Not a directory)"
    ], stderr
    with outputs.folder_lock(tmp_path / "held"):
        status, stderr = _report_error(tmp_path / "held")
    lines = stderr.strip().splitlines()
    assert status == 2 and len(lines) == 1, stderr
    assert lines[0].startswith("replicate_study: error: out: ") and "in use by" in lines[0]
    assert not (tmp_path / "held" / "report.json").exists()
