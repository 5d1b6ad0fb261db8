"""Output files a user can trust (`ppl_imitation.study.outputs`), through the command that writes
them (`reproduce`): a folder that cannot be written is refused before any compute, a write
that fails leaves the previous outputs byte for byte, and one command at a time holds an
output folder (`outputs.folder_lock`: a second is refused at once, a stale lock of this host
is taken over, another host's is obeyed).

The file helpers are those of `tests/study/test_reproduce.py`; `no_compute` is
`tests/conftest.py`'s.
"""

import errno
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from ppl_imitation.study import cli, outputs, plots, reproduce, results
from tests.study.test_reproduce import REPRODUCE, _checksums, _previous_outputs


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes in read-only folders")
def test_a_read_only_folder_is_refused(tmp_path, capsys):
    tmp_path.chmod(0o500)
    try:
        assert cli.main(REPRODUCE + ["--out", str(tmp_path / "results")]) == 2
    finally:
        tmp_path.chmod(0o700)
    assert "out: cannot write" in capsys.readouterr().err


def test_a_write_failure_leaves_the_previous_outputs_byte_identical(tmp_path, monkeypatch, capsys):
    args = REPRODUCE + ["--agents", "Oracle", "--out", str(tmp_path), "--quiet"]
    assert cli.main(args) == 0
    folder = tmp_path / "chain"
    before = _checksums(folder)
    original = plots.plot_learning_curves

    def full_disk(ds, path):
        Path(path).write_bytes(b"half a figure")
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(plots, "plot_learning_curves", full_disk)
    assert cli.main(args + ["--seed", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0]
    now = _checksums(folder)
    assert {k: v for k, v in now.items() if not k.startswith(reproduce.PARTS)} == before
    assert list(now.keys() - before.keys()) == [f"{reproduce.PARTS}/Oracle.nc"]  # kept
    monkeypatch.setattr(plots, "plot_learning_curves", original)
    assert cli.main(args[:-1] + ["--seed", "1", "--resume"]) == 0
    assert "Oracle: kept from" in capsys.readouterr().out
    assert results.load(folder / "results.nc").attrs["seed"] == 1
    assert sorted(_checksums(folder)) == sorted(before)


def _lock_holder(folder: Path) -> subprocess.Popen:
    """A child process holding `folder` (`outputs.folder_lock`) until its stdin closes."""
    child = subprocess.Popen(
        [sys.executable, "-c", "import sys; from ppl_imitation.study import outputs\n"
         f"with outputs.folder_lock({str(folder)!r}):\n"
         "    print('held', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert child.stdout.readline() == "held\n"
    return child


def test_a_second_command_into_a_held_folder_refuses_at_once(tmp_path, no_compute, capsys):
    folder = tmp_path / "chain"
    _previous_outputs(folder)
    holder = _lock_holder(folder)
    try:
        before = _checksums(tmp_path)
        for args in (REPRODUCE + ["--agents", "Oracle"], ["tune", "chain", "--testing"]):
            assert cli.main(args + ["--out", str(tmp_path)]) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert err == [
                f"ppl-imitation: error: out: {str(folder)!r} is in use by another "
                f"ppl-imitation command (pid {holder.pid} on {socket.gethostname()}); wait for "
                "it to end, or write elsewhere (--out)"
            ]
            assert _checksums(tmp_path) == before
        assert no_compute == []  # refused before any compute
    finally:
        holder.communicate("", timeout=60)
    assert holder.returncode == 0
    assert not (folder / outputs.LOCK_NAME).exists()  # released as the holder ends
    assert cli.main(REPRODUCE + ["--agents", "Oracle", "--out", str(tmp_path), "--quiet"]) == 0


def test_a_stale_lock_is_taken_over_and_another_hosts_lock_is_obeyed(tmp_path, no_compute, capsys):
    ended = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    lock = tmp_path / "chain" / outputs.LOCK_NAME
    lock.parent.mkdir()
    args = REPRODUCE + ["--agents", "Oracle", "--out", str(tmp_path), "--quiet"]
    lock.write_text(json.dumps({"pid": int(ended.stdout), "host": socket.gethostname()}))
    assert cli.main(args) == 0
    assert no_compute and not lock.exists()
    assert (lock.parent / "results.nc").is_file()
    lock.write_text(json.dumps({"pid": int(ended.stdout), "host": "elsewhere"}))
    no_compute.clear()
    assert cli.main(args) == 2
    err = capsys.readouterr().err
    pid = ended.stdout.strip()
    assert f"(pid {pid} on elsewhere) (if it has ended, delete {str(lock)!r})" in err
    assert no_compute == [] and lock.exists()
